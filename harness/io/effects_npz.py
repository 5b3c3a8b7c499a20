"""``multiples.npz`` and ``lines.npz`` of a bake folder: the other two smear effects.

``multiples.npz``
    ``positions`` (T,K,n,3) float64, ghost copy ``k`` of output frame ``t``;
    ``opacity`` (T,K,n) float64 in [0, 1]; ``times`` (T,K,n) float64, sub-frame time of each
    ghost vertex on its trajectory; ``faces`` (m,3) int64, the input's.
``lines.npz``
    ``points`` (N,3) float64; ``width`` (N,) float64, full width in scene units;
    ``opacity`` (N,) float64 in [0, 1]; ``line_offsets`` (L+1,) int64 into points;
    ``frame_offsets`` (T+1,) int64 into lines (frame ``t`` owns lines
    ``frame_offsets[t]:frame_offsets[t+1]``); ``seed_ids`` (L,) int64, the seed that drew
    each line; ``seed_faces`` (S,) int64 and ``seed_bary`` (S,3) float64, where the seeds
    sit on the surface.

The readers check every array (presence, dtype, shape, finiteness, ranges, monotonic
offsets) and raise :class:`~harness.errors.InputError` naming the file and the array.
"""

from __future__ import annotations

import os
import zipfile
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError
from smear.effects import LinesResult, MultiplesResult

MULTIPLES_FILE = "multiples.npz"
LINES_FILE = "lines.npz"


def multiples_arrays(res: MultiplesResult, faces: NDArray[Any]) -> dict[str, NDArray[Any]]:
    """The arrays of ``multiples.npz``."""
    return {
        "positions": np.asarray(res.positions, dtype=np.float64),
        "opacity": np.asarray(res.opacity, dtype=np.float64),
        "times": np.asarray(res.times, dtype=np.float64),
        "faces": np.asarray(faces, dtype=np.int64),
    }


def lines_arrays(res: LinesResult) -> dict[str, NDArray[Any]]:
    """The arrays of ``lines.npz``."""
    return {
        "points": np.asarray(res.points, dtype=np.float64),
        "width": np.asarray(res.width, dtype=np.float64),
        "opacity": np.asarray(res.opacity, dtype=np.float64),
        "line_offsets": np.asarray(res.line_offsets, dtype=np.int64),
        "frame_offsets": np.asarray(res.frame_offsets, dtype=np.int64),
        "seed_ids": np.asarray(res.seed_ids, dtype=np.int64),
        "seed_faces": np.asarray(res.seed_faces, dtype=np.int64),
        "seed_bary": np.asarray(res.seed_bary, dtype=np.float64),
    }


def _load(path: Path, names: tuple[str, ...]) -> dict[str, NDArray[Any]]:
    try:
        with np.load(path, allow_pickle=False) as z:
            missing = [k for k in names if k not in z.files]
            if missing:
                raise InputError(path, f"missing arrays {', '.join(missing)}")
            return {k: np.asarray(z[k]) for k in names}
    except (OSError, ValueError, zipfile.BadZipFile, EOFError) as err:
        if isinstance(err, InputError):
            raise
        raise InputError(path, f"not a readable NPZ file ({err})") from None


def _expect(
    path: Path, name: str, a: NDArray[Any], kind: str, shape: tuple[int | None, ...]
) -> None:
    if (
        a.dtype.kind not in kind
        or a.ndim != len(shape)
        or any(s is not None and s != d for s, d in zip(shape, a.shape, strict=True))
    ):
        want = "x".join("?" if s is None else str(s) for s in shape)
        raise InputError(
            path,
            f"{name} must be a {want} {'integer' if kind == 'iu' else 'float'} "
            f"array, got {a.dtype} of shape {a.shape}",
        )
    if a.dtype.kind == "f" and not np.isfinite(a).all():
        raise InputError(path, f"{name} contains NaN or infinite values")


def read_multiples(
    path: str | os.PathLike[str], *, n_frames: int, n_vertices: int
) -> MultiplesResult:
    """``multiples.npz`` checked against the bake's frame and vertex counts."""
    p = Path(path)
    z = _load(p, ("positions", "opacity", "times"))
    pos = z["positions"]
    _expect(p, "positions", pos, "f", (n_frames, None, n_vertices, 3))
    K = pos.shape[1]
    for name in ("opacity", "times"):
        _expect(p, name, z[name], "f", (n_frames, K, n_vertices))
    op = z["opacity"]
    if op.size and (op.min() < 0 or op.max() > 1):
        raise InputError(p, "opacity must lie in [0, 1]")
    return MultiplesResult(
        positions=pos.astype(np.float64), opacity=op.astype(np.float64), times=z["times"]
    )


def read_lines(path: str | os.PathLike[str], *, n_frames: int) -> LinesResult:
    """``lines.npz`` with its offsets checked (monotonic, in range, ``n_frames`` frames)."""
    p = Path(path)
    names = ("points", "width", "opacity", "line_offsets", "frame_offsets")
    z = _load(p, names)
    _expect(p, "points", z["points"], "f", (None, 3))
    N = z["points"].shape[0]
    for name in ("width", "opacity"):
        _expect(p, name, z[name], "f", (N,))
    lo, fo = z["line_offsets"], z["frame_offsets"]
    _expect(p, "line_offsets", lo, "iu", (None,))
    _expect(p, "frame_offsets", fo, "iu", (n_frames + 1,))
    L = lo.size - 1
    if L < 0 or lo[0] != 0 or lo[-1] != N or (np.diff(lo) < 0).any():
        raise InputError(p, f"line_offsets must rise from 0 to {N} (the number of points)")
    if fo[0] != 0 or fo[-1] != L or (np.diff(fo) < 0).any():
        raise InputError(p, f"frame_offsets must rise from 0 to {L} (the number of lines)")
    if (z["width"] < 0).any() or (z["opacity"] < 0).any() or (z["opacity"] > 1).any():
        raise InputError(p, "width must be >= 0 and opacity in [0, 1]")
    return LinesResult(
        points=z["points"].astype(np.float64),
        width=z["width"].astype(np.float64),
        opacity=z["opacity"].astype(np.float64),
        line_offsets=lo.astype(np.int64),
        frame_offsets=fo.astype(np.int64),
        seed_ids=np.zeros(L, np.int64),
        seed_faces=np.zeros(0, np.int64),
        seed_bary=np.zeros((0, 3)),
    )


def frame_lines(lines: LinesResult, t: int) -> tuple[NDArray[Any], ...]:
    """Points, widths, opacities and local line offsets of output frame ``t``."""
    a, b = int(lines.frame_offsets[t]), int(lines.frame_offsets[t + 1])
    p0, p1 = int(lines.line_offsets[a]), int(lines.line_offsets[b])
    return (
        lines.points[p0:p1],
        lines.width[p0:p1],
        lines.opacity[p0:p1],
        lines.line_offsets[a : b + 1] - p0,
    )


def max_frame_points(lines: LinesResult) -> int:
    """Most line points of any frame."""
    per_line_end = lines.line_offsets[lines.frame_offsets]
    return int(np.diff(per_line_end).max()) if per_line_end.size > 1 else 0
