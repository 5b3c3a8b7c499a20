"""glibc's ``malloc`` set to keep freed memory for reuse, for numpy's temporaries of a few MB.

glibc gives memory back to the system as soon as it is freed when a block is large (above
its *mmap threshold*: 128 KiB at first, raised up to 32 MiB as such blocks are freed) or
when the free space at the top of its heap passes the *trim threshold* (twice the mmap
threshold). The next array of that size then faults its pages in again, 4 KiB at a time.
The weights' blocks of frames (:mod:`smear.ribbon`, :mod:`smear.weights`) allocate and
free arrays of 1-3 MB by the dozen, call after call. Measured on this project's 2-core VM
(2026-12-23): a fresh process computing the Knight spin's ribbon weights on one thread
faulted in about 3,400 pages (14 MB) per call and took 35-40 ms a call, against 0 pages and
24-25 ms with the two thresholds fixed.

:func:`tune_malloc` fixes both thresholds with ``mallopt``: blocks under
:data:`MMAP_THRESHOLD` come from the heap, and up to :data:`TRIM_THRESHOLD` of free heap is
kept for the next arrays. Larger arrays (a clip's positions, a whole clip's weights) are
still mapped and unmapped on their own, so a bake's peak grows by little (the 250k x 100
cylinder bake of ``smear bench --scale``: 994 MB against 987 MB). It also exports glibc's
environment variables for the same settings (``MALLOC_MMAP_THRESHOLD_``,
``MALLOC_TRIM_THRESHOLD_``), so worker processes started from here (batch and bake
workers, ``smear bench`` cases) start with them.

Nothing is changed when either variable is already set (the user's own setting), when
``SMEAR_MALLOC=system``, or where the C library is not glibc.
"""

from __future__ import annotations

import ctypes
import logging
import os

__all__ = [
    "ENV",
    "MMAP_THRESHOLD",
    "TRIM_THRESHOLD",
    "malloc_choice",
    "malloc_settings",
    "tune_malloc",
]

log = logging.getLogger(__name__)

#: Environment variable: ``tuned`` (the default) or ``system`` (leave malloc as it is).
ENV = "SMEAR_MALLOC"
#: Blocks from this size on are mapped on their own (the largest value glibc's own
#: adjustment reaches on 64-bit systems).
MMAP_THRESHOLD = 32 * 2**20
#: Free memory at the top of the heap kept for reuse.
TRIM_THRESHOLD = 128 * 2**20
#: glibc's ``mallopt`` parameters and their environment variables.
_M_TRIM_THRESHOLD, _M_MMAP_THRESHOLD = -1, -3
_GLIBC_VARS = {"MALLOC_TRIM_THRESHOLD_": TRIM_THRESHOLD, "MALLOC_MMAP_THRESHOLD_": MMAP_THRESHOLD}


def malloc_choice() -> str:
    """``"tuned"`` or ``"system"`` from :data:`ENV` (unset or empty: ``"tuned"``).

    Raises
    ------
    ValueError
        Another value.
    """
    text = os.environ.get(ENV, "").strip().lower()
    if text in ("", "tuned"):
        return "tuned"
    if text == "system":
        return "system"
    raise ValueError(f"{ENV} must be 'tuned' or 'system', got {os.environ[ENV]!r}")


def _glibc_mallopt() -> object | None:
    try:
        libc = ctypes.CDLL(None)
        libc.gnu_get_libc_version  # noqa: B018 (glibc only)
        mallopt = libc.mallopt
    except (OSError, AttributeError):
        return None
    mallopt.argtypes = [ctypes.c_int, ctypes.c_int]
    mallopt.restype = ctypes.c_int
    return mallopt


def tune_malloc() -> bool:
    """Fix glibc's mmap and trim thresholds for this process and its children (see the
    module notes). Returns whether they were set here.

    Raises
    ------
    ValueError
        :data:`ENV` has a value other than ``tuned`` or ``system``.
    """
    if malloc_choice() == "system":
        return False
    if any(os.environ.get(k) for k in _GLIBC_VARS):
        log.debug("malloc: the environment sets its thresholds; left as they are")
        return False
    mallopt = _glibc_mallopt()
    if mallopt is None:
        return False
    ok = mallopt(_M_MMAP_THRESHOLD, MMAP_THRESHOLD) == 1  # type: ignore[operator]
    ok = mallopt(_M_TRIM_THRESHOLD, TRIM_THRESHOLD) == 1 and ok  # type: ignore[operator]
    if not ok:
        log.debug("malloc: mallopt refused the thresholds; left as they are")
        return False
    for k, v in _GLIBC_VARS.items():
        os.environ[k] = str(v)
    log.debug("malloc: mmap threshold %d, trim threshold %d", MMAP_THRESHOLD, TRIM_THRESHOLD)
    return True


def malloc_settings() -> dict[str, object]:
    """What a benchmark's results should say about malloc: :data:`ENV`'s choice and the
    thresholds in the environment (this process's, when :func:`tune_malloc` set them or
    glibc read them at start-up), ``None`` where unset."""
    try:
        choice: str = malloc_choice()
    except ValueError:
        choice = "invalid"
    env = {k: os.environ.get(k) for k in _GLIBC_VARS}
    return {
        "choice": choice,
        "mmap_threshold": env["MALLOC_MMAP_THRESHOLD_"],
        "trim_threshold": env["MALLOC_TRIM_THRESHOLD_"],
    }
