"""The ribbon weights' blocks of frames and groups of bones (smear/ribbon.py) against a
plain evaluation of shared/paper/ribbon_weights_2024.md, one frame and one bone at a time."""

from __future__ import annotations

import numpy as np
import pytest

from smear import ribbon
from smear.ribbon import DIR_EPS, EPS, SLERP_MIN_SIN, forward_velocity, ribbon_weights


def _reference(X, idx, w, heads, tails, parents):
    """Steps 1-9 and the joint values of the module notes, looping over frames and bones."""
    T, n, _ = X.shape
    B = parents.size
    tol = EPS * np.linalg.norm(X[0].max(axis=0) - X[0].min(axis=0))
    Vh, Vt = forward_velocity(heads), forward_velocity(tails)
    owns = [np.nonzero((idx == b) & (w > 0)) for b in range(B)]
    children = [np.flatnonzero(parents == b) for b in range(B)]
    out = np.zeros((T, n))
    for f in range(T):
        m = np.zeros(B)
        still = np.zeros(B, dtype=bool)
        parts = {}
        for b in range(B):
            n0, n1 = np.linalg.norm(Vh[f, b]), np.linalg.norm(Vt[f, b])
            still[b] = n0 == 0 and n1 == 0
            rows, slots = owns[b]
            if rows.size == 0:
                continue
            u0 = Vh[f, b] / n0 if n0 > 0 else np.zeros(3)
            u1 = Vt[f, b] / n1 if n1 > 0 else np.zeros(3)
            omega = np.arccos(np.clip(u0 @ u1, -1, 1)) if n0 > 0 and n1 > 0 else 0.0
            h, L = heads[f, b], np.linalg.norm(tails[f, b] - heads[f, b])
            q = X[f, rows] - h
            if L > tol:
                a = (tails[f, b] - h) / L
                s = np.clip(1 - (q @ a) / L, 0, 1)
                w0 = s * s * (3 - 2 * s)
            else:
                a = np.zeros(3)
                w0 = np.full(rows.size, 0.5)
            w1 = 1 - w0
            if np.sin(omega) > SLERP_MIN_SIN:
                d = np.sin(w0 * omega)[:, None] * u0 + np.sin(w1 * omega)[:, None] * u1
                d /= np.sin(omega)
            else:
                d = w0[:, None] * u0 + w1[:, None] * u1
            along = d @ a
            perp = d - along[:, None] * a
            size = np.linalg.norm(perp, axis=1)
            normal = np.where(size[:, None] > DIR_EPS, perp / np.maximum(size, 1e-300)[:, None], 0)
            delta = np.einsum("ik,ik->i", q, normal)
            m[b] = np.abs(delta).max()
            parts[b] = (rows, w[rows, slots], w0, w1, delta, 1 - along**2)
        has = np.array([owns[b][0].size > 0 for b in range(B)])
        S = np.array(
            [m[b] + sum(m[c] for c in children[b] if has[c] and not still[c]) for b in range(B)]
        )
        roots = parents < 0
        for b, (rows, ww, w0, w1, delta, c) in parts.items():
            if still[b]:
                continue
            P = parents[b]
            J_head = m[roots].sum() if P < 0 else S[P] / (children[P].size + 1)
            J_tail = m[b] if children[b].size == 0 else S[b] / (children[b].size + 1)
            D = w0 * J_head + w1 * J_tail
            term = np.where(D > tol, c * ww * delta / np.where(D > tol, D, 1.0), 0.0)
            np.add.at(out[f], rows, term)
    return out


def _skeleton(many_children: bool):
    """A skinned 8-bone skeleton over 9 frames: a zero-length bone, a bone still for two
    frames, vertices in no group, a vertex listing one bone twice, one bone whose vertices
    are one run of indices and the others scattered."""
    rng = np.random.default_rng(3)
    T, B = 9, 8
    parents = np.array([-1, 0, 1, 1, 0, 4, 5, 1 if many_children else 6])
    t = np.arange(T, dtype=float)[:, None]
    rest = rng.normal(size=(B, 3)) * 0.8
    heads = rest[None] + 0.3 * np.sin(0.4 * t[..., None] + rng.normal(size=(1, B, 3)))
    heads = heads + np.array([0.2, 0.0, 0.1]) * t[..., None]
    tails = (
        heads
        + rng.normal(size=(1, B, 3))
        + 0.2 * np.cos(0.3 * t[..., None] * rng.random((1, B, 3)))
    )
    tails[:, 6] = heads[:, 6]  # zero length
    heads[3:6, 5] = heads[3, 5]  # still at frames 3 and 4
    tails[3:6, 5] = tails[3, 5]
    n = 400
    idx = rng.integers(0, B, size=(n, 3))
    w = rng.random((n, 3))
    w[rng.random((n, 3)) < 0.3] = 0.0
    idx[:40] = [2, 2, 2]  # vertices 0..39: bone 2 alone, one run of indices
    w[:40] = [1.0, 0.0, 0.0]
    idx[idx[:, 0] == 2, 0] = 3  # bone 2 has no other vertex
    idx[40:, 1:][idx[40:, 1:] == 2] = 3
    idx[45] = [4, 4, 1]  # the same bone twice
    w[50:55] = 0.0  # in no group
    bone_of = np.argmax(w, axis=1)
    X = heads[:, idx[np.arange(n), bone_of]] + rng.normal(size=(1, n, 3))
    return X, idx, w, heads, tails, parents


@pytest.mark.parametrize("many_children", [False, True])
def test_blocks_and_groups_match_a_frame_by_frame_evaluation(monkeypatch, many_children) -> None:
    X, idx, w, heads, tails, parents = _skeleton(many_children)
    ref = _reference(X, idx, w, heads, tails, parents)
    assert np.abs(ref).max() > 0.1 and np.count_nonzero(ref) > X.shape[1]
    kw = dict(skin_indices=idx, skin_weights=w, heads=heads, tails=tails, parents=parents)
    first = None
    # one group of all bones or one group per bone (per-frame values repeated over the
    # pairs or broadcast), blocks of one frame or of every frame, every pair through
    # steps 5-8 or only those between a bone's ends
    for long_row in (1, 10**9):
        for sub_block in (1, 10**9):
            for dense in (0.0, 1.0):
                monkeypatch.setattr(ribbon, "LONG_ROW", long_row)
                monkeypatch.setattr(ribbon, "SUB_BLOCK", sub_block)
                monkeypatch.setattr(ribbon, "DENSE", dense)
                out = ribbon_weights(X, **kw)
                np.testing.assert_allclose(out, ref, rtol=0, atol=1e-10)
                if first is None:
                    first = out
                np.testing.assert_allclose(out, first, rtol=0, atol=1e-14)
    np.testing.assert_array_equal(first[:, 50:55], 0.0)


@pytest.mark.parametrize("dense", [0.0, 1.0])
def test_motion_along_a_slanted_bone_gives_no_normal_beyond_its_ends(monkeypatch, dense) -> None:
    """A parent bone moving along its own slanted axis has no ribbon normal: its delta
    (and so its m, which the child's head joint averages) is 0 for the vertices beyond its
    head and its tail too, although the rounded part of the motion orthogonal to the axis
    is not exactly 0 there."""
    axis = np.array([1.0, 2.0, 3.0]) / np.sqrt(14.0)
    side = np.cross(axis, [0.0, 0.0, 1.0])
    side /= np.linalg.norm(side)
    T = 4
    t = np.arange(T, dtype=float)[:, None]
    heads = np.zeros((T, 2, 3))
    tails = np.zeros((T, 2, 3))
    heads[:, 0] = 0.37 * t * axis + np.array([0.1, -0.2, 0.3])
    tails[:, 0] = heads[:, 0] + 1.3 * axis
    heads[:, 1] = tails[:, 0]
    tails[:, 1] = heads[:, 1] + np.array([0.8, 0.1, -0.2]) + 0.3 * np.sin(t) * side
    U0 = forward_velocity(heads[:, :1])[:, 0]
    U0 /= np.linalg.norm(U0, axis=1, keepdims=True)
    assert 0 < np.linalg.norm(U0 - (U0 @ axis)[:, None] * axis, axis=1).max() <= DIR_EPS
    along = [-0.5, 0.6, 2.0]  # beyond the head, between, beyond the tail
    P0 = np.array([heads[0, 0] + a * 1.3 * axis + 0.25 * side for a in along])
    child = (heads[:, 1] + tails[:, 1]) / 2 + np.array([0.1, 0.3, -0.2])  # off its axis
    X = np.concatenate([P0[None] + 0.37 * t[:, None] * axis, child[:, None]], axis=1)
    idx = np.array([[0], [0], [0], [1]])
    w = np.ones((4, 1))
    parents = np.array([-1, 0])
    ref = _reference(X, idx, w, heads, tails, parents)
    monkeypatch.setattr(ribbon, "DENSE", dense)
    out = ribbon_weights(
        X, skin_indices=idx, skin_weights=w, heads=heads, tails=tails, parents=parents
    )
    np.testing.assert_allclose(out, ref, rtol=0, atol=1e-10)
    assert np.abs(out[:, 3]).min() > 0.1  # the child's weights, through its head joint
