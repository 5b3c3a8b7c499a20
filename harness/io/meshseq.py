"""Animated meshes from OBJ/PLY sequences: one file per frame, same topology.

Frame 0 defines the topology (vertex count and triangles); every other frame must match it
exactly. OBJ files are read with libigl (``igl.read_triangle_mesh``), which fan-triangulates
polygons ``(v0,v1,v2), (v0,v2,v3), ...`` and keeps vertex order. PLY files are read with
``plyfile`` (:func:`harness.io.ply.read_ply`) and fan-triangulated the same way, because the
installed libigl returns PLY polygons untriangulated and aborts the interpreter on PLY files
mixing triangles and quads. Vertices are never merged, so OBJ and PLY frames of one mesh can
be mixed in a sequence.

Before libigl reads an OBJ file, its face lines are checked here (vectorised over the bytes
of the file): every vertex reference must be an integer naming an existing vertex, ``1..n``
or a relative ``-1..-k`` (``k`` vertices defined above the line); a zero, a reference past
the vertex count, a negative one reaching above the first vertex, or an overflowing number
such as ``99999999999999999999`` (which libigl would silently wrap onto a real vertex) is an
error naming the file and the line. What libigl prints itself is captured
(:func:`harness.native.captured_native_output`) and becomes part of the error. OBJ
``mtllib`` and other references to further files are never followed (the geometry needs
none), so no file outside the listed frames is read.

Memory: once frame 0 is read, ``frames x vertices`` is checked against the budget of
:mod:`harness.budget` before the positions array is allocated.
"""

from __future__ import annotations

import glob
import logging
import os
import re
from collections.abc import Sequence
from pathlib import Path

import igl
import numpy as np
from numpy.typing import NDArray

from harness.budget import check_frames
from harness.errors import InputError
from harness.io.ply import read_ply
from harness.native import captured_native_output
from smear.animation import AnimatedMesh, AnimationError

__all__ = ["MESH_SUFFIXES", "find_mesh_files", "load_mesh_sequence", "read_mesh"]

log = logging.getLogger(__name__)

MESH_SUFFIXES = (".obj", ".ply")
_GLOB_MAGIC = re.compile(r"[*?\[]")
_DIGITS = re.compile(r"(\d+)")
# A vertex line holding a NaN or infinite coordinate (libigl refuses these files outright).
_OBJ_NONFINITE = re.compile(rb"^[ \t]*v[ \t][^\n]*\b(?:nan|inf)", re.IGNORECASE | re.MULTILINE)

Source = str | os.PathLike[str] | Sequence[str | os.PathLike[str]]


def load_mesh_sequence(source: Source, *, fps: float = 24.0) -> AnimatedMesh:
    """Load an animation stored as one OBJ or PLY file per frame.

    Parameters
    ----------
    source : str, path-like, or sequence of those
        A directory (every ``*.obj`` / ``*.ply`` file in it, case-insensitive suffix), a
        glob pattern (``"shot/frame_*.obj"``), or an explicit list of files in frame order.
        Directory and glob matches are sorted naturally (``frame_2`` before ``frame_10``).
        OBJ and PLY files may be mixed.
    fps : float, default 24
        Sampling rate; frame ``t`` is at ``t / fps`` seconds.

    Returns
    -------
    AnimatedMesh
        ``X`` (T,n,3) float64, ``F`` (m,3) int64 from frame 0, ``rest = X[0]``,
        ``times = arange(T) / fps``, one part named ``"mesh"``, no skeleton.
        ``source`` is the directory or pattern (for a list: the common folder of the files).

    Raises
    ------
    InputError
        If nothing matches, fewer than 2 files match, a file is unreadable or empty, has
        NaN/infinite coordinates or bad face indices, or its vertex count or faces differ
        from frame 0 (the first such file is named).

    Examples
    --------
    >>> anim = load_mesh_sequence("shots/bounce/", fps=30)
    >>> anim.X.shape
    (48, 2562, 3)
    """
    files, label = find_mesh_files(source)
    if not (np.isfinite(fps) and fps > 0):
        raise InputError(label, f"fps must be a positive number, got {fps}")
    if len(files) < 2:
        raise InputError(
            label, f"only 1 mesh file found ({files[0]}); smear frames need at least 2 frames"
        )

    V0, F0 = read_mesh(files[0])
    n = V0.shape[0]
    check_frames(label, f"a sequence of {len(files)} mesh files", len(files), n)
    X = np.empty((len(files), n, 3), dtype=np.float64)
    X[0] = V0
    for t, f in enumerate(files[1:], start=1):
        V, F = read_mesh(f)
        if V.shape[0] != n:
            raise InputError(
                f,
                f"has {V.shape[0]} vertices but frame 0 ({files[0]}) has {n}; "
                "all frames must share one topology",
            )
        if not np.array_equal(F, F0):
            raise InputError(f, _faces_differ(F, F0, files[0]))
        X[t] = V

    log.info(
        "loaded %d frames (%d vertices, %d triangles) from %s",
        len(files),
        n,
        F0.shape[0],
        label,
    )
    try:
        return AnimatedMesh(
            X=X,
            F=F0,
            fps=fps,
            times=np.arange(len(files), dtype=np.float64) / fps,
            rest=V0,
            part_ids=np.zeros(n, dtype=np.int64),
            part_names=("mesh",),
            source=label,
        )
    except AnimationError as e:  # pragma: no cover - everything is checked above
        raise InputError(label, str(e).removeprefix(f"{label}: ")) from None


def find_mesh_files(source: Source) -> tuple[list[str], str]:
    """Resolve a directory, glob pattern or list of paths to an ordered list of mesh files.

    Parameters
    ----------
    source : str, path-like, or sequence of those
        See :func:`load_mesh_sequence`.

    Returns
    -------
    files : list of str
        Mesh files in frame order (natural sort for directories and patterns, given order
        for lists).
    label : str
        The directory or pattern, or the common folder of a list, for messages.

    Raises
    ------
    InputError
        If nothing matches, a listed file is missing, or a file is not ``.obj`` / ``.ply``.
    """
    if isinstance(source, (str, os.PathLike)):
        label = os.fspath(source)
        if os.path.isdir(label):
            files = [
                os.fspath(p)
                for p in Path(label).iterdir()
                if p.suffix.lower() in MESH_SUFFIXES and p.is_file()
            ]
            if not files:
                raise InputError(label, "directory holds no .obj or .ply files")
            files.sort(key=_natural_key)
        elif _GLOB_MAGIC.search(label):
            files = sorted((p for p in glob.glob(label) if os.path.isfile(p)), key=_natural_key)
            if not files:
                raise InputError(label, "no files match this pattern")
        elif os.path.isfile(label):
            files = [label]
        else:
            raise InputError(label, "no such file or directory")
    else:
        files = [os.fspath(p) for p in source]
        if not files:
            raise InputError("<list>", "the list of mesh files is empty")
        try:
            label = os.path.commonpath([os.path.abspath(f) for f in files])
        except ValueError:  # pragma: no cover - different drives on Windows
            label = files[0]
        for f in files:
            if not os.path.isfile(f):
                raise InputError(f, "no such file")
    for f in files:
        if Path(f).suffix.lower() not in MESH_SUFFIXES:
            raise InputError(f, "unsupported mesh format (expected .obj or .ply)")
    return files, label


def read_mesh(path: str | os.PathLike[str]) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Read one OBJ or PLY frame as a triangle mesh, keeping vertex order.

    Parameters
    ----------
    path : str or path-like
        ``.obj`` (libigl) or ``.ply`` (plyfile) file; polygons are fan-triangulated.

    Returns
    -------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Raises
    ------
    InputError
        If the file is missing or unreadable, has no vertices or no faces, non-finite
        coordinates, or face indices outside ``[0, n)``.
    """
    fname = os.fspath(path)
    suffix = Path(fname).suffix.lower()
    if not os.path.isfile(fname):
        raise InputError(fname, "no such file")
    if suffix == ".ply":
        V, F, _ = read_ply(fname)
    elif suffix == ".obj":
        try:
            with open(fname, "rb") as fh:
                data = fh.read()
        except OSError as e:
            raise InputError(fname, f"cannot read file ({e.strerror or e})") from None
        _check_obj_faces(fname, data)
        with captured_native_output("libigl readOBJ") as printed:
            try:
                V, F = igl.read_triangle_mesh(fname)
                failure: Exception | None = None
            except (RuntimeError, ValueError) as e:
                failure = e
        if failure is not None:
            raise InputError(fname, _why_obj_failed(data, failure, printed.summary())) from None
    else:
        raise InputError(fname, "unsupported mesh format (expected .obj or .ply)")
    V = np.ascontiguousarray(V, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if V.size == 0:
        raise InputError(fname, "file is empty or holds no vertices")
    if V.ndim != 2 or V.shape[1] != 3:
        raise InputError(fname, f"vertices have shape {V.shape}, expected (n,3)")
    if F.size == 0:
        raise InputError(fname, "mesh has no faces")
    if F.ndim != 2 or F.shape[1] != 3:  # pragma: no cover - both readers triangulate
        raise InputError(fname, f"faces have shape {F.shape}, expected (m,3)")
    finite = np.isfinite(V).all(axis=1)
    if not finite.all():
        bad = np.flatnonzero(~finite)
        raise InputError(
            fname, f"{bad.size} vertices have NaN or infinite coordinates (first: {bad[0]})"
        )
    n = V.shape[0]
    if F.min() < 0 or F.max() >= n:
        raise InputError(fname, f"face indices outside [0, {n}) (the file has {n} vertices)")
    return V, F


def _why_obj_failed(data: bytes, err: Exception, printed: str) -> str:
    m = _OBJ_NONFINITE.search(data)
    if m is not None:
        line = data.count(b"\n", 0, m.start()) + 1
        return f"NaN or infinite vertex coordinate (line {line})"
    said = f"; it printed: {printed}" if printed else ""
    return f"libigl could not parse it as an OBJ mesh ({err}{said})"


_WS = np.zeros(256, dtype=bool)
_WS[[ord(c) for c in " \t\r\v\f\n"]] = True
_DIGIT = np.zeros(256, dtype=bool)
_DIGIT[ord("0") : ord("9") + 1] = True
_POW10 = 10.0 ** np.arange(21)


def _check_obj_faces(fname: str, data: bytes) -> None:
    """Refuse OBJ face lines whose vertex references are not existing vertices.

    Vectorised over the file (no loop over lines): lines are classified by their first
    word (``v`` or ``f``), the first component (``v`` of ``v/vt/vn``) of every further word
    of a face line is parsed as an integer, and positive references are checked against
    the number of ``v`` lines of the file, negative (relative) ones against the number of
    ``v`` lines above their line, as libigl resolves them.

    Raises
    ------
    InputError
        Naming the file, the line and the reference.
    """
    a = np.frombuffer(data, dtype=np.uint8)
    if a.size == 0:
        return
    ws = _WS[a]
    starts = np.concatenate([[0], np.flatnonzero(a == ord("\n")) + 1])
    starts = starts[starts < a.size]
    # First word of each line: its first non-blank byte (usually the line's first byte).
    first = starts.copy()
    blank = ws[first]
    if blank.any():
        solid = np.flatnonzero(~ws)
        k = np.searchsorted(solid, first[blank])
        first[blank] = np.where(k < solid.size, solid[np.minimum(k, solid.size - 1)], a.size)
    ends = np.append(starts[1:], a.size)
    has = first < ends
    first_c = np.minimum(first, a.size - 1)
    nxt = np.minimum(first + 1, a.size - 1)
    alone = has & ((first + 1 >= a.size) | ws[nxt])
    is_v = alone & (a[first_c] == ord("v"))
    is_f = alone & (a[first_c] == ord("f"))
    if not is_f.any():
        return
    n_total = int(is_v.sum())
    v_above = np.cumsum(is_v) - is_v  # vertices defined above each line
    # Words of face lines after the "f": non-blank bytes that follow a blank one.
    tok = np.flatnonzero(~ws[1:] & ws[:-1]) + 1
    tok_line = np.searchsorted(starts, tok, side="right") - 1
    keep = is_f[tok_line] & (tok != first[tok_line])
    tok, tok_line = tok[keep], tok_line[keep]
    if tok.size == 0:
        return
    stops = np.flatnonzero(ws | (a == ord("/")))
    end = np.append(stops, a.size)[np.searchsorted(stops, tok)]
    negative = a[tok] == ord("-")
    digits0 = tok + (negative | (a[tok] == ord("+")))
    n_digits = end - digits0
    # Parse up to 20 digits per word (>= 1e20 is out of range anyway) as float64.
    width = int(min(max(int(n_digits.max()), 1), 20))
    j = np.arange(width)
    used = j[None, :] < n_digits[:, None]
    chars = a[np.minimum(digits0[:, None] + j[None, :], a.size - 1)]
    bad_word = (n_digits <= 0) | (used & ~_DIGIT[chars]).any(axis=1)
    place = np.maximum(np.minimum(n_digits, width)[:, None] - 1 - j[None, :], 0)
    digit = np.where(used, chars - np.uint8(ord("0")), np.uint8(0))
    value = (digit * _POW10[place]).sum(axis=1)
    value[n_digits > width] = np.inf
    valid = np.where(negative, value <= v_above[tok_line], value <= n_total) & (value >= 1)
    wrong = bad_word | ~valid
    if not wrong.any():
        return
    i = int(np.flatnonzero(wrong)[0])
    text = data[tok[i] : end[i]].decode("ascii", errors="replace")
    where = f"line {int(tok_line[i]) + 1}"
    if bad_word[i]:
        problem = f"face vertex reference {text!r} is not an integer"
    elif value[i] == 0:
        problem = "face vertex reference 0 (OBJ vertices count from 1)"
    elif negative[i]:
        problem = (
            f"face indices outside [0, {n_total}): the relative reference {text} reaches "
            f"above the first vertex (only {int(v_above[tok_line[i]])} vertices are defined "
            "above this line)"
        )
    else:
        problem = (
            f"face indices outside [0, {n_total}): the reference {text} is past the "
            f"{n_total} vertices of the file (OBJ counts from 1)"
        )
    raise InputError(fname, f"{where}: {problem}")


def _faces_differ(F: NDArray[np.int64], F0: NDArray[np.int64], file0: str) -> str:
    if F.shape != F0.shape:
        return (
            f"faces differ from frame 0 ({file0}): {F.shape[0]} triangles vs {F0.shape[0]}; "
            "all frames must share one topology"
        )
    k = int(np.flatnonzero((F != F0).any(axis=1))[0])
    return (
        f"faces differ from frame 0 ({file0}): triangle {k} is {F[k].tolist()} "
        f"vs {F0[k].tolist()}; all frames must share one topology"
    )


def _natural_key(path: str) -> tuple[list[str | int], str]:
    parts: list[str | int] = [
        int(p) if i % 2 else p.lower() for i, p in enumerate(_DIGITS.split(path))
    ]
    return parts, path
