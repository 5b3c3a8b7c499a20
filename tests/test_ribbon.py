"""Ribbon weights (smear/ribbon.py) against values computed by hand from the description in
shared/paper/ribbon_weights_2024.md, and its divide-by-zero cases."""

from __future__ import annotations

import numpy as np
import pytest

from smear.ribbon import forward_velocity, object_weights, prune_skeleton, ribbon_weights


def _one_bone(points: np.ndarray, head_path: np.ndarray, tail_path: np.ndarray):
    """Vertices rigidly following nothing (given per frame), one root bone."""
    n = points.shape[1]
    return dict(
        X=points,
        skin_indices=np.zeros((n, 1), np.int64),
        skin_weights=np.ones((n, 1)),
        heads=head_path[:, None],
        tails=tail_path[:, None],
        parents=np.array([-1]),
    ), head_path.shape[0]


def test_forward_velocity_is_backward_at_the_last_frame() -> None:
    P = np.array([[0.0], [1.0], [3.0], [6.0]])
    np.testing.assert_array_equal(forward_velocity(P)[:, 0], [1, 2, 3, 3])


def test_a_translating_bone_is_a_plane_through_its_axis() -> None:
    # bone along +y from the origin, everything moving along +x by 1 per frame
    T = 3
    shift = np.arange(T, dtype=float)[:, None] * [1.0, 0.0, 0.0]
    P0 = np.array([[0.5, 0.5, 0.0], [-0.25, 0.2, 0.3], [1.0, 0.9, -0.2]])
    kw, _ = _one_bone(P0[None] + shift[:, None], shift, shift + np.array([0.0, 1.0, 0.0]))
    out = ribbon_weights(**kw)
    # u0 = u1 = x: omega = 0, d = x, n = x, delta = x-coordinate relative to the head,
    # c = 1 - (x . y)^2 = 1; one root bone without children: J_head = J_tail = m
    delta = P0[:, 0]
    np.testing.assert_allclose(out, np.broadcast_to(delta / np.abs(delta).max(), (T, 3)))


def test_collinearity_uses_the_unnormalized_direction() -> None:
    # motion at 45 degrees to the bone: n is x, c = 1 - (d . a)^2 = 1/2
    T = 3
    v = np.array([1.0, 1.0, 0.0]) / np.sqrt(2)
    shift = np.arange(T, dtype=float)[:, None] * v
    P0 = np.array([[0.5, 0.5, 0.0], [-1.0, 0.2, 0.0]])
    kw, _ = _one_bone(P0[None] + shift[:, None], shift, shift + np.array([0.0, 1.0, 0.0]))
    out = ribbon_weights(**kw)
    np.testing.assert_allclose(out[0], 0.5 * P0[:, 0] / 1.0)


def test_slerped_direction_at_the_middle_of_a_turning_bone() -> None:
    # head moves along +x, tail along +z: omega = 90 degrees; bone along +y, length 2
    h = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    t = np.array([[0.0, 2, 0], [0.0, 2, 1.0]])
    # vertex 0 half way (s = 1/2, w0 = 1/2): d = sin(45)/sin(90) (x + z), n = (x + z)/sqrt2
    # vertex 1 at the head (w0 = 1): d = x; vertex 2 at the tail (w0 = 0): d = z
    P0 = np.array([[1.0, 1.0, 0.0], [1.0, 0.0, 0.5], [0.3, 2.0, -0.4]])
    X = np.repeat(P0[None], 2, axis=0)
    kw, _ = _one_bone(X, h, t)
    out = ribbon_weights(**kw)
    delta = np.array([1.0 / np.sqrt(2), 1.0, -0.4])
    w0 = np.array([0.5, 1.0, 0.0])
    # joints: root bone without children, J_head = J_tail = m = 1: D = 1 for everyone
    m = np.abs(delta).max()
    np.testing.assert_allclose(out[0], delta / m, atol=1e-12)
    assert w0.shape == (3,)


def test_joint_normalization_of_a_two_bone_chain() -> None:
    # parent bone P (0 -> 1 on y) and child C (1 -> 2 on y); everything moves along +x
    hP = np.array([[0.0, 0, 0], [1.0, 0, 0]])
    tP = np.array([[0.0, 1, 0], [1.0, 1, 0]])
    hC, tC = tP, np.array([[0.0, 2, 0], [1.0, 2, 0]])
    P0 = np.array([[0.4, 0.5, 0.0], [-0.2, 0.25, 0.1], [0.8, 1.5, 0.0], [-0.6, 1.0, 0.2]])
    X = P0[None] + np.array([0.0, 1.0])[:, None, None] * [1.0, 0, 0]
    kw = dict(
        X=X,
        skin_indices=np.array([[0], [0], [1], [1]]),
        skin_weights=np.ones((4, 1)),
        heads=np.stack([hP, hC], axis=1),
        tails=np.stack([tP, tC], axis=1),
        parents=np.array([-1, 0]),
    )
    out = ribbon_weights(**kw)
    delta = P0[:, 0]
    mP, mC = 0.4, 0.8
    S_P = mP + mC  # tail joint of P collects P and its moving child
    J = {
        "P_head": mP,  # the root joint: sum over roots, not divided
        "P_tail": S_P / 2,
        "C_head": S_P / 2,  # one child of P, + 1
        "C_tail": mC,  # no children
    }

    def w0(y, head, length=1.0):
        s = np.clip(1 - (y - head) / length, 0, 1)
        return 3 * s**2 - 2 * s**3

    expect = []
    for i, (bone, y) in enumerate([("P", 0.5), ("P", 0.25), ("C", 1.5), ("C", 1.0)]):
        a = w0(y, 0.0 if bone == "P" else 1.0)
        D = a * J[f"{bone}_head"] + (1 - a) * J[f"{bone}_tail"]
        expect.append(delta[i] / D)
    np.testing.assert_allclose(out[0], expect, atol=1e-12)
    # the weights can exceed 1: a vertex of the small bone near the big joint
    assert np.isfinite(out).all()


def test_pruned_bone_follows_its_ancestor() -> None:
    rng = np.random.default_rng(0)
    T, n = 4, 12
    hP = np.cumsum(rng.normal(size=(T, 3)), axis=0)
    tP = hP + np.array([0.0, 1.0, 0.0])
    tC = tP + rng.normal(size=(T, 3)) * 0.3 + np.array([0.0, 1.0, 0.0])
    X = rng.normal(size=(T, n, 3)) + hP[:, None]
    heads = np.stack([hP, tP], axis=1)
    tails = np.stack([tP, tC], axis=1)
    kw = dict(
        X=X,
        skin_indices=np.stack([np.zeros(n, np.int64), np.ones(n, np.int64)], axis=1),
        skin_weights=np.full((n, 2), 0.5),
        parents=np.array([-1, 0]),
    )
    pruned = ribbon_weights(**kw, heads=heads, tails=tails, pruned=np.array([False, True]))
    H2, T2, anc = prune_skeleton(heads, tails, np.array([-1, 0]), np.array([False, True]))
    assert anc.tolist() == [0, 0]
    np.testing.assert_array_equal(H2[:, 1], hP)
    np.testing.assert_array_equal(T2[:, 1], tP)
    by_hand = ribbon_weights(**kw, heads=H2, tails=T2)
    # the same ribbon; only the tail-joint rule differs (P's only child is pruned: m_P)
    assert np.isfinite(pruned).all() and pruned.shape == (T, n)
    assert np.corrcoef(pruned.ravel(), by_hand.ravel())[0, 1] > 0.9
    with pytest.raises(ValueError, match="no kept ancestor"):
        prune_skeleton(heads, tails, np.array([-1, 0]), np.array([True, False]))


@pytest.mark.parametrize(
    "case",
    ["tail_plane", "motion_along_bone", "zero_length", "still_next_to_moving", "same_distance"],
)
def test_divide_by_zero_cases_give_finite_values(case: str) -> None:
    T = 3
    x = np.arange(T, dtype=float)[:, None] * [1.0, 0.0, 0.0]
    hP, tP = x, x + np.array([0.0, 1.0, 0.0])
    hC, tC = tP, x + np.array([0.0, 2.0, 0.0])
    P0 = np.array([[0.3, 0.5, 0.0], [-0.2, 1.5, 0.1], [0.5, 1.0, 0.0]])
    move = x[:, None]
    if case == "tail_plane":
        P0[0] = [0.7, 1.0, 0.0]  # exactly in P's tail plane
    if case == "motion_along_bone":
        move = np.arange(T, dtype=float)[:, None, None] * [0.0, 1.0, 0.0]
        hP, tP = move[:, 0], move[:, 0] + np.array([0.0, 1.0, 0.0])
        hC, tC = tP, move[:, 0] + np.array([0.0, 2.0, 0.0])
    if case == "zero_length":
        tP = hP.copy()
    if case == "still_next_to_moving":
        hC = tC = np.zeros((T, 3)) + np.array([0.0, 1.0, 0.0])
    if case == "same_distance":
        P0[:, 0] = 0.0  # every vertex on the ribbon: every delta is 0
    X = P0[None] + move
    out = ribbon_weights(
        X=X,
        skin_indices=np.array([[0, 1], [1, 0], [0, 1]]),
        skin_weights=np.array([[0.7, 0.3], [1.0, 0.0], [0.5, 0.5]]),
        heads=np.stack([hP, hC], axis=1),
        tails=np.stack([tP, tC], axis=1),
        parents=np.array([-1, 0]),
    )
    assert np.isfinite(out).all()
    if case in ("motion_along_bone", "same_distance"):
        np.testing.assert_array_equal(out, 0.0)


def test_vertices_in_no_group_get_zero() -> None:
    T = 2
    x = np.arange(T, dtype=float)[:, None] * [1.0, 0, 0]
    X = np.array([[0.5, 0.5, 0.0], [0.2, 0.1, 0.0]])[None] + x[:, None]
    out = ribbon_weights(
        X=X,
        skin_indices=np.array([[0], [0]]),
        skin_weights=np.array([[1.0], [0.0]]),
        heads=x[:, None],
        tails=(x + np.array([0, 1.0, 0]))[:, None],
        parents=np.array([-1]),
    )
    assert out[0, 1] == 0.0 and out[0, 0] == pytest.approx(1.0)


def test_object_path_divides_by_the_largest_signed_value() -> None:
    P0 = np.array([[2.0, 0, 0], [-1.0, 0, 0], [0.0, 1.0, 0], [-1.0, -1.0, 0]])
    X = P0[None] + np.arange(3, dtype=float)[:, None, None] * [1.0, 0, 0]
    c = P0.mean(axis=0)
    delta = P0[:, 0] - c[0]
    np.testing.assert_allclose(object_weights(X)[1], delta / delta.max())
    still = np.repeat(P0[None], 3, axis=0)
    np.testing.assert_array_equal(object_weights(still), 0.0)


def test_vertex_order_and_frame_chunks_do_not_change_the_weights(monkeypatch) -> None:
    # A 3-bone chain whose vertices are grouped by bone (every bone's vertices one run of
    # indices, summed as slices) and the same mesh shuffled (gathered and summed per
    # vertex), each in one chunk of frames and in chunks of one frame: the same numbers.
    rng = np.random.default_rng(5)
    T, per = 9, 40
    n = 3 * per
    t = np.arange(T, dtype=float)
    heads = np.zeros((T, 3, 3))
    heads[:, 1, 1], heads[:, 2, 1] = 1.0, 2.0
    heads[:, :, 0] = 0.3 * np.sin(0.5 * t)[:, None] * np.arange(3)  # bending sideways
    heads[:, :, 2] = 0.2 * t[:, None]
    tails = np.roll(heads, -1, axis=1)
    tails[:, 2] = heads[:, 2] + [0.4, 1.0, 0.0]
    bone = np.repeat(np.arange(3), per)
    rest = rng.normal(scale=0.3, size=(n, 3))
    X = heads[:, bone] + rest[None]
    idx = np.stack([bone, np.minimum(bone + 1, 2)], axis=1)
    w = np.stack([np.full(n, 0.7), np.full(n, 0.3)], axis=1)
    kw = dict(heads=heads, tails=tails, parents=np.array([-1, 0, 1]))
    ref = ribbon_weights(X, skin_indices=idx, skin_weights=w, **kw)
    assert np.isfinite(ref).all() and np.abs(ref).max() > 0.1
    # chunk_bytes=1: blocks of one frame; the joint values' sums are the same numbers
    np.testing.assert_array_equal(
        ribbon_weights(X, skin_indices=idx, skin_weights=w, **kw, chunk_bytes=1), ref
    )
    perm = rng.permutation(n)
    for chunk in (1 << 22, 1):
        shuffled = ribbon_weights(
            X[:, perm], skin_indices=idx[perm], skin_weights=w[perm], **kw, chunk_bytes=chunk
        )
        np.testing.assert_allclose(shuffled, ref[:, perm], atol=1e-13)
