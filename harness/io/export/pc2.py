"""A bake as a PC2 point cache (Blender's Mesh Cache modifier, 3ds Max, Houdini) plus a
mesh of frame 0 in the same vertex order.

PC2 layout (little-endian, as Blender's ``MOD_meshcache_pc2`` reads it)::

    char   magic[12]     "POINTCACHE2\\0"
    int32  version       1
    int32  numPoints     n
    float  startFrame    the first exported frame's input frame number
    float  sampleRate    1.0 (one sample per frame)
    int32  numSamples    T
    float  positions[T][n][3]

:func:`write_pc2` writes the header and the (T,n,3) float32 positions in one write, and
``<stem>.obj`` (or ``<stem>.ply``) beside it: frame 0, every vertex in the cache's order.
The OBJ has one object named after the input (``o``) and one group per part (``g``, the
part's name, whitespace replaced by ``_``), ``vt`` when the input has texture coordinates
(``v`` flipped to the OBJ convention, 0 at the bottom of the image) and 1-based
``f v/vt`` faces. In Blender, import it with *Split by Object* and *Split by Group* off
(the defaults of Blender 4 are object on, group off: one object), then add a Mesh Cache
modifier with the ``.pc2``. Positions are the bake's own: Y-up, metres. Blender's OBJ
importer turns the object (not the vertices) from Y-up to Z-up, and the modifier's
default axes (forward +Y, up +Z) leave the cache as stored, so the two agree; elsewhere
(Houdini, Max) read both files with the same axis conversion. The PLY sidecar is binary
(:func:`harness.io.ply.write_ply`, double positions), with ``s``/``t`` texture
coordinates in the same convention.

:func:`read_pc2` reads a cache back, checking the header against the file size.
"""

from __future__ import annotations

import logging
import os
import re
import struct
import time
from pathlib import Path
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError
from harness.io.atomic import atomic_path
from harness.io.export.source import ExportData

__all__ = ["PC2Cache", "read_pc2", "write_pc2"]

logger = logging.getLogger(__name__)

MAGIC = b"POINTCACHE2\0"
VERSION = 1
_HEADER = struct.Struct("<12siiffi")  # 32 bytes


class PC2Cache(NamedTuple):
    """A point cache read by :func:`read_pc2`.

    Attributes
    ----------
    positions : (S,N,3) float32 array
    start : float
        ``startFrame`` of the header.
    rate : float
        ``sampleRate`` of the header (frames between samples).
    """

    positions: NDArray[np.float32]
    start: float
    rate: float


def write_pc2(
    data: ExportData, out: Path, *, sidecar: Literal["obj", "ply"] = "obj"
) -> dict[str, Any]:
    """Write ``data`` as a PC2 point cache and a sidecar mesh of its frame 0.

    Parameters
    ----------
    data : ExportData
        From :func:`harness.io.export.source.collect_export`; ``positions`` (T,n,3).
    out : Path
        The ``.pc2`` file (its folder is created; existing files are replaced). The
        sidecar is ``out.with_suffix(".obj")`` (or ``.ply``).
    sidecar : {"obj", "ply"}

    Returns
    -------
    dict
        ``path``, ``sidecar``, ``parts``, ``frames``, ``vertices``, ``seconds``,
        ``bytes`` (of the cache) and ``sidecar_bytes``.

    Examples
    --------
    >>> write_pc2(collect_export("bakes/knight"), Path("knight.pc2"))  # doctest: +SKIP
    """
    if sidecar not in ("obj", "ply"):
        raise ValueError(f"sidecar must be 'obj' or 'ply', got {sidecar!r}")
    t0 = time.perf_counter()
    out = Path(out)
    X = np.ascontiguousarray(data.positions, dtype="<f4")
    T, n = X.shape[:2]
    if T < 1 or n < 1:
        raise ValueError(f"nothing to export: {T} frames of {n} vertices")
    if not np.isfinite(X).all():
        raise InputError(out, "cannot write positions that are NaN, infinite or beyond float32")
    out.parent.mkdir(parents=True, exist_ok=True)
    mesh = out.with_suffix(f".{sidecar}")
    if sidecar == "obj":
        _write_obj(data, X[0], mesh)
    else:
        _write_ply(data, X[0], mesh)
    header = _HEADER.pack(MAGIC, VERSION, n, float(data.frames[0]), 1.0, T)
    with atomic_path(out) as tmp, open(tmp, "wb") as fh:
        fh.write(header)
        X.tofile(fh)  # one write of the (T,n,3) little-endian float32 array
    seconds = time.perf_counter() - t0
    size = out.stat().st_size
    logger.debug("wrote %s (%d frames x %d points) and %s in %.2f s", out, T, n, mesh, seconds)
    return {
        "path": str(out),
        "sidecar": str(mesh),
        "parts": len(data.parts),
        "frames": T,
        "vertices": n,
        "seconds": seconds,
        "bytes": size,
        "sidecar_bytes": mesh.stat().st_size,
    }


def read_pc2(path: str | os.PathLike[str]) -> PC2Cache:
    """Read a PC2 point cache.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    PC2Cache
        ``(positions (S,N,3) float32, start, rate)``; unpacks as a tuple.

    Raises
    ------
    InputError
        Missing file, a header shorter than 32 bytes, a wrong magic or version,
        non-positive counts, a non-finite start or rate, a file size that does not match
        ``numSamples x numPoints``, or non-finite positions; naming the file.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(p, "no such PC2 file")
    size = p.stat().st_size
    with open(p, "rb") as fh:
        head = fh.read(_HEADER.size)
        if len(head) < _HEADER.size:
            raise InputError(
                p, f"truncated PC2 header: {len(head)} bytes, a header has {_HEADER.size}"
            )
        magic, version, n, start, rate, S = _HEADER.unpack(head)
        if magic != MAGIC:
            raise InputError(p, f"not a PC2 point cache (magic {magic!r}, expected {MAGIC!r})")
        if version != VERSION:
            raise InputError(p, f"unsupported PC2 version {version} (expected {VERSION})")
        if n <= 0 or S <= 0:
            raise InputError(p, f"PC2 header announces {S} samples of {n} points")
        if not (np.isfinite(start) and np.isfinite(rate)):
            raise InputError(p, f"PC2 header has startFrame {start} and sampleRate {rate}")
        expected = _HEADER.size + S * n * 12
        if size != expected:
            what = "truncated" if size < expected else "trailing bytes"
            raise InputError(
                p,
                f"{what}: the header announces {S} samples of {n} points ({expected} bytes), "
                f"the file has {size} bytes",
            )
        X = np.fromfile(fh, dtype="<f4", count=S * n * 3)
    if X.size != S * n * 3:  # the file shrank while being read
        raise InputError(p, f"truncated: read {X.size} of {S * n * 3} floats")
    X = X.reshape(S, n, 3).astype(np.float32, copy=False)
    if not np.isfinite(X).all():
        raise InputError(p, "positions contain NaN or infinite values")
    return PC2Cache(X, float(start), float(rate))


# --------------------------------------------------------------------------------------
# Sidecar meshes
# --------------------------------------------------------------------------------------

_SPACE = re.compile(r"\s+")


def _rows(fmt: str, a: NDArray[Any]) -> str:
    """``fmt`` (one row, ending in a newline) applied to every row of ``a`` at once."""
    if a.size == 0:
        return ""
    text: str = (fmt * a.shape[0]) % tuple(a.ravel().tolist())
    return text


def _write_obj(data: ExportData, V: NDArray[np.float32], path: Path) -> None:
    """Frame 0 as OBJ: all vertices in cache order, then one group of faces per part."""
    lines = [
        f"# smear-frames: frame {int(data.frames[0])} of {data.source}, "
        f"{'original' if data.original else 'smeared'}; vertex order of "
        f"{path.with_suffix('.pc2').name}; Y-up, metres",
        f"o {_SPACE.sub('_', data.name) or 'smear'}",
    ]
    body = [_rows("v %.9g %.9g %.9g\n", V.astype(np.float64))]
    uv = data.uv
    if uv is not None:
        vt = np.column_stack([uv[:, 0], 1.0 - uv[:, 1]]).astype(np.float32).astype(np.float64)
        body.append(_rows("vt %.9g %.9g\n", vt))
    for part in data.parts:
        if not part.faces.size:
            continue
        body.append(f"g {_SPACE.sub('_', part.name) or 'part'}\n")
        F = part.vertices[part.faces] + 1  # global, 1-based
        if uv is not None:
            body.append(_rows("f %d/%d %d/%d %d/%d\n", np.repeat(F, 2, axis=1)))
        else:
            body.append(_rows("f %d %d %d\n", F))
    text = "\n".join(lines) + "\n" + "".join(body)
    with atomic_path(path) as tmp:
        tmp.write_text(text, encoding="utf-8")


def _write_ply(data: ExportData, V: NDArray[np.float32], path: Path) -> None:
    from harness.io.ply import write_ply

    props = None
    if data.uv is not None:
        props = {"s": data.uv[:, 0], "t": 1.0 - data.uv[:, 1]}
    with atomic_path(path) as tmp:
        write_ply(tmp, V.astype(np.float64), data.faces, vertex_properties=props)
