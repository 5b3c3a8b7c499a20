"""Ribbon weights: the authors' 2024 follow-up (SMEAR, SIGGRAPH 2024) and its Blender add-on.

The 2023 method (:mod:`smear.weights`) gives each bone one secant plane. The follow-up
replaces it by a *ribbon* through the bone axis whose normal turns along the bone, from the
direction the head joint moves to the direction the tail joint moves, and normalizes at the
joints so that weights are continuous across them. This module follows the description in
``shared/paper/ribbon_weights_2024.md`` step by step (the step numbers below are its own),
vectorized over (vertex, bone) pairs and chunks of frames.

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

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
BoolArray = NDArray[np.bool_]

#: Relative tolerance (times the mesh's size) under which a length counts as zero.
EPS = 1e-9
#: Under this length the in-plane part of a motion direction (about unit length) is zero.
DIR_EPS = 1e-12
#: Below this ``sin(omega)`` the direction is interpolated linearly (the add-on's value).
SLERP_MIN_SIN = 0.1
#: Fewest numbers per bone in a chunk of frames (under it, numpy's per-call cost dominates).
MIN_BLOCK = 16384


def forward_velocity(P: FloatArray) -> FloatArray:
    """``P(f+1) - P(f)`` along axis 0, backward ``P(T-1) - P(T-2)`` at the last frame."""
    P = np.asarray(P, dtype=np.float64)
    out = np.empty_like(P)
    out[:-1] = P[1:] - P[:-1]
    out[-1] = P[-1] - P[-2]
    return out


def _normalized(v: FloatArray) -> tuple[FloatArray, FloatArray]:
    """``(v / |v|, |v|)`` along the last axis, 0 where ``|v| = 0`` exactly."""
    n = np.linalg.norm(v, axis=-1)
    safe = np.where(n > 0, n, 1.0)
    return np.where((n > 0)[..., None], v / safe[..., None], 0.0), n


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
        Cache budget for the temporary ``(frames, pairs)`` blocks (a chunk still holds
        enough frames for each bone's block to have about 16k numbers).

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
    order = np.lexsort((vv, gg))
    vv, gg, ww = vv[order], gg[order], wts[vv[order], slot[order]]
    out = np.zeros((T, n), dtype=np.float64)
    if gg.size == 0:
        return out
    lo, hi = X[0].min(axis=0), X[0].max(axis=0)
    tol = EPS * (float(np.linalg.norm(hi - lo)) or 1.0)

    # per bone and frame: steps 1-3
    U0, n0 = _normalized(forward_velocity(H))
    U1, n1 = _normalized(forward_velocity(Tl))
    still = (n0 == 0) & (n1 == 0)  # (T,B)
    cos = np.clip(np.einsum("tbk,tbk->tb", U0, U1), -1.0, 1.0)
    omega = np.where((n0 > 0) & (n1 > 0), np.arccos(cos), 0.0)
    sin_o = np.sin(omega)
    A, L = _normalized(Tl - H)
    has_axis = L > tol
    A = np.where(has_axis[..., None], A, 0.0)
    Ls = np.where(has_axis, L, 1.0)

    has_vertices = np.zeros(B, dtype=bool)
    has_vertices[gg] = True
    children = np.zeros((B, B))  # children[P, c] = 1
    child = np.flatnonzero(parents >= 0)
    children[parents[child], child] = 1.0
    n_children = children.sum(axis=1)
    n_kept_children = (children * kept_children[None]).sum(axis=1)
    roots = parents < 0
    starts = np.flatnonzero(np.r_[True, gg[1:] != gg[:-1]])  # first pair of each bone
    bones_with_pairs = gg[starts]

    # per bone and frame, the scalars the per-pair terms are built from
    hM = np.einsum("tbk,tbjk->tbj", H, np.stack([U0, U1, A], axis=2))  # h.U0, h.U1, h.a
    U0a = np.einsum("tbk,tbk->tb", U0, A)
    U1a = np.einsum("tbk,tbk->tb", U1, A)
    U01 = np.einsum("tbk,tbk->tb", U0, U1)
    q0 = (n0 > 0).astype(np.float64)  # |U0|^2: 1, or 0 for a joint that does not move
    q1 = (n1 > 0).astype(np.float64)
    inv_L = np.where(has_axis, 1.0 / Ls, 0.0)
    slerp_b = sin_o > SLERP_MIN_SIN
    inv_sin = np.where(slerp_b, 1.0 / np.where(slerp_b, sin_o, 1.0), 0.0)
    rows_of = np.stack([U0, U1, A], axis=2)  # (T,B,3,3): rows U0, U1, a
    ends = np.r_[starts[1:], gg.size]
    segments = []
    for g, i, j in zip(bones_with_pairs, starts, ends, strict=True):
        vb = vv[i:j]
        # a bone whose vertices are one run of indices reads them as a slice (no copy)
        run = slice(int(vb[0]), int(vb[-1]) + 1) if vb[-1] - vb[0] + 1 == vb.size else vb
        segments.append((int(g), slice(int(i), int(j)), run))
    # per-vertex sums of the pairs' terms: bones whose vertices are one run add a slice;
    # the others' pairs are gathered in vertex order and summed per vertex
    gathered = [(seg, run) for _, seg, run in segments if not isinstance(run, slice)]
    if gathered:
        gidx = np.concatenate([np.arange(seg.start, seg.stop) for seg, _ in gathered])
        gv = vv[gidx]
        vorder = gidx[np.argsort(gv, kind="stable")]
        vstart = np.flatnonzero(np.r_[True, vv[vorder][1:] != vv[vorder][:-1]])
        owners = vv[vorder][vstart]
    P = gg.size
    # Frames per chunk: the per-pair blocks stay in cache (``chunk_bytes``), but each
    # bone's block holds at least MIN_BLOCK numbers so the per-bone overhead stays small.
    per_bone = max(1, P // max(1, len(segments)))
    step = max(1, int(chunk_bytes) // max(1, 8 * 12 * P), -(-MIN_BLOCK // per_bone))
    for t0 in range(0, T, step):
        t1 = min(T, t0 + step)
        nt = t1 - t0
        sl = slice(t0, t1)
        Xc = X[sl]
        m = np.zeros((nt, B))
        terms = np.empty((nt, P))  # c_ig w_ig delta_ig, then divided by D_ig
        w0s = np.empty((nt, P))
        for g, seg, run in segments:  # a loop over bones (the skeleton's size), vectorized
            Xg = Xc[:, run] if isinstance(run, slice) else np.take(Xc, run, axis=1)
            # (p . U0, p . U1, p . a) - (h . U0, h . U1, h . a), one batched 3x3 product
            # (the transposed view goes to BLAS as is: no copy of the positions)
            R = np.matmul(rows_of[sl, g], Xg.transpose(0, 2, 1))  # (t,3,kb), rows contiguous
            R -= hM[sl, g][:, :, None]
            rU0, rU1, x = R[:, 0], R[:, 1], R[:, 2]
            # step 4: s = 1 - x / L (1/2 without an axis), w0 = smoothstep(clamp(s))
            il = inv_L[sl, g]
            w0 = w0s[:, seg]
            np.multiply(x, -il[:, None], out=w0)
            w0 += 1.0
            no_axis = il <= 0
            if no_axis.any():
                w0[no_axis] = 0.5
            np.clip(w0, 0.0, 1.0, out=w0)
            w1 = w0 * -2.0  # smoothstep in place: w0 <- w0^2 (3 - 2 w0)
            w1 += 3.0
            w1 *= w0
            w0 *= w1
            np.subtract(1.0, w0, out=w1)
            # step 5: coefficients of U0 and U1 in d (slerp where sin(omega) > 0.1)
            sb = slerp_b[sl, g]
            if sb.all():
                om = omega[sl, g][:, None]
                isn = inv_sin[sl, g][:, None]
                c0 = np.multiply(w0, om)
                np.sin(c0, out=c0)
                c0 *= isn
                c1 = np.multiply(w1, om)
                np.sin(c1, out=c1)
                c1 *= isn
            elif sb.any():
                # slerp rows: sin(w omega) / sin(omega) + 0; linear rows: sin(0) * 0 + w
                om = np.where(sb, omega[sl, g], 0.0)[:, None]
                isn = inv_sin[sl, g][:, None]  # 0 on the linear rows
                lin = (~sb).astype(np.float64)[:, None]
                c0 = np.multiply(w0, om)
                np.sin(c0, out=c0)
                c0 *= isn
                c0 += w0 * lin
                c1 = np.multiply(w1, om)
                np.sin(c1, out=c1)
                c1 *= isn
                c1 += w1 * lin
            else:
                c0, c1 = w0, w1
            # steps 6-8 from scalars: d . a, |d|^2 and (p - h) . d
            da = c0 * U0a[sl, g][:, None]
            da += c1 * U1a[sl, g][:, None]
            da2 = da * da
            coll = 1.0 - da2  # step 8 (d not re-normalized)
            # |d|^2 = q0 c0^2 + q1 c1^2 + 2 (U0 . U1) c0 c1 (q = 1 for a moving joint)
            moving = bool(q0[sl, g].all() and q1[sl, g].all())
            dd = c0 * c0
            if not moving:
                dd *= q0[sl, g][:, None]
            cc = c1 * c1
            if not moving:
                cc *= q1[sl, g][:, None]
            dd += cc
            np.multiply(c0, c1, out=cc)
            cc *= 2.0 * U01[sl, g][:, None]
            dd += cc
            dd -= da2
            np.maximum(dd, 0.0, out=dd)
            perp = np.sqrt(dd, out=dd)  # |d - (d . a) a|
            num = c0 * rU0
            num += c1 * rU1
            num -= da * x
            flat = perp <= DIR_EPS
            with np.errstate(divide="ignore", invalid="ignore"):  # flat pairs are set below
                np.divide(num, perp, out=num)
            if flat.any():
                num[flat] = 0.0  # d along the axis: no ribbon normal, delta = 0
            delta = num
            m[:, g] = np.abs(delta, out=cc).max(axis=1)  # step 9
            coll *= ww[seg][None]
            np.multiply(coll, delta, out=terms[:, seg])
        st = still[sl]
        active = (has_vertices[None] & ~st).astype(np.float64)
        S = m + (m * active) @ children.T  # sum collected at each bone's tail joint
        root_sum = (m * roots[None]).sum(axis=1, keepdims=True)
        p = np.maximum(parents, 0)
        J_head = np.where(roots[None], root_sum, S[:, p] / (n_children[p] + 1.0)[None])
        J_tail = np.where(
            (n_kept_children > 0)[None], S / (n_children + 1.0)[None], m
        )  # all bones count as having a vertex group
        acc = out[sl]
        for g, seg, run in segments:
            w0 = w0s[:, seg]
            D = w0 * (J_head[:, g] - J_tail[:, g])[:, None]
            D += J_tail[:, g][:, None]
            ok = D > tol
            ok &= ~st[:, g][:, None]
            part = terms[:, seg]
            np.divide(part, D, out=part, where=ok)
            part[~ok] = 0.0
            if isinstance(run, slice):
                acc[:, run] += part
        if gathered:
            acc[:, owners] += np.add.reduceat(np.take(terms, vorder, axis=1), vstart, axis=1)
    return out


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
