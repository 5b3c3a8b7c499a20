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

Two paths, chosen by :func:`swept_baseline`:

``rigid`` (:func:`swept_volume_rigid`)
    For rigid animations: one rigid transform per sub-frame pose, the least-squares (Kabsch)
    fit to the Catmull-Rom sub-frame positions of all vertices, and libigl's
    ``igl.swept_volume`` of the frame's mesh under those transforms.
``deforming`` (:func:`swept_volume_deforming`)
    For skinned or otherwise deforming meshes: marching cubes of the minimum, over the
    sub-frame poses, of their signed distances, computed in a narrow band only. Each part
    (glTF primitive) is swept with as many poses as its own speed needs; a part that moves
    rigidly over the window (a sword, a shield, a helmet), whose sub-frame poses are then
    affine images of its pose at ``f``, reuses one distance grid of that pose through
    trilinear lookups instead of new distance queries per pose.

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
  spike tips) are rounded off or lost, sharp edges are chamfered; no texture coordinates
  and not the input's topology (the point the paper makes against swept volumes). Enclosed
  cavities (thin gaps between stacked pieces, or ``igl.swept_volume``'s bubbles between
  poses spaced wider than its band) are filled by default.
* The rigid path costs what ``igl.swept_volume`` costs: about a second per pose at 128^3
  for a 7k-triangle mesh, i.e. tens of seconds per frame. ``swept_baseline(...,
  rigid=False)`` sweeps the same rigid motion through the deforming path in seconds.
"""

from __future__ import annotations

import logging
import math
import time
from typing import NamedTuple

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

#: :func:`rigidity_residual` under which :func:`swept_baseline` takes the rigid path.
RIGID_RESIDUAL = 1e-6
#: Default narrow-band half width, in grid cells.
DEFAULT_BAND = 1.5
#: Default tolerance, in grid cells, for sweeping a part through affine maps of one grid.
DEFAULT_AFFINE_TOL = 0.25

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
        ``"rigid"`` or ``"deforming"``.
    steps : int
        Sub-steps per frame interval (``steps * window length + 1`` poses); for the
        deforming path, the largest over the parts.
    grid_res : int
        Grid cells along the longest side of the keyframes' bounding box.
    seconds : float
        Wall-clock time of the computation.
    """

    V: FloatArray
    F: IntArray
    method: str
    steps: int
    grid_res: int
    seconds: float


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
    X: FloatArray, frame: int, cell: float, steps: int | None, window: int = 1
) -> tuple[int, FloatArray, FloatArray]:
    """``(steps, times, P)``: the given steps, or the fewest with <= one cell per step."""
    if steps is not None:
        return (int(steps), *subframe_poses(X, frame, steps=int(steps), window=window))
    # speed from 8 samples per frame, then refine until no step exceeds a cell
    s0 = _max_step(subframe_poses(X, frame, steps=8, window=window)[1])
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
            isolevel=0.0,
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

    Returns
    -------
    SV : (k,3) float64 array
    SF : (l,3) int64 array
        ``igl.swept_volume`` of ``X[frame]`` under :func:`subframe_rigid_transforms`
        (fast-winding-number sign, isolevel 0).
    """
    X, F = _check_mesh(X, F)
    SV, SF, _ = _swept_rigid(X, F, frame, grid_res, steps, fill_cavities, window)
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

    def brick_axes(self, b0: IntArray, b1: IntArray) -> list[FloatArray]:
        """Coordinates of the centres of bricks ``[b0, b1)`` along x, y and z."""
        return [
            self.origin[a] + self.cell * (2.0 * np.arange(b0[a], b1[a]) + 0.5) for a in range(3)
        ]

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


def _winding(V: FloatArray, F: IntArray, P: FloatArray) -> FloatArray:
    """Fast winding number of ``(V, F)`` at ``P`` (N,3)."""
    if P.shape[0] == 0:
        return np.empty(0)
    return np.asarray(igl.fast_winding_number(V, F, np.ascontiguousarray(P)))


def _pose_bricks(
    V: FloatArray,
    surf: _Surface,
    grid: _Grid,
    b0: IntArray,
    b1: IntArray,
    bound: float,
    *,
    interior: bool,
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
       beyond it have all their points beyond ``bound`` (distance is 1-Lipschitz).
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
    cell = grid.cell
    nb = tuple(int(n) for n in b1 - b0)
    C = _outer(grid.brick_axes(b0, b1))
    closed = surf.welded is not None
    Fq = surf.welded if surf.welded is not None else surf.F
    sign_type = _PSEUDONORMAL if closed else _UNSIGNED
    sd_c = _bounded(C, V, Fq, bound + _HALF_DIAG * cell, sign_type)
    far = np.isnan(sd_c)
    mixed = np.flatnonzero(~far)
    Cm = np.ascontiguousarray(C[mixed])
    P = (Cm[:, None, :] + cell * _BRICK_OFFSETS[None]).reshape(-1, 3)
    sd = _bounded(P, V, Fq, bound, sign_type).reshape(-1, 8)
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
    rows = grid.rows(mixed, b0, b1)
    S = S.astype(np.float32)
    if not interior or not far.any():
        return rows, S
    far_i = np.flatnonzero(far)
    blocks = np.stack(np.unravel_index(far_i, nb), axis=1) + b0
    blocks //= 2
    k0 = b0 // 2
    kshape = tuple(int(n) for n in (b1 - 1) // 2 - k0 + 1)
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


def _min_into(B: Float32Array, rows: IntArray, S: Float32Array) -> None:
    """``B[rows] = min(B[rows], S)`` for distinct ``rows`` of a brick-major field."""
    if rows.size:
        B[rows] = np.minimum(B[rows], S)


class _Lookup:
    """Trilinear lookups in a clamped signed-distance grid, skipping decided cells.

    A trilinear value is a convex combination of its cell's 8 corners: where all of them are
    ``>= thr`` (or all ``<= -thr``) so is the value, and the costly interpolation
    (``scipy.ndimage.map_coordinates``) is skipped. Cell codes are cached per threshold,
    padded by two cells of "outside" (the grid's border value is beyond every threshold).
    """

    _PAD = 2

    def __init__(self, field: Float32Array) -> None:
        self.field = field
        self.top = np.asarray(field.shape, dtype=np.float64) - 1.0
        self.padded = np.asarray(field.shape, dtype=np.int64) - 1 + 2 * self._PAD
        self._codes: dict[float, NDArray[np.int8]] = {}

    def codes(self, thr: float) -> NDArray[np.int8]:
        """Per cell: 0 all corners ``>= thr``, 1 all corners ``<= -thr``, 2 otherwise."""
        if thr not in self._codes:
            f = self.field
            n = np.asarray(f.shape) - 1
            views = [
                f[i : n[0] + i, j : n[1] + j, k : n[2] + k]
                for i in (0, 1)
                for j in (0, 1)
                for k in (0, 1)
            ]
            inner = np.full(views[0].shape, 2, dtype=np.int8)
            inner[np.minimum.reduce(views) >= thr] = 0
            inner[np.maximum.reduce(views) <= -thr] = 1
            self._codes[thr] = np.pad(inner, self._PAD).reshape(-1)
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

    def __call__(self, q: FloatArray, thr: float) -> tuple[IntArray, Float32Array]:
        """Indices of the points ``q`` (3,N) inside the grid, and their :meth:`values`."""
        inside = (q[0] >= 0.0) & (q[0] <= self.top[0])
        inside &= (q[1] >= 0.0) & (q[1] <= self.top[1])
        inside &= (q[2] >= 0.0) & (q[2] <= self.top[2])
        hit = np.flatnonzero(inside)
        return hit, self.values(q[:, hit], thr)


def _sweep_part_exact(
    B: Float32Array,
    grid: _Grid,
    P: FloatArray,
    surf: _Surface,
    times: FloatArray,
    frame: int,
    bound: float,
) -> None:
    """Min the narrow-band signed distance of every pose ``P[k]`` into the field ``B``.

    Only the pose at ``frame`` marks its deep interior. A point deep inside another pose is
    negative all the same: consecutive poses move by less than ``bound`` at every vertex, so
    on the way from that pose to the frame's (which it is not deep inside) its signed
    distance, 1-Lipschitz in the vertex motion, enters the band at a negative value; and a
    point deep inside every pose is deep inside the frame's.
    """
    pad = bound + grid.cell
    for k in range(P.shape[0]):
        V = np.ascontiguousarray(P[k])
        b0, b1 = grid.brick_range(V.min(axis=0) - pad, V.max(axis=0) + pad)
        if np.any(b1 <= b0):
            continue
        rows, S = _pose_bricks(V, surf, grid, b0, b1, bound, interior=bool(times[k] == frame))
        _min_into(B, rows, S)


def _sweep_part_affine(
    B: Float32Array,
    grid: _Grid,
    ref: FloatArray,
    surf: _Surface,
    M: FloatArray,
    c: FloatArray,
    bound: float,
    slack: float,
) -> None:
    """Min the signed distance of ``ref`` moved by each affine map into the field ``B``.

    Parameters
    ----------
    B : (n_bricks,8) float32 array
        Field of ``grid``, updated in place.
    grid : _Grid
    ref : (n,3) float64 array
        The part's pose at the frame.
    surf : _Surface
    M : (K,3,3) float64 array
    c : (K,3) float64 array
        Pose ``k`` is ``ref @ M[k].T + c[k]`` (up to ``slack``), with singular values of
        ``M[k]`` near 1.
    bound : float
        Band half width (scene units).
    slack : float
        Largest distance between a fitted and an actual vertex (scene units).

    Notes
    -----
    One narrow-band signed-distance grid of the reference pose, interior included
    (:func:`_pose_bricks`), on a sub-lattice of the world grid (so the frame's own pose is
    reproduced exactly), its band wide enough that every trilinear lookup of a point within
    ``bound`` of a pose reads unclamped corners. An affine map with singular values in
    ``[s0, s1]`` keeps inside and outside and scales distances to the surface by a factor
    in ``[s0, s1]``: the world value is the lookup ``L`` at ``M^-1 (g - c)`` times
    ``det(M)^(1/3)``. Each pose looks the grid up at the centres of the world bricks around
    it; the trilinear interpolant of a 1-Lipschitz field is sqrt(3)-Lipschitz, so a brick
    whose centre value is beyond ``(bound + 1.5 cells) / s0`` is entirely outside the band
    (skipped) or entirely deep inside (set to ``-bound``), and only the others are looked
    up at their 8 points.
    """
    cell = grid.cell
    sv = np.linalg.svd(M, compute_uv=False)
    s0 = float(sv.min())
    scale = np.cbrt(np.linalg.det(M))
    ref_bound = bound / s0 + 1.75 * cell
    lo_ref, hi_ref = ref.min(axis=0), ref.max(axis=0)
    pad_ref = ref_bound + 2.0 * cell
    i0 = np.floor((lo_ref - pad_ref - grid.origin) / cell).astype(np.int64)
    i1 = np.ceil((hi_ref + pad_ref - grid.origin) / cell).astype(np.int64)
    shape = i1 - i0 + 1
    shape += shape % 2
    rgrid = _Grid(grid.origin + cell * i0, (int(shape[0]), int(shape[1]), int(shape[2])), cell)
    field_b = np.full((int(np.prod(rgrid.n_bricks)), 8), ref_bound, dtype=np.float32)
    rows, S = _pose_bricks(
        ref, surf, rgrid, np.zeros(3, np.int64), rgrid.n_bricks, ref_bound, interior=True
    )
    _min_into(field_b, rows, S)
    lookup = _Lookup(np.ascontiguousarray(rgrid.dense(field_b)))
    corners = np.stack(np.meshgrid(*zip(lo_ref, hi_ref, strict=True), indexing="ij"), axis=-1)
    corners = corners.reshape(8, 3)
    pad = bound + cell + slack
    skip = (bound + 1.5 * cell) / s0 * (1.0 + 1e-6)
    thr = bound / s0
    for k in range(M.shape[0]):
        moved = corners @ M[k].T + c[k]
        b0, b1 = grid.brick_range(moved.min(axis=0) - pad, moved.max(axis=0) + pad)
        if np.any(b1 <= b0):
            continue
        gx, gy, gz = grid.brick_axes(b0, b1)
        # reference-lattice coordinates of M^-1 (g - c): separable in the world axes
        Minv = np.linalg.inv(M[k])
        A = Minv / cell
        off = (-(Minv @ c[k]) - rgrid.origin) / cell
        q = (
            (A[:, 0, None] * gx)[:, :, None, None]
            + (A[:, 1, None] * gy)[:, None, :, None]
            + (A[:, 2, None] * gz)[:, None, None, :]
            + off[:, None, None, None]
        ).reshape(3, -1)
        hit, L = lookup(q, skip)
        deep = L <= -skip
        if deep.any():
            rows = grid.rows(hit[deep], b0, b1)
            _min_into(B, rows, np.full((rows.size, 8), -bound, dtype=np.float32))
        mixed = np.abs(L) < skip
        if mixed.any():
            D = Minv @ _BRICK_OFFSETS.T  # (3,8) brick point offsets in reference cells
            qp = (q[:, hit[mixed], None] + D[:, None, :]).reshape(3, -1)
            Lp = np.maximum(np.float32(scale[k]) * lookup.values(qp, thr), -bound)
            _min_into(B, grid.rows(hit[mixed], b0, b1), Lp.reshape(-1, 8))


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
) -> tuple[FloatArray, IntArray, int]:
    t0 = time.perf_counter()
    cell = grid_cell(X, frame, grid_res=grid_res, window=window)
    face_part = np.zeros(F.shape[0], np.int64) if parts is None else parts[F[:, 0]]
    pieces = []
    for p in np.unique(face_part):
        vp, local = np.unique(F[face_part == p], return_inverse=True)
        s, times, P = _adaptive_poses(X[:, vp], frame, cell, steps, window)
        pieces.append((vp, np.ascontiguousarray(local.reshape(-1, 3), np.int64), s, times, P))
    # band: more than a cell (exact crossings) and than a step (interior of other poses)
    step_max = max(_max_step(P) for *_, P in pieces)
    bound = max((DEFAULT_BAND if band is None else float(band)) * cell, 1.25 * cell)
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
    B = np.full((int(np.prod(grid.n_bricks)), 8), bound, dtype=np.float32)
    t1 = time.perf_counter()
    n_affine = 0
    for vp, Fl, _, times, P in pieces:
        ref = np.ascontiguousarray(X[frame, vp])
        M, c, residual = _affine_fit(ref, P)
        surf = _surface(ref, Fl)
        sv = np.linalg.svd(M, compute_uv=False) if np.isfinite(M).all() else np.zeros((1, 3))
        # bound on |lookup - signed distance| in the band: fit residual + distance scaling
        error = residual.max() + (sv.max() - sv.min()) * bound / max(sv.min(), 1e-12)
        if sv.min() > 0.5 and np.all(np.linalg.det(M) > 0) and error <= affine_tol * cell:
            n_affine += 1
            _sweep_part_affine(B, grid, ref, surf, M, c, bound, float(residual.max()))
        else:
            _sweep_part_exact(B, grid, P, surf, times, frame, bound)
    t2 = time.perf_counter()
    nx, ny, nz = grid.shape
    ax = [grid.origin[a] + cell * np.arange(grid.shape[a]) for a in range(3)]
    GV = np.ascontiguousarray(_outer([ax[2], ax[1], ax[0]])[:, ::-1])  # x fastest
    S = grid.dense(B, x_fastest=True).astype(np.float64).reshape(-1)
    with captured_native_output("libigl marching_cubes"):
        SV, SF, _ = igl.marching_cubes(S, GV, nx, ny, nz, 0.0)
    SV, SF = np.asarray(SV, dtype=np.float64), np.asarray(SF, dtype=np.int64)
    if fill:
        SV, SF = _fill_cavities(SV, SF)
    t3 = time.perf_counter()
    log.debug(
        "deforming sweep of frame %d: %d parts (%d affine), poses %s, grid %s, band %.2f "
        "cells; setup %.2fs, distance fields %.2fs, marching cubes %.2fs",
        frame,
        len(pieces),
        n_affine,
        [piece[3].size for piece in pieces],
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
) -> tuple[FloatArray, IntArray]:
    """Swept volume of a deforming mesh over ``[frame-w, frame+w]`` (marching cubes;
    ``w = window``, default 1).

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
        A part whose sub-frame poses are affine images of its pose at ``frame`` to within
        ``affine_tol`` cells (fit residual plus distance scaling over the band) is swept
        through those maps (see Notes); 0 evaluates every pose.
    fill_cavities : bool
        Remove enclosed cavities (see :func:`_fill_cavities`).

    Returns
    -------
    SV : (k,3) float64 array
    SF : (l,3) int64 array
        The 0-isosurface of ``U = min_parts min_poses S_pose`` on a grid covering every pose
        plus ``band + 2`` cells: closed (the grid's border is outside), oriented outwards.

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
    (:func:`_sweep_part_affine`), within ``affine_tol`` cells plus the interpolation error
    (which chamfers sharp edges by up to about half a cell) of the exact values; the others
    (skinned arms, a bending capsule) are evaluated pose by pose.
    """
    X, F = _check_mesh(X, F)
    if parts is not None:
        parts = np.asarray(parts, dtype=np.int64)
        if parts.shape != (X.shape[1],):
            raise ValueError(f"parts must have shape ({X.shape[1]},), got {parts.shape}")
    SV, SF, _ = _swept_deforming(
        X, F, frame, grid_res, steps, band, parts, affine_tol, fill_cavities, window
    )
    return SV, SF


# --------------------------------------------------------------------------- entry point


def swept_baseline(
    anim: AnimatedMesh,
    frame: int,
    *,
    grid_res: int = 128,
    steps: int | None = None,
    rigid: bool | None = None,
    fill_cavities: bool = True,
    window: int = 1,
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
    rigid : bool, optional
        Force the rigid (``igl.swept_volume``) or the deforming path; by default rigid when
        :func:`rigidity_residual` of the window's keyframes is below ``1e-6``.
    fill_cavities : bool
        Remove enclosed cavities.
    window : int
        Frames swept each side of ``frame``: ``[frame-w, frame+w]`` clamped (default 1,
        the paper's).

    Returns
    -------
    SweptResult
        The deforming path sweeps each of ``anim.part_ids`` with its own poses.
    """
    t0 = time.perf_counter()
    X, F = _check_mesh(anim.X, anim.F)
    lo, hi = sweep_window(X.shape[0], frame, window=window)
    if rigid is None:
        rigid = rigidity_residual(X[lo : hi + 1]) < RIGID_RESIDUAL
    if rigid:
        SV, SF, s = _swept_rigid(X, F, frame, grid_res, steps, fill_cavities, window)
    else:
        parts = None if anim.part_ids is None else np.asarray(anim.part_ids, dtype=np.int64)
        SV, SF, s = _swept_deforming(
            X, F, frame, grid_res, steps, None, parts, DEFAULT_AFFINE_TOL, fill_cavities, window
        )
    seconds = time.perf_counter() - t0
    method = "rigid" if rigid else "deforming"
    log.info(
        "swept volume of %s frame %d +-%d (%s, grid %d, %d steps/frame): %d triangles in %.2fs",
        anim.source,
        frame,
        window,
        method,
        grid_res,
        s,
        SF.shape[0],
        seconds,
    )
    return SweptResult(SV, SF, method, int(s), int(grid_res), seconds)
