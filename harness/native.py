"""Keep what native libraries print (libigl, CGAL) off the terminal.

libigl's C++ code writes its own diagnostics straight to the process's standard output and
error (``printf``, ``std::cerr``), around Python: a malformed OBJ prints
``Error: readOBJ() face on line 4 has invalid format`` even when the caller turns the
failure into a clean error. :func:`captured_native_output` redirects file descriptors 1
and 2 into a temporary file for the duration of a call, so those lines never reach the
terminal raw: callers put them into their error message, and otherwise they are logged at
DEBUG level.
"""

from __future__ import annotations

import contextlib
import ctypes
import logging
import os
import sys
import tempfile
import threading
from collections.abc import Iterator

__all__ = ["NativeOutput", "captured_native_output"]

log = logging.getLogger(__name__)

_LOCK = threading.RLock()  # file descriptors 1 and 2 are process-wide
try:
    _LIBC: ctypes.CDLL | None = ctypes.CDLL(None)
except OSError:  # pragma: no cover - no C library to flush (not on Linux/macOS)
    _LIBC = None


class NativeOutput:
    """What native code printed inside :func:`captured_native_output` (``text``, stripped;
    empty while the block runs)."""

    def __init__(self) -> None:
        self.text = ""

    def summary(self, limit: int = 300) -> str:
        """The captured lines joined with ``"; "``, cut to ``limit`` characters."""
        lines = [line.strip() for line in self.text.splitlines() if line.strip()]
        joined = "; ".join(lines)
        return joined if len(joined) <= limit else joined[: limit - 3] + "..."


def _flush_c_streams() -> None:
    if _LIBC is not None:
        _LIBC.fflush(None)


@contextlib.contextmanager
def captured_native_output(what: str = "native code") -> Iterator[NativeOutput]:
    """Redirect file descriptors 1 and 2 for the ``with`` block; collect what was written.

    Parameters
    ----------
    what : str
        Named in the DEBUG log line of what was captured.

    Yields
    ------
    NativeOutput
        Its ``text`` is set when the block ends (also when it raises).

    Notes
    -----
    Python's own ``sys.stdout``/``sys.stderr`` are flushed first and the C library's
    streams before the descriptors are put back, so nothing printed before the block is
    swallowed and nothing printed inside it leaks out later. When the descriptors cannot
    be duplicated (closed or unusual streams) the block runs without capturing.
    """
    out = NativeOutput()
    with _LOCK:
        for stream in (sys.stdout, sys.stderr):
            with contextlib.suppress(Exception):
                stream.flush()
        _flush_c_streams()
        try:
            saved = (os.dup(1), os.dup(2))
        except OSError:
            saved = None
        if saved is None:
            yield out
            return
        with tempfile.TemporaryFile() as sink:
            try:
                os.dup2(sink.fileno(), 1)
                os.dup2(sink.fileno(), 2)
                yield out
            finally:
                _flush_c_streams()
                os.dup2(saved[0], 1)
                os.dup2(saved[1], 2)
                os.close(saved[0])
                os.close(saved[1])
                sink.seek(0)
                out.text = sink.read().decode("utf-8", errors="replace").strip()
                if out.text:
                    log.debug("%s printed: %s", what, out.summary(2000))
