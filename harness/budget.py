"""Memory budget: refuse work that would not fit, before allocating it.

Every loader estimates what an animation will cost *before* it allocates the per-frame
arrays (a glTF clip lasting 1e7 s, ``--fps 1e7``, a mesh sequence of huge frames, an NPZ
whose headers declare giant arrays) and raises :class:`~harness.errors.InputError` naming
the file, the estimate and the limit when the estimate is past the limit.

The estimate
------------
``frames x vertices x BAKE_BYTES_PER_VERTEX_FRAME`` bytes: the positions array ``(T,n,3)``
float64 is 24 bytes per vertex and frame, and a bake holds about five arrays of that size
at its peak (the input positions, the stretched positions, ``delta_hat``, ``delta_bar``,
``beta`` and the temporaries of Eqs. 1-6; ``smear bench`` measures the peak of weights +
stylize + stretch at <= 3x the positions array, on top of the input), so the constant is
``5 x 24 = 120`` bytes. Loaders add what they need beside it (e.g. the glTF node matrices
``(T,N,4,4)``).

The limit
---------
:func:`memory_limit`, in this order: the value given to :func:`set_memory_limit` (the
global ``smear --max-memory SIZE`` option), else the ``SMEAR_MAX_MEMORY`` environment
variable (``"4G"``, ``"512M"``, ``"1.5GB"``, ``"2GiB"`` or a byte count; ``set_memory_limit``
sets it too, so worker processes inherit it), else ``DEFAULT_FRACTION`` (50 %) of the
memory available now (``MemAvailable`` of ``/proc/meminfo``, else ``os.sysconf``), else
8 GiB when the system does not say.
"""

from __future__ import annotations

import math
import os
import re
from pathlib import Path

from harness.errors import InputError

__all__ = [
    "BAKE_BYTES_PER_VERTEX_FRAME",
    "CHUNK_BYTES_PER_VERTEX_FRAME",
    "DEFAULT_FRACTION",
    "ENV_VAR",
    "available_memory",
    "check_allocation",
    "check_frames",
    "chunk_frames_for",
    "format_bytes",
    "memory_limit",
    "parse_size",
    "peak_rss",
    "ru_maxrss",
    "set_memory_limit",
]

#: Bytes a bake needs per vertex and frame (5 arrays the size of the positions, 24 B each).
BAKE_BYTES_PER_VERTEX_FRAME = 120
#: A chunked bake's memory per vertex: :data:`CHUNK_BYTES_PER_VERTEX_FRAME` per frame of
#: its chunk (the chunk's weights, beta and stretched positions, two chunks in flight) and
#: :data:`HALO_BYTES_PER_VERTEX_FRAME` per frame of the halos (the ``k + 2`` frames on each
#: side its weights read); like :data:`BAKE_BYTES_PER_VERTEX_FRAME`, the data only, not the
#: interpreter. Fitted, with a margin, to ``smear bench --scale`` on 2026-12-23 (a mapped
#: input, so the input does not count): 1M vertices peaked at 1.48 GB with chunks of 8
#: frames and 1.74 GB with 10 (130 MB a frame, 0.44 GB besides, the process's 40 MB
#: included); 250k at 490 MB with 10; the model gives 1.6, 1.9 and 0.48 GB.
CHUNK_BYTES_PER_VERTEX_FRAME = 150
HALO_BYTES_PER_VERTEX_FRAME = 40
#: Fraction of the available memory used as the default limit.
DEFAULT_FRACTION = 0.5
#: Environment variable overriding the default limit (inherited by worker processes).
ENV_VAR = "SMEAR_MAX_MEMORY"
_FALLBACK = 8 * 1024**3  # when the system does not report its memory

_UNITS = {
    "": 1,
    "b": 1,
    "k": 1000,
    "kb": 1000,
    "kib": 1024,
    "m": 1000**2,
    "mb": 1000**2,
    "mib": 1024**2,
    "g": 1000**3,
    "gb": 1000**3,
    "gib": 1024**3,
    "t": 1000**4,
    "tb": 1000**4,
    "tib": 1024**4,
}
_SIZE_RE = re.compile(r"^\s*([0-9]*\.?[0-9]+(?:[eE][+-]?[0-9]+)?)\s*([A-Za-z]*)\s*$")

_override: int | None = None


def parse_size(text: str) -> int:
    """Bytes of a size such as ``"4G"``, ``"512M"``, ``"1.5GB"``, ``"2GiB"`` or ``"1000000"``.

    ``K``, ``M``, ``G``, ``T`` (with or without ``B``) are powers of 1000, ``KiB``, ``MiB``,
    ``GiB``, ``TiB`` powers of 1024; case does not matter.

    Raises
    ------
    ValueError
        On anything else, or a size that is not positive and finite.
    """
    m = _SIZE_RE.match(str(text))
    unit = m.group(2).lower() if m else ""
    if m is None or unit not in _UNITS:
        raise ValueError(
            f"invalid memory size {text!r} (expected a number with an optional unit: "
            "K, M, G, T or KiB, MiB, GiB, TiB, e.g. 4G)"
        )
    value = float(m.group(1)) * _UNITS[unit]
    if not (math.isfinite(value) and value >= 1):
        raise ValueError(f"invalid memory size {text!r}: must be at least 1 byte")
    return int(value)


def format_bytes(n: float) -> str:
    """``n`` bytes as ``"12.5 GB"`` (powers of 1000)."""
    for unit, size in (("TB", 1e12), ("GB", 1e9), ("MB", 1e6), ("kB", 1e3)):
        if abs(n) >= size:
            return f"{n / size:.3g} {unit}" if n / size < 1000 else f"{n / size:.4g} {unit}"
    return f"{int(n)} B"


def available_memory() -> int | None:
    """Bytes of memory available now (``MemAvailable``), or None when unknown."""
    try:
        text = Path("/proc/meminfo").read_text()
    except OSError:
        text = ""
    m = re.search(r"^MemAvailable:\s+(\d+)\s*kB", text, re.MULTILINE)
    if m:
        return int(m.group(1)) * 1024
    try:
        pages = os.sysconf("SC_AVPHYS_PAGES")
        size = os.sysconf("SC_PAGE_SIZE")
    except (AttributeError, OSError, ValueError):
        return None
    return int(pages) * int(size) if pages > 0 and size > 0 else None


def set_memory_limit(n_bytes: int | None) -> None:
    """Set (or, with None, clear) the limit for this process and its child processes."""
    global _override
    if n_bytes is None:
        _override = None
        os.environ.pop(ENV_VAR, None)
        return
    if n_bytes < 1:
        raise ValueError(f"memory limit must be at least 1 byte, got {n_bytes}")
    _override = int(n_bytes)
    os.environ[ENV_VAR] = str(int(n_bytes))


def _limit_and_source() -> tuple[int, str]:
    if _override is not None:
        return _override, "set by --max-memory"
    env = os.environ.get(ENV_VAR)
    if env is not None and env.strip():
        try:
            return parse_size(env), f"set by {ENV_VAR}"
        except ValueError as err:
            raise InputError(ENV_VAR, str(err)) from None
    avail = available_memory()
    if avail is None:
        return _FALLBACK, "the default: the system does not report its memory"
    return (
        max(1, int(avail * DEFAULT_FRACTION)),
        f"{DEFAULT_FRACTION:.0%} of the available memory",
    )


def memory_limit() -> int:
    """The memory limit in bytes (see the module docstring for where it comes from).

    Raises
    ------
    InputError
        When ``SMEAR_MAX_MEMORY`` is set to something that is not a size.
    """
    return _limit_and_source()[0]


def check_allocation(
    path: str | os.PathLike[str], what: str, n_bytes: float, *, detail: str = ""
) -> None:
    """Refuse an allocation of about ``n_bytes`` past :func:`memory_limit`.

    Parameters
    ----------
    path : str or PathLike
        The input, named first in the message.
    what : str
        What would be allocated, e.g. ``'clip "Run"'``.
    n_bytes : float
        The estimate (may be huge or infinite: it is never allocated).
    detail : str
        How the estimate was formed, e.g. ``"240000 frames x 1234 vertices x 120 bytes"``.

    Raises
    ------
    InputError
        ``"<path>: <what> would need 12.5 GB (<detail>); the limit is 7.8 GB (<source>);
        change it with --max-memory SIZE or SMEAR_MAX_MEMORY"``.
    """
    limit, source = _limit_and_source()
    if n_bytes <= limit:  # False for NaN: refused
        return
    how = f" ({detail})" if detail else ""
    need = format_bytes(n_bytes) if math.isfinite(n_bytes) else "unbounded memory"
    raise InputError(
        path,
        f"{what} would need {need}{how}; the limit is {format_bytes(limit)} ({source}); "
        f"change it with --max-memory SIZE or {ENV_VAR}",
    )


def check_frames(
    path: str | os.PathLike[str],
    what: str,
    n_frames: int,
    n_vertices: int,
    *,
    bytes_per_vertex_frame: int = BAKE_BYTES_PER_VERTEX_FRAME,
    extra_per_frame: int = 0,
    extra_what: str = "",
) -> None:
    """:func:`check_allocation` of ``n_frames x (n_vertices x bytes_per_vertex_frame +
    extra_per_frame)`` bytes, with that product spelled out in the message.

    Parameters
    ----------
    path, what
        As in :func:`check_allocation`.
    n_frames, n_vertices : int
        Frames to sample and vertices per frame.
    bytes_per_vertex_frame : int
        Default :data:`BAKE_BYTES_PER_VERTEX_FRAME` (what a bake needs).
    extra_per_frame : int
        Further bytes per frame (e.g. node matrices), described by ``extra_what``.
    """
    need = float(n_frames) * (float(n_vertices) * bytes_per_vertex_frame + extra_per_frame)
    detail = f"{n_frames} frames x {n_vertices} vertices x {bytes_per_vertex_frame} bytes"
    if extra_per_frame:
        detail += f" + {extra_per_frame} bytes per frame for {extra_what or 'the rest'}"
    check_allocation(path, what, need, detail=detail)


def chunked_bake_bytes(n_vertices: int, chunk: int, *, halo: int = 3) -> float:
    """The data one process of a chunked bake of ``chunk`` frames at a time of a mesh of
    ``n_vertices`` holds (see :data:`CHUNK_BYTES_PER_VERTEX_FRAME`); ``halo`` is the
    weights' halo, ``k + 1`` (3 for the default smoothing)."""
    per_vertex = chunk * CHUNK_BYTES_PER_VERTEX_FRAME
    per_vertex += 2 * (halo + 2) * HALO_BYTES_PER_VERTEX_FRAME
    return float(n_vertices) * per_vertex


def chunk_frames_for(
    n_vertices: int,
    *,
    halo: int,
    processes: int = 1,
    resident: int = 0,
    limit: int | None = None,
) -> int:
    """The most frames per chunk with which ``processes`` chunked bakes of a mesh of
    ``n_vertices`` fit :func:`memory_limit` (or ``limit``) beside ``resident`` bytes held
    already (an input in memory; 0 for a memory-mapped one), each needing
    :func:`chunked_bake_bytes`. At least 1."""
    lim = memory_limit() if limit is None else int(limit)
    per_process = (lim - resident) / max(1, processes)
    spare = per_process - chunked_bake_bytes(n_vertices, 0, halo=halo)
    return max(1, int(spare / (max(1, n_vertices) * CHUNK_BYTES_PER_VERTEX_FRAME)))


def ru_maxrss() -> int:
    """``ru_maxrss`` of this process in bytes (KiB on Linux, bytes on macOS)."""
    import resource
    import sys

    scale = 1 if sys.platform == "darwin" else 1024
    return resource.getrusage(resource.RUSAGE_SELF).ru_maxrss * scale


def peak_rss() -> int:
    """Peak resident bytes of this process itself: ``VmHWM`` of ``/proc/self/status``,
    else :func:`ru_maxrss` (which, on Linux, a new process inherits from its parent)."""
    try:
        text = Path("/proc/self/status").read_text()
    except OSError:
        return ru_maxrss()
    for line in text.splitlines():
        if line.startswith("VmHWM:"):
            return int(line.split()[1]) * 1024
    return ru_maxrss()
