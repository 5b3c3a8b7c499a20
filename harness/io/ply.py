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

__all__ = ["PlyMesh", "fan_triangulate", "read_ply", "write_ply", "write_ply_sequence"]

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
    InputError
        (A ``ValueError`` too.) On NaN or infinite positions, or an extra property with
        NaN, infinite or values beyond the float32 range (about 3.4e38), naming the file
        and the property: an output never holds non-finite values.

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

    finite = np.isfinite(V).all(axis=1)
    if not finite.all():
        first = int(np.flatnonzero(~finite)[0])
        raise InputError(
            path,
            f"cannot write positions: {int((~finite).sum())} vertices have NaN or infinite "
            f"coordinates (first: vertex {first}, {V[first].tolist()})",
        )
    props: dict[str, NDArray[np.float32]] = {}
    for name, values in (vertex_properties or {}).items():
        if not _NAME_RE.match(name) or name in ("x", "y", "z"):
            raise ValueError(f"bad PLY vertex property name {name!r}")
        a = np.asarray(values)
        if a.shape != (n,):
            raise ValueError(f"vertex property {name!r} has shape {a.shape}, expected ({n},)")
        props[name] = _as_float32(path, name, a)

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


def write_ply_sequence(
    paths: list[str | os.PathLike[str]],
    X: ArrayLike,
    F: ArrayLike,
    *,
    vertex_properties: Mapping[str, ArrayLike] | None = None,
    on_frame: Any = None,
    reuse: dict[str, Any] | None = None,
) -> None:
    """Binary PLY files of every frame of an animation, as :func:`write_ply` writes them
    (the same bytes), with the work that does not change between frames done once.

    The faces are checked and encoded once, the header built once; the positions and
    the properties are checked for all frames at once; each file is then one ``writev``
    of the header, the frame's vertex records and the shared face records.

    Parameters
    ----------
    paths : list of T paths
    X : (T,n,3) float array
    F : (m,3) int array
    vertex_properties : mapping str -> (T,n) float array, optional
    on_frame : callable, optional
        Called with no argument after each file (a progress bar's ``update``).
    reuse : dict, optional
        Keeps the checked faces' bytes and the header for the next call with the same
        ``F`` object, vertex count and property names (a bake's chunks of frames: about
        20 ms a call for 250k vertices).

    Raises
    ------
    ValueError, InputError
        As :func:`write_ply`, naming the file of the frame with the problem.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[0] != len(paths):
        raise ValueError(f"X has shape {X.shape}, expected ({len(paths)},n,3)")
    if not paths:
        return
    T, n, _ = X.shape
    props = {k: np.asarray(v) for k, v in (vertex_properties or {}).items()}
    for name, a in props.items():
        if a.shape != (T, n):
            raise ValueError(f"vertex property {name!r} has shape {a.shape}, expected ({T},{n})")
    first = paths[0]
    key = (n, tuple(props))
    if reuse is not None and reuse.get("F") is F and reuse.get("key") == key:
        header, face_bytes = reuse["header"], reuse["faces"]
        start = 0  # the faces were checked by the call that kept them
    else:
        # One frame through write_ply's checks and encoding: the header and face bytes.
        write_ply(first, X[0], F, vertex_properties={k: a[0] for k, a in props.items()})
        with open(first, "rb") as fh:
            head = fh.read(4096)
        end = head.index(b"end_header\n") + len(b"end_header\n")
        header = head[:end]
        Fi = np.asarray(F)
        m = 0 if Fi.size == 0 else Fi.shape[0]
        face = np.empty(m, dtype=[("count", "u1"), ("vertex_indices", "<i4", (3,))])
        face["count"] = 3
        if m:
            face["vertex_indices"] = Fi
        face_bytes = face.tobytes()
        start = 1
        if reuse is not None:  # F itself is kept: the identity test cannot be fooled
            reuse.update(F=F, key=key, header=header, faces=face_bytes)
    finite = np.isfinite(X).all(axis=(1, 2))
    f32 = {}
    for name, a in props.items():
        try:
            f32[name] = _as_float32(first, name, a.reshape(-1)).reshape(T, n)
        except InputError:  # name the frame's own file and vertex
            for t in range(T):
                _as_float32(paths[t], name, a[t])
            raise
    vdtype = np.dtype([("x", "<f8"), ("y", "<f8"), ("z", "<f8")] + [(k, "<f4") for k in props])
    vert = np.empty(n, dtype=vdtype)
    if start and on_frame is not None:
        on_frame()
    for t in range(start, T):
        if not finite[t]:
            write_ply(paths[t], X[t], F)  # raises, naming the file and the vertex
        if props:
            vert["x"], vert["y"], vert["z"] = X[t, :, 0], X[t, :, 1], X[t, :, 2]
            for k, a in f32.items():
                vert[k] = a[t]
            body = vert.view(np.uint8)
        else:  # the vertex records are the positions' own bytes
            body = np.ascontiguousarray(X[t], dtype="<f8").view(np.uint8).reshape(-1)
        fd = os.open(paths[t], os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o666)
        try:
            bufs = [header, memoryview(body), face_bytes]
            total = len(header) + body.nbytes + len(face_bytes)
            done = os.writev(fd, bufs)
            if done < total:  # a short write: finish the rest plainly
                rest = b"".join(bytes(b) for b in bufs)[done:]
                while rest:
                    rest = rest[os.write(fd, rest) :]
        finally:
            os.close(fd)
        if on_frame is not None:
            on_frame()


_FLOAT32_MAX = float(np.finfo(np.float32).max)


def _as_float32(path: str | os.PathLike[str], name: str, a: NDArray[Any]) -> NDArray[np.float32]:
    """``a`` as float32; non-finite values or values past the float32 range (which the
    cast would turn into infinities) are an :class:`InputError` naming the file and the
    property, never written silently."""
    f = np.asarray(a, dtype=np.float64)
    if f.size:
        lo, hi = float(f.min()), float(f.max())  # NaN makes both NaN: the checks below
        if -_FLOAT32_MAX <= lo and hi <= _FLOAT32_MAX:
            return f.astype(np.float32)
    bad = ~np.isfinite(f)
    if bad.any():
        k = int(np.flatnonzero(bad)[0])
        raise InputError(
            path,
            f"cannot write vertex property {name!r}: {int(bad.sum())} values are NaN or "
            f"infinite (first: vertex {k}, {f[k]})",
        )
    big = np.abs(f) > _FLOAT32_MAX
    if big.any():
        k = int(np.flatnonzero(big)[0])
        raise InputError(
            path,
            f"cannot write vertex property {name!r} as float32: {int(big.sum())} values "
            f"are beyond its range +-{_FLOAT32_MAX:.4g} (first: vertex {k}, {f[k]:.6g})",
        )
    return f.astype(np.float32)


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
    _check_declared_counts(fname)
    try:
        # Memory-map fixed-size triangle lists (fast); plyfile checks every list length and
        # raises if a face is not a triangle, in which case read row by row.
        try:
            ply = PlyData.read(fname, known_list_len={"face": dict.fromkeys(_FACE_LISTS, 3)})
        except PlyParseError:
            ply = PlyData.read(fname)
    except PlyParseError as e:
        raise InputError(fname, f"not a readable PLY file ({e}{_ascii_line(fname, e)})") from None
    except (ValueError, OSError, UnicodeDecodeError, OverflowError, MemoryError) as e:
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
            flat = np.concatenate(col)
            if flat.dtype.kind not in "iu":
                raise InputError(fname, f"PLY '{key}' holds {flat.dtype} values, not integers")
            _check_face_indices(fname, ply, flat, np.repeat(np.arange(lengths.size), lengths), n)
            F = fan_triangulate(flat, lengths)
        elif not col.dtype.hasobject:
            if col.dtype.kind not in "iu":
                raise InputError(fname, f"PLY '{key}' holds {col.dtype} values, not integers")
            raw = np.asarray(col).reshape(len(fdata), -1)
            if raw.shape[1] != 3:
                raise InputError(fname, f"PLY '{key}' is not a list of vertex indices")
            _check_face_indices(fname, ply, raw.reshape(-1), np.repeat(np.arange(len(raw)), 3), n)
            F = raw.astype(np.int64)
    del ply
    return PlyMesh(np.ascontiguousarray(V), np.ascontiguousarray(F), properties)


_SCALAR_BYTES = {
    **dict.fromkeys(("char", "uchar", "int8", "uint8"), 1),
    **dict.fromkeys(("short", "ushort", "int16", "uint16"), 2),
    **dict.fromkeys(("int", "uint", "float", "int32", "uint32", "float32"), 4),
    **dict.fromkeys(("double", "float64"), 8),
}


def _check_declared_counts(fname: str) -> None:
    """Refuse a header whose element counts cannot fit the file (before anything is
    allocated for them): each row takes at least its scalar sizes (binary) or two bytes per
    property (ASCII: a digit and a separator); a list at least its count."""
    try:
        size = os.path.getsize(fname)
        with open(fname, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return  # reported by the reader
    end = head.find(b"end_header")
    if not head.startswith(b"ply") or end < 0:
        return
    ascii_body = b"format ascii" in head[:end]
    elements: list[list[Any]] = []  # [name, count, minimal bytes per row]
    for raw in head[:end].splitlines():
        words = raw.decode("ascii", "replace").split()
        if len(words) >= 3 and words[0] == "element":
            elements.append([words[1], int(words[2]) if words[2].isdigit() else 0, 0])
        elif len(words) >= 3 and words[0] == "property" and elements:
            if ascii_body:
                elements[-1][2] += 2
            elif words[1] == "list" and len(words) >= 5:
                elements[-1][2] += _SCALAR_BYTES.get(words[2], 1)
            else:
                elements[-1][2] += _SCALAR_BYTES.get(words[1], 1)
    need = sum(count * per_row for _, count, per_row in elements)
    body = size - end
    if elements and need > body:
        name, count, _ = max(elements, key=lambda e: e[1] * e[2])
        raise InputError(
            fname,
            f"truncated or inconsistent PLY file: its header declares {count} {name!r} rows "
            f"(at least {need} bytes in all) but the file holds only {max(body, 0)} bytes "
            "after the header",
        )


def _check_face_indices(
    fname: str, ply: PlyData, flat: NDArray[Any], face_of: NDArray[np.int64], n: int
) -> None:
    """Refuse vertex indices outside ``[0, n)``, naming the first bad face (and its line in
    an ASCII file). ``flat`` holds every face's indices in file order, ``face_of`` the face
    each belongs to."""
    if flat.size == 0:
        return
    wide = flat.astype(np.int64) if flat.dtype != np.uint64 else flat
    bad = (wide < 0) | (wide >= n)
    if not bad.any():
        return
    i = int(np.flatnonzero(bad)[0])
    k = int(face_of[i])
    where = f"face {k}"
    line = _ascii_row_line(ply, "face", k)
    if line is not None:
        where += f" (line {line})"
    count = int(bad.sum())
    raise InputError(
        fname,
        f"face indices outside [0, {n}): {where} refers to vertex {int(flat[i])} (the file "
        f"has {n} vertices; {count} bad {'index' if count == 1 else 'indices'} in all)",
    )


def _ascii_row_line(ply: PlyData, element: str, row: int) -> int | None:
    """1-based line of row ``row`` of ``element`` in an ASCII PLY file (one row per line
    after the header), or None for a binary file."""
    if not ply.text:
        return None
    line = len(ply.header.splitlines()) + 1
    for el in ply.elements:
        if el.name == element:
            return line + row
        line += el.count
    return None


def _ascii_line(fname: str, err: PlyParseError) -> str:
    """``", line L"`` for a parse error of an ASCII file that names its element and row."""
    element, row = getattr(err, "element", None), getattr(err, "row", None)
    if element is None or row is None:
        return ""
    try:
        with open(fname, "rb") as fh:
            head = fh.read(1 << 16)
    except OSError:
        return ""
    end = head.find(b"end_header")
    if end < 0 or b"format ascii" not in head[:end]:
        return ""
    header = head[: head.find(b"\n", end) + 1 if head.find(b"\n", end) >= 0 else len(head)]
    line = header.count(b"\n") + 1
    name = getattr(element, "name", element)
    for m in re.finditer(rb"^element\s+(\S+)\s+(\d+)", header, re.MULTILINE):
        if m.group(1).decode("ascii", "replace") == name:
            return f", line {line + int(row)}"
        line += int(m.group(2))
    return ""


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
