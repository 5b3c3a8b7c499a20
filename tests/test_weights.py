"""Displacement weights (Eqs. 1-3), temporal smoothing (Eq. 4) and the naive baseline."""

from __future__ import annotations

import numpy as np
import pytest

from smear import (
    displacement_weights,
    naive_weights,
    secant_planes,
    smoothing_kernel,
    temporal_smoothing,
    vertex_normals,
)


def _cloud(n: int = 200, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    P = rng.normal(size=(n, 3))
    P[:, 1] = rng.uniform(0.0, 2.0, n)  # a capsule-ish cloud along +y
    return P


def _translate(P: np.ndarray, velocity: np.ndarray, T: int = 6) -> np.ndarray:
    return P[None] + np.arange(T)[:, None, None] * np.asarray(velocity)[None, None, :]


def _one_bone(T: int, head=(0.0, 0.0, 0.0), tail=(0.0, 2.0, 0.0), shift=None):
    heads = np.broadcast_to(np.asarray(head, float), (T, 1, 3)).copy()
    tails = np.broadcast_to(np.asarray(tail, float), (T, 1, 3)).copy()
    if shift is not None:
        heads += shift
        tails += shift
    return heads, tails


def test_translating_object_without_skeleton_is_signed_distance_to_centroid_plane():
    # No skeleton: n_hat = v_hat, c = centroid, omega = 1 (Sec. 2.1), then Eq. (3) normalizes.
    P = _cloud()
    v = np.array([0.3, 0.0, 0.4])
    X = _translate(P, v)
    D = displacement_weights(X)
    v_hat = v / np.linalg.norm(v)
    for f in range(X.shape[0]):
        d = (X[f] - X[f].mean(axis=0)) @ v_hat
        np.testing.assert_allclose(D[f], d / np.abs(d).max(), atol=1e-12)
    assert np.abs(D).max() == pytest.approx(1.0)


def test_bone_axis_constraint_eq1_and_collinearity_eq3():
    # Vertical bone, diagonal motion in the xy-plane: Eq. (1) gives n_hat = x, the plane
    # contains the bone axis through the head, and omega = 1 - (b.v_hat)^2 = 1/2.
    P = _cloud()
    v = np.array([1.0, 1.0, 0.0]) * 0.1
    T = 5
    X = _translate(P, v, T)
    heads, tails = _one_bone(T, shift=np.arange(T)[:, None, None] * v)
    idx = np.zeros((P.shape[0], 1), np.int64)
    w = np.ones((P.shape[0], 1))
    D = displacement_weights(X, skin_indices=idx, skin_weights=w, heads=heads, tails=tails)
    for f in range(T):
        d = X[f, :, 0] - heads[f, 0, 0]
        np.testing.assert_allclose(D[f], 0.5 * d / np.abs(d).max(), atol=1e-12)
    D_off = displacement_weights(
        X, skin_indices=idx, skin_weights=w, heads=heads, tails=tails, collinearity=False
    )
    np.testing.assert_allclose(D_off, 2.0 * D, atol=1e-12)
    # Without the constraint the plane is orthogonal to v through the centroid.
    D_free = displacement_weights(
        X,
        skin_indices=idx,
        skin_weights=w,
        heads=heads,
        tails=tails,
        bone_axis=False,
        collinearity=False,
    )
    v_hat = v / np.linalg.norm(v)
    d = (X[2] - X[2].mean(axis=0)) @ v_hat
    np.testing.assert_allclose(D_free[2], d / np.abs(d).max(), atol=1e-12)


def test_motion_collinear_with_bone_gives_zero_not_nan():
    P = _cloud()
    T = 4
    v = np.array([0.0, 0.2, 0.0])  # along the bone
    X = _translate(P, v, T)
    heads, tails = _one_bone(T, shift=np.arange(T)[:, None, None] * v)
    idx = np.zeros((P.shape[0], 1), np.int64)
    w = np.ones((P.shape[0], 1))
    for collinearity in (True, False):
        D = displacement_weights(
            X,
            skin_indices=idx,
            skin_weights=w,
            heads=heads,
            tails=tails,
            collinearity=collinearity,
        )
        assert np.isfinite(D).all()
        np.testing.assert_array_equal(D, 0.0)


def test_still_frames_and_still_bones_give_zero():
    P = _cloud()
    X = np.repeat(P[None], 5, axis=0)
    np.testing.assert_array_equal(displacement_weights(X), 0.0)
    heads, tails = _one_bone(5)
    idx = np.zeros((P.shape[0], 1), np.int64)
    D = displacement_weights(
        X, skin_indices=idx, skin_weights=np.ones_like(idx, float), heads=heads, tails=tails
    )
    np.testing.assert_array_equal(D, 0.0)
    # Moving then stopping: the still frames are 0, the moving ones are not.
    X2 = X.copy()
    X2[:2] += np.array([[[-0.2, 0, 0]], [[-0.1, 0, 0]]])
    D2 = displacement_weights(X2, velocity="forward")
    assert np.abs(D2[0]).max() == pytest.approx(1.0)
    np.testing.assert_array_equal(D2[2:], 0.0)


def test_zero_length_bone_falls_back_to_plane_orthogonal_to_motion():
    P = _cloud()
    T = 4
    v = np.array([1.0, 1.0, 0.0]) * 0.1
    X = _translate(P, v, T)
    shift = np.arange(T)[:, None, None] * v
    heads, _ = _one_bone(T, shift=shift)
    idx = np.zeros((P.shape[0], 1), np.int64)
    D = displacement_weights(
        X, skin_indices=idx, skin_weights=np.ones_like(idx, float), heads=heads, tails=heads
    )
    v_hat = v / np.linalg.norm(v)
    d = (X[1] - heads[1, 0]) @ v_hat  # through the head, omega = 1
    np.testing.assert_allclose(D[1], d / np.abs(d).max(), atol=1e-12)


def test_vertices_without_influence_get_zero():
    P = _cloud()
    T = 4
    X = _translate(P, [0.1, 0, 0], T)
    heads, tails = _one_bone(T, shift=np.arange(T)[:, None, None] * np.array([0.1, 0, 0]))
    idx = np.zeros((P.shape[0], 2), np.int64)
    w = np.zeros((P.shape[0], 2))
    w[::2, 0] = 1.0  # odd vertices: no bone influences them
    D = displacement_weights(X, skin_indices=idx, skin_weights=w, heads=heads, tails=tails)
    np.testing.assert_array_equal(D[:, 1::2], 0.0)
    assert np.abs(D[:, ::2]).max() == pytest.approx(1.0)


def _reference_weights(X, idx, w, heads, tails, bone_axis=True, collinearity=True):
    """Eqs. (1)-(3) and the skinning blend written with explicit loops, for comparison."""
    T, n, _ = X.shape
    B = heads.shape[1]
    out = np.zeros((T, n))
    for f in range(T):
        lo, hi = max(f - 1, 0), min(f + 1, T - 1)
        for g in range(B):
            wg = np.zeros(n)
            for s in range(idx.shape[1]):
                wg[idx[:, s] == g] += w[idx[:, s] == g, s]
            part = wg > 0
            if not part.any():
                continue
            vel = ((X[hi] - X[lo]) * wg[:, None]).sum(0) / wg.sum()
            v_hat = vel / np.linalg.norm(vel)
            b = tails[f, g] - heads[f, g]
            b = b / np.linalg.norm(b)
            if bone_axis:
                nn = v_hat - (v_hat @ b) * b
                n_hat = nn / np.linalg.norm(nn)
                c = heads[f, g]
            else:
                n_hat = v_hat
                c = (X[f] * wg[:, None]).sum(0) / wg.sum()
            d = (X[f] - c) @ n_hat
            omega = 1 - (b @ v_hat) ** 2 if collinearity else 1.0
            out[f] += wg * omega * d / np.abs(d[part]).max()
    return out


@pytest.mark.parametrize("bone_axis", [True, False])
@pytest.mark.parametrize("collinearity", [True, False])
def test_matches_loop_reference_on_random_skinned_motion(bone_axis, collinearity):
    rng = np.random.default_rng(3)
    n, T, B, k = 300, 7, 4, 3
    X = rng.normal(size=(n, 3))[None] + np.cumsum(rng.normal(size=(T, B, 3)), 0)[:, [0], :]
    X = X + 0.05 * rng.normal(size=(T, n, 3))
    heads = rng.normal(size=(T, B, 3))
    tails = heads + rng.normal(size=(T, B, 3))
    idx = rng.integers(0, B, size=(n, k))
    w = rng.random((n, k))
    w /= w.sum(1, keepdims=True)
    D = displacement_weights(
        X,
        skin_indices=idx,
        skin_weights=w,
        heads=heads,
        tails=tails,
        bone_axis=bone_axis,
        collinearity=collinearity,
    )
    ref = _reference_weights(X, idx, w, heads, tails, bone_axis, collinearity)
    np.testing.assert_allclose(D, ref, atol=1e-10)
    assert np.abs(D).max() <= 1.0


@pytest.mark.parametrize("bone_axis", [True, False])
def test_many_bone_skeleton_pair_path_matches_loop_reference(bone_axis):
    # 24 bones, at most 2 per vertex: the (vertex, bone) pair path is taken (4 P < n B).
    # One vertex lists the same bone twice (weights summed), one has a zero-weight slot,
    # two bones own no vertex, and vertices 0..9 no bone at all.
    rng = np.random.default_rng(11)
    n, T, B = 400, 6, 24
    X = rng.normal(size=(n, 3))[None] + np.cumsum(rng.normal(size=(T, 1, 3)), 0)
    X = X + 0.05 * rng.normal(size=(T, n, 3))
    heads = rng.normal(size=(T, B, 3))
    tails = heads + rng.normal(size=(T, B, 3))
    idx = rng.integers(0, B - 2, size=(n, 2))
    w = rng.random((n, 2)) + 0.1
    w /= w.sum(1, keepdims=True)
    idx[20, :] = 5  # the same bone twice
    w[21, 1] = 0.0  # a zero-weight slot
    w[:10] = 0.0  # no bone
    kw = dict(skin_indices=idx, skin_weights=w, heads=heads, tails=tails, bone_axis=bone_axis)
    D = displacement_weights(X, **kw)
    ref = _reference_weights(X, idx, w, heads, tails, bone_axis, True)
    np.testing.assert_allclose(D, ref, atol=1e-10)
    np.testing.assert_array_equal(D[:, :10], 0.0)
    # the same result when the frames are processed in chunks of two
    chunked = displacement_weights(X, **kw, chunk_bytes=1 << 12)
    np.testing.assert_allclose(D, chunked, atol=1e-12)


def test_secant_planes_shapes_and_units():
    T, G = 4, 2
    C = np.zeros((T, G, 3))
    C[:, :, 0] = np.arange(T)[:, None]
    heads = np.zeros((T, G, 3))
    tails = heads + np.array([0.0, 1.0, 0.0])
    p = secant_planes(C, heads=heads, tails=tails)
    np.testing.assert_allclose(p.normals, np.broadcast_to([1.0, 0, 0], (T, G, 3)))
    np.testing.assert_allclose(p.omega, 1.0)
    np.testing.assert_allclose(p.offsets, 0.0)


def test_smoothing_kernel_matches_eq4():
    w = smoothing_kernel(2)
    raw = np.array([(1 - (j / 3) ** 2) ** 2 for j in range(-2, 3)])
    np.testing.assert_allclose(w, raw / raw.sum())
    np.testing.assert_allclose(raw, [25 / 81, 64 / 81, 1, 64 / 81, 25 / 81])
    np.testing.assert_array_equal(smoothing_kernel(0), [1.0])
    with pytest.raises(ValueError):
        smoothing_kernel(-1)


def test_smoothing_keeps_constants_and_range_and_clamps_ends():
    D = np.full((9, 5), 0.37)
    np.testing.assert_allclose(temporal_smoothing(D, k=2), 0.37, atol=1e-15)
    rng = np.random.default_rng(1)
    R = rng.uniform(-1, 1, size=(20, 50))
    S = temporal_smoothing(R, k=2)
    assert S.min() >= -1 and S.max() <= 1
    # Impulse in the middle: the response is the kernel.
    imp = np.zeros((11, 1))
    imp[5] = 1.0
    np.testing.assert_allclose(temporal_smoothing(imp, k=2)[3:8, 0], smoothing_kernel(2))
    # Impulse on the first frame: clamping counts frame 0 for j = -1 and -2 too.
    first = np.zeros((11, 1))
    first[0] = 1.0
    w = smoothing_kernel(2)
    assert temporal_smoothing(first, k=2)[0, 0] == pytest.approx(w[0] + w[1] + w[2])
    np.testing.assert_array_equal(temporal_smoothing(R, k=0), R)


def _uv_sphere(n_lat: int = 24, n_lon: int = 48):
    th = np.linspace(0, np.pi, n_lat + 1)[1:-1]
    ph = np.linspace(0, 2 * np.pi, n_lon, endpoint=False)
    T_, P_ = np.meshgrid(th, ph, indexing="ij")
    V = np.stack([np.sin(T_) * np.cos(P_), np.cos(T_), np.sin(T_) * np.sin(P_)], -1).reshape(-1, 3)
    V = np.vstack([V, [[0, 1, 0], [0, -1, 0]]])
    ring = lambda r, c: r * n_lon + (c % n_lon)  # noqa: E731
    faces = []
    r, c = np.meshgrid(np.arange(n_lat - 2), np.arange(n_lon), indexing="ij")
    a, b, d, e = ring(r, c), ring(r, c + 1), ring(r + 1, c), ring(r + 1, c + 1)
    faces += [np.stack([a, b, d], -1).reshape(-1, 3), np.stack([b, e, d], -1).reshape(-1, 3)]
    top, bot = len(V) - 2, len(V) - 1
    c = np.arange(n_lon)
    faces.append(np.stack([np.full(n_lon, top), ring(0, c + 1), ring(0, c)], -1))
    last = n_lat - 2
    faces.append(np.stack([np.full(n_lon, bot), ring(last, c), ring(last, c + 1)], -1))
    return V, np.vstack(faces).astype(np.int64)


def test_vertex_normals_of_sphere_point_outward():
    V, F = _uv_sphere()
    N = vertex_normals(V, F)
    cos = np.einsum("nc,nc->n", N, V / np.linalg.norm(V, axis=1, keepdims=True))
    assert cos.min() > 0.99


def test_naive_weights_of_translating_sphere_are_normal_dot_motion():
    V, F = _uv_sphere()
    X = _translate(V, [0.0, 0.0, 0.5], 4)
    D = naive_weights(X, F)
    N = vertex_normals(V, F)
    np.testing.assert_allclose(D[1], N[:, 2], atol=1e-12)
    assert np.isfinite(naive_weights(np.repeat(V[None], 3, 0), F)).all()


def test_smoothing_rows_are_those_rows_of_the_whole_result() -> None:
    from smear.weights import temporal_smoothing

    rng = np.random.default_rng(4)
    D = rng.normal(size=(13, 50))
    for k in (0, 2, 5, 20):  # 20: wider than the clip
        whole = temporal_smoothing(D, k=k)
        for r0, r1 in ((0, 13), (0, 1), (3, 9), (12, 13), (5, 5)):
            np.testing.assert_array_equal(temporal_smoothing(D, k=k, rows=(r0, r1)), whole[r0:r1])
    for bad in ((-1, 3), (4, 2), (0, 14)):
        with pytest.raises(ValueError, match="rows"):
            temporal_smoothing(D, rows=bad)


@pytest.mark.parametrize("bones", [2, 12])  # the dense path, the pairs path
def test_skin_cache_gives_the_same_weights(bones: int) -> None:
    """A cache kept over windows of one clip holds what follows from the skin; the
    windows' weights are those computed without it, and another mesh size is recomputed."""
    from smear.weights import displacement_weights

    rng = np.random.default_rng(bones)
    T, n = 20, 300
    heads = rng.normal(size=(T, bones, 3)).cumsum(axis=0) * 0.1
    tails = heads + rng.normal(size=(1, bones, 3))
    idx = rng.integers(0, bones, size=(n, 1))
    X = heads[:, idx[:, 0]] + rng.normal(size=(1, n, 3))
    kw = dict(skin_indices=idx, skin_weights=np.ones((n, 1)))
    cache: dict = {}
    for a, b in ((0, 8), (6, 14), (12, 20)):
        H, Tl = heads[a:b], tails[a:b]
        plain = displacement_weights(X[a:b], heads=H, tails=Tl, **kw, scale=1.0)
        cached = displacement_weights(X[a:b], heads=H, tails=Tl, **kw, scale=1.0, cache=cache)
        np.testing.assert_array_equal(cached, plain)
        assert list(cache) == ["displacement_weights"]
    kept = cache["displacement_weights"]
    displacement_weights(X[:4], heads=heads[:4], tails=tails[:4], **kw, cache=cache)
    assert cache["displacement_weights"] is kept  # reused
    small = displacement_weights(
        X[:4, :100],
        heads=heads[:4],
        tails=tails[:4],
        skin_indices=idx[:100],
        skin_weights=np.ones((100, 1)),
        cache=cache,
    )
    assert cache["displacement_weights"] is not kept  # another mesh: recomputed
    np.testing.assert_array_equal(
        small,
        displacement_weights(
            X[:4, :100],
            heads=heads[:4],
            tails=tails[:4],
            skin_indices=idx[:100],
            skin_weights=np.ones((100, 1)),
        ),
    )


def test_smoothing_in_steps_of_several_frames_gives_the_same_bits(monkeypatch) -> None:
    # Steps of several output frames (slices, or clamped index arrays at the clip's ends)
    # against one frame at a time: each frame's terms are added in the same order.
    from smear import weights

    rng = np.random.default_rng(11)
    for T, n, k in ((58, 50, 2), (4, 30, 3), (9, 20, 1), (6, 10, 5)):
        D = rng.normal(size=(T, n))
        for rows in (None, (1, T - 1), (T // 2, T)):
            monkeypatch.setattr(weights, "SMOOTH_ROWS", 1)
            one = weights.temporal_smoothing(D, k=k, rows=rows)
            monkeypatch.setattr(weights, "SMOOTH_ROWS", 7 * n)  # 7 frames a step
            np.testing.assert_array_equal(weights.temporal_smoothing(D, k=k, rows=rows), one)
