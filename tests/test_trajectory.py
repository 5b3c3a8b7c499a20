"""Catmull-Rom trajectories and stretched positions, Eq. (6)."""

from __future__ import annotations

import numpy as np
import pytest

from smear import catmull_rom, catmull_rom_basis, stretch, trajectory_points


def _curvy(T: int = 9, n: int = 40, seed: int = 0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return np.cumsum(rng.normal(size=(T, n, 3)), axis=0)


def test_basis_partition_of_unity_and_interpolation():
    t = np.linspace(0, 1, 11)
    b = np.stack(catmull_rom_basis(t))
    np.testing.assert_allclose(b.sum(0), 1.0, atol=1e-15)
    np.testing.assert_array_equal(np.stack(catmull_rom_basis(np.array([0.0])))[:, 0], [0, 1, 0, 0])
    np.testing.assert_allclose(np.stack(catmull_rom_basis(np.array([1.0])))[:, 0], [0, 0, 1, 0])


def test_catmull_rom_passes_through_keys_with_central_tangents():
    P = np.random.default_rng(1).normal(size=(4, 3))
    np.testing.assert_array_equal(catmull_rom(*P, 0.0), P[1])
    np.testing.assert_allclose(catmull_rom(*P, 1.0), P[2], atol=1e-15)
    h = 1e-6
    d0 = (catmull_rom(*P, h) - catmull_rom(*P, 0.0)) / h
    np.testing.assert_allclose(d0, (P[2] - P[0]) / 2, atol=1e-5)


def test_beta_zero_is_input_and_beta_one_is_next_frame_exactly():
    X = _curvy()
    T, n, _ = X.shape
    np.testing.assert_array_equal(stretch(X, np.zeros((T, n))), X)
    S = stretch(X, np.ones((T, n)))
    np.testing.assert_array_equal(S[:-1], X[1:])
    S = stretch(X, -np.ones((T, n)))
    np.testing.assert_array_equal(S[1:], X[:-1])


def test_beta_outside_unit_range_shifts_start_frame():
    # Paper: for f = 1 and beta = 1.4, p' = Q(i, 2, 0.4).
    X = _curvy()
    T, n, _ = X.shape
    beta = np.full((T, n), 1.4)
    S = stretch(X, beta)
    q = catmull_rom(X[1], X[2], X[3], X[4], np.full(n, 0.4))
    np.testing.assert_allclose(S[1], q, atol=1e-12)
    # Negative beta goes toward the past: Q(i, 4, -0.3) = Q(i, 3, 0.7).
    beta = np.full((T, n), -0.3)
    q = catmull_rom(X[2], X[3], X[4], X[5], np.full(n, 0.7))
    np.testing.assert_allclose(stretch(X, beta)[4], q, atol=1e-12)


def test_c1_at_keys():
    X = _curvy(T=7, n=5)
    h = 1e-5
    for f in range(1, 6):
        v = np.arange(5)

        def at(tau, v=v):
            return trajectory_points(X, np.full(5, tau), v)

        left = (at(f) - at(f - h)) / h
        right = (at(f + h) - at(f)) / h
        np.testing.assert_allclose(left, right, atol=1e-3)
        np.testing.assert_allclose(right, (X[f + 1] - X[f - 1]) / 2, atol=1e-3)


def test_fast_path_equals_general_path():
    X = _curvy(T=12, n=300)
    rng = np.random.default_rng(4)
    beta = rng.uniform(-2.5, 2.5, size=(12, 300))
    beta[::3] = rng.uniform(-0.99, 0.99, size=(4, 300))
    S = stretch(X, beta)
    rows, cols = np.indices(beta.shape)
    ref = trajectory_points(X, (rows + beta).ravel(), cols.ravel()).reshape(S.shape)
    np.testing.assert_allclose(S, ref, atol=1e-12)


def test_linear_motion_is_reproduced_including_phantom_ends():
    # Catmull-Rom reproduces straight uniform motion; phantom keys extend it past the ends.
    P = np.random.default_rng(2).normal(size=(10, 3))
    v = np.array([0.2, -0.1, 0.3])
    T = 6
    X = P[None] + np.arange(T)[:, None, None] * v
    rng = np.random.default_rng(5)
    beta = rng.uniform(-1.5, 1.5, size=(T, 10))
    S = stretch(X, beta)
    tau = np.clip(np.arange(T)[:, None] + beta, -1, T)
    np.testing.assert_allclose(S, P[None] + tau[..., None] * v, atol=1e-12)


def test_times_beyond_phantom_range_are_clamped():
    X = _curvy(T=5, n=3)
    beta = np.full((5, 3), 10.0)
    S = stretch(X, beta)
    end = 2 * X[-1] - X[-2]
    np.testing.assert_allclose(S, np.broadcast_to(end, S.shape), atol=1e-12)


def test_explicit_start_frames():
    X = _curvy(T=8, n=6)
    frames = np.array([0, 0, 2, 2, 4, 4, 6, 6])
    beta = np.full((8, 6), 0.5)
    S = stretch(X, beta, frames=frames)
    full = stretch(X, np.full((8, 6), 0.5))
    np.testing.assert_allclose(S, full[frames], atol=1e-12)


def test_bad_beta_is_rejected():
    X = _curvy(T=4, n=2)
    with pytest.raises(ValueError, match="shape"):
        stretch(X, np.zeros((3, 2)))
    with pytest.raises(ValueError, match="NaN"):
        stretch(X, np.full((4, 2), np.nan))


def test_vertex_blocks_do_not_change_the_result():
    X = _curvy(T=9, n=50)
    beta = np.random.default_rng(6).uniform(-1.5, 1.5, size=(9, 50))
    np.testing.assert_allclose(stretch(X, beta, block=7), stretch(X, beta), atol=1e-13)
    frames = np.array([0, 0, 2, 2, 4, 4, 6, 6, 8])
    np.testing.assert_allclose(
        stretch(X, beta, frames=frames, block=3), stretch(X, beta, frames=frames), atol=1e-13
    )


def test_trajectory_points_mixed_inner_and_end_segments_against_explicit_keys():
    # One call holding inner segments (flat gathers) and end segments (phantom keys), in
    # random order: each point equals Catmull-Rom of its four keys built here by hand.
    X = _curvy(T=9, n=40)
    T = X.shape[0]
    rng = np.random.default_rng(11)
    tau = rng.uniform(-1.0, T, size=500)
    tau[:4] = [-1.0, 0.0, T - 1.0, float(T)]  # both ends of the phantom segments
    v = rng.integers(0, 40, size=500)

    def key(k, i):
        if k < 0:
            return X[0, i] + (X[0, i] - X[1, i]) * (-k)
        if k > T - 1:
            return X[T - 1, i] + (X[T - 1, i] - X[T - 2, i]) * (k - (T - 1))
        return X[k, i]

    got = trajectory_points(X, tau, v)
    for j in range(tau.size):
        s = min(int(np.floor(tau[j])), T - 1)
        P = [key(s - 1 + m, v[j]) for m in range(4)]
        ref = catmull_rom(*P, np.array(tau[j] - s))
        np.testing.assert_allclose(got[j], ref, atol=1e-12, err_msg=f"tau={tau[j]}")


def test_stretch_into_a_given_buffer_and_frames_in_chunks():
    from smear.pipeline import stretch_frames

    X = _curvy(T=9, n=30)
    rng = np.random.default_rng(2)
    beta = rng.uniform(-2.0, 2.0, size=(9, 30))
    whole = stretch(X, beta)
    buf = np.full((4, 30, 3), np.nan)
    got = stretch_frames(X, beta[3:7], np.arange(3, 7), out=buf)
    assert got is buf and buf.tobytes() == whole[3:7].tobytes()  # the same bits, in place
    held = np.array([2, 2, 5, 8])  # stepped timing: a frame held twice
    ref = stretch_frames(X, beta[[2, 2, 5, 8]], held)
    assert stretch_frames(X, beta[[2, 2, 5, 8]], held, out=buf).tobytes() == ref.tobytes()
    with pytest.raises(ValueError, match="C-contiguous"):
        stretch(X, beta, out=np.empty((9, 30, 3))[:, ::-1])
