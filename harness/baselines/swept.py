"""Swept-volume comparison baseline (paper Sec. 3, Fig. 6c; Sellán et al. 2021 [SAJ21]).

To compare elongated inbetweens with swept volumes, the paper "replace[s] each frame of the
animation by the swept volume of the current frame and one adjacent frame in the past and
future". Here frame ``f`` is replaced by the union of the poses the mesh takes over the time
window ``[f-1, f+1]`` (clamped to the animation), sampled finely enough that consecutive
poses move by at most about one grid cell, so the union has no ridges between poses.
``window = w`` (every function takes it, default 1) sweeps ``[f-w, f+w]`` instead (the
user-study stimuli use it as the swept-volume condition's intensity).

Sub-frame poses follow the per-vertex Catmull-Rom trajectories of the smear
(:func:`smear.trajectory.stretch`), so the baseline and our method sweep the same motion.

Two methods, chosen by :func:`swept_baseline` (``method=``; the batch config's
``[baselines] swept.method``):

``"sdf"`` (the default; :func:`swept_volume_deforming`)
    For any motion, rigid or deforming: marching cubes of the minimum, over the sub-frame
    poses, of their signed distances, computed in a narrow band only. Each part (glTF
    primitive) is swept with as many poses as its own speed needs. A run of consecutive
    poses that are affine images of one of them (all the poses of a part that moves
    rigidly over the window: a sword, a shield, a helmet, a thrown object; a few runs for a
    skinned arm or a bending capsule) reuses one distance grid of that pose through
    trilinear lookups instead of new distance queries per pose; the other poses are
    evaluated one by one. The lookups skip whatever cannot lower the field (bounds from the
    grid's values, slopes and cell corners: the same field as evaluating them all), are
    batched over a few poses at a time and spread over the cores; the distance queries of
    all grids, and of all the poses evaluated one by one, go to libigl together.
``"igl"`` (the reference; :func:`swept_volume_rigid`)
    For rigid animations only: one rigid transform per sub-frame pose, the least-squares
    (Kabsch) fit to the Catmull-Rom sub-frame positions of all vertices, and libigl's
    ``igl.swept_volume`` of the frame's mesh under those transforms.

On rigid motion the two agree to within a cell of each other plus how far the rigid fits
leave the Catmull-Rom poses (which ``"sdf"`` follows exactly): symmetric Hausdorff distance
0.50-0.72 cells on the thrown object (frames 3, 6, 12, 18 at 48^3-64^3, fits within 0.04
cells), a tumbling copy of it and a spinning bar (``tests/test_swept.py`` asserts 1 cell plus
the fits' distance). Near the ends of a clip, where the spline extrapolates, the blend of
fast-turning rigid keys shrinks the pose (singular values down to 0.84 on a small fast
spinning object) and the rigid fits leave it by up to ~3 cells, and so does ``"igl"``.

Units: positions in scene units, times in frames, ``grid_res`` = grid cells along the
longest side of the bounding box of the keyframes ``f-1..f+1``, ``cell`` = that side over
``grid_res``.

Limitations
-----------
* Inside and outside come from the generalised (fast) winding number thresholded at 1/2.
  Pieces with small holes (an open-ended handle inside a hand, a cylinder without caps)
  behave as the solids they almost enclose; a single open sheet (a cape) or a shell with a
  wide opening (a helmet) has a winding number near 1/2 around it, so it is solid only in
  patches: a cape mostly vanishes or leaves small floating bits.
* The swept solid is the union of the parts' solids (per-part winding numbers): overlapping
  closed pieces (armour over a body) add up as expected; nothing is ever carved away.
* A marching-cubes surface: features thinner than about a cell (blade edges, sword and
  spike tips) are rounded off or lost (a blade swept edge-on leaves a ragged or holed
  sheet; ``iso`` of about a cell contours the surface that far out, whole and smooth,
  thickening everything by as much), sharp edges are chamfered; no texture coordinates
  and not the input's topology (the point the paper makes against swept volumes). Enclosed
  cavities (thin gaps between stacked pieces, or ``igl.swept_volume``'s bubbles between
  poses spaced wider than its band) are filled by default.
* ``method="igl"`` costs what ``igl.swept_volume`` costs: about a second per pose at 128^3
  for the thrown object (8k vertices), some 50 s per frame; ``"sdf"`` sweeps the same
  rigid motion in about 1.3 s (Knight frame 30: about 1.7 s; 2 cores, ``smear bench
  --baselines``).
* Runs of a deforming part's poses swept through one pose's grid are within
  ``affine_tol`` (0.25 cells) plus the interpolation error of evaluating each pose, where
  the pose's signed distance is consistent. A skinned mesh that intersects itself (the
  Knight's arms do) has pockets where the pseudonormal sign is wrong; the runs move those
  pockets a little: on the Knight (frames 10 and 30 at 128^3) 99% of the surface is within
  0.1 cell of evaluating every pose, a few vertices up to 2 cells. ``affine_tol=0`` in
  :func:`swept_volume_deforming` evaluates every pose of a deforming part.
"""

from __future__ import annotations

import logging
import math
import os
import threading
import time
from collections.abc import Generator
from concurrent.futures import ThreadPoolExecutor
from typing import Any, NamedTuple, TypeVar

import igl
import numpy as np
from numpy.typing import ArrayLike, NDArray
from scipy import ndimage
from scipy.sparse import coo_matrix
from scipy.sparse.csgraph import connected_components

from harness.native import captured_native_output
from smear.animation import AnimatedMesh
from smear.trajectory import stretch

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Float32Array = NDArray[np.float32]

log = logging.getLogger(__name__)
_T = TypeVar("_T")

#: :func:`rigidity_residual` under which an animation counts as rigid (``method="igl"``).
RIGID_RESIDUAL = 1e-6
#: The methods of :func:`swept_baseline`: the narrow-band signed-distance path and libigl's
#: ``igl.swept_volume`` (rigid motion only), the reference.
METHODS = ("sdf", "igl")
DEFAULT_METHOD = "sdf"
#: Default narrow-band half width, in grid cells.
DEFAULT_BAND = 1.5
#: Default tolerance, in grid cells, for sweeping a part through affine maps of one grid.
DEFAULT_AFFINE_TOL = 0.25
#: Largest ``iso`` offset, in grid cells (the surface at that distance from the swept solid).
MAX_ISO = 2.0

_UNSIGNED = igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_UNSIGNED
_PSEUDONORMAL = igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_PSEUDONORMAL
_FWN = igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER


class SweptResult(NamedTuple):
    """A swept-volume baseline surface for one frame.

    Attributes
    ----------
    V : (k,3) float64 array
        Surface vertices (scene units).
    F : (l,3) int64 array
        Triangles, oriented outwards; the surface is closed.
    method : str
        ``"sdf"`` or ``"igl"`` (see :func:`swept_baseline`).
    steps : int
        Sub-steps per frame interval (``steps * window length + 1`` poses); for the
        ``"sdf"`` path, the largest over the parts.
    grid_res : int
        Grid cells along the longest side of the keyframes' bounding box.
    seconds : float
        Wall-clock time of the computation.
    iso : float
        The surface's offset from the swept solid, in grid cells (0: the solid itself).
    """

    V: FloatArray
    F: IntArray
    method: str
    steps: int
    grid_res: int
    seconds: float
    iso: float = 0.0


def check_iso(iso: object) -> float:
    """``iso`` (grid cells) as a float in ``[0, MAX_ISO]``; a ``ValueError`` otherwise."""
    number = not isinstance(iso, bool) and isinstance(iso, int | float)
    if not number or not 0.0 <= float(iso) <= MAX_ISO:  # NaN fails the range too
        raise ValueError(
            f"iso must be a finite number of grid cells in [0, {MAX_ISO:g}], got {iso!r}"
        )
    return float(iso)


# --------------------------------------------------------------------------- rigid fits


def _kabsch(A: FloatArray, B: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Least-squares rigid transforms mapping ``A`` onto each of ``B``.

    Parameters
    ----------
    A : (n,3) float64 array
    B : (K,n,3) float64 array

    Returns
    -------
    R : (K,3,3) float64 array
        Proper rotations (``det = +1``).
    t : (K,3) float64 array
        Translations: ``B[k] ~ A @ R[k].T + t[k]``.
    """
    ca = A.mean(axis=0)
    cb = B.mean(axis=1)
    H = np.einsum("ni,knj->kij", A - ca, B - cb[:, None, :])
    U, _, Vt = np.linalg.svd(H)
    d = np.sign(np.linalg.det(np.matmul(U, Vt)))
    d[d == 0] = 1.0
    Vt[:, 2, :] *= d[:, None]  # reflection -> rotation
    R = np.swapaxes(np.matmul(U, Vt), 1, 2)
    t = cb - np.einsum("kij,j->ki", R, ca)
    return R, t


def _homogeneous(R: FloatArray, t: FloatArray) -> FloatArray:
    """(K,3,3) rotations and (K,3) translations -> (K,4,4) matrices."""
    M = np.zeros((R.shape[0], 4, 4))
    M[:, :3, :3] = R
    M[:, :3, 3] = t
    M[:, 3, 3] = 1.0
    return M


def _affine_fit(A: FloatArray, B: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Least-squares affine maps of ``A`` onto each of ``B``.

    Parameters
    ----------
    A : (n,3) float64 array
    B : (K,n,3) float64 array

    Returns
    -------
    M : (K,3,3) float64 array
    c : (K,3) float64 array
        ``B[k] ~ A @ M[k].T + c[k]``.
    residual : (K,) float64 array
        Largest distance between a fitted and an actual point, per map.
    """
    ca = A.mean(axis=0)
    Ac = A - ca
    G = Ac.T @ Ac
    cb = B.mean(axis=1)
    H = np.einsum("ni,knj->kij", Ac, B - cb[:, None, :])  # Ac^T Bc
    if np.linalg.cond(G) > 1e12:  # flat or degenerate part: no unique affine map
        M = np.full((B.shape[0], 3, 3), np.nan)
    else:
        M = np.swapaxes(np.linalg.solve(G[None], H), 1, 2)
    c = cb - np.einsum("kij,j->ki", M, ca)
    fit = np.einsum("kij,nj->kni", M, A) + c[:, None, :]
    residual = np.sqrt(np.max(np.sum((fit - B) ** 2, axis=2), axis=1))
    return M, c, residual


def rigid_transform(A: ArrayLike, B: ArrayLike) -> FloatArray:
    """Least-squares rigid transform (Kabsch: rotation and translation, no scaling).

    Parameters
    ----------
    A, B : (n,3) float64 arrays
        Corresponding points.

    Returns
    -------
    M : (4,4) float64 array
        Homogeneous matrix with a proper rotation (``det = +1``: reflections excluded)
        minimising ``sum_i |M [a_i; 1] - [b_i; 1]|^2``.

    Examples
    --------
    >>> A = np.random.default_rng(0).normal(size=(10, 3))
    >>> bool(np.allclose(rigid_transform(A, A + [1.0, 2.0, 3.0])[:3, 3], [1, 2, 3]))
    True
    """
    A = np.asarray(A, dtype=np.float64)
    B = np.asarray(B, dtype=np.float64)
    if A.shape != B.shape or A.ndim != 2 or A.shape[1] != 3:
        raise ValueError(f"point sets must both be (n,3), got {A.shape} and {B.shape}")
    R, t = _kabsch(A, B[None])
    return _homogeneous(R, t)[0]


def rigidity_residual(X: ArrayLike) -> float:
    """How far an animation is from a rigid motion.

    Parameters
    ----------
    X : (T,n,3) float64 array

    Returns
    -------
    float
        ``max_t RMS_i |M_t x_i(0) - x_i(t)| / size``, where ``M_t`` is the least-squares
        rigid transform of frame 0 onto frame ``t`` and ``size`` the diagonal of frame 0's
        bounding box: 0 (to rounding) for a rigid animation.
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3:
        raise ValueError(f"X must be (T,n,3), got {X.shape}")
    R, t = _kabsch(X[0], X)
    fit = np.einsum("kij,nj->kni", R, X[0]) + t[:, None, :]
    rms = np.sqrt(np.mean(np.sum((fit - X) ** 2, axis=2), axis=1))
    size = float(np.linalg.norm(np.ptp(X[0], axis=0)))
    return float(rms.max() / (size if size > 0 else 1.0))


# --------------------------------------------------------------------------- sub-frame poses


def sweep_window(n_frames: int, frame: int, *, window: int = 1) -> tuple[int, int]:
    """First and last keyframe of the sweep of ``frame``: ``[frame-w, frame+w]`` clamped
    to the animation (``w = window``, an integer >= 1 frames; 1 is the paper's)."""
    if not 0 <= frame < n_frames:
        raise ValueError(f"frame {frame} outside [0, {n_frames})")
    if isinstance(window, bool) or int(window) != window or window < 1:
        raise ValueError(f"window must be an integer >= 1 (frames), got {window!r}")
    w = int(window)
    return max(frame - w, 0), min(frame + w, n_frames - 1)


def grid_cell(X: ArrayLike, frame: int, *, grid_res: int, window: int = 1) -> float:
    """Grid cell size of the sweep of ``frame``.

    Parameters
    ----------
    X : (T,n,3) float64 array
    frame : int
    grid_res : int
        Cells along the longest side.
    window : int
        Frames each side of ``frame`` (see :func:`sweep_window`).

    Returns
    -------
    float
        Longest side of the bounding box of the keyframes ``X[f-w..f+w]`` (scene units)
        divided by ``grid_res``.
    """
    X = np.asarray(X, dtype=np.float64)
    if int(grid_res) != grid_res or grid_res < 2:
        raise ValueError(f"grid_res must be an integer >= 2, got {grid_res!r}")
    lo, hi = sweep_window(X.shape[0], frame, window=window)
    side = float(np.ptp(X[lo : hi + 1].reshape(-1, 3), axis=0).max())
    if side <= 0:
        raise ValueError("the mesh has an empty bounding box")
    return side / grid_res


def subframe_poses(
    X: ArrayLike, frame: int, *, steps: int, window: int = 1
) -> tuple[FloatArray, FloatArray]:
    """Poses sampled uniformly in time over the sweep window of ``frame``.

    Parameters
    ----------
    X : (T,n,3) float64 array
    frame : int
    steps : int
        Sub-steps per frame interval (>= 1).
    window : int
        Frames each side of ``frame`` (see :func:`sweep_window`).

    Returns
    -------
    times : (K,) float64 array
        ``lo + arange(K) / steps`` (frames) with ``K = steps (hi - lo) + 1``: the window's
        ends and ``frame`` itself are samples.
    P : (K,n,3) float64 array
        Positions on the per-vertex Catmull-Rom trajectories, Eq. (6) with
        ``beta = times - frame`` (:func:`smear.trajectory.stretch`); ``X[frame]`` exactly at
        ``times == frame``.
    """
    X = np.asarray(X, dtype=np.float64)
    if int(steps) != steps or steps < 1:
        raise ValueError(f"steps must be an integer >= 1, got {steps!r}")
    s = int(steps)
    lo, hi = sweep_window(X.shape[0], frame, window=window)
    beta = (np.arange(s * (hi - lo) + 1) - s * (frame - lo)) / float(s)
    P = stretch(
        X,
        np.repeat(beta[:, None], X.shape[1], axis=1),
        frames=np.full(beta.size, frame, dtype=np.int64),
    )
    return frame + beta, P


def _max_step(P: FloatArray) -> float:
    """Largest vertex displacement between consecutive poses of ``P`` (K,n,3)."""
    if P.shape[0] < 2:
        return 0.0
    return float(np.sqrt(np.max(np.sum(np.diff(P, axis=0) ** 2, axis=2))))


def _adaptive_poses(
    X: FloatArray,
    frame: int,
    cell: float,
    steps: int | None,
    window: int = 1,
    step8: float | None = None,
) -> tuple[int, FloatArray, FloatArray]:
    """``(steps, times, P)``: the given steps, or the fewest with <= one cell per step
    (``step8``: :func:`_max_step` of the poses at 8 steps per frame, if known)."""
    if steps is not None:
        return (int(steps), *subframe_poses(X, frame, steps=int(steps), window=window))
    # speed from 8 samples per frame, then refine until no step exceeds a cell
    s0 = _max_step(subframe_poses(X, frame, steps=8, window=window)[1]) if step8 is None else step8
    s = max(1, math.ceil(8 * s0 / cell))
    for _ in range(8):
        times, P = subframe_poses(X, frame, steps=s, window=window)
        worst = _max_step(P)
        if worst <= cell * (1.0 + 1e-9):
            break
        s = max(s + 1, math.ceil(s * worst / cell))
    return s, times, P


def default_steps(X: ArrayLike, frame: int, *, cell: float, window: int = 1) -> int:
    """Sub-steps per frame that move every vertex by at most ``cell`` per step.

    Parameters
    ----------
    X : (T,n,3) float64 array
    frame : int
    cell : float
        Grid cell size (scene units), see :func:`grid_cell`.
    window : int
        Frames each side of ``frame`` (see :func:`sweep_window`).

    Returns
    -------
    int
        ``ceil(speed / cell)``, ``speed`` the fastest vertex's displacement per frame
        (from 8 samples per frame), raised until consecutive poses of
        :func:`subframe_poses` differ by at most ``cell`` at every vertex.
    """
    return _adaptive_poses(np.asarray(X, dtype=np.float64), frame, cell, None, window)[0]


def subframe_rigid_transforms(
    X: ArrayLike, frame: int, *, steps: int, window: int = 1
) -> list[FloatArray]:
    """Rigid transforms from ``X[frame]`` to the sub-frame poses of :func:`subframe_poses`.

    Each transform is the least-squares rigid fit (:func:`rigid_transform`) of the frame's
    vertices to their Catmull-Rom sub-frame positions. It follows the very trajectories of
    the smear: its translation moves the centroid exactly along the Catmull-Rom trajectory
    of the centroid (the spline is linear in its keys), and its rotation is the one closest
    to the (slightly non-rigid) spline blend of rigid keys, where a slerp would follow
    another path than the vertices.

    Parameters
    ----------
    X : (T,n,3) float64 array
    frame : int
    steps : int
        Sub-steps per frame interval.
    window : int
        Frames each side of ``frame`` (see :func:`sweep_window`).

    Returns
    -------
    list of K (4,4) float64 arrays
        In time order over the window; the identity (to rounding) at ``frame``.
    """
    X = np.asarray(X, dtype=np.float64)
    _, P = subframe_poses(X, frame, steps=steps, window=window)
    R, t = _kabsch(X[frame], P)
    return [np.ascontiguousarray(M) for M in _homogeneous(R, t)]


# --------------------------------------------------------------------------- mesh helpers


def _check_mesh(X: ArrayLike, F: ArrayLike) -> tuple[FloatArray, IntArray]:
    X = np.ascontiguousarray(X, dtype=np.float64)
    F = np.ascontiguousarray(F, dtype=np.int64)
    if X.ndim != 3 or X.shape[2] != 3 or X.shape[0] < 1:
        raise ValueError(f"X must be (T,n,3), got {X.shape}")
    if F.ndim != 2 or F.shape[1] != 3 or F.shape[0] == 0:
        raise ValueError(f"F must be a non-empty (m,3) array, got {F.shape}")
    if F.min() < 0 or F.max() >= X.shape[1]:
        raise ValueError(f"face indices outside [0, {X.shape[1]})")
    return X, F


class _Surface(NamedTuple):
    """A part's triangles, with what its sign computation needs.

    Attributes
    ----------
    F : (m,3) int64 array
        Triangles as given (a soup: UV seams split, pieces may overlap).
    open_edges : (k,2) int64 array
        Edges used by one triangle only once coincident vertices are welded (split seams
        are not boundaries); empty for a closed surface.
    welded : (m,3) int64 array or None
        The triangles on welded vertices when they form one closed, edge-manifold,
        consistently oriented component; the sign is then exact from libigl's
        pseudonormals, with no winding number. ``None`` otherwise.
    """

    F: IntArray
    open_edges: IntArray
    welded: IntArray | None


def _surface(V: FloatArray, F: IntArray) -> _Surface:
    """Weld ``(V, F)`` by position and classify it (see :class:`_Surface`)."""
    _, weld = np.unique(V, axis=0, return_inverse=True)
    rep = np.zeros(int(weld.max()) + 1, dtype=np.int64)
    rep[weld.reshape(-1)] = np.arange(V.shape[0])  # one vertex index per position
    Fw = rep[weld.reshape(-1)][F]
    E = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    Ew = Fw[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    _, first, count = np.unique(np.sort(Ew, axis=1), axis=0, return_index=True, return_counts=True)
    open_edges = np.ascontiguousarray(E[first[count == 1]], dtype=np.int64)
    welded = None
    n = V.shape[0]
    directed = Ew[:, 0] * n + Ew[:, 1]
    degenerate = (Fw[:, 0] == Fw[:, 1]) | (Fw[:, 1] == Fw[:, 2]) | (Fw[:, 2] == Fw[:, 0])
    if (
        np.all(count == 2)  # closed and edge-manifold
        and np.unique(directed).size == directed.size  # consistently oriented
        and not degenerate.any()
    ):
        A = coo_matrix((np.ones(Ew.shape[0]), (Ew[:, 0], Ew[:, 1])), shape=(n, n))
        used = np.unique(Fw)
        _, label = connected_components(A, directed=False)
        if np.unique(label[used]).size == 1:
            welded = np.ascontiguousarray(Fw)
    return _Surface(F, open_edges, welded)


def _fill_cavities(V: FloatArray, F: IntArray) -> tuple[FloatArray, IntArray]:
    """Drop the connected components of a closed surface that bound cavities.

    A component of an outward-oriented closed surface with negative signed volume is the
    inner wall of a cavity; removing it fills the cavity. Unused vertices are removed.
    """
    if F.shape[0] == 0:
        return V, F
    n = V.shape[0]
    A = coo_matrix(
        (np.ones(2 * F.shape[0]), (F[:, [0, 1]].reshape(-1), F[:, [1, 2]].reshape(-1))),
        shape=(n, n),
    )
    n_comp, label = connected_components(A, directed=False)
    face_comp = label[F[:, 0]]
    six_vol = np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]]))
    volume = np.bincount(face_comp, weights=six_vol, minlength=n_comp)
    keep = volume[face_comp] > 0.0
    if keep.all():
        return V, F
    used, Fk = np.unique(F[keep], return_inverse=True)
    return np.ascontiguousarray(V[used]), Fk.reshape(-1, 3).astype(np.int64)


# --------------------------------------------------------------------------- rigid sweep


def _swept_rigid(
    X: FloatArray,
    F: IntArray,
    frame: int,
    grid_res: int,
    steps: int | None,
    fill: bool,
    window: int = 1,
    iso: float = 0.0,
) -> tuple[FloatArray, IntArray, int]:
    cell = grid_cell(X, frame, grid_res=grid_res, window=window)
    steps = default_steps(X, frame, cell=cell, window=window) if steps is None else int(steps)
    transforms = subframe_rigid_transforms(X, frame, steps=steps, window=window)
    log.debug("rigid sweep of frame %d: %d poses at grid %d", frame, len(transforms), grid_res)
    with captured_native_output("libigl swept_volume"):
        SV, SF = igl.swept_volume(
            np.ascontiguousarray(X[frame]),
            F,
            transforms,
            sign_type=_FWN,
            grid_res=int(grid_res),
            isolevel=iso * cell,
        )
    SV, SF = np.asarray(SV, dtype=np.float64), np.asarray(SF, dtype=np.int64)
    if fill:
        SV, SF = _fill_cavities(SV, SF)
    return SV, SF, steps


def swept_volume_rigid(
    X: ArrayLike,
    F: ArrayLike,
    frame: int,
    *,
    grid_res: int = 128,
    steps: int | None = None,
    fill_cavities: bool = True,
    window: int = 1,
    iso: float = 0.0,
) -> tuple[FloatArray, IntArray]:
    """Swept volume of a rigidly moving mesh over ``[frame-w, frame+w]`` (libigl;
    ``w = window``, default 1).

    Parameters
    ----------
    X : (T,n,3) float64 array
        A rigid animation (see :func:`rigidity_residual`).
    F : (m,3) int64 array
    frame : int
    grid_res : int
        Grid cells along the longest side of the motion's bounding box.
    steps : int, optional
        Sub-steps per frame interval; default :func:`default_steps` (at most one cell of
        motion per pose: ``igl.swept_volume`` only unions the poses it is given).
    fill_cavities : bool
        Remove enclosed cavities (see :func:`_fill_cavities`).
    iso : float
        Contour ``iso`` grid cells outside the swept solid (``igl.swept_volume``'s
        ``isolevel``; see :func:`swept_volume_deforming`).

    Returns
    -------
    SV : (k,3) float64 array
    SF : (l,3) int64 array
        ``igl.swept_volume`` of ``X[frame]`` under :func:`subframe_rigid_transforms`
        (fast-winding-number sign, isolevel ``iso`` cells).
    """
    X, F = _check_mesh(X, F)
    SV, SF, _ = _swept_rigid(X, F, frame, grid_res, steps, fill_cavities, window, check_iso(iso))
    return SV, SF


# --------------------------------------------------------------------------- deforming sweep
#
# Grids are lattices of spacing ``cell`` whose fields are stored in 2x2x2 *bricks*, as
# (n_bricks, 8) float32 arrays. A brick's centre is sqrt(3)/2 cells from each of its 8
# points, so one distance, winding number or lookup at the centre decides for the whole
# brick when the centre is far enough from the surface.

_HALF_DIAG = 0.5 * math.sqrt(3.0)  # brick centre to its points, in cells
#: Offsets (8,3) of a brick's points from its centre, in cells, in (2,2,2) C order.
_BRICK_OFFSETS = (
    np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij"), axis=-1).reshape(8, 3) - 0.5
)


class _Grid(NamedTuple):
    """A lattice ``origin + cell * (i, j, k)`` of ``shape`` points (even sizes).

    Fields on it are brick-major, ``(n_bricks, 8)``: brick ``(bi, bj, bk)`` at row
    ``(bi * nby + bj) * nbz + bk``, its points in (2,2,2) C order.
    """

    origin: FloatArray
    shape: tuple[int, int, int]
    cell: float

    @property
    def n_bricks(self) -> IntArray:
        return np.asarray(self.shape, dtype=np.int64) // 2

    def brick_range(self, lo: FloatArray, hi: FloatArray) -> tuple[IntArray, IntArray]:
        """Bricks ``[b0, b1)`` holding the lattice points within ``[lo, hi]`` (clamped)."""
        b0 = np.floor((lo - self.origin) / (2.0 * self.cell)).astype(np.int64)
        b1 = np.floor((hi - self.origin) / (2.0 * self.cell)).astype(np.int64) + 1
        return np.clip(b0, 0, self.n_bricks), np.clip(b1, 0, self.n_bricks)

    def rows(self, flat: IntArray, b0: IntArray, b1: IntArray) -> IntArray:
        """Rows of the bricks with C-order indices ``flat`` in the brick range ``[b0, b1)``."""
        i, j, k = np.unravel_index(flat, tuple(int(n) for n in b1 - b0))
        nb = self.n_bricks
        return np.asarray(((i + b0[0]) * nb[1] + (j + b0[1])) * nb[2] + (k + b0[2]), np.int64)

    def dense(self, B: Float32Array, *, x_fastest: bool = False) -> Float32Array:
        """A brick-major field as an (nx,ny,nz) array, or (nz,ny,nx) with ``x_fastest``."""
        nb = self.n_bricks
        B6 = B.reshape(nb[0], nb[1], nb[2], 2, 2, 2)
        if x_fastest:
            return B6.transpose(2, 5, 1, 4, 0, 3).reshape(self.shape[::-1])
        return B6.transpose(0, 3, 1, 4, 2, 5).reshape(self.shape)


def _grid_around(lo: FloatArray, hi: FloatArray, pad: float, cell: float) -> _Grid:
    """A grid covering ``[lo - pad, hi + pad]``, even sizes, points at multiples of ``cell``."""
    i0 = np.floor((lo - pad) / cell)
    shape = (np.ceil((hi + pad) / cell) - i0).astype(np.int64) + 1
    shape += shape % 2
    return _Grid(i0 * cell, (int(shape[0]), int(shape[1]), int(shape[2])), cell)


def _outer(axes: list[FloatArray]) -> FloatArray:
    """(N,3) points of the tensor grid of three coordinate arrays (first one slowest)."""
    P = np.empty((axes[0].size, axes[1].size, axes[2].size, 3))
    P[..., 0] = axes[0][:, None, None]
    P[..., 1] = axes[1][None, :, None]
    P[..., 2] = axes[2][None, None, :]
    return P.reshape(-1, 3)


def _bounded(
    P: FloatArray, V: FloatArray, F: IntArray, bound: float, sign_type: object
) -> FloatArray:
    """Distance from ``P`` (N,3) to ``(V, F)``, signed by ``sign_type`` (libigl's unsigned
    or pseudonormal), NaN where it is at least ``bound`` in magnitude.

    libigl's AABB traversal is pruned by the bounds, so far points cost little.
    """
    if P.shape[0] == 0:
        return np.empty(0)
    S = igl.signed_distance(P, V, F, sign_type=sign_type, lower_bound=-bound, upper_bound=bound)
    return np.asarray(S[0])


class _Query(NamedTuple):
    """A :func:`_bounded` query: distances from ``P`` to ``(V, F)`` below ``bound``."""

    P: FloatArray
    V: FloatArray
    F: IntArray
    bound: float
    sign_type: object


def _bounded_batch(queries: list[_Query]) -> list[FloatArray]:
    """:func:`_bounded` of several queries, in one libigl call per sign type.

    libigl's signed distance runs on every core only from 10,000 query points on, and each
    call builds its own tree: the meshes are placed side by side along x, far enough apart
    that no query reaches another's mesh, queried together within the largest bound, and
    each query's answers beyond its own bound set to NaN. The shift changes distances by
    rounding only (about 1e-13 relative).
    """
    out: list[FloatArray] = [np.empty(0)] * len(queries)
    groups: dict[int, list[int]] = {}
    for i, q in enumerate(queries):
        if q.P.shape[0]:
            groups.setdefault(id(q.sign_type), []).append(i)
    for idx in groups.values():
        if len(idx) == 1:
            q = queries[idx[0]]
            out[idx[0]] = _bounded(q.P, q.V, q.F, q.bound, q.sign_type)
            continue
        top = max(queries[i].bound for i in idx)
        boxes = [
            (
                np.minimum(q.P.min(axis=0), q.V.min(axis=0)),
                np.maximum(q.P.max(axis=0), q.V.max(axis=0)),
            )
            for q in (queries[i] for i in idx)
        ]
        spacing = max(float(np.max(hi - lo)) for lo, hi in boxes) + 2.0 * top
        spacing = 2.0 ** math.ceil(math.log2(2.0 * spacing))
        Ps, Vs, Fs, n = [], [], [], 0
        for j, (i, (lo, _)) in enumerate(zip(idx, boxes, strict=True)):
            q = queries[i]
            shift = np.array([j * spacing, 0.0, 0.0]) - lo
            Ps.append(q.P + shift)
            Vs.append(q.V + shift)
            Fs.append(q.F + n)
            n += q.V.shape[0]
        S = _bounded(
            np.concatenate(Ps),
            np.concatenate(Vs),
            np.concatenate(Fs),
            top,
            queries[idx[0]].sign_type,
        )
        start = 0
        for i in idx:
            q = queries[i]
            part = S[start : start + q.P.shape[0]]
            part[np.abs(part) >= q.bound] = np.nan
            out[i] = part
            start += q.P.shape[0]
    return out


def _run_batched(steps: list[Generator[_Query, FloatArray, _T]]) -> list[_T]:
    """Run computations that yield :class:`_Query` objects in lock step, answering the
    queries of each round together (:func:`_bounded_batch`); their return values."""
    results: list[Any] = [None] * len(steps)
    pending: dict[int, _Query] = {}
    for i, g in enumerate(steps):
        try:
            pending[i] = next(g)
        except StopIteration as stop:
            results[i] = stop.value
    while pending:
        order = list(pending)
        answers = _bounded_batch([pending[i] for i in order])
        pending = {}
        for i, answer in zip(order, answers, strict=True):
            try:
                pending[i] = steps[i].send(answer)
            except StopIteration as stop:
                results[i] = stop.value
    return results


def _winding(V: FloatArray, F: IntArray, P: FloatArray) -> FloatArray:
    """Fast winding number of ``(V, F)`` at ``P`` (N,3)."""
    if P.shape[0] == 0:
        return np.empty(0)
    return np.asarray(igl.fast_winding_number(V, F, np.ascontiguousarray(P)))


class _Field:
    """The swept field being built: brick-major values and the bricks already settled.

    Values start at ``bound`` and only ever decrease, to ``-bound`` (in float32: ``least``)
    at the least; a brick whose 8 values are all ``least`` is *done*: nothing can change it
    any more.
    """

    def __init__(self, grid: _Grid, bound: float) -> None:
        self.grid = grid
        self.bound = bound
        self.least = np.float32(-bound)
        n = int(np.prod(grid.n_bricks))
        self.B = np.full((n, 8), bound, dtype=np.float32)
        self.done = np.zeros(tuple(int(m) for m in grid.n_bricks), dtype=bool)
        self.lock = threading.Lock()  # updates are read-modify-write; reads need none

    def undone(self, b0: IntArray, b1: IntArray) -> NDArray[np.bool_]:
        """C-order mask of the bricks ``[b0, b1)`` not done yet."""
        return ~self.done[b0[0] : b1[0], b0[1] : b1[1], b0[2] : b1[2]].reshape(-1)

    def set_deep(self, rows: IntArray) -> None:
        """Set the bricks ``rows`` to ``-bound`` (deep inside)."""
        with self.lock:
            self.B[rows] = self.least
            self.done.reshape(-1)[rows] = True

    def lower_points(self, rows: IntArray, points: IntArray, S: Float32Array) -> None:
        """``B[rows, points] = min(B[rows, points], S)``, pairs repeated or not."""
        settled = np.unique(rows[S <= self.least])
        with self.lock:
            np.minimum.at(self.B.reshape(-1), rows * 8 + points, S)
            deep = settled[self.B[settled].max(axis=1) <= self.least]
            self.done.reshape(-1)[deep] = True

    def lower(self, rows: IntArray, S: Float32Array) -> None:
        """``B[rows] = min(B[rows], S)`` for distinct ``rows``."""
        if rows.size:
            with self.lock:
                new = np.minimum(self.B[rows], S)
                self.B[rows] = new
                self.done.reshape(-1)[rows[new.max(axis=1) <= self.least]] = True


class _PoseJob(NamedTuple):
    """The arguments of :func:`_pose_bricks`."""

    V: FloatArray
    surf: _Surface
    grid: _Grid
    b0: IntArray
    b1: IntArray
    bound: float
    interior: bool
    field: _Field | None = None


def _pose_bricks_many(jobs: list[_PoseJob]) -> list[tuple[IntArray, Float32Array]]:
    """:func:`_pose_bricks` of several poses, their distance queries batched."""
    return _run_batched([_pose_bricks_steps(*job) for job in jobs])


def _pose_bricks(
    V: FloatArray,
    surf: _Surface,
    grid: _Grid,
    b0: IntArray,
    b1: IntArray,
    bound: float,
    *,
    interior: bool,
    field: _Field | None = None,
) -> tuple[IntArray, Float32Array]:
    """Narrow-band signed distance of one pose on the bricks ``[b0, b1)`` of ``grid``.

    Parameters
    ----------
    V : (n,3) float64 array
    surf : _Surface
    grid : _Grid
    b0, b1 : (3,) int64 arrays
        Brick range.
    bound : float
        Band half width (scene units).
    interior : bool
        Also return the bricks deep inside the mesh.
    field : _Field, optional
        The field these values will be min'd into: the bricks it has done are skipped.

    Returns
    -------
    rows : (k,) int64 array
        Bricks (rows of ``grid``'s fields) with a point in the band (and, with ``interior``,
        the bricks deep inside).
    S : (k,8) float32 array
        Signed distance (negative inside) clamped to ``[-bound, bound]``.

    Notes
    -----
    1. Distance at every brick centre, bounded by ``bound + sqrt(3)/2`` cells: bricks
       beyond it have all their points beyond ``bound`` (distance is 1-Lipschitz). The
       centres of the 2x2x2 blocks of bricks go first (unsigned, bounded by that radius
       plus sqrt(3) cells): a block beyond it has all its bricks beyond.
    2. Distance at the 8 points of the other bricks, bounded by ``bound``.
    3. Sign: fast winding number ``w`` (inside where ``w > 1/2``) at each such brick's
       centre, shared with every point ``g`` of the brick whose segment to the centre
       cannot meet the surface (``d(g) + d(c) > sqrt(3)/2`` cells); the others (about
       1.5 per brick) get their own. For a closed surface this is the winding number at
       every point. Near an open boundary the winding number changes without a surface in
       between, so bricks within 2 cells of a boundary edge get one at every point. A
       single closed component (``surf.welded``) takes libigl's pseudonormal sign instead,
       exact there and free with the distance.
    4. ``interior``: a far brick takes the winding number at the centre of its 2x2x2 block
       of bricks, sqrt(3) cells away, less than its distance to the surface; blocks outside
       the mesh's bounding box are outside without a winding number (a plane separates
       them from the mesh, so ``|w| < 1/2``).
    """
    return _run_batched([_pose_bricks_steps(V, surf, grid, b0, b1, bound, interior, field)])[0]


def _pose_bricks_steps(
    V: FloatArray,
    surf: _Surface,
    grid: _Grid,
    b0: IntArray,
    b1: IntArray,
    bound: float,
    interior: bool,
    field: _Field | None,
) -> Generator[_Query, FloatArray, tuple[IntArray, Float32Array]]:
    """:func:`_pose_bricks`, yielding its distance queries (see :func:`_run_batched`)."""
    cell = grid.cell
    nb = tuple(int(n) for n in b1 - b0)
    closed = surf.welded is not None
    Fq = surf.welded if surf.welded is not None else surf.F
    sign_type = _PSEUDONORMAL if closed else _UNSIGNED
    # 2x2x2 blocks of bricks first: a block centre sqrt(3) cells farther than the brick
    # radius from the surface rules out its bricks (they are within sqrt(3) cells of it)
    radius = bound + _HALF_DIAG * cell
    k0 = b0 // 2
    kshape = tuple(int(n) for n in (b1 + 1) // 2 - k0)
    block_axes = [
        grid.origin[a] + cell * (4.0 * np.arange(k0[a], k0[a] + kshape[a]) + 1.5) for a in range(3)
    ]
    reach = radius + 2.0 * _HALF_DIAG * cell * (1.0 + 1e-6)
    near = np.flatnonzero(~np.isnan((yield _Query(_outer(block_axes), V, Fq, reach, _UNSIGNED))))
    sub = np.stack(np.meshgrid([0, 1], [0, 1], [0, 1], indexing="ij")).reshape(3, 1, 8)
    bricks = 2 * (np.stack(np.unravel_index(near, kshape)) + k0[:, None])[:, :, None] + sub
    bricks = bricks.reshape(3, -1)
    in_range = np.all((bricks >= b0[:, None]) & (bricks < b1[:, None]), axis=0)
    cand = np.sort(np.ravel_multi_index(tuple(bricks[:, in_range] - b0[:, None]), nb))
    todo = np.ones(int(np.prod(nb)), dtype=bool) if field is None else field.undone(b0, b1)
    cand = cand[todo[cand]]
    C = grid.origin + cell * (2.0 * (np.stack(np.unravel_index(cand, nb), axis=1) + b0) + 0.5)
    sd_c = yield _Query(C, V, Fq, radius, sign_type)
    mixed = np.flatnonzero(~np.isnan(sd_c))
    Cm = np.ascontiguousarray(C[mixed])
    mixed_flat = cand[mixed]
    rows = grid.rows(mixed_flat, b0, b1)
    P = (Cm[:, None, :] + cell * _BRICK_OFFSETS[None]).reshape(-1, 3)
    sd = (yield _Query(P, V, Fq, bound, sign_type)).reshape(-1, 8)
    if closed:
        # beyond the band: the centre's side (the segment to it cannot meet the surface)
        S = np.where(np.isnan(sd), np.copysign(bound, sd_c[mixed])[:, None], sd)
    else:
        ud = np.where(np.isnan(sd), bound, sd)
        inside = np.repeat((_winding(V, surf.F, Cm) > 0.5)[:, None], 8, axis=1)
        own = ud + sd_c[mixed, None] <= _HALF_DIAG * cell * (1.0 + 1e-9)
        if surf.open_edges.shape[0] and mixed.size:
            d2 = igl.point_mesh_squared_distance(Cm, V, surf.open_edges)[0]
            own[d2 < (2.0 * cell) ** 2] = True
        if own.any():
            inside[own] = _winding(V, surf.F, P[own.reshape(-1)]) > 0.5
        S = np.where(inside, -ud, ud)
    S = S.astype(np.float32)
    if not interior:
        return rows, S
    todo[mixed_flat] = False
    far_i = np.flatnonzero(todo)  # the bricks not done and not in the band
    if not far_i.size:
        return rows, S
    blocks = np.stack(np.unravel_index(far_i, nb), axis=1) + b0
    blocks //= 2
    key = np.ravel_multi_index(tuple((blocks - k0).T), kshape)
    used = np.flatnonzero(np.bincount(key, minlength=int(np.prod(kshape))))
    centres = grid.origin + cell * (
        4.0 * (np.stack(np.unravel_index(used, kshape), axis=1) + k0) + 1.5
    )
    in_box = np.all((centres >= V.min(axis=0)) & (centres <= V.max(axis=0)), axis=1)
    deep_block = np.zeros(int(np.prod(kshape)), dtype=bool)
    deep_block[used[in_box]] = _winding(V, surf.F, centres[in_box]) > 0.5
    deep = far_i[deep_block[key]]
    if deep.size:
        rows = np.concatenate([rows, grid.rows(deep, b0, b1)])
        S = np.concatenate([S, np.full((deep.size, 8), -bound, dtype=np.float32)])
    return rows, S


def _shifted(a: Float32Array, axis: int, start: int, n: int) -> Float32Array:
    """The view ``a[..., start : start + n, ...]`` along ``axis``."""
    index = [slice(None)] * a.ndim
    index[axis] = slice(start, start + n)
    return a[tuple(index)]


def _running(a: Float32Array, size: int, op: np.ufunc) -> Float32Array:
    """``op`` (``np.minimum`` or ``np.maximum``) over windows of ``size`` consecutive
    entries along every axis; each axis shrinks by ``size - 1`` (doubling: a few passes)."""
    for axis in range(a.ndim):
        w = 1
        while 2 * w <= size:
            n = a.shape[axis] - w
            a = op(_shifted(a, axis, 0, n), _shifted(a, axis, w, n))
            w *= 2
        if w < size:  # windows of w overlapping into windows of size
            n = a.shape[axis] - (size - w)
            a = op(_shifted(a, axis, 0, n), _shifted(a, axis, size - w, n))
    return a


class _Lookup:
    """Trilinear lookups in a clamped signed-distance grid, skipping decided cells.

    A trilinear value is a convex combination of its cell's 8 corners: where all of them are
    ``>= thr`` (or all ``<= -thr``) so is the value, and the costly interpolation
    (``scipy.ndimage.map_coordinates``) is skipped. Per-cell tables are padded by two cells
    of "outside" (the grid's border value is beyond every threshold).
    """

    _PAD = 2

    def __init__(self, field: Float32Array) -> None:
        self.field = field
        self.top = np.asarray(field.shape, dtype=np.float64) - 1.0
        self.padded = np.asarray(field.shape, dtype=np.int64) - 1 + 2 * self._PAD
        lo, hi = _running(field, 2, np.minimum), _running(field, 2, np.maximum)
        #: Per cell (padded, +inf outside): the least and the greatest of its 8 corners,
        #: bounds of every trilinear value in it.
        self.lo = np.pad(lo, self._PAD, constant_values=np.inf).reshape(-1)
        self.hi = np.pad(hi, self._PAD, constant_values=np.inf).reshape(-1)
        self._codes: dict[float, NDArray[np.int8]] = {}
        self._slopes: dict[int, tuple[Float32Array, int]] = {}
        self._windows: dict[int, tuple[Float32Array, Float32Array, int]] = {}

    def codes(self, thr: float) -> NDArray[np.int8]:
        """Per cell: 0 all corners ``>= thr``, 1 all corners ``<= -thr``, 2 otherwise."""
        if thr not in self._codes:
            code = np.full(self.lo.shape, 2, dtype=np.int8)
            code[self.lo >= thr] = 0
            code[self.hi <= -thr] = 1
            self._codes[thr] = code
        return self._codes[thr]

    def values(self, q: FloatArray, thr: float) -> Float32Array:
        """Values at ``q`` (3,N), in lattice units, less than two cells outside the grid:
        exact where ``|value| < thr``, else ``+thr`` or ``-thr`` on the same side."""
        i = (q + self._PAD).astype(np.int64)  # cell index + pad (q > -pad: floor)
        n = self.padded
        code = self.codes(thr)[(i[0] * n[1] + i[1]) * n[2] + i[2]]
        out = np.where(code == 1, np.float32(-thr), np.float32(thr))
        need = np.flatnonzero(code == 2)
        if need.size:
            out[need] = ndimage.map_coordinates(
                self.field, q[:, need], order=1, mode="nearest", prefilter=False
            )
        return out

    def lowered(
        self,
        q: FloatArray,
        current: Float32Array,
        *,
        thr: float,
        scale: float | Float32Array,
        least: float,
    ) -> tuple[IntArray, Float32Array]:
        """The points of ``q`` (3,N) where ``max(scale * values(q, thr), least)`` is below
        ``current`` (N,), and those values (``scale``: one, or one per point); only cells
        that may lower ``current`` are interpolated."""
        i = (q + self._PAD).astype(np.int64)  # cell index + pad (q > -pad: floor)
        n = self.padded
        cell = (i[0] * n[1] + i[1]) * n[2] + i[2]
        s = np.broadcast_to(np.asarray(scale, dtype=np.float32), current.shape)
        cand = np.flatnonzero(np.maximum(s * self.lo[cell], least) < current)
        cell = cell[cand]
        out = np.full(cand.size, least, dtype=np.float32)  # all corners <= -thr
        need = np.flatnonzero(self.hi[cell] > -thr)  # (all corners >= thr cannot lower)
        if need.size:
            at = cand[need]
            v = ndimage.map_coordinates(
                self.field, q[:, at], order=1, mode="nearest", prefilter=False
            )
            out[need] = np.maximum(s[at] * v, least)
        low = np.flatnonzero(out < current[cand])
        return cand[low], out[low]

    def windows(self, *, radius: int) -> tuple[Float32Array, Float32Array, int]:
        """Least and greatest lattice value within ``radius`` (per axis) of each point.

        Returns
        -------
        lo, hi : float32 arrays
            On the lattice padded by ``radius + 1`` points on each side, the border
            extended as the lookups extend it.
        pad : int
            ``radius + 1``.
        """
        if radius not in self._windows:
            pad = radius + 1
            f = np.pad(self.field, pad + radius, mode="edge")
            size = 2 * radius + 1
            self._windows[radius] = (
                _running(f, size, np.minimum),
                _running(f, size, np.maximum),
                pad,
            )
        return self._windows[radius]

    def slopes(self, *, radius: int) -> tuple[Float32Array, int]:
        """Bounds on the slopes of the trilinear interpolant near each cell.

        Returns
        -------
        G : (3,a,b,c) float32 array
            ``G[d]`` at cell ``i + off`` (``i`` the cell's lower corner): the largest
            difference between adjacent corners along axis ``d`` over the cells within
            ``radius`` of ``i`` (per axis), so ``|df/dx_d| <= G[d]`` there; cells
            outside the grid (where the lookups extend the border) count as the border's.
        off : int
            ``radius + 1``: the padding of ``G``.
        """
        if radius not in self._slopes:
            f = self.field
            pad = radius + 1
            G = []
            for d in range(3):
                e = np.abs(np.diff(f, axis=d))  # edges along d
                for a in range(3):  # the cell's 4 edges along d: max over the other axes
                    if a != d:
                        n = e.shape[a] - 1
                        e = np.maximum(_shifted(e, a, 0, n), _shifted(e, a, 1, n))
                e = np.pad(e, pad + radius, mode="edge")
                G.append(_running(e, 2 * radius + 1, np.maximum))
            self._slopes[radius] = (np.stack(G), pad)
        return self._slopes[radius]


def _sweep_part_exact(
    field: _Field,
    P: FloatArray,
    surf: _Surface,
    times: FloatArray,
    frame: int,
    bound: float,
) -> None:
    """Min the narrow-band signed distance of every pose ``P[k]`` into ``field``.

    Only the pose at ``frame`` marks its deep interior. A point deep inside another pose is
    negative all the same: consecutive poses move by less than ``bound`` at every vertex, so
    on the way from that pose to the frame's (which it is not deep inside) its signed
    distance, 1-Lipschitz in the vertex motion, enters the band at a negative value; and a
    point deep inside every pose is deep inside the frame's.
    """
    grid = field.grid
    pad = bound + grid.cell

    def job(k: int, interior: bool) -> _PoseJob | None:
        V = np.ascontiguousarray(P[k])
        b0, b1 = grid.brick_range(V.min(axis=0) - pad, V.max(axis=0) + pad)
        return None if np.any(b1 <= b0) else _PoseJob(V, surf, grid, b0, b1, bound, interior, field)

    # the frame's pose first (its interior settles bricks), then the others together
    for k in np.flatnonzero(times == frame):
        j = job(int(k), True)
        if j is not None:
            field.lower(*_pose_bricks(*j[:6], interior=True, field=field))
    jobs = [job(int(k), False) for k in np.flatnonzero(times != frame)]
    for rows, S in _pose_bricks_many([j for j in jobs if j is not None]):
        field.lower(rows, S)


class _Reference(NamedTuple):
    """A key pose's distance grid, to be computed by :func:`_pose_bricks`."""

    job: _PoseJob
    lo: FloatArray  # (3,) the pose's bounding box
    hi: FloatArray


def _reference(
    grid: _Grid, V: FloatArray, surf: _Surface, *, bound: float, s0: float
) -> _Reference:
    """The distance grid a part's poses are looked up in: a sub-lattice of ``grid`` (so the
    key pose ``V`` itself is reproduced exactly), its band ``bound / s0 + 1.75`` cells wide
    so that every trilinear lookup of a point within ``bound`` of a pose mapped with
    singular values no less than ``s0`` reads unclamped corners."""
    cell = grid.cell
    ref_bound = bound / s0 + 1.75 * cell
    lo, hi = V.min(axis=0), V.max(axis=0)
    pad_ref = ref_bound + 2.0 * cell
    i0 = np.floor((lo - pad_ref - grid.origin) / cell).astype(np.int64)
    i1 = np.ceil((hi + pad_ref - grid.origin) / cell).astype(np.int64)
    shape = i1 - i0 + 1
    shape += shape % 2
    rgrid = _Grid(grid.origin + cell * i0, (int(shape[0]), int(shape[1]), int(shape[2])), cell)
    job = _PoseJob(V, surf, rgrid, np.zeros(3, np.int64), rgrid.n_bricks, ref_bound, True)
    return _Reference(job, lo, hi)


class _AffineSweep:
    """Min the signed distance of a key pose moved by each affine map into a field.

    Pass 1 (:meth:`centres`) for every pose, a few consecutive ones at a time, then pass 2
    (:meth:`points`) for every pose that has mixed bricks, coarse to fine in time
    (:func:`_coarse_to_fine`), a few poses of one level (far apart in time) at a time; the
    calls may be spread over threads (numpy and scipy release the GIL; the field's updates
    are locked): see :func:`_sweep_affine`.

    Parameters
    ----------
    field : _Field
        Updated in place (by the passes).
    reference : _Reference
        The key pose's grid (:func:`_reference`).
    values : tuple
        Its :func:`_pose_bricks`, interior included.
    M : (K,3,3) float64 array
    c : (K,3) float64 array
        Pose ``k`` is ``V @ M[k].T + c[k]`` (up to ``slack``; ``V`` the key pose), with
        singular values of ``M[k]`` near 1.
    bound : float
        Band half width (scene units).
    slack : float
        Largest distance between a fitted and an actual vertex (scene units).

    Notes
    -----
    An affine map with singular values in ``[s0, s1]`` keeps inside and outside and scales
    distances to the surface by a factor in ``[s0, s1]``: the world value is the lookup
    ``L`` at ``M^-1 (g - c)`` times ``det(M)^(1/3)``. Each pose looks the grid up at the
    centres of the world bricks around it; the trilinear interpolant of a 1-Lipschitz field
    is sqrt(3)-Lipschitz, so a brick whose centre value is beyond ``(bound + 1.5 cells) /
    s0`` is entirely outside the band (skipped) or entirely deep inside (set to
    ``-bound``), and only the others are looked up at their 8 points. Lookups that cannot
    lower the field are skipped, so the result is the same as evaluating them all:

    * blocks of 2x2x2 bricks whose lattice window is all beyond ``+-skip``
      (:meth:`_Lookup.windows`) are decided at once;
    * a brick point is looked up only if the centre's value less the slopes around it
      (:meth:`_Lookup.slopes`) times its offset from the centre is below the field, and
      then only if its cell's least corner (``_Lookup.lo``) is; the poses are
      visited coarse to fine in time (:func:`_coarse_to_fine`) so that the field is low
      early.
    """

    def __init__(
        self,
        field: _Field,
        reference: _Reference,
        values: tuple[IntArray, Float32Array],
        M: FloatArray,
        c: FloatArray,
        bound: float,
        slack: float,
    ) -> None:
        self.field, self.M, self.c, self.bound = field, M, c, bound
        grid = field.grid
        cell = grid.cell
        sv = np.linalg.svd(M, compute_uv=False)
        s0 = float(sv.min())
        self.scale = np.cbrt(np.linalg.det(M)).astype(np.float32)
        rgrid, ref_bound = reference.job.grid, reference.job.bound
        self.origin = rgrid.origin
        rows, S = values
        ref_b = np.full((int(np.prod(rgrid.n_bricks)), 8), ref_bound, dtype=np.float32)
        ref_b[rows] = np.minimum(ref_b[rows], S)
        self.lookup = _Lookup(np.ascontiguousarray(rgrid.dense(ref_b)))
        lo, hi = reference.lo, reference.hi
        self.corners = np.stack(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij"), axis=-1)
        self.corners = self.corners.reshape(8, 3)
        self.pad = bound + cell + slack
        self.skip = (bound + 1.5 * cell) / s0 * (1.0 + 1e-6)
        self.thr = bound / s0
        self.least = np.float32(-bound)
        self.eps = np.float32(1e-4 * cell)  # float32 rounding of lookups and products
        self.Minv = np.linalg.inv(M)
        # (K,3,8) lattice offsets of a block's brick centres from its centre, and of a
        # brick's points from its centre
        self.DB = self.Minv @ (2.0 * _BRICK_OFFSETS.T)
        self.D = self.Minv @ _BRICK_OFFSETS.T
        # the lookup's tables, made here once (the passes may run on several threads)
        self.lookup.codes(self.skip)
        self.windows = self.lookup.windows(radius=math.ceil(float(np.abs(self.DB).max())) + 1)
        self.slopes = self.lookup.slopes(radius=math.ceil(float(np.abs(self.D).max())))

    def centres(self, ks: IntArray) -> list[_Mixed]:
        """Pass 1 for the poses ``ks`` (a few consecutive ones, together): brick centres.
        Deep bricks are set; the mixed ones are returned, pose by pose."""
        field, grid, lookup, skip = self.field, self.field.grid, self.lookup, self.skip
        cell = grid.cell
        moved = self.corners @ self.M[ks].transpose(0, 2, 1) + self.c[ks][:, None, :]  # (G,8,3)
        b0, b1 = grid.brick_range(moved.min(axis=1) - self.pad, moved.max(axis=1) + self.pad)
        use = ~np.any(b1 <= b0, axis=1)
        if not use.any():
            return []
        ks, b0, b1 = ks[use], b0[use], b1[use]
        # blocks of 2x2x2 bricks first: the window of lattice values that the trilinear
        # values at a block's 8 brick centres read decides the block when it is all beyond
        # +-skip (its bricks are far, or deep, alike)
        k0, k1 = b0 // 2, (b1 + 1) // 2  # blocks covering each pose's bricks [b0, b1)
        K0, K1 = k0.min(axis=0), k1.max(axis=0)  # and all of them
        kshape = tuple(int(n) for n in K1 - K0)
        ax = [np.arange(K0[a], K1[a]) for a in range(3)]
        mine = (  # (G, blocks): the block is one of the pose's
            ((ax[0] >= k0[:, 0, None]) & (ax[0] < k1[:, 0, None]))[:, :, None, None]
            & ((ax[1] >= k0[:, 1, None]) & (ax[1] < k1[:, 1, None]))[:, None, :, None]
            & ((ax[2] >= k0[:, 2, None]) & (ax[2] < k1[:, 2, None]))[:, None, None, :]
        ).reshape(ks.size, -1)
        # reference-lattice coordinates of M^-1 (g - c): separable in the world axes
        A = self.Minv[ks] / cell  # (G,3,3)
        off = (-np.einsum("gij,gj->gi", self.Minv[ks], self.c[ks]) - self.origin) / cell
        x = [grid.origin[a] + cell * (4.0 * ax[a] + 1.5) for a in range(3)]
        qb = (
            (A[:, :, 0, None] * x[0])[:, :, :, None, None]
            + (A[:, :, 1, None] * x[1])[:, :, None, :, None]
            + (A[:, :, 2, None] * x[2])[:, :, None, None, :]
            + off[:, :, None, None, None]
        ).reshape(ks.size, 3, -1)
        wmin, wmax, wpad = self.windows
        ib = np.floor(qb).astype(np.int64) + wpad
        mine &= np.all((ib >= 0) & (ib < np.asarray(wmin.shape)[:, None]), axis=1)
        g, blk = np.nonzero(mine)
        ib = tuple(ib[g, :, blk].T)
        lo_w, hi_w = wmin[ib], wmax[ib]
        deep_b = hi_w <= -skip
        open_b = np.flatnonzero((lo_w < skip) & ~deep_b)
        nb = grid.n_bricks
        if deep_b.any():
            rows, _ = _block_rows(blk[deep_b], kshape, K0, b0[g[deep_b]], b1[g[deep_b]], nb)
            field.set_deep(rows)
        if not open_b.size:
            return []
        g, blk = g[open_b], blk[open_b]
        rows, keep = _block_rows(blk, kshape, K0, b0[g], b1[g], nb)
        q = (qb[g, :, blk][:, :, None] + self.DB[ks[g]]).transpose(1, 0, 2).reshape(3, -1)
        kid = np.repeat(g, 8)
        if keep is not None:
            q, kid = q[:, keep], kid[keep]
        inside = ~field.done.reshape(-1)[rows]
        inside &= (q[0] >= 0.0) & (q[0] <= lookup.top[0])
        inside &= (q[1] >= 0.0) & (q[1] <= lookup.top[1])
        inside &= (q[2] >= 0.0) & (q[2] <= lookup.top[2])
        hit = np.flatnonzero(inside)
        L = lookup.values(q[:, hit], skip)
        deep = L <= -skip
        if deep.any():
            field.set_deep(rows[hit[deep]])
        mixed = hit[np.abs(L) < skip]
        L = L[np.abs(L) < skip]
        # by pose (the entries are in pose order)
        ends = np.searchsorted(kid[mixed], np.arange(1, ks.size + 1))
        out, start = [], 0
        for i, end in enumerate(ends):
            if end > start:
                m = mixed[start:end]
                out.append(_Mixed(int(ks[i]), rows[m], q[:, m], L[start:end]))
            start = end
        return out

    def points(self, entries: list[_Mixed]) -> None:
        """Pass 2 for the mixed bricks of some poses (together: poses far apart in time,
        the field is read once): their 8 points, skipping those a lookup cannot lower: the
        centre's value less the largest slopes around it times the offsets to the points,
        then the least corner of the point's cell."""
        if not entries:
            return
        slopes, off_s = self.slopes
        rows = np.concatenate([e.rows for e in entries])
        qc = np.concatenate([e.q for e in entries], axis=1)
        sizes = [e.rows.size for e in entries]
        Bk = self.field.B[rows]  # (may be stale while other threads lower it: no matter)
        ic = qc.astype(np.int64) + off_s  # cell of the centre (qc >= 0: floor)
        G = slopes[:, ic[0], ic[1], ic[2]].T  # (n,3)
        limit = np.empty(Bk.shape, dtype=np.float32)
        sk = np.empty(rows.size, dtype=np.float32)
        start = 0
        for e, size in zip(entries, sizes, strict=True):
            sl = slice(start, start + size)
            s = self.scale[e.pose]
            lb = e.L[:, None] - G[sl] @ np.abs(self.D[e.pose]).astype(np.float32)
            limit[sl] = np.maximum(s * lb - self.eps, self.least)
            sk[sl] = s
            start += size
        ii, jj = np.nonzero(Bk > limit)
        if not ii.size:
            return
        kid = np.repeat(np.arange(len(entries)), sizes)[ii]
        D = np.stack([self.D[e.pose].T for e in entries]).reshape(-1, 3)  # (8 m, 3)
        qp = qc[:, ii] + D[kid * 8 + jj].T
        low, Lp = self.lookup.lowered(qp, Bk[ii, jj], thr=self.thr, scale=sk[ii], least=self.least)
        if low.size:
            self.field.lower_points(rows[ii[low]], jj[low], Lp)


class _Mixed(NamedTuple):
    """One pose's mixed bricks (pass 1 of :class:`_AffineSweep`)."""

    pose: int
    rows: IntArray
    q: FloatArray  # (3,n) lattice coordinates of their centres
    L: Float32Array  # (n,) values there


def _block_rows(
    blocks: IntArray,
    kshape: tuple[int, int, int],
    k0: IntArray,
    b0: IntArray,
    b1: IntArray,
    nb: IntArray,
) -> tuple[IntArray, IntArray | None]:
    """Rows of the bricks of some blocks (2x2x2 bricks), kept within a brick range.

    Parameters
    ----------
    blocks : (n,) int64 array
        C-order indices in a block range of shape ``kshape`` starting at block ``k0``.
    b0, b1 : (3,) or (n,3) int64 arrays
        Brick range ``[b0, b1)``, one or one per block.
    nb : (3,) int64 array
        Bricks of the grid along each axis.

    Returns
    -------
    rows : (k,) int64 array
        Block by block, each block's bricks in (2,2,2) C order, those outside the range
        left out.
    keep : (k,) int64 array or None
        Their positions among the ``8 n`` bricks of the blocks; None when all are kept.
    """
    first = [2 * (i + k0[a]) for a, i in enumerate(np.unravel_index(blocks, kshape))]
    base = (first[0] * nb[1] + first[1]) * nb[2] + first[2]
    sub = np.arange(2)
    step = (sub[:, None, None] * nb[1] + sub[None, :, None]) * nb[2] + sub[None, None, :]
    rows = (base[:, None] + step.reshape(1, 8)).reshape(-1)
    lo, hi = np.atleast_2d(b0), np.atleast_2d(b1)
    ok = [
        (f[:, None] + sub >= lo[:, a, None]) & (f[:, None] + sub < hi[:, a, None])
        for a, f in enumerate(first)
    ]
    mask = ok[0][:, :, None, None] & ok[1][:, None, :, None] & ok[2][:, None, None, :]
    if mask.all():
        return rows, None
    keep = np.flatnonzero(mask.reshape(-1))
    return rows[keep], keep


def _coarse_to_fine(n: int) -> list[int]:
    """``0..n-1`` in bit-reversed order (0, n/2, n/4, 3n/4, ...): coarse to fine."""
    if n <= 1:
        return list(range(n))
    bits = (n - 1).bit_length()
    return sorted(range(n), key=lambda i: int(f"{i:0{bits}b}"[::-1], 2))


#: Fewest poses swept through one key pose's distance grid (:func:`_affine_runs`); the
#: poses of shorter runs are evaluated one by one (a grid costs about as much as 3 poses).
MIN_RUN = 4


class _Run(NamedTuple):
    """Poses of a part swept through affine maps of its key pose."""

    key: int
    poses: IntArray  # (k,) indices of the poses
    M: FloatArray  # (k,3,3)
    c: FloatArray  # (k,3)
    slack: float  # largest fit residual (scene units)


class _Fits(NamedTuple):
    """Affine fits of some poses onto a key pose, per pose."""

    M: FloatArray
    c: FloatArray
    residual: FloatArray
    s0: FloatArray  # least singular value
    s1: FloatArray  # greatest
    proper: NDArray[np.bool_]  # det > 0 and s0 > 1/2


def _fits(P: FloatArray, key: int, lo: int = 0, hi: int | None = None) -> _Fits:
    """Fits of the poses ``P[lo:hi]`` onto ``P[key]`` (the others: improper)."""
    K = P.shape[0]
    hi = K if hi is None else hi
    M = np.full((K, 3, 3), np.nan)
    c = np.full((K, 3), np.nan)
    residual = np.full(K, np.inf)
    s0, s1 = np.full(K, np.nan), np.full(K, np.nan)
    proper = np.zeros(K, dtype=bool)
    M[lo:hi], c[lo:hi], residual[lo:hi] = _affine_fit(P[key], P[lo:hi])
    if np.isfinite(M[lo:hi]).all():  # (else a flat part: no affine map)
        sv = np.linalg.svd(M[lo:hi], compute_uv=False)
        s0[lo:hi], s1[lo:hi] = sv.min(axis=1), sv.max(axis=1)
        proper[lo:hi] = (np.linalg.det(M[lo:hi]) > 0) & (s0[lo:hi] > 0.5)
    return _Fits(M, c, residual, s0, s1, proper)


def _fit_error(f: _Fits, idx: slice, bound: float) -> float:
    """Bound on ``|lookup - signed distance|`` in the band over the poses ``idx``: the fit
    residual plus the spread of the distance scaling; inf for improper maps."""
    if not f.proper[idx].all():
        return math.inf
    s0 = float(f.s0[idx].min())
    return float(f.residual[idx].max() + (f.s1[idx].max() - s0) * bound / s0)


def _affine_runs(P: FloatArray, kf: int, *, bound: float, tol: float) -> list[_Run]:
    """Split a part's poses into runs of consecutive poses that are affine images of a key
    pose of the run to within ``tol`` (scene units, :func:`_fit_error` over the run).

    The whole window is one run keyed at the frame's pose ``kf`` when it fits (a part moving
    rigidly: a sword, a shield, a helmet). Otherwise, when ``tol > 0``: the longest run
    around ``kf`` keyed at ``kf``, then outwards from it, run after run, the longest one
    starting next to the previous whose key is one of its first (or last, going back)
    ``2 * MIN_RUN`` poses. Runs of fewer than :data:`MIN_RUN` poses are dropped (their
    poses evaluated one by one).
    """
    K = P.shape[0]
    f = _fits(P, kf)
    if _fit_error(f, slice(None), bound) <= tol:
        return [_Run(kf, np.arange(K), f.M, f.c, float(f.residual.max()))]
    if tol <= 0.0:
        return []

    def longest(fk: _Fits, a: int, b: int, lo: int, hi: int) -> tuple[int, int] | None:
        """``[a, b]`` grown within ``[lo, hi]``, back then forth; None if it does not fit."""
        if _fit_error(fk, slice(a, b + 1), bound) > tol:
            return None
        while a > lo and _fit_error(fk, slice(a - 1, b + 1), bound) <= tol:
            a -= 1
        while b < hi and _fit_error(fk, slice(a, b + 2), bound) <= tol:
            b += 1
        return a, b

    def run(key: int, fk: _Fits, a: int, b: int) -> _Run:
        sl = slice(a, b + 1)
        return _Run(key, np.arange(a, b + 1), fk.M[sl], fk.c[sl], float(fk.residual[sl].max()))

    first = longest(f, kf, kf, 0, K - 1)  # the frame's pose fits itself
    assert first is not None
    runs = [run(kf, f, *first)]
    start = first[1] + 1
    while start < K:  # forwards: runs [start, e] keyed in their first poses
        best: tuple[int, int, _Fits] | None = None
        for key in range(start, min(K, start + 2 * MIN_RUN)):
            fk = _fits(P, key, start, K)
            span = longest(fk, start, key, start, K - 1)
            if span is not None and (best is None or span[1] > best[1]):
                best = (key, span[1], fk)
        if best is None:
            start += 1
            continue
        runs.append(run(best[0], best[2], start, best[1]))
        start = best[1] + 1
    end = first[0] - 1
    while end >= 0:  # backwards: runs [s, end] keyed in their last poses
        best = None
        for key in range(end, max(-1, end - 2 * MIN_RUN), -1):
            fk = _fits(P, key, 0, end + 1)
            span = longest(fk, key, end, 0, end)
            if span is not None and (best is None or span[0] < best[1]):
                best = (key, span[0], fk)
        if best is None:
            end -= 1
            continue
        runs.append(run(best[0], best[2], best[1], end))
        end = best[1] - 1
    return [r for r in runs if r.poses.size >= MIN_RUN]


#: Poses looked up together (consecutive ones in pass 1, spread in time in pass 2).
_GROUP = 8


def _workers() -> int:
    """Threads for the lookups: the cores this process may use, at most 4."""
    try:
        n = len(os.sched_getaffinity(0))
    except AttributeError:  # not on Linux
        n = os.cpu_count() or 1
    return max(1, min(n, 4))


def _sweep_affine(
    field: _Field,
    refs: list[_Reference],
    values: list[tuple[IntArray, Float32Array]],
    runs: list[_Run],
    bound: float,
) -> None:
    """Sweep every run through its key pose's grid (:class:`_AffineSweep`), on threads."""
    if not runs:
        return
    n = _workers()
    pool = ThreadPoolExecutor(max_workers=n) if n > 1 else None
    run_map = map if pool is None else pool.map
    try:
        sweeps = list(
            run_map(
                lambda i: _AffineSweep(
                    field, refs[i], values[i], runs[i].M, runs[i].c, bound, runs[i].slack
                ),
                range(len(runs)),
            )
        )
        groups = [
            (sw, np.arange(k, min(k + _GROUP, sw.M.shape[0])))
            for sw in sweeps
            for k in range(0, sw.M.shape[0], _GROUP)
        ]
        found = list(run_map(lambda t: t[0].centres(t[1]), groups))
        chunks = []
        i = 0
        for sw in sweeps:
            entries: list[_Mixed] = []
            while i < len(groups) and groups[i][0] is sw:
                entries += found[i]
                i += 1
            order = [entries[j] for j in _coarse_to_fine(len(entries))]
            # levels of the coarse-to-fine order (1, 1, 2, 4, ... poses, spread in time)
            start = 0
            while start < len(order):
                size = min(max(1, start), _GROUP)
                chunks.append((sw, order[start : start + size]))
                start += size
        for _ in run_map(lambda t: t[0].points(t[1]), chunks):
            pass
    finally:
        if pool is not None:
            pool.shutdown()


def _swept_deforming(
    X: FloatArray,
    F: IntArray,
    frame: int,
    grid_res: int,
    steps: int | None,
    band: float | None,
    parts: IntArray | None,
    affine_tol: float,
    fill: bool,
    window: int = 1,
    iso: float = 0.0,
) -> tuple[FloatArray, IntArray, int]:
    t0 = time.perf_counter()
    cell = grid_cell(X, frame, grid_res=grid_res, window=window)
    face_part = np.zeros(F.shape[0], np.int64) if parts is None else parts[F[:, 0]]
    pieces = []
    # the parts' speeds from one sampling of every vertex at 8 steps per frame
    P8 = None if steps is not None else subframe_poses(X, frame, steps=8, window=window)[1]
    for p in np.unique(face_part):
        vp, local = np.unique(F[face_part == p], return_inverse=True)
        step8 = None if P8 is None else _max_step(P8[:, vp])
        s, times, P = _adaptive_poses(X[:, vp], frame, cell, steps, window, step8)
        pieces.append((vp, np.ascontiguousarray(local.reshape(-1, 3), np.int64), s, times, P))
    # band: more than a cell (exact crossings) and than a step (interior of other poses)
    step_max = max(_max_step(P) for *_, P in pieces)
    # the contour iso cells out needs exact values up to a cell beyond it
    bound = max((DEFAULT_BAND if band is None else float(band)) * cell, (iso + 1.25) * cell)
    if bound < 1.25 * step_max:
        log.info(
            "band widened to %.3g cells (poses up to %.3g cells apart)",
            1.25 * step_max / cell,
            step_max / cell,
        )
        bound = 1.25 * step_max
    lo = np.min([P.min(axis=(0, 1)) for *_, P in pieces], axis=0)
    hi = np.max([P.max(axis=(0, 1)) for *_, P in pieces], axis=0)
    grid = _grid_around(lo, hi, bound + 2.0 * cell, cell)
    field = _Field(grid, bound)
    t1 = time.perf_counter()
    plans = []
    refs: list[_Reference] = []
    for vp, Fl, _, times, P in pieces:
        kf = int(np.flatnonzero(times == frame)[0])
        surf = _surface(np.ascontiguousarray(X[frame, vp]), Fl)
        runs = _affine_runs(P, kf, bound=bound, tol=affine_tol * cell)
        exact = np.ones(P.shape[0], dtype=bool)
        for r in runs:
            exact[r.poses] = False
            s0 = float(np.linalg.svd(r.M, compute_uv=False).min())
            refs.append(_reference(grid, np.ascontiguousarray(P[r.key]), surf, bound=bound, s0=s0))
        plans.append((P, times, surf, runs, np.flatnonzero(exact)))
    values = _pose_bricks_many([r.job for r in refs])
    runs_all = [r for plan in plans for r in plan[3]]
    _sweep_affine(field, refs, values, runs_all, bound)
    for P, times, surf, _, exact in plans:
        if exact.size:
            _sweep_part_exact(field, P[exact], surf, times[exact], frame, bound)
    t2 = time.perf_counter()
    nx, ny, nz = grid.shape
    ax = [grid.origin[a] + cell * np.arange(grid.shape[a]) for a in range(3)]
    GV = np.empty((nz, ny, nx, 3))  # x fastest
    GV[..., 0] = ax[0]
    GV[..., 1] = ax[1][:, None]
    GV[..., 2] = ax[2][:, None, None]
    GV = GV.reshape(-1, 3)
    S = grid.dense(field.B, x_fastest=True).astype(np.float64).reshape(-1)
    with captured_native_output("libigl marching_cubes"):
        SV, SF, _ = igl.marching_cubes(S, GV, nx, ny, nz, iso * cell)
    SV, SF = np.asarray(SV, dtype=np.float64), np.asarray(SF, dtype=np.int64)
    if fill:
        SV, SF = _fill_cavities(SV, SF)
    t3 = time.perf_counter()
    log.debug(
        "sdf sweep of frame %d: %d parts, poses %s (%d affine runs, %d poses one by one), "
        "grid %s, band %.2f cells; setup %.2fs, distance fields %.2fs, marching cubes %.2fs",
        frame,
        len(pieces),
        [piece[3].size for piece in pieces],
        len(refs),
        sum(plan[4].size for plan in plans),
        grid.shape,
        bound / cell,
        t1 - t0,
        t2 - t1,
        t3 - t2,
    )
    return SV, SF, max(piece[2] for piece in pieces)


def swept_volume_deforming(
    X: ArrayLike,
    F: ArrayLike,
    frame: int,
    *,
    grid_res: int = 128,
    steps: int | None = None,
    band: float | None = None,
    parts: ArrayLike | None = None,
    affine_tol: float = DEFAULT_AFFINE_TOL,
    fill_cavities: bool = True,
    window: int = 1,
    iso: float = 0.0,
) -> tuple[FloatArray, IntArray]:
    """Swept volume of a mesh moving in any way over ``[frame-w, frame+w]`` (marching
    cubes; ``w = window``, default 1): the ``"sdf"`` method of :func:`swept_baseline`.

    Parameters
    ----------
    X : (T,n,3) float64 array
    F : (m,3) int64 array
        Any triangle soup: open pieces, several components and overlaps are allowed.
    frame : int
    grid_res : int
        Grid cells along the longest side of the keyframes' bounding box.
    steps : int, optional
        Sub-steps per frame interval for every part; default per part, the fewest that move
        each of its vertices by at most one cell per step (:func:`default_steps`).
    band : float, optional
        Narrow-band half width in grid cells (default 1.5); widened to 1.25 cells, and to
        1.25 times the largest motion between consecutive poses, when smaller.
    parts : (n,) int64 array, optional
        Part of each vertex (``AnimatedMesh.part_ids``); a face belongs to the part of its
        first vertex. Default: the whole mesh is one part.
    affine_tol : float
        A run of a part's consecutive sub-frame poses that are affine images of one of them
        to within ``affine_tol`` cells (fit residual plus distance scaling over the band) is
        swept through those maps (see Notes); 0 evaluates every pose.
    fill_cavities : bool
        Remove enclosed cavities (see :func:`_fill_cavities`).
    iso : float
        Contour the field at ``iso`` grid cells (0 to :data:`MAX_ISO`) instead of 0: the
        surface that far outside the swept solid. A part thinner than a cell (a blade's
        edge, swept edge-on into a sheet) falls between the grid's points, and its 0-level
        surface is ragged or holed; half a cell out it is whole (on the Knight's sword,
        with a saw-toothed edge along the sweep), a cell out whole and smooth, the price
        being every surface that much outside (the band widens to stay exact).

    Returns
    -------
    SV : (k,3) float64 array
    SF : (l,3) int64 array
        The ``iso``-isosurface (default 0) of ``U = min_parts min_poses S_pose`` on a grid
        covering every pose plus ``band + 2`` cells: closed (the grid's border is outside),
        oriented outwards.

    Notes
    -----
    ``S_pose`` is the signed distance to a pose clamped to ``[-band, band]``: unsigned
    distance from libigl's AABB tree, bounded by the band (a bounded query that finds
    nothing closer stops early), and sign from the fast winding number of the pose (inside
    where it exceeds 1/2) or, for a part that is one closed component once its UV seams
    are welded, from libigl's pseudonormals (the same sign there, and free). Both are
    computed only on 2x2x2 bricks of grid points that a query at the brick's centre cannot
    rule out, and one winding number per brick serves all its points where no surface can
    lie in between (:func:`_pose_bricks`). Deep points need no distance: the frame's pose
    marks its interior, the others are covered by the argument in
    :func:`_sweep_part_exact`.

    Poses are sampled per part, each part's own speed setting its number of poses. The
    Catmull-Rom blend of rigid keys is an affine map of the frame's pose (the spline's
    weights are the same for every vertex), slightly shrunk where the part turns fast. So a
    part that is rigid over the window (a sword, a shield, a helmet: one bone) gets one
    distance grid of its pose at ``frame`` and trilinear lookups through the fitted maps
    (:class:`_AffineSweep`), within ``affine_tol`` cells plus the interpolation error
    (which chamfers sharp edges by up to about half a cell) of the exact values. A part
    that deforms (a skinned arm, a bending capsule) is split into runs of consecutive poses
    that are affine images of one of them within the same tolerance
    (:func:`_affine_runs`), each run swept through that pose's grid; poses left over (runs
    shorter than :data:`MIN_RUN`) are evaluated one by one (:func:`_sweep_part_exact`).
    The lookups skip bricks and points that cannot lower the field, so the field is the
    one all lookups would give; the libigl queries of all grids, then of all poses
    evaluated one by one, are batched (:func:`_bounded_batch`).
    """
    X, F = _check_mesh(X, F)
    if parts is not None:
        parts = np.asarray(parts, dtype=np.int64)
        if parts.shape != (X.shape[1],):
            raise ValueError(f"parts must have shape ({X.shape[1]},), got {parts.shape}")
    SV, SF, _ = _swept_deforming(
        X, F, frame, grid_res, steps, band, parts, affine_tol, fill_cavities, window, check_iso(iso)
    )
    return SV, SF


# --------------------------------------------------------------------------- entry point


def resolve_method(method: str | None = None, rigid: bool | None = None) -> str:
    """The swept-volume method of :func:`swept_baseline`'s ``method`` and ``rigid``.

    ``method`` is ``"sdf"`` (the default) or ``"igl"``; ``rigid``, the older switch, means
    ``"igl"`` when true and ``"sdf"`` when false. Both given must agree.
    """
    if method is not None and method not in METHODS:
        raise ValueError(f"method must be one of {METHODS}, got {method!r}")
    implied = None if rigid is None else ("igl" if rigid else "sdf")
    if method is not None and implied is not None and method != implied:
        raise ValueError(f"method={method!r} contradicts rigid={rigid!r}")
    return method or implied or DEFAULT_METHOD


def swept_baseline(
    anim: AnimatedMesh,
    frame: int,
    *,
    grid_res: int = 128,
    steps: int | None = None,
    method: str | None = None,
    rigid: bool | None = None,
    fill_cavities: bool = True,
    window: int = 1,
    iso: float = 0.0,
) -> SweptResult:
    """Swept volume of ``frame`` with its neighbours: the baseline of the paper's Fig. 6c.

    Parameters
    ----------
    anim : AnimatedMesh
    frame : int
    grid_res : int
        Grid cells along the longest side of the keyframes' bounding box.
    steps : int, optional
        Sub-steps per frame interval (default: at most one cell of motion per step).
    method : {"sdf", "igl"}, optional
        ``"sdf"`` (default): the narrow-band signed-distance path
        (:func:`swept_volume_deforming`), for any motion, each of ``anim.part_ids`` with
        its own poses. ``"igl"``: libigl's ``igl.swept_volume`` of the Kabsch-fitted
        transforms (:func:`swept_volume_rigid`), the reference, for rigid animations only
        (:func:`rigidity_residual` of the window's keyframes below ``1e-6``; a
        ``ValueError`` otherwise).
    rigid : bool, optional
        The former switch: true for ``method="igl"``, false for ``"sdf"``.
    fill_cavities : bool
        Remove enclosed cavities.
    window : int
        Frames swept each side of ``frame``: ``[frame-w, frame+w]`` clamped (default 1,
        the paper's).
    iso : float
        The surface's offset outside the swept solid, in grid cells (default 0; see
        :func:`swept_volume_deforming`): about 0.5 keeps parts thinner than a cell whole.

    Returns
    -------
    SweptResult
        ``method`` says which ran.
    """
    t0 = time.perf_counter()
    which = resolve_method(method, rigid)
    iso = check_iso(iso)
    X, F = _check_mesh(anim.X, anim.F)
    lo, hi = sweep_window(X.shape[0], frame, window=window)
    if which == "igl":
        residual = rigidity_residual(X[lo : hi + 1])
        if residual >= RIGID_RESIDUAL:
            raise ValueError(
                f"method='igl' sweeps rigid motion only: {anim.source} frames {lo}-{hi} "
                f"deform (rigidity residual {residual:.2g} >= {RIGID_RESIDUAL:g}); "
                "use method='sdf'"
            )
        SV, SF, s = _swept_rigid(X, F, frame, grid_res, steps, fill_cavities, window, iso)
    else:
        parts = None if anim.part_ids is None else np.asarray(anim.part_ids, dtype=np.int64)
        SV, SF, s = _swept_deforming(
            X,
            F,
            frame,
            grid_res,
            steps,
            None,
            parts,
            DEFAULT_AFFINE_TOL,
            fill_cavities,
            window,
            iso,
        )
    seconds = time.perf_counter() - t0
    log.info(
        "swept volume of %s frame %d +-%d (%s, grid %d, iso %g cells, %d steps/frame): "
        "%d triangles in %.2fs",
        anim.source,
        frame,
        window,
        which,
        grid_res,
        iso,
        s,
        SF.shape[0],
        seconds,
    )
    return SweptResult(SV, SF, which, int(s), int(grid_res), seconds, iso)
