"""Threads for the blocks of frames of the weights (numpy releases the GIL in its loops).

The weights (both methods) and their temporal smoothing work on blocks of frames that do
not depend on each other; :func:`map_blocks` runs such blocks on a few threads. Each block
computes exactly what it computes alone, so the result is the same, bit for bit, with any
number of threads (tested).

The number of threads is :func:`threads`: the ``SMEAR_THREADS`` environment variable when
it is set (a positive integer), else the CPUs this process may run on, at most
:data:`MAX_THREADS`. Processes that already run one job per core (the harness's batch and
bake workers) call :func:`set_threads` with 1, as they do for BLAS.
"""

from __future__ import annotations

import os
from collections.abc import Callable, Iterable
from concurrent.futures import ThreadPoolExecutor

#: Environment variable with the number of threads (a positive integer).
ENV = "SMEAR_THREADS"
#: Most threads used by default (more rarely pays for numpy passes of this size).
MAX_THREADS = 4

_threads: int | None = None


def _cpus() -> int:
    try:
        return len(os.sched_getaffinity(0))
    except (AttributeError, OSError):  # not on Linux
        return os.cpu_count() or 1


def _from_env() -> int | None:
    text = os.environ.get(ENV)
    if text is None or not text.strip():
        return None
    try:
        n = int(text)
    except ValueError:
        n = 0
    if n < 1:
        raise ValueError(f"{ENV} must be a positive integer, got {text!r}")
    return n


def threads() -> int:
    """Threads that :func:`map_blocks` uses (see the module notes)."""
    if _threads is not None:
        return _threads
    env = _from_env()
    return env if env is not None else max(1, min(MAX_THREADS, _cpus()))


def set_threads(n: int | None) -> None:
    """Use ``n`` threads from now on (``None``: back to the default)."""
    global _threads
    if n is not None and (isinstance(n, bool) or not isinstance(n, int) or n < 1):
        raise ValueError(f"threads must be a positive integer or None, got {n!r}")
    _threads = n


#: Fewest numbers a call's blocks must hold in all for threads to pay (measured: the
#: Knight's smoothing, 7k vertices x 58 frames, is 0.4 ms slower on two threads).
MIN_WORK = 1 << 20


def map_blocks(fn: Callable[[int], None], starts: Iterable[int], *, work: int = MIN_WORK) -> None:
    """``fn(start)`` for every block start, on :func:`threads` threads when there are
    several blocks and ``work`` (the numbers they hold in all) is at least
    :data:`MIN_WORK`. ``fn`` writes its own block's rows of its outputs (nothing shared)."""
    todo = list(starts)
    n = min(threads(), len(todo)) if work >= MIN_WORK else 1
    if n <= 1:
        for s in todo:
            fn(s)
        return
    # A pool per call (two threads start in about 0.1 ms): nothing is left running for
    # a fork to copy.
    with ThreadPoolExecutor(max_workers=n, thread_name_prefix="smear-blocks") as pool:
        for _ in pool.map(fn, todo):
            pass
