"""PLY triangle meshes with extra per-vertex properties.

Writes one frame of a (smeared) animation as a PLY file whose vertices carry extra scalar
properties (for example the displacement weight ``delta`` and the bone weight ``beta``), and
reads such files back for tests and tools.

Layout written by :func:`write_ply` (binary little-endian by default, ASCII on request)::

    ply
    format binary_little_endian 1.0
    element vertex n
    property double x
    property double y
    property double z
    property float <name>          # one per extra vertex property, in the order given
    element face m
    property list uchar int vertex_indices
    end_header

The binary body is built as numpy structured arrays and written in one call per element, so
writing costs no Python loop over vertices or faces (``plyfile`` serialises list properties
row by row, which is about 40 times slower). ``plyfile`` still writes the header; the ASCII
body is written with ``np.savetxt`` (``%.17g`` doubles, ``%.9g`` floats: values round-trip).

:func:`read_ply` reads with ``plyfile``. Binary all-triangle files are memory-mapped (fast);
ASCII files and files with polygons go through ``plyfile``'s row-by-row parser, and polygons
are fan-triangulated ``(v0,v1,v2), (v0,v2,v3), ...`` exactly as libigl triangulates OBJ
polygons. Vertex order is kept; vertices are never merged.
"""

from __future__ import annotations

import logging
import os
import re
from collections.abc import Mapping
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import ArrayLike, NDArray
from plyfile import PlyData, PlyElement, PlyParseError

from harness.errors import InputError

__all__ = ["PlyMesh", "fan_triangulate", "read_ply", "write_ply"]

log = logging.getLogger(__name__)

_NAME_RE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*$")
_FACE_LISTS = ("vertex_indices", "vertex_index")


class PlyMesh(NamedTuple):
    """A triangle mesh read from a PLY file.

    Attributes
    ----------
    V : (n,3) float64 array
        Vertex positions, in file order.
    F : (m,3) int64 array
        Triangles (polygons fan-triangulated); ``(0,3)`` when the file has no faces.
    properties : dict str -> (n,) array
        Every scalar vertex property other than ``x, y, z``, in its stored dtype.
    """

    V: NDArray[np.float64]
    F: NDArray[np.int64]
    properties: dict[str, NDArray[Any]]


def write_ply(
    path: str | os.PathLike[str],
    V: ArrayLike,
    F: ArrayLike,
    *,
    vertex_properties: Mapping[str, ArrayLike] | None = None,
    binary: bool = True,
) -> None:
    """Write a triangle mesh with optional extra scalar vertex properties.

    Parameters
    ----------
    path : str or path-like
        Output file (overwritten). Its folder must exist.
    V : (n,3) float array
        Vertex positions, written as ``double``.
    F : (m,3) int array
        Triangles, indices in ``[0, n)``; written as ``list uchar int vertex_indices``.
    vertex_properties : mapping str -> (n,) float array, optional
        Extra per-vertex scalars, written as ``float`` (float32) in the mapping's order.
        Names must be PLY identifiers (letters, digits, ``_``) other than ``x, y, z``.
    binary : bool, default True
        Binary little-endian if true, ASCII otherwise.

    Raises
    ------
    ValueError
        On wrong shapes, out-of-range face indices or bad property names.

    Examples
    --------
    >>> write_ply(tmp / "frame_0001.ply", V, F, vertex_properties={"delta": d, "beta": b})
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F)
    if V.ndim != 2 or V.shape[1] != 3:
        raise ValueError(f"V has shape {V.shape}, expected (n,3)")
    n = V.shape[0]
    if F.size == 0:
        F = F.reshape(0, 3)
    if F.ndim != 2 or F.shape[1] != 3:
        raise ValueError(f"F has shape {F.shape}, expected (m,3)")
    if not np.issubdtype(F.dtype, np.integer):
        raise ValueError(f"F has dtype {F.dtype}, expected integers")
    if F.size and (F.min() < 0 or F.max() >= n):
        raise ValueError(f"F has indices outside [0, {n})")
    if n >= 2**31:
        raise ValueError(f"{n} vertices do not fit PLY int32 face indices")

    props: dict[str, NDArray[np.float32]] = {}
    for name, values in (vertex_properties or {}).items():
        if not _NAME_RE.match(name) or name in ("x", "y", "z"):
            raise ValueError(f"bad PLY vertex property name {name!r}")
        a = np.asarray(values)
        if a.shape != (n,):
            raise ValueError(f"vertex property {name!r} has shape {a.shape}, expected ({n},)")
        props[name] = a.astype(np.float32)

    vdtype = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8")] + [(k, "<f4") for k in props])
    vert = np.empty(n, dtype=vdtype)
    vert["x"], vert["y"], vert["z"] = V[:, 0], V[:, 1], V[:, 2]
    for k, a in props.items():
        vert[k] = a
    tri = np.ascontiguousarray(F, dtype="<i4").view([("vertex_indices", "<i4", (3,))])[:, 0]

    v_el = PlyElement.describe(vert, "vertex")
    f_el = PlyElement.describe(
        tri,
        "face",
        len_types={"vertex_indices": "u1"},
        val_types={"vertex_indices": "i4"},
    )
    ply = PlyData([v_el, f_el], text=not binary, byte_order="<")
    if not binary:
        _write_ascii_body(path, ply.header, V, props, F)
        return
    with open(path, "wb") as fh:
        fh.write(ply.header.encode("ascii") + b"\n")
        fh.write(vert.tobytes())
        # Binary list rows: uchar count (3) then 3 int32 indices.
        face = np.empty(F.shape[0], dtype=[("count", "u1"), ("vertex_indices", "<i4", (3,))])
        face["count"] = 3
        face["vertex_indices"] = F
        fh.write(face.tobytes())


def _write_ascii_body(
    path: str | os.PathLike[str],
    header: str,
    V: NDArray[np.float64],
    props: Mapping[str, NDArray[np.float32]],
    F: NDArray[Any],
) -> None:
    """ASCII body with round-trip precision: ``%.17g`` for doubles, ``%.9g`` for floats."""
    cols = np.column_stack([V, *(a.astype(np.float64) for a in props.values())])
    fmt = " ".join(["%.17g"] * 3 + ["%.9g"] * len(props))
    with open(path, "w", encoding="ascii", newline="\n") as fh:
        fh.write(header + "\n")
        np.savetxt(fh, cols.reshape(len(V), -1), fmt=fmt)
        np.savetxt(fh, np.column_stack([np.full(len(F), 3), F]).reshape(-1, 4), fmt="%d")


def read_ply(path: str | os.PathLike[str]) -> PlyMesh:
    """Read a PLY mesh (ASCII or binary, any polygon sizes) and its vertex properties.

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    PlyMesh
        ``(V, F, properties)``: ``V`` (n,3) float64, ``F`` (m,3) int64 fan-triangulated,
        ``properties`` the other scalar vertex properties in stored dtype.

    Raises
    ------
    InputError
        If the file is missing or unparsable, has no ``vertex`` element or no ``x, y, z``,
        or its faces have fewer than 3 vertices or indices outside ``[0, n)``.
    """
    fname = os.fspath(path)
    if not os.path.isfile(fname):
        raise InputError(fname, "no such file")
    try:
        # Memory-map fixed-size triangle lists (fast); plyfile checks every list length and
        # raises if a face is not a triangle, in which case read row by row.
        try:
            ply = PlyData.read(fname, known_list_len={"face": dict.fromkeys(_FACE_LISTS, 3)})
        except PlyParseError:
            ply = PlyData.read(fname)
    except (PlyParseError, ValueError, OSError, UnicodeDecodeError) as e:
        raise InputError(fname, f"not a readable PLY file ({e})") from None

    names = [el.name for el in ply.elements]
    if "vertex" not in names:
        raise InputError(fname, "PLY file has no 'vertex' element")
    vdata = ply["vertex"].data
    fields = vdata.dtype.names or ()
    if not {"x", "y", "z"} <= set(fields):
        raise InputError(fname, f"PLY vertices lack x, y, z (properties: {', '.join(fields)})")
    V = np.stack([vdata["x"], vdata["y"], vdata["z"]], axis=1).astype(np.float64)
    properties = {
        k: np.array(vdata[k])
        for k in fields
        if k not in ("x", "y", "z") and not vdata.dtype[k].hasobject
    }
    n = V.shape[0]

    F = np.zeros((0, 3), dtype=np.int64)
    if "face" in names:
        fdata = ply["face"].data
        key = next((k for k in _FACE_LISTS if k in (fdata.dtype.names or ())), None)
        if key is None:
            raise InputError(fname, "PLY faces have no 'vertex_indices' list")
        col = fdata[key]
        if col.dtype.hasobject and col.size:
            # Variable-length lists: plyfile already parsed them row by row.
            lengths = np.frompyfunc(len, 1, 1)(col).astype(np.int64)
            if (lengths < 3).any():
                k = int(np.flatnonzero(lengths < 3)[0])
                raise InputError(fname, f"face {k} has {lengths[k]} vertices (need at least 3)")
            F = fan_triangulate(np.concatenate(col), lengths)
        elif not col.dtype.hasobject:
            F = np.array(col, dtype=np.int64).reshape(len(fdata), -1)
            if F.shape[1] != 3:
                raise InputError(fname, f"PLY '{key}' is not a list of vertex indices")
        if F.size and (F.min() < 0 or F.max() >= n):
            raise InputError(fname, f"face indices outside [0, {n})")
    del ply
    return PlyMesh(np.ascontiguousarray(V), np.ascontiguousarray(F), properties)


def fan_triangulate(flat: ArrayLike, lengths: ArrayLike) -> NDArray[np.int64]:
    """Fan-triangulate polygons given as a flat index list and per-polygon lengths.

    Polygon ``(v0, v1, ..., v_{k-1})`` becomes ``(v0,v1,v2), (v0,v2,v3), ...``, in order (the
    triangulation libigl applies to OBJ polygons). Polygons with fewer than 3 vertices are
    dropped.

    Parameters
    ----------
    flat : (sum(lengths),) int array
        Vertex indices of all polygons, concatenated.
    lengths : (P,) int array
        Number of vertices of each polygon.

    Returns
    -------
    F : (sum(max(lengths-2, 0)),) x 3 int64 array

    Examples
    --------
    >>> fan_triangulate([0, 1, 2, 3, 1, 4, 2], [4, 3])
    array([[0, 1, 2],
           [0, 2, 3],
           [1, 4, 2]])
    """
    flat = np.asarray(flat, dtype=np.int64)
    lengths = np.asarray(lengths, dtype=np.int64)
    starts = np.cumsum(lengths) - lengths
    ntri = np.maximum(lengths - 2, 0)
    poly = np.repeat(np.arange(lengths.size), ntri)
    first_tri = np.cumsum(ntri) - ntri
    j = np.arange(poly.size) - first_tri[poly] + 1
    s = starts[poly]
    return np.stack([flat[s], flat[s + j], flat[s + j + 1]], axis=1)
