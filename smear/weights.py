"""Displacement weights (paper Sec. 2.1, Eqs. 1-4) and the naive baseline.

A *group* is a body part: the vertices a bone influences, weighted by their skinning
weights. For each group and frame we build a secant plane (Eq. 1), take each vertex's
signed distance to it (Eq. 2), normalize per group and reweight by motion collinearity
(Eq. 3), then blend the groups with the skinning weights. Eq. (4) smooths over time.

Choices where the paper is silent (all documented in the functions below):

* The mean velocity of a body part is the skinning-weighted mean of its vertex velocities,
  computed exactly as the finite difference of the skinning-weighted centroid.
* The plane passes through the bone head (``c`` = bone head) with the bone-axis
  constraint, and through the body part's weighted centroid without it.
* ``max_i |delta_i|`` of Eq. (3) is taken over the vertices with a non-zero weight for the
  bone.
* Undefined cases give 0, never NaN: a still body part (``v = 0``), motion exactly along
  the bone (``n = 0``), a flat body part lying in its plane (``max |delta| = 0``), a vertex
  that no bone influences. A zero-length bone has no axis: its plane is orthogonal to the
  motion and ``omega_collinear = 1``.
"""

from __future__ import annotations

from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from smear.parallel import MIN_WORK, map_blocks, threads
from smear.velocity import VelocityMethod, velocities

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

#: Relative tolerance under which a speed, bone length or normal counts as zero.
EPS = 1e-9


class Groups(NamedTuple):
    """Dense per-vertex group (bone) weights.

    Attributes
    ----------
    W : (n,G) float64 array
        Weight of vertex ``i`` in group ``g``.
    mask : (n,G) bool array
        ``W > 0``: vertex ``i`` belongs to body part ``g``.
    centroid_weights : (G,n) float64 array
        Rows of ``W.T`` normalized to sum to 1 (0 for an empty group).
    """

    W: FloatArray
    mask: NDArray[np.bool_]
    centroid_weights: FloatArray


def dense_groups(
    indices: IntArray | None, weights: FloatArray | None, *, n_vertices: int, n_groups: int
) -> Groups:
    """Dense group weights from sparse skinning weights.

    Parameters
    ----------
    indices, weights : (n,k) arrays or None
        Sparse skinning weights. ``None`` puts every vertex in one group with weight 1
        (the paper's no-skeleton case).
    n_vertices : int
    n_groups : int
        Number of bones ``B`` (ignored when ``indices`` is None).

    Returns
    -------
    Groups
    """
    if indices is None or weights is None:
        W = np.ones((n_vertices, 1), dtype=np.float64)
    else:
        idx = np.asarray(indices, dtype=np.int64)
        w = np.asarray(weights, dtype=np.float64)
        if idx.shape != (n_vertices, idx.shape[1]) or w.shape != idx.shape:
            raise ValueError(
                f"skin indices {idx.shape} / weights {w.shape} do not match {n_vertices} vertices"
            )
        W = np.zeros((n_vertices, n_groups), dtype=np.float64)
        rows = np.broadcast_to(np.arange(n_vertices)[:, None], idx.shape)
        np.add.at(W, (rows.ravel(), idx.ravel()), w.ravel())
    mask = W > 0
    total = W.sum(axis=0)
    inv = np.divide(1.0, total, out=np.zeros_like(total), where=total > 0)
    return Groups(W=W, mask=mask, centroid_weights=np.ascontiguousarray((W * inv).T))


def bbox_diagonal(V: FloatArray) -> float:
    """Length of the diagonal of the bounding box of the ``(n,3)`` points ``V`` (the
    extremes taken one coordinate at a time: many times faster than ``V.min(axis=0)``)."""
    lo = np.array([V[:, c].min() for c in range(V.shape[1])])
    hi = np.array([V[:, c].max() for c in range(V.shape[1])])
    return float(np.linalg.norm(hi - lo))


def mesh_scale(X: FloatArray, scale: float | None = None) -> float:
    """``scale`` if given, else the bounding-box diagonal of the first frame ``X[0]`` (1
    for a mesh of one point): the size zero tolerances are relative to."""
    if scale is not None:
        return float(scale)
    return bbox_diagonal(np.asarray(X[0], dtype=np.float64)) or 1.0


def _unit(v: FloatArray, tol: float | FloatArray) -> FloatArray:
    """Normalize along the last axis; vectors not longer than ``tol`` become 0."""
    norm = np.linalg.norm(v, axis=-1, keepdims=True)
    ok = norm > tol
    out = np.zeros_like(v)
    np.divide(v, norm, out=out, where=ok)
    return out


class Planes(NamedTuple):
    """Secant plane per group and frame (Eq. 1) and the collinearity weight (Eq. 3).

    Attributes
    ----------
    normals : (T,G,3) float64 array
        Unit normal ``n_hat`` (0 where undefined).
    offsets : (T,G) float64 array
        ``c . n_hat``: the plane is ``{p : p . n_hat = offset}``.
    omega : (T,G) float64 array
        ``omega_collinear`` of Eq. (3) (1 when the weighting is off).
    """

    normals: FloatArray
    offsets: FloatArray
    omega: FloatArray


def secant_planes(
    centroids: FloatArray,
    *,
    heads: FloatArray | None,
    tails: FloatArray | None,
    fps: float = 1.0,
    velocity: VelocityMethod = "central",
    bone_axis: bool = True,
    collinearity: bool = True,
    scale: float = 1.0,
) -> Planes:
    """Secant planes of Eq. (1) and collinearity weights of Eq. (3).

    ``v_hat`` is the normalized mean velocity of the body part (the velocity of its
    weighted centroid). With the bone-axis constraint, Eq. (1)
    ``n = v_hat - (v_hat . b) b``, ``n_hat = n / ||n||`` and the plane passes through the
    bone head; without it, ``n_hat = v_hat`` through the body part's centroid.
    ``omega = 1 - (b . v_hat)^2`` (Eq. 3).

    Parameters
    ----------
    centroids : (T,G,3) float64 array
        Weighted centroid of each body part at each frame.
    heads, tails : (T,G,3) float64 arrays or None
        Bone extremities; ``None`` for the no-skeleton case (no bone axis: ``b = 0``).
    fps : float
        Only scales velocities; the planes do not depend on it.
    velocity : {"central", "forward"}
    bone_axis : bool
        Constrain the plane to contain the bone axis (paper Fig. 3c); off gives Fig. 3b.
    collinearity : bool
        Apply ``omega_collinear`` (paper Fig. 4c); off gives Fig. 4b.
    scale : float
        Size of the scene (e.g. bounding-box diagonal), for the zero tolerances.

    Returns
    -------
    Planes
    """
    C = np.asarray(centroids, dtype=np.float64)
    vel = velocities(C, fps=1.0, method=velocity)  # units per frame: tolerance is per frame
    v_hat = _unit(vel, EPS * scale)
    if heads is None or tails is None:
        b = np.zeros_like(C)
        anchor = C
    else:
        b = _unit(np.asarray(tails, dtype=np.float64) - heads, EPS * scale)
        anchor = np.asarray(heads, dtype=np.float64)
    vb = np.einsum("tgc,tgc->tg", v_hat, b)
    if bone_axis:
        n_hat = _unit(v_hat - vb[..., None] * b, EPS)
    else:
        n_hat = v_hat
        anchor = C
    omega = 1.0 - vb**2 if collinearity else np.ones_like(vb)
    offsets = np.einsum("tgc,tgc->tg", anchor, n_hat)
    return Planes(normals=n_hat, offsets=offsets, omega=omega)


def displacement_weights(
    X: FloatArray,
    *,
    skin_indices: IntArray | None = None,
    skin_weights: FloatArray | None = None,
    heads: FloatArray | None = None,
    tails: FloatArray | None = None,
    velocity: VelocityMethod = "central",
    bone_axis: bool = True,
    collinearity: bool = True,
    chunk_bytes: int = 1 << 21,
    scale: float | None = None,
    cache: dict[str, Any] | None = None,
) -> FloatArray:
    """Per-vertex displacement weights ``delta_hat_i(f)`` (Eqs. 1-3, skinning blend).

    For every bone ``g`` and frame ``f``: the secant plane of Eq. (1), the signed distance
    ``delta_ig = (p_i - c_g) . n_hat_g`` of Eq. (2), normalized by the largest
    ``|delta_ig|`` over the bone's body part and multiplied by ``omega_collinear`` (Eq. 3);
    then ``delta_hat_i = sum_g w_ig delta_hat_ig`` with the skinning weights ``w_ig``. With
    rows of weights summing to 1 the result is in ``[-1, 1]``.

    Without a skeleton (``skin_indices is None``) the whole mesh is one body part with
    ``n_hat = v_hat``, ``c`` = centroid and ``omega = 1`` (paper, end of "Single bone
    objects"); ``bone_axis`` and ``collinearity`` then have no effect.

    Parameters
    ----------
    X : (T,n,3) float64 array
        Vertex positions, ``T >= 2``.
    skin_indices, skin_weights : (n,k) arrays or None
        Sparse skinning weights over ``B`` bones.
    heads, tails : (T,B,3) float64 arrays or None
        Bone extremities (required with skinning weights; ``heads == tails`` marks a
        zero-length bone). Pass ``None`` with skinning weights to use body parts without
        bone axes (e.g. one group per rigid part).
    velocity : {"central", "forward"}
        Finite difference for the body parts' mean velocities.
    bone_axis, collinearity : bool
        See :func:`secant_planes`.
    chunk_bytes : int
        Bound on the temporary ``(frames, n, B)`` block. When each vertex has only a few
        of many bones (``4 P < n B`` for ``P`` weighted (vertex, bone) pairs), the same
        equations run on the pairs alone (:func:`_sparse_weights`), in chunks of frames of
        about ``16 chunk_bytes``.
    scale : float, optional
        The mesh's size, to which the zero tolerances are relative: by default the
        bounding-box diagonal of ``X[0]`` (a window of a longer clip passes its clip's,
        so that the window's frames get the clip's numbers).
    cache : dict, optional
        Keeps what follows from the skin alone (the body parts' weights, or the pairs and
        their gathering), for the next call on the same mesh and skin: the windows of one
        clip (:func:`smear.chunks.iter_chunks`) pass one dict. Never shared between skins.

    Returns
    -------
    delta_hat : (T,n) float64 array in [-1, 1]
    """
    X = np.asarray(X, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3:
        raise ValueError(f"X must be (T,n,3), got {X.shape}")
    T, n, _ = X.shape
    if T < 2:
        raise ValueError(f"displacement weights need at least 2 frames, got {T}")
    if skin_indices is None:
        heads = tails = None
        n_bones = 1
    else:
        n_bones = int(np.max(skin_indices)) + 1 if heads is None else int(np.shape(heads)[1])
        if heads is not None and np.shape(heads) != (T, n_bones, 3):
            raise ValueError(f"bone heads must be ({T},{n_bones},3), got {np.shape(heads)}")
        if tails is not None and np.shape(tails) != (T, n_bones, 3):
            raise ValueError(f"bone tails must have the shape of heads, got {np.shape(tails)}")
    key = (n, skin_indices is None, n_bones)
    layout = None if cache is None else cache.get("displacement_weights")
    if layout is None or layout[0] != key:
        layout = (key, _skin_layout(skin_indices, skin_weights, n, n_bones=n_bones))
        if cache is not None:
            cache["displacement_weights"] = layout
    parts = layout[1]
    if isinstance(parts, _SparseLayout):
        # few bones per vertex among many bones: work on (vertex, bone) pairs only
        out = _sparse_weights(
            X,
            parts,
            heads,
            tails,
            velocity=velocity,
            bone_axis=bone_axis,
            collinearity=collinearity,
            chunk_bytes=chunk_bytes,
            scale=scale,
        )
        np.clip(out, -1.0, 1.0, out=out)  # only rounding can leave [-1, 1]
        return out
    used, Cw, WT, maskT, everyone = parts
    G = used.size
    if G == 0:
        return np.zeros((T, n), dtype=np.float64)
    scale = mesh_scale(X, scale)
    centroids = np.matmul(Cw, X)  # (T,G,3)
    planes = secant_planes(
        centroids,
        heads=None if heads is None else np.asarray(heads)[:, used],
        tails=None if tails is None else np.asarray(tails)[:, used],
        velocity=velocity,
        bone_axis=bone_axis,
        collinearity=collinearity,
        scale=scale,
    )
    out = np.empty((T, n), dtype=np.float64)
    step = max(1, chunk_bytes // max(1, 8 * n * G))
    # one thread: the two products are BLAS's, which has threads of its own
    for t0 in range(0, T, step):
        t1 = min(T, t0 + step)
        # (t,G,n) layout: the reductions over vertices run along contiguous memory.
        D = np.matmul(planes.normals[t0:t1], X[t0:t1].transpose(0, 2, 1))  # p_i . n_hat_g
        D -= planes.offsets[t0:t1, :, None]  # Eq. (2)
        A = np.abs(D)
        if not everyone:
            A *= maskT  # max over the body part only
        peak = A.max(axis=2)
        s = np.divide(
            planes.omega[t0:t1], peak, out=np.zeros_like(peak), where=peak > EPS * scale
        )  # Eq. (3)
        D *= WT
        np.matmul(s[:, None, :], D, out=out[t0:t1, None, :])
    np.clip(out, -1.0, 1.0, out=out)  # only rounding can leave [-1, 1]
    return out


class _DenseLayout(NamedTuple):
    """The body parts of :func:`displacement_weights`'s dense path: the groups that own
    vertices, their centroid weights ``(G,n)``, skin weights and membership ``(G,n)``,
    and whether every vertex is in every group."""

    used: IntArray
    centroid_weights: FloatArray
    WT: FloatArray
    maskT: FloatArray
    everyone: bool


class _SparseLayout(NamedTuple):
    """The (vertex, bone) pairs of :func:`_sparse_weights`, sorted by bone, and what
    follows from them alone."""

    vertices: IntArray
    starts: IntArray
    weights: FloatArray
    counts: IntArray
    centroid_weights: FloatArray  # per pair, summing to 1 over each bone's pairs
    used: IntArray
    sums: VertexSums
    cols: IntArray  # (3,P) columns of the pairs' coordinates in a (t, 3n) view of X


def _skin_layout(
    indices: IntArray | None, weights: FloatArray | None, n: int, *, n_bones: int
) -> _DenseLayout | _SparseLayout:
    """What :func:`displacement_weights` computes from the skin alone (its dense or its
    sparse path, whichever the skin takes)."""
    if indices is None:
        groups = dense_groups(None, None, n_vertices=n, n_groups=1)
    else:
        pairs = _pairs(indices, weights, n)
        vv, gg, ww, starts = pairs
        if vv.size and int(gg.max()) >= n_bones:
            raise ValueError(f"skin indices reach bone {int(gg.max())}, only {n_bones}")
        if vv.size and 4 * vv.size < n * starts.size:
            counts = np.diff(np.r_[starts, vv.size])
            return _SparseLayout(
                vertices=vv,
                starts=starts,
                weights=ww,
                counts=counts,
                centroid_weights=ww / np.repeat(np.add.reduceat(ww, starts), counts),
                used=gg[starts],
                sums=VertexSums(vv),
                cols=3 * vv[None] + np.arange(3)[:, None],
            )
        groups = dense_groups(indices, weights, n_vertices=n, n_groups=n_bones)
    # Only groups that own vertices matter: drop the others (e.g. joints without weights).
    used = np.flatnonzero(groups.mask.any(axis=0))
    return _DenseLayout(
        used=used,
        centroid_weights=np.ascontiguousarray(groups.centroid_weights[used]),
        WT=np.ascontiguousarray(groups.W[:, used].T),
        maskT=np.ascontiguousarray(groups.mask[:, used].T.astype(np.float64)),
        everyone=bool(groups.mask[:, used].all()),
    )


def _pairs(
    indices: IntArray, weights: FloatArray | None, n: int
) -> tuple[IntArray, IntArray, FloatArray, IntArray]:
    """The (vertex, bone) pairs with a positive weight, sorted by bone then vertex, with
    repeated entries of one pair summed (as :func:`dense_groups` does): ``(vertices,
    bones, weights, starts)``, ``starts`` the first pair of each bone that has pairs."""
    idx = np.asarray(indices, dtype=np.int64)
    w = np.asarray(weights, dtype=np.float64)
    if idx.ndim != 2 or idx.shape[0] != n or w.shape != idx.shape:
        raise ValueError(f"skin indices {idx.shape} / weights {w.shape} do not match {n} vertices")
    vv, slot = np.nonzero(w > 0)
    key = idx[vv, slot] * n + vv
    order = np.argsort(key, kind="stable")
    key = key[order]
    first = np.flatnonzero(np.r_[True, key[1:] != key[:-1]]) if key.size else key
    ww = np.add.reduceat(w[vv[order], slot[order]], first) if key.size else np.zeros(0)
    key = key[first]
    gg, vv = np.divmod(key, n)
    starts = np.flatnonzero(np.r_[True, gg[1:] != gg[:-1]]) if gg.size else gg
    return vv, gg, ww, starts


class VertexSums:
    """Per-vertex sums of values given per (vertex, bone) pair, with the rounding of
    ``np.add.reduceat`` over the pairs sorted by vertex (stable).

    ``reduceat`` adds a vertex's first pair to the sum of the others taken in order,
    ``a + ((b + c) + d)``; here that is one gather per rank of a pair among its vertex's
    pairs (a vertex has a few bones), so the sums are the same numbers for a fraction of
    the cost. Vertices with more than 8 pairs (where ``reduceat`` sums pairwise) use
    ``reduceat`` itself.

    Parameters
    ----------
    vertices : (P,) int array
        Vertex of each pair.
    pairs : (Q,) int array, optional
        The pairs to sum (indices into ``vertices``, in the order ``reduceat`` would see
        them for a vertex); all of them by default.
    """

    #: Most pairs of one vertex summed by ranks (beyond, ``reduceat`` sums pairwise).
    MAX_RANKS = 8

    def __init__(self, vertices: IntArray, pairs: IntArray | None = None) -> None:
        vertices = np.asarray(vertices, dtype=np.int64)
        if pairs is None:
            pairs = np.arange(vertices.size)
        order = pairs[np.argsort(vertices[pairs], kind="stable")]
        sv = vertices[order]
        start = np.flatnonzero(np.r_[True, sv[1:] != sv[:-1]]) if sv.size else sv
        counts = np.diff(np.r_[start, sv.size])
        #: Vertices with at least one pair, ascending: the columns of :meth:`__call__`.
        self.owners: IntArray = sv[start]
        self._order, self._start = order, start
        self._by_rank = bool(sv.size) and int(counts.max()) <= self.MAX_RANKS
        if not self._by_rank:
            return
        rank = np.arange(sv.size) - np.repeat(start, counts)
        self._first = order[start]  # each owner's first pair
        self._multi = np.flatnonzero(counts > 1)  # owners with more pairs
        # rank r >= 1: the pairs, and where their vertices are among ``_multi``
        self._rest = [
            (order[rank == r], np.flatnonzero(counts[self._multi] > r))
            for r in range(1, int(counts.max()))  # a loop over the bones of one vertex
        ]

    def __call__(self, D: FloatArray) -> FloatArray:
        """``(t, owners)`` sums of the ``(t, P)`` per-pair values ``D``."""
        if not self._by_rank:
            return np.add.reduceat(np.take(D, self._order, axis=1), self._start, axis=1)
        total = np.take(D, self._first, axis=1)
        if self._multi.size:
            rest = np.take(D, self._rest[0][0], axis=1)
            for pr, pos in self._rest[1:]:
                rest[:, pos] += np.take(D, pr, axis=1)
            total[:, self._multi] += rest
        return total


def _sparse_weights(
    X: FloatArray,
    parts: _SparseLayout,
    heads: FloatArray | None,
    tails: FloatArray | None,
    *,
    velocity: VelocityMethod,
    bone_axis: bool,
    collinearity: bool,
    chunk_bytes: int,
    scale: float | None = None,
) -> FloatArray:
    """:func:`displacement_weights` on (vertex, bone) pairs: the same Eqs. (1)-(3) and
    blend, for skeletons where each vertex has a few of many bones. Pairs are sorted by
    bone, so per-bone sums (centroids) and maxima (Eq. 3) are ``reduceat`` over runs, and
    per-bone values are repeated over the bone's pairs."""
    T, n, _ = X.shape
    vv, starts, ww, counts = parts.vertices, parts.starts, parts.weights, parts.counts
    cw, used, sums, cols = parts.centroid_weights, parts.used, parts.sums, parts.cols
    P = vv.size
    G = used.size
    scale = mesh_scale(X, scale)

    def each(v: FloatArray) -> FloatArray:  # a (t,G) value for each pair: (t,P)
        return np.repeat(v, counts, axis=1)

    # (t,3,P) positions of the pairs' vertices, gathered from the (t, 3n) rows of X (cols)
    X2 = X.reshape(T, 3 * n)
    step = max(1, chunk_bytes * 16 // max(1, 8 * 4 * P))
    # When every frame's gathered positions fit the budget they are gathered once and
    # kept, in a block per thread.
    keep = step >= T
    if keep and T * P >= MIN_WORK:
        step = -(-T // threads())
    C = np.empty((T, 3, G))
    kept: dict[int, FloatArray] = {}

    def gather(t0: int) -> None:  # writes C[t0 : t0 + step] and kept[t0] only
        t1 = min(T, t0 + step)
        Xp = np.take(X2[t0:t1], cols, axis=1)  # (t,3,P)
        if keep:
            kept[t0] = Xp
        C[t0:t1] = np.add.reduceat(Xp * cw, starts, axis=2)  # weighted centroids

    map_blocks(gather, range(0, T, step), work=T * P)
    planes = secant_planes(
        np.ascontiguousarray(C.transpose(0, 2, 1)),
        heads=None if heads is None else np.asarray(heads)[:, used],
        tails=None if tails is None else np.asarray(tails)[:, used],
        velocity=velocity,
        bone_axis=bone_axis,
        collinearity=collinearity,
        scale=scale,
    )
    N = planes.normals
    out = np.zeros((T, n), dtype=np.float64)

    def one_block(t0: int) -> None:  # writes out[t0 : t0 + step] only
        t1 = min(T, t0 + step)
        f = slice(t0, t1)
        Xp = kept[t0] if keep else np.take(X2[f], cols, axis=1)
        D = Xp[:, 0] * each(N[f, :, 0])  # p_i . n_hat_g
        tmp = Xp[:, 1] * each(N[f, :, 1])
        D += tmp
        np.multiply(Xp[:, 2], each(N[f, :, 2]), out=tmp)
        D += tmp
        D -= each(planes.offsets[f])  # Eq. (2)
        peak = np.maximum.reduceat(np.abs(D), starts, axis=1)
        s = np.divide(
            planes.omega[f], peak, out=np.zeros_like(peak), where=peak > EPS * scale
        )  # Eq. (3)
        D *= ww
        D *= each(s)
        out[f, sums.owners] = sums(D)

    map_blocks(one_block, range(0, T, step), work=T * P)  # blocks of frames, on threads
    return out


def smoothing_kernel(k: int) -> FloatArray:
    """Normalized weights of Eq. (4): ``(1 - (j/(k+1))^2)^2`` for ``j = -k..k``.

    The paper's sum is not normalized; dividing by the sum of the weights keeps a
    constant constant and the result in ``[-1, 1]``.
    """
    if k < 0:
        raise ValueError(f"smoothing window k must be >= 0, got {k}")
    j = np.arange(-k, k + 1, dtype=np.float64)
    w = (1.0 - (j / (k + 1)) ** 2) ** 2
    return np.asarray(w / w.sum(), dtype=np.float64)


def temporal_smoothing(
    delta_hat: FloatArray, *, k: int = 2, rows: tuple[int, int] | None = None
) -> FloatArray:
    """Temporal smoothing of displacement weights, Eq. (4).

    ``delta_bar_i(f) = sum_j w_j delta_hat_i(f+j) / sum_j w_j`` over ``j = -k..k`` with
    ``w_j = (1 - (j/(k+1))^2)^2``. Frames outside the animation are clamped to the first
    or last frame (the end frames are repeated), so a constant stays constant.

    A window wider than the clip (``k >= T``) is exact too, at the cost of ``k = T - 1``:
    every offset then reaches past an end, the weights of the offsets clamped onto the first
    and last frames are summed in closed form, and the result is one ``(T,T)`` weight matrix
    applied in row blocks, so ``k = 10**8`` neither hangs nor allocates the kernel.

    Parameters
    ----------
    delta_hat : (T,n) float64 array
    k : int
        Half window in frames (the paper uses 2); 0 returns a copy.
    rows : (int, int), optional
        Only the output frames ``[r0, r1)`` (the same numbers as those rows of the whole
        result; :func:`smear.chunks.iter_chunks` smooths its window's middle rows).

    Returns
    -------
    delta_bar : (T,n) float64 array, or ``(r1 - r0, n)`` with ``rows``
    """
    D = np.asarray(delta_hat, dtype=np.float64)
    T = D.shape[0]
    if k < 0:
        raise ValueError(f"smoothing window k must be >= 0, got {k}")
    r0, r1 = (0, T) if rows is None else (int(rows[0]), int(rows[1]))
    if not 0 <= r0 <= r1 <= T:
        raise ValueError(f"rows [{r0}, {r1}) of {T} frames")
    if 0 < T <= k:
        return _wide_smoothing(D, int(k))[r0:r1]
    w = smoothing_kernel(k)
    out = np.empty((r1 - r0, *D.shape[1:]))
    block = max(1, -(-(r1 - r0) // threads()))
    # output frames a few at a time (about SMOOTH_ROWS numbers: they stay in cache), each
    # frame's terms added in the same order as one frame at a time
    step = max(1, SMOOTH_ROWS // max(1, D[0].size))

    def shifted(f0: int, f1: int, j: int) -> FloatArray:
        """Frames ``f + j`` for ``f`` in ``[f0, f1)``, clamped to the clip: a view inside."""
        if f0 + j >= 0 and f1 - 1 + j <= T - 1:
            return D[f0 + j : f1 + j]
        return D[np.clip(np.arange(f0 + j, f1 + j), 0, T - 1)]

    def frames(b0: int) -> None:  # writes out[b0 - r0 : b0 - r0 + block] only
        buf = np.empty((min(step, block), *D.shape[1:]))  # one per thread, reused per step
        for f0 in range(b0, min(r1, b0 + block), step):
            f1 = min(r1, b0 + block, f0 + step)
            rows_out = out[f0 - r0 : f1 - r0]
            tmp = buf[: f1 - f0]
            np.multiply(D[f0:f1], w[k], out=rows_out)
            for j in range(1, k + 1):  # the kernel is even: w[k + j] == w[k - j]
                np.add(shifted(f0, f1, j), shifted(f0, f1, -j), out=tmp)
                tmp *= w[k + j]
                rows_out += tmp

    # a block of frames per thread
    map_blocks(frames, range(r0, r1, block), work=D[r0:r1].size)
    return out


#: Numbers per step of the smoothing's output frames (a few frames of a small mesh).
SMOOTH_ROWS = 1 << 16


_WIDE_BLOCK = 1 << 22  # weight-matrix entries per row block of _wide_smoothing


def _wide_smoothing(D: FloatArray, k: int) -> FloatArray:
    """Eq. (4) for a half window ``k >= T``: exact, in ``O(T^2 n)``.

    With ``u(j) = (1 - (j/(k+1))^2)^2`` and ``R(a) = sum_{j=a..k} u(j)`` (closed form for
    ``a = 0`` from the power sums of ``j^2`` and ``j^4``), output frame ``f`` weighs an
    inner frame ``g`` by ``u(g - f)``, the first frame by ``R(f)`` (every offset clamped
    onto it) and the last by ``R(T-1-f)``, all over ``S = 2 R(0) - 1``.
    """
    T = D.shape[0]
    if T == 1:
        return D.copy()
    kf = float(k)
    c = kf + 1.0
    # sum_{j=0..k} (1 - 2 j^2/c^2 + j^4/c^4), with c = k + 1
    r0 = (
        c
        - kf * (2 * kf + 1) / (3 * c)
        + kf * (2 * kf + 1) * (3 * kf * kf + 3 * kf - 1) / (30 * c**3)
    )
    j = np.arange(T, dtype=np.float64)
    u = (1.0 - (j / c) ** 2) ** 2  # u(0..T-1), all inside the window
    R = r0 - np.concatenate([[0.0], np.cumsum(u[:-1])])  # R(0..T-1)
    S = 2.0 * r0 - 1.0
    out = np.empty_like(D)
    rows = max(1, _WIDE_BLOCK // T)
    g = np.arange(T)
    for f0 in range(0, T, rows):
        f = np.arange(f0, min(f0 + rows, T))
        M = u[np.abs(g[None, :] - f[:, None])]
        M[:, 0] = R[f]
        M[:, -1] = R[T - 1 - f]
        M /= S
        out[f0 : f0 + len(f)] = M @ D
    return out


def vertex_normals(V: FloatArray, F: IntArray) -> FloatArray:
    """Area-weighted unit vertex normals of a triangle mesh.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array

    Returns
    -------
    N : (n,3) float64 array (0 for isolated vertices)
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    FN = np.cross(V[F[:, 1]] - V[F[:, 0]], V[F[:, 2]] - V[F[:, 0]])  # twice the area
    n = V.shape[0]
    corners = F.ravel()
    FN3 = np.repeat(FN, 3, axis=0)  # one row per corner, aligned with ``corners``
    N = np.stack(
        [np.bincount(corners, weights=FN3[:, c], minlength=n) for c in range(3)], axis=1
    ).astype(np.float64)
    return _unit(N, 0.0)


def naive_weights(
    X: FloatArray,
    F: IntArray,
    *,
    velocity: VelocityMethod = "central",
    scale: float | None = None,
) -> FloatArray:
    """Naive displacement weights ``delta_i = n_hat_i . v_hat_i`` ([JK05], paper Sec. 2.1).

    How much each vertex faces its own motion: the cosine between its area-weighted
    normal and its velocity (0 for a still vertex). The paper's argument for the secant
    plane: on detailed meshes these weights are spatially noisy.

    Parameters
    ----------
    X : (T,n,3) float64 array
    F : (m,3) int64 array
    velocity : {"central", "forward"}
    scale : float, optional
        As in :func:`displacement_weights`.

    Returns
    -------
    delta : (T,n) float64 array in [-1, 1]
    """
    X = np.asarray(X, dtype=np.float64)
    scale = mesh_scale(X, scale)
    out = np.empty(X.shape[:2], dtype=np.float64)
    V = velocities(X, fps=1.0, method=velocity)
    v_hat = _unit(V, EPS * scale)
    del V
    for t in range(X.shape[0]):
        out[t] = np.einsum("nc,nc->n", vertex_normals(X[t], F), v_hat[t])
    return np.clip(out, -1.0, 1.0)
