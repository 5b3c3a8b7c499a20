"""Machine-independent bounds for tests that used to assert times: the memory a block
allocates (``tracemalloc``), and how many Python lines it runs (a trace that aborts the
block as soon as it passes the bound, so a runaway loop fails at once instead of hanging).
"""

from __future__ import annotations

import contextlib
import sys
import tracemalloc
from collections.abc import Iterator
from typing import Any


class Peak:
    mb = 0.0


@contextlib.contextmanager
def peak_mb() -> Iterator[Peak]:
    """``with peak_mb() as p: ...``; then ``p.mb`` is the block's peak allocation in MB."""
    tracemalloc.start()
    peak = Peak()
    try:
        yield peak
    finally:
        peak.mb = tracemalloc.get_traced_memory()[1] / 1e6
        tracemalloc.stop()


class TooManyLines(AssertionError):
    pass


@contextlib.contextmanager
def at_most_lines(limit: int) -> Iterator[None]:
    """Fail (``TooManyLines``) as soon as the block has run ``limit`` Python lines: work that
    must be vectorized (or refused before it starts) runs a few hundred."""
    count = 0

    def trace(frame: Any, event: str, arg: Any) -> Any:
        nonlocal count
        if event == "line":
            count += 1
            if count > limit:
                raise TooManyLines(f"more than {limit} Python lines run")
        return trace

    old = sys.gettrace()
    # new frames get the trace from settrace; the frames already running (the caller's
    # own loop) need it set on them
    running = []
    frame = sys._getframe(1)
    while frame is not None:
        running.append((frame, frame.f_trace))
        frame.f_trace = trace
        frame = frame.f_back
    sys.settrace(trace)
    try:
        yield
    finally:
        sys.settrace(old)
        for frame, before in running:
            frame.f_trace = before
