"""Ribbon weights: the authors' 2024 follow-up (SMEAR, SIGGRAPH 2024) and its Blender add-on.

The 2023 method (:mod:`smear.weights`) gives each bone one secant plane. The follow-up
replaces it by a *ribbon* through the bone axis whose normal turns along the bone, from the
direction the head joint moves to the direction the tail joint moves, and normalizes at the
joints so that weights are continuous across them. This module follows the description in
``shared/paper/ribbon_weights_2024.md`` step by step (the step numbers below are its own),
vectorized over (vertex, bone) pairs and chunks of frames (the blocks of frames on a few
threads, :mod:`smear.parallel`: the same bits with any number).

Per bone ``g`` and frame ``f``:

1. joint velocities ``u0 = h(f+1) - h(f)``, ``u1 = t(f+1) - t(f)`` (backward at the last
   frame); a bone with both exactly zero is *still* and contributes nothing;
2. ``u0``, ``u1`` normalized (a zero one stays zero), ``omega = arccos(u0 . u1)`` (0 when
   either is zero);
3. axis ``a = (t - h) / L``;
4. per vertex, ``s_i = 1 - ((p_i - h) . a) / L`` (1 at the head, 0 at the tail: the signed,
   normalized distance of its projection from the tail), ``w0 = smoothstep(clamp(s, 0, 1))``,
   ``w1 = 1 - w0``;
5. ``d_i`` = slerp of ``u0``, ``u1`` with weights ``w0``, ``w1`` where ``sin(omega) > 0.1``,
   else ``w0 u0 + w1 u1``;
6. ``n_i`` = the part of ``d_i`` orthogonal to ``a``, normalized;
7. ``delta_ig = (p_i - h) . n_i``;
8. ``c_ig = 1 - (d_i . a)^2``;
9. ``m_g = max_i |delta_ig|`` over the bone's vertices.

A vertex at or beyond its bone's head (``s >= 1``) or tail (``s <= 0``) has ``w0 = 1`` or
``0``: its direction is the bone's ``U0`` or ``U1`` (times the coefficient step 5 gives a
weight of 1), so its normal, ``c`` and (below) ``D`` are per (frame, bone) values and
``delta`` is one product. Only the pairs strictly between go through steps 5-8 one by one,
gathered; where they are most of a group's pairs (:data:`DENSE`), every pair does, as that
is then faster. Both give the same values to rounding (tested).

Joint values: ``S(P) = m_P + sum of m_c`` over the children ``c`` of ``P`` that have
vertices and are not still; a bone with parent ``P`` has ``J_head = S(P) / (children(P) + 1)``;
a root bone has ``J_head`` = the sum of ``m`` over every root; ``J_tail = m_g`` for a bone
without (kept) children, else ``S(g) / (children(g) + 1)`` (every bone of the skeleton
counts as having a vertex group: the glTF counterpart is "a joint of the skin"). Then
``D_ig = w0_i J_head(g) + w1_i J_tail(g)`` and
``delta_hat_i = sum_g c_ig w_ig delta_ig / D_ig`` over the bones that are not still. The
values can exceed 1 in magnitude (a joint averages bones of different sizes).

Where the add-on divides by zero (or gives NaN) this module gives a finite value:

* a vertex in the plane through the tail orthogonal to the axis: ``s = 0`` (the closed
  form ``s = 1 - x / L`` has no sign to take);
* ``d`` parallel to the axis (motion along the bone, or ``d = 0``): ``n = 0``, so
  ``delta = 0``;
* a zero-length bone (``L = 0``, below ``EPS`` times the mesh size): no axis; ``w0 = w1 =
  1/2``, ``n = d / |d|`` (a plane orthogonal to the motion, the 2023 convention) and
  ``c = 1``;
* a joint value of 0 (a still bone next to moving ones, or every vertex at the same signed
  distance): the pair contributes 0;
* a vertex in no bone's group: 0.

Without a skeleton, :func:`object_weights` follows the add-on's object path: the plain mean
of the vertices as centroid, its forward-difference velocity (backward at the last frame),
``delta_i = (p_i - centroid) . v_hat`` divided by the largest *signed* value (0 where that
is not positive).
"""

from __future__ import annotations

from collections.abc import Callable
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from smear.parallel import map_blocks
from smear.weights import mesh_scale

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Relative tolerance (times the mesh's size) under which a length counts as zero.
EPS = 1e-9
#: Under this length the in-plane part of a motion direction (about unit length) is zero.
DIR_EPS = 1e-12
#: Below this ``sin(omega)`` the direction is interpolated linearly (the add-on's value).
SLERP_MIN_SIN = 0.1
#: Numbers per (frame, pair) array of a block of frames (so that its arrays stay in cache).
SUB_BLOCK = 131072
#: About how many numpy passes over its (frame, pair) arrays a block takes at most (fewer
#: where many pairs lie beyond their bone's ends): the work that
#: :func:`smear.parallel.map_blocks` weighs against the threads' cost.
PAIR_PASSES = 48
#: Pairs from which a bone's per-pair steps run apart from the others' (per-frame values broadcast).
LONG_ROW = 4096
#: Above this share of a group's (frame, pair) values strictly between a bone's head and
#: tail, every pair goes through steps 5-8 (else only those, gathered).
DENSE = 0.5


def forward_velocity(P: FloatArray) -> FloatArray:
    """``P(f+1) - P(f)`` along axis 0, backward ``P(T-1) - P(T-2)`` at the last frame."""
    P = np.asarray(P, dtype=np.float64)
    out = np.empty_like(P)
    out[:-1] = P[1:] - P[:-1]
    out[-1] = P[-1] - P[-2]
    return out


def _normalized(v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(v / |v|, |v|)`` along the last axis, 0 where ``|v| = 0`` exactly."""
    sq = v * v
    n = np.sqrt(sq[..., 0] + sq[..., 1] + sq[..., 2])  # as np.linalg.norm sums them
    return np.divide(v, n[..., None], out=np.zeros_like(v), where=(n > 0)[..., None]), n


def smoothstep(x: FloatArray) -> FloatArray:
    """``3 x^2 - 2 x^3`` (on ``x`` already clamped to [0, 1])."""
    return x * x * (3.0 - 2.0 * x)


def prune_skeleton(
    heads: FloatArray, tails: FloatArray, parents: IntArray, pruned: BoolArray
) -> tuple[FloatArray, FloatArray, IntArray]:
    """Heads and tails with every pruned bone's replaced by its closest kept ancestor's.

    Parameters
    ----------
    heads, tails : (T,B,3) float arrays
    parents : (B,) int array, -1 for roots
    pruned : (B,) bool array

    Returns
    -------
    heads, tails : (T,B,3) float64 arrays
    ancestor : (B,) int64 array
        The kept bone each bone stands for (itself when kept).

    Raises
    ------
    ValueError
        A pruned bone has no kept ancestor.
    """
    parents = np.asarray(parents, dtype=np.int64)
    pruned = np.asarray(pruned, dtype=bool)
    B = parents.size
    anc = np.arange(B, dtype=np.int64)
    # climb: at most B steps (a loop over the skeleton's depth, not over vertices)
    for _ in range(B + 1):
        climb = (anc >= 0) & pruned[np.maximum(anc, 0)]
        if not climb.any():
            break
        anc = np.where(climb, parents[np.maximum(anc, 0)], anc)
    if (anc < 0).any():
        raise ValueError(f"pruned bones {np.flatnonzero(anc < 0).tolist()} have no kept ancestor")
    H = np.asarray(heads, dtype=np.float64)[:, anc]
    Tl = np.asarray(tails, dtype=np.float64)[:, anc]
    return H, Tl, anc


def ribbon_weights(
    X: FloatArray,
    *,
    skin_indices: IntArray,
    skin_weights: FloatArray,
    heads: FloatArray,
    tails: FloatArray,
    parents: IntArray,
    pruned: BoolArray | None = None,
    chunk_bytes: int = 1 << 22,
    scale: float | None = None,
) -> FloatArray:
    """Ribbon displacement weights ``delta_hat_i(f)`` (see the module notes), ``(T,n)``.

    Parameters
    ----------
    X : (T,n,3) float64 array, ``T >= 2``
    skin_indices, skin_weights : (n,k) arrays
        As stored (not renormalized, like the add-on).
    heads, tails : (T,B,3) float64 arrays
    parents : (B,) int array
    pruned : (B,) bool array, optional
        Bones replaced by their closest kept ancestor (:func:`prune_skeleton`); their
        vertices follow the ancestor's ribbon, and a bone whose children are all pruned
        takes its own ``m`` as tail-joint value.
    chunk_bytes : int
        Cache budget for the temporary ``(frames, pairs)`` arrays: the frames go through
        every step in blocks of at most ``min(SUB_BLOCK, chunk_bytes / 8)`` numbers per
        array (at least one frame). The result does not depend on the blocks.
    scale : float, optional
        The mesh's size for the zero tolerances (default: the bounding-box diagonal of
        ``X[0]``; a window of a longer clip passes its clip's).

    Returns
    -------
    delta_hat : (T,n) float64 array (finite; may exceed 1 in magnitude)
    """
    X = np.asarray(X, dtype=np.float64)
    T, n, _ = X.shape
    if T < 2:
        raise ValueError(f"ribbon weights need at least 2 frames, got {T}")
    parents = np.asarray(parents, dtype=np.int64)
    B = parents.size
    H = np.asarray(heads, dtype=np.float64)
    Tl = np.asarray(tails, dtype=np.float64)
    if H.shape != (T, B, 3) or Tl.shape != (T, B, 3):
        raise ValueError(f"heads and tails must be ({T},{B},3), got {H.shape}, {Tl.shape}")
    kept_children = np.ones(B, dtype=bool)
    if pruned is not None:
        pruned = np.asarray(pruned, dtype=bool)
        H, Tl, _ = prune_skeleton(H, Tl, parents, pruned)
        kept_children = ~pruned
    idx = np.asarray(skin_indices, dtype=np.int64)
    wts = np.asarray(skin_weights, dtype=np.float64)
    # (vertex, bone) pairs with a non-zero weight, sorted by bone (for per-bone maxima)
    vv, slot = np.nonzero(wts > 0)
    gg = idx[vv, slot]
    if gg.size and (gg.max() >= B):
        raise ValueError(f"skin indices reach bone {int(gg.max())}, the skeleton has {B}")
    # vv is sorted already: by bone, then vertex (a radix sort on 16-bit bone indices)
    order = np.argsort(gg.astype(np.int16 if B <= 2**15 else np.int64), kind="stable")
    vv, gg, ww = vv[order], gg[order], wts[vv[order], slot[order]]
    if gg.size == 0:
        return np.zeros((T, n), dtype=np.float64)
    tol = EPS * mesh_scale(X, scale)
    starts = np.flatnonzero(np.r_[True, gg[1:] != gg[:-1]])  # first pair of each bone
    used = gg[starts]  # the bones with vertices

    # per bone and frame: steps 1-3; whether a bone is still for every bone (the joint
    # values), the rest for the bones with vertices only (their positions in
    # ``used`` index the arrays below)
    U0, n0 = _normalized(forward_velocity(H))
    U1, n1 = _normalized(forward_velocity(Tl))
    still = (n0 == 0) & (n1 == 0)  # (T,B)
    u = used
    U0, n0, U1, n1, H, Tl = U0[:, u], n0[:, u], U1[:, u], n1[:, u], H[:, u], Tl[:, u]
    cos = np.clip(np.einsum("tbk,tbk->tb", U0, U1), -1.0, 1.0)
    omega = np.where((n0 > 0) & (n1 > 0), np.arccos(cos), 0.0)
    sin_o = np.sin(omega)
    A, L = _normalized(Tl - H)
    has_axis = L > tol
    A = np.where(has_axis[..., None], A, 0.0)
    Ls = np.where(has_axis, L, 1.0)

    has_vertices = np.zeros(B, dtype=bool)
    has_vertices[gg] = True
    child = np.flatnonzero(parents >= 0)  # every bone with a parent, in order
    child_parent = parents[child]
    n_children = np.bincount(child_parent, minlength=B).astype(np.float64)
    n_kept_children = np.bincount(
        child_parent, weights=kept_children[child].astype(np.float64), minlength=B
    )
    roots = parents < 0

    # per bone and frame, the scalars the per-pair terms are built from
    slerp = sin_o > SLERP_MIN_SIN
    inv_sin = np.where(slerp, 1.0 / np.where(slerp, sin_o, 1.0), 0.0)
    inv_L = np.where(has_axis, 1.0 / Ls, 0.0)
    U0a = np.einsum("tbk,tbk->tb", U0, A)
    U1a = np.einsum("tbk,tbk->tb", U1, A)
    # the parts of U0 and U1 orthogonal to the axis (d - (d . a) a = c0 U0p + c1 U1p,
    # step 6), as lengths N times unit vectors (0 for a zero part)
    N0n, N0 = _normalized(U0 - U0a[..., None] * A)
    N1n, N1 = _normalized(U1 - U1a[..., None] * A)
    # One product per pair and an offset per bone give (p - h) . N0n, (p - h) . N1n and
    # s = 1 - (p - h) . a / L (step 4; 1/2 without an axis), the offsets as a fourth
    # column: rows . (x, y, z, 1) (T,K,3,4)
    rows = np.empty((*A.shape[:2], 3, 4))
    rows[:, :, 0, :3] = N0n
    rows[:, :, 1, :3] = N1n
    np.multiply(A, -inv_L[..., None], out=rows[:, :, 2, :3])
    rows[:, :, 0, 3] = -np.einsum("tbk,tbk->tb", H, N0n)
    rows[:, :, 1, 3] = -np.einsum("tbk,tbk->tb", H, N1n)
    rows[:, :, 2, 3] = np.where(has_axis, 1.0 + np.einsum("tbk,tbk->tb", H, A) * inv_L, 0.5)
    # A pair at or beyond the head (s >= 1) has w0 = 1 and d = at_one U0, one at or
    # beyond the tail (s <= 0) w0 = 0 and d = at_one U1, where at_one is the coefficient
    # step 5 gives a weight of 1 (sin(omega) / sin(omega) as computed, or 1 where the
    # direction is interpolated linearly): their normal is N0n (N1n), delta the first
    # (second) product, c = 1 - (at_one U0 . a)^2 per (frame, bone), and 0 where the
    # normal's length at_one N is not above DIR_EPS (the bad cells: N > 0, so the
    # product is not 0 already).
    at_one = np.where(slerp, sin_o * inv_sin, 1.0)
    outer = []
    for N, Ua in ((N0, U0a), (N1, U1a)):
        length = at_one * N
        coll = at_one * Ua
        outer.append((1.0 - coll * coll, (length <= DIR_EPS) & (N > 0)))
    (coll0, bad0), (coll1, bad1) = outer
    # the per (frame, bone) values the other pairs take (:func:`_pair_terms`): N0, N1,
    # 2 N0n . N1n, U0 . a and U1 . a, stacked (one repeat per group)
    inner = np.stack([N0, N1, 2.0 * np.einsum("tbk,tbk->tb", N0n, N1n), U0a, U1a])
    ends = np.r_[starts[1:], gg.size]
    counts = ends - starts
    segments = []
    for k, (i, j) in enumerate(zip(starts, ends, strict=True)):
        vb = vv[i:j]
        # a bone whose vertices are one run of indices reads them as a slice (no copy)
        run = slice(int(vb[0]), int(vb[-1]) + 1) if vb[-1] - vb[0] + 1 == vb.size else None
        segments.append((k, slice(int(i), int(j)), run))
    # per-vertex sums of the pairs' terms: slices added when every bone's vertices are one
    # run of indices, else a bincount of every pair per frame (in the pairs' order)
    gathered = any(run is None for _, _, run in segments)
    # every row of a block is a bincount when gathered; else slices are added to zeros
    out = np.empty((T, n)) if gathered else np.zeros((T, n))
    P = gg.size
    # Bones are processed in groups of consecutive ones: a bone with at least LONG_ROW
    # pairs alone (its per-frame values broadcast along its pairs), the others together
    # (their per-frame values repeated over their pairs).
    groups = []
    j = 0
    while j < len(segments):
        j1 = j + 1
        if counts[j] < LONG_ROW:
            while j1 < len(segments) and counts[j1] < LONG_ROW:
                j1 += 1
        gp = slice(int(starts[j]), int(ends[j1 - 1]))
        local = []
        for k, sg, run in segments[j:j1]:
            local.append((k, slice(sg.start - gp.start, sg.stop - gp.start), run))
        first = np.r_[0, np.cumsum(counts[j:j1][:-1])]  # each bone's first pair in gp
        # the columns of the pairs' coordinates in a (t, 3n) block, x then y then z (None
        # when every bone of the group reads its vertices as a slice)
        cols = None
        if any(run is None for _, _, run in local):
            cols = (3 * vv[gp][None, :] + np.arange(3)[:, None]).ravel()
        groups.append((j, j1, gp, local, first, cols))
        j = j1
    # Frames per block (at most SUB_BLOCK numbers per (frame, pair) array, so that a
    # block's arrays stay in cache: ``chunk_bytes``), the clip cut into blocks of equal
    # size; each block goes through every step, joint values included, on its own (the
    # blocks run on threads, and the result does not depend on them).
    widest = max(gp.stop - gp.start for _, _, gp, _, _, _ in groups)
    block = max(1, min(SUB_BLOCK, int(chunk_bytes) // 8) // widest)
    block = -(-T // -(-T // block))
    p = np.maximum(parents, 0)
    # the bins of a block's pairs, frame after frame (its first nb * P for a shorter block)
    frame_vv = (np.arange(block)[:, None] * n + vv[None]).ravel() if gathered else vv
    # the children's m are summed at their parent's tail joint one child at a time, in the
    # order of the bones (the same numbers for any block of frames); the children that
    # have vertices and move, per frame
    active_child = has_vertices[child][None] & ~still[:, child]
    # the joints of the bones with vertices: their parent's (or the roots') and their own
    parent_used = p[used]
    root_used = roots[used]
    head_count = n_children[parent_used] + 1.0
    kids_used = n_kept_children[used] > 0
    tail_count = n_children[used] + 1.0
    still_used = still[:, used]

    def one_block(b0: int) -> None:  # writes out[b0 : b0 + block] only
        b1 = min(T, b0 + block)
        nb = b1 - b0
        m = np.zeros((nb, B))
        kept = []
        for j0, j1, _, local, first, cols in groups:  # steps 4-9
            ks = slice(j0, j1)  # the group's bones in the per-bone arrays
            R = _along_rows(X[b0:b1], cols, local, rows[b0:b1], counts[j0:j1])
            part = _group_deltas(
                R,
                inner[:, b0:b1, ks],
                omega[b0:b1, ks],
                inv_sin[b0:b1, ks],
                slerp[b0:b1, ks],
                at_one[b0:b1, ks],
                bad0[b0:b1, ks],
                bad1[b0:b1, ks],
                counts[j0:j1],
                first,
            )
            m[:, used[ks]] = part.m
            kept.append(part)
        # joint values: S = m + the m of the children that have vertices and move
        collected = np.zeros((nb, B))
        moving = np.where(active_child[b0:b1], m[:, child], 0.0)
        np.add.at(collected.T, child_parent, moving.T)  # in the children's order
        S = m + collected  # sum collected at each bone's tail joint
        root_sum = m[:, roots].sum(axis=1, keepdims=True)
        # for the bones with vertices only (all bones count as having a vertex group)
        J_head = np.where(root_used, root_sum, S[:, parent_used] / head_count)
        J_tail = np.where(kids_used, S[:, used] / tail_count, m[:, used])
        st = still_used[b0:b1]
        # delta_hat terms: c w delta / D with D = w0 J_head + w1 J_tail, 0 where D <= tol
        # or the bone is still. D is J_head at or beyond the head, J_tail at or beyond
        # the tail, and at least about min(J_head, J_tail) between: above tol there, no
        # pair of a moving bone has D <= tol.
        with np.errstate(divide="ignore", invalid="ignore"):
            head = np.where((J_head > tol) & ~st, coll0[b0:b1] / J_head, 0.0)
            tail = np.where((J_tail > tol) & ~st, coll1[b0:b1] / J_tail, 0.0)
        fine = np.minimum(J_head, J_tail) > 2.0 * tol + 1e-15 * np.maximum(J_head, J_tail)
        fine &= ~st
        dJ = J_head - J_tail
        terms = np.empty((nb, P))
        for (j0, j1, gp, _, _, _), part in zip(groups, kept, strict=True):
            ks = slice(j0, j1)
            cn = counts[j0:j1]
            if part.idx is None:  # every pair: F = c / D
                F = _over_d(part, dJ[:, ks], J_tail[:, ks], st[:, ks], fine[:, ks], tol, cn)
            else:  # c / J_head at or beyond the head, c / J_tail beyond the tail
                # (t, pairs), for one bone too (not broadcast): copyto writes into it
                F = np.repeat(tail[:, ks], cn, axis=1)
                np.copyto(F, _each(head[:, ks], cn), where=part.high)
                if part.idx.size:
                    Fi = _over_d(part, dJ[:, ks], J_tail[:, ks], st[:, ks], fine[:, ks], tol)
                    F.ravel()[part.idx] = Fi
            F *= part.delta
            np.multiply(F, ww[gp], out=terms[:, gp])
        acc = out[b0:b1]
        if gathered:  # one bincount for the block: frame i's vertices are bins i n + v
            acc[...] = np.bincount(
                frame_vv[: nb * P], weights=terms.ravel(), minlength=nb * n
            ).reshape(nb, n)
        else:
            for _, seg, run in segments:
                acc[:, run] += terms[:, seg]

    # blocks of frames, on threads (the per-pair steps take about PAIR_PASSES passes)
    map_blocks(one_block, range(0, T, block), work=T * P * PAIR_PASSES)
    return out


def _along_rows(
    Xc: FloatArray,
    cols: IntArray | None,
    segments: list[tuple[int, slice, slice | None]],
    rows: FloatArray,
    counts: IntArray,
) -> FloatArray:
    """``rows . (p, 1)`` of a group's pairs, ``(3,t,P)``: ``(p - h) . N0n``,
    ``(p - h) . N1n`` and ``s``, one batched product per bone. ``segments`` holds ``(k,
    pairs, vertices or None)`` per bone, ``k`` its index in ``rows`` (``(t,K,3,4)``, the
    bones with vertices, the offsets in the last column). With ``cols`` the pairs'
    coordinates are gathered from the block's ``(t, 3n)`` rows, x then y then z, below a
    row of ones (contiguous operands for BLAS); without, every bone reads its vertices as
    a slice of ``Xc`` (``(t,n,3)``; transposed views go to BLAS as they are) and the
    offsets are added after."""
    t = Xc.shape[0]
    P = segments[-1][1].stop
    R = np.empty((3, t, P))
    Rt = R.transpose(1, 0, 2)  # (t,3,P): each product's rows, contiguous along the pairs
    if cols is None:
        for k, seg, run in segments:  # a loop over bones (the skeleton's size)
            np.matmul(rows[:, k, :, :3], Xc[:, run].transpose(0, 2, 1), out=Rt[:, :, seg])
        k0 = segments[0][0]  # a group's bones are consecutive
        R += _each(rows[:, k0 : k0 + len(segments), :, 3].transpose(2, 0, 1), counts)
    else:
        XP = np.empty((t, 4, P))
        XP[:, :3] = np.take(Xc.reshape(t, -1), cols, axis=1).reshape(t, 3, P)
        XP[:, 3] = 1.0
        for k, seg, _ in segments:  # a loop over bones (the skeleton's size)
            np.matmul(rows[:, k], XP[:, :, seg], out=Rt[:, :, seg])
    return R


class _Deltas(NamedTuple):
    """What :func:`_group_deltas` leaves for the joint values' step, for a group on a
    block of frames: ``delta`` per (frame, pair), ``m`` per (frame, bone), and ``w0`` and
    ``c`` of the pairs that went through steps 5-8 one by one. Those are every pair when
    ``idx`` is ``None``; else the pairs strictly between the head and the tail, at flat
    indices ``idx`` (``per_cell`` of them per (frame, bone)), ``high`` telling the others
    at or beyond the head from those at or beyond the tail."""

    delta: FloatArray
    m: FloatArray
    w0: FloatArray
    coll: FloatArray
    idx: IntArray | None
    per_cell: IntArray
    high: BoolArray


def _group_deltas(
    R: FloatArray,
    inner: FloatArray,
    omega: FloatArray,
    inv_sin: FloatArray,
    slerp: BoolArray,
    at_one: FloatArray,
    bad0: BoolArray,
    bad1: BoolArray,
    counts: IntArray,
    starts: IntArray,
) -> _Deltas:
    """Steps 4-9 for a group of bones on a block of frames, vectorized over (frame, pair).

    ``R`` is :func:`_along_rows`'s ``(3,t,P)``, the pairs sorted by bone (``counts`` each,
    the first at ``starts``); ``inner`` the stacked ``(5,t,k)`` values of
    :func:`ribbon_weights` for :func:`_pair_terms`; ``omega``, ``inv_sin``, ``slerp``,
    ``at_one`` and the bad cells (``bad0`` at the head, ``bad1`` at the tail) are per
    (frame, bone).

    A pair at or beyond the head or the tail has a bone's per-frame normal: its delta is
    one of the products of ``R``. When they are at least ``1 - DENSE`` of the pairs, only
    the pairs between go through steps 5-8 one by one (gathered); else every pair does.
    """
    d0, d1, s = R
    high = s >= 1.0  # w0 = 1: the normal N0n, c = coll0
    between = s > 0.0
    between ^= high  # 0 < s < 1 (high is a part of s > 0)
    t, P = between.shape
    if np.count_nonzero(between) > DENSE * between.size:  # every pair through steps 5-8
        w0, coll, delta = _pair_terms(
            np.clip(s, 0.0, 1.0),
            d0,
            d1,
            [_each(v, counts) for v in inner],
            lambda w0, w1: _direction_coefficients(
                w0, w1, _each(at_one, counts), omega, inv_sin, slerp, counts, starts
            ),
        )
        per_cell = np.empty(0, dtype=np.int64)
        kept_idx = None
    else:
        idx = np.flatnonzero(between)
        # d1 where s <= 0 (w0 = 0, the normal N1n, c = coll1), d0 where s >= 1; in place,
        # as the pairs between (taken from d1 below) keep their value
        delta = d1
        np.copyto(delta, d0, where=high)
        if bad0.any():
            delta[high & _each(bad0, counts)] = 0.0
        if bad1.any():
            delta[(s <= 0.0) & _each(bad1, counts)] = 0.0
        per_cell = _per_cell(idx, t, P, counts, starts)
        if idx.size:
            cells = np.repeat(inner.reshape(inner.shape[0], -1), per_cell, axis=1)
            w0, coll, delta_i = _pair_terms(
                np.take(s, idx),
                np.take(d0, idx),
                np.take(d1, idx),
                list(cells),
                lambda w0, w1: _slerp_between(
                    w0, w1, omega.ravel(), inv_sin.ravel(), slerp.ravel(), per_cell
                ),
            )
            delta.ravel()[idx] = delta_i
        else:
            w0 = coll = np.empty(0)
        kept_idx = idx
    # step 9: m_g = max |delta| over the bone's pairs, per frame
    size = np.abs(delta)
    if counts.size == 1:
        m = size.max(axis=1, keepdims=True)
    else:
        m = np.maximum.reduceat(size, starts, axis=1)
    return _Deltas(delta, m, w0, coll, kept_idx, per_cell, high)


def _over_d(
    part: _Deltas,
    dJ: FloatArray,
    J_tail: FloatArray,
    still: BoolArray,
    fine: BoolArray,
    tol: float,
    counts: IntArray | None = None,
) -> FloatArray:
    """``c / D`` for the pairs of ``part`` that went through steps 5-8, with ``D = w0
    J_head + w1 J_tail = J_tail + w0 (J_head - J_tail)`` (``dJ`` and ``J_tail`` per (frame,
    bone)), 0 where ``D <= tol`` or the bone is ``still``; ``fine`` cells have neither.
    Every pair of the group (``counts`` per bone) or, without ``counts``, the gathered
    pairs between the head and the tail. Overwrites ``part.coll``."""
    if counts is None:

        def expand(v: NDArray[Any]) -> NDArray[Any]:
            return np.repeat(v.ravel(), part.per_cell)
    else:

        def expand(v: NDArray[Any]) -> NDArray[Any]:
            return _each(v, counts)

    D = np.multiply(part.w0, expand(dJ))
    D += expand(J_tail)
    with np.errstate(divide="ignore", invalid="ignore", over="ignore"):
        F: FloatArray = np.divide(part.coll, D, out=part.coll)  # zeroed below: D <= tol
    if not fine.all():
        zero = D <= tol
        zero |= expand(still)
        F[zero] = 0.0
    return F


def _per_cell(idx: IntArray, t: int, P: int, counts: IntArray, starts: IntArray) -> IntArray:
    """How many of the sorted flat indices ``idx`` into a ``(t,P)`` array fall in each
    (frame, bone) cell, in order (``counts`` pairs per bone, the first at ``starts``)."""
    edges = np.empty(t * counts.size + 1, dtype=np.int64)
    edges[:-1] = (np.arange(t)[:, None] * P + starts[None]).ravel()
    edges[-1] = t * P
    return np.diff(np.searchsorted(idx, edges))


def _each(v: NDArray[Any], counts: IntArray) -> NDArray[Any]:
    """A ``(..., bones)`` value for each of the bones' pairs (``counts`` of them): the
    value itself, broadcast, for one bone; else repeated."""
    return v if counts.size == 1 else np.repeat(v, counts, axis=-1)


def _pair_terms(
    w0: FloatArray,
    d0: FloatArray,
    d1: FloatArray,
    values: list[NDArray[Any]],
    coefficients: Callable[[FloatArray, FloatArray], tuple[FloatArray, FloatArray]],
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Steps 4-8 for a set of pairs, given ``s`` clamped to [0, 1] (as ``w0``; overwritten):
    returns ``w0``, ``c`` and ``delta``.

    ``d0, d1`` are ``(p - h) . N0n`` and ``(p - h) . N1n`` (overwritten); ``values`` the
    values N0, N1, 2 N0n . N1n, U0 . a and U1 . a of each pair's (frame, bone) cell
    (repeated, or broadcast); ``coefficients`` step 5's ``(c0, c1)`` from ``(w0, w1)``
    (:func:`_slerp_between`, :func:`_direction_coefficients`).
    """
    # step 4 (continued): w0 = smoothstep(clamp(s))
    w1 = w0 * -2.0  # smoothstep in place: w0 <- w0^2 (3 - 2 w0)
    w1 += 3.0
    w1 *= w0
    w0 *= w1
    np.subtract(1.0, w0, out=w1)
    # step 5: d = c0 U0 + c1 U1
    c0, c1 = coefficients(w0, w1)
    N0, N1, B2, U0a, U1a = values
    # step 8: c = 1 - (d . a)^2 (d not re-normalized)
    da = c0 * U0a
    tmp = c1 * U1a
    da += tmp
    da *= da
    coll = np.subtract(1.0, da, out=da)
    # steps 6-7: d - (d . a) a = e0 N0n + e1 N1n with e = c N, of squared length
    # e0 (e0 + e1 2 N0n . N1n) + e1^2; delta = e0 d0 + e1 d1 over that length
    e0 = c0 * N0
    e1 = np.multiply(c1, N1, out=c1)  # c1 (or w1) is not needed after
    dd = np.multiply(e1, B2, out=tmp)
    dd += e0
    dd *= e0
    num = np.multiply(e0, d0, out=d0)
    np.multiply(e1, d1, out=d1)
    num += d1
    e1 *= e1
    dd += e1
    with np.errstate(divide="ignore", invalid="ignore"):  # flat pairs are set below
        perp = np.sqrt(dd, out=dd)  # NaN for a rounded dd < 0
        ribbon = perp > DIR_EPS
        np.divide(num, perp, out=num)
    if not ribbon.all():
        num[~ribbon] = 0.0  # d along the axis: no ribbon normal, delta = 0
    return w0, coll, num


def _slerp_between(
    w0: FloatArray,
    w1: FloatArray,
    omega: FloatArray,
    inv_sin: FloatArray,
    slerp: BoolArray,
    per_cell: IntArray,
) -> tuple[FloatArray, FloatArray]:
    """Step 5 for pairs strictly between the head and the tail (flat, ``per_cell`` of them
    per (frame, bone) cell, in order): ``c = sin(w omega) / sin(omega)`` in the cells where
    the direction is slerped, ``c = w`` in the others (``omega``, ``inv_sin`` and
    ``slerp`` per cell)."""
    if not slerp.any():
        return w0, w1
    if slerp.all():
        om = np.repeat(omega, per_cell)
        isn = np.repeat(inv_sin, per_cell)
        return _slerp_values(w0, None, om, isn), _slerp_values(w1, None, om, isn)
    pos = np.flatnonzero(np.repeat(slerp, per_cell))
    om = np.repeat(omega[slerp], per_cell[slerp])
    isn = np.repeat(inv_sin[slerp], per_cell[slerp])
    c0, c1 = w0.copy(), w1  # w0 is kept for D; w1 is not needed after
    c0[pos] = _slerp_values(w0, pos, om, isn)
    c1[pos] = _slerp_values(w1, pos, om, isn)
    return c0, c1


def _slerp_values(
    w: FloatArray, pos: IntArray | None, omega: FloatArray, inv_sin: FloatArray
) -> FloatArray:
    """``sin(w omega) / sin(omega)`` (step 5's slerp coefficients) at the flat indices
    ``pos`` of ``w`` (everywhere for ``None``), with ``omega`` and ``1 / sin(omega)`` given
    for each of those entries."""
    v = np.multiply(w, omega) if pos is None else np.take(w, pos)
    if pos is not None:
        v *= omega
    np.sin(v, out=v)
    v *= inv_sin
    return v


def _direction_coefficients(
    w0: FloatArray,
    w1: FloatArray,
    at_one: FloatArray,
    omega: FloatArray,
    inv_sin: FloatArray,
    slerp: BoolArray,
    counts: IntArray,
    starts: IntArray,
) -> tuple[FloatArray, FloatArray]:
    """Step 5 for every pair of a group (``(t,P)``): ``d = c0 U0 + c1 U1`` with ``c =
    sin(w omega) / sin(omega)`` on the (frame, bone) where the direction is slerped, ``c =
    w`` on the others.

    ``sin`` runs only where ``0 < w0 < 1``: at a weight of 0 the slerp coefficient is
    ``sin(0) = 0``, at a weight of 1 it is ``at_one``, and ``w * at_one`` gives both (and
    ``w`` where ``at_one = 1``), with the same rounding as the sine would. ``omega``,
    ``inv_sin`` and ``slerp`` are per (frame, bone); ``w0, w1`` and ``at_one`` (repeated,
    or broadcast for one bone) per (frame, pair), with ``counts`` pairs per bone, the
    first at ``starts``.
    """
    if not slerp.any():
        return w0, w1
    c0 = w0 * at_one
    c1 = w1 * at_one
    inside = np.multiply(w0, w1) > 0.0  # 0 < w0 < 1 (w1 = 1 - w0)
    if not slerp.all():
        inside &= _each(slerp, counts)
    idx = np.flatnonzero(inside)
    if idx.size:
        # omega and 1/sin(omega) of each of these pairs: idx runs through the (frame,
        # bone) cells in order, each repeated as many times as it has such pairs
        t, P = inside.shape
        per_cell = _per_cell(idx, t, P, counts, starts)
        om = np.repeat(omega.ravel(), per_cell)
        isn = np.repeat(inv_sin.ravel(), per_cell)
        c0.ravel()[idx] = _slerp_values(w0, idx, om, isn)
        c1.ravel()[idx] = _slerp_values(w1, idx, om, isn)
    return c0, c1


def object_weights(X: FloatArray) -> FloatArray:
    """The add-on's weights without a skeleton (see the module notes), ``(T,n)``."""
    X = np.asarray(X, dtype=np.float64)
    T = X.shape[0]
    if T < 2:
        raise ValueError(f"weights need at least 2 frames, got {T}")
    c = X.mean(axis=1)  # (T,3)
    v, _ = _normalized(forward_velocity(c))
    delta = np.asarray(np.einsum("tnd,td->tn", X - c[:, None], v), dtype=np.float64)
    top = delta.max(axis=1, keepdims=True)
    out = np.zeros_like(delta)
    np.divide(delta, top, out=out, where=top > 0)
    return out
