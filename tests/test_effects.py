"""Multiples and motion lines (smear/effects.py), tested against hand-computed values.

Linear motion makes the expected values easy to write down: a uniform Catmull-Rom spline
through keys on a line reproduces the line exactly, phantom end keys included, so a vertex
at ``X0 + t v`` is at ``X0 + tau v`` at any time ``tau`` in ``[-1, T]``.
"""

from __future__ import annotations

import numpy as np
import pytest

from smear.effects import (
    EffectError,
    Lines,
    Multiples,
    falloff_curve,
    line_seeds,
    motion_lines,
    multiples,
    visibility,
)
from smear.trajectory import stretch, stretch_scaled


def _grid(nx: int = 6, ny: int = 4) -> tuple[np.ndarray, np.ndarray]:
    """A flat ``nx x ny`` vertex grid in the xy plane, unit spacing, and its triangles."""
    xs, ys = np.meshgrid(np.arange(nx, dtype=float), np.arange(ny, dtype=float))
    V = np.stack([xs.ravel(), ys.ravel(), np.zeros(xs.size)], axis=1)
    F = []
    for j in range(ny - 1):
        for i in range(nx - 1):
            a = j * nx + i
            F += [[a, a + 1, a + nx + 1], [a, a + nx + 1, a + nx]]
    return V, np.asarray(F, dtype=np.int64)


def _linear(V: np.ndarray, v: np.ndarray, T: int) -> np.ndarray:
    """Positions ``V + t v`` at frames ``t = 0..T-1``, ``(T,n,3)``."""
    return V[None] + np.arange(T, dtype=float)[:, None, None] * np.asarray(v, float)


# --------------------------------------------------------------------------- multiples


def test_visibility_ramp_and_falloff_values() -> None:
    thr = 0.2
    m = visibility(np.array([0.0, 0.2, 0.3, 0.4, 1.0]), thr)
    np.testing.assert_allclose(m, [0.0, 0.0, 0.5, 1.0, 1.0])
    np.testing.assert_array_equal(visibility(np.array([0.0, 1e-9]), 0.0), [0.0, 1.0])
    d = np.array([0.0, 0.25, 0.5, 1.0, 2.0])
    np.testing.assert_allclose(falloff_curve(d, "linear"), [1, 0.75, 0.5, 0, 0])
    np.testing.assert_allclose(falloff_curve(d, "quadratic"), [1, 0.5625, 0.25, 0, 0])
    np.testing.assert_allclose(falloff_curve(d, "smooth"), [1, 1 - 0.15625, 0.5, 0, 0])
    np.testing.assert_allclose(falloff_curve(d, "constant"), 1.0)


def test_multiples_follow_linear_trajectories() -> None:
    V, _ = _grid()
    v = np.array([0.3, -0.1, 0.05])
    T, K, span = 6, 4, 1.5
    X = _linear(V, v, T)
    rng = np.random.default_rng(3)
    beta = rng.uniform(-0.8, 0.8, size=(T, V.shape[0]))
    out = multiples(X, beta, params=Multiples(copies=K, span=span, threshold=0.0))
    assert out.positions.shape == (T, K, V.shape[0], 3)
    for j in range(1, K + 1):
        tau = np.arange(T)[:, None] + (j / K) * span * beta  # the module's equation
        tau_c = np.clip(tau, -1.0, T)
        expect = V[None] + tau_c[..., None] * v
        np.testing.assert_allclose(out.positions[:, j - 1], expect, atol=1e-12)
        np.testing.assert_allclose(out.times[:, j - 1], tau, atol=1e-15)
        d = np.abs((j / K) * span * beta) / (span * (K + 1) / K)
        np.testing.assert_allclose(out.opacity[:, j - 1], 1.0 - d, atol=1e-15)


def test_multiples_opacity_of_a_full_offset_is_the_falloff_of_j() -> None:
    V, _ = _grid(3, 2)
    X = _linear(V, [1.0, 0, 0], 4)
    beta = np.full((4, V.shape[0]), -1.0)
    out = multiples(X, beta, params=Multiples(copies=4, span=1.0, threshold=0.05))
    np.testing.assert_allclose(out.opacity[0, :, 0], [0.8, 0.6, 0.4, 0.2])
    # trailing by one frame: copy j sits j/4 of a frame in the past
    np.testing.assert_allclose(out.positions[2, :, 0, 0], 2.0 - np.arange(1, 5) / 4)


def test_multiples_direction_keeps_one_side() -> None:
    V, _ = _grid(3, 2)
    X = _linear(V, [1.0, 0, 0], 5)
    beta = np.where(np.arange(V.shape[0]) % 2 == 0, 0.6, -0.6)[None].repeat(5, axis=0)
    past = multiples(X, beta, params=Multiples(direction="past"))
    lead = beta[0] > 0
    # leading vertices stay where they are, invisible; trailing ones ghost behind
    np.testing.assert_array_equal(
        past.positions[:, :, lead],
        np.broadcast_to(X[:, None, lead], past.positions[:, :, lead].shape),
    )
    assert (past.opacity[:, :, lead] == 0).all()
    assert (past.opacity[:, :, ~lead] > 0).all()
    assert (past.positions[:, :, ~lead, 0] < X[:, None, ~lead, 0]).all()
    future = multiples(X, beta, params=Multiples(direction="future"))
    assert (future.opacity[:, :, ~lead] == 0).all()
    assert (future.positions[:, :, lead, 0] > X[:, None, lead, 0]).all()


def test_multiples_of_a_still_input_are_transparent_copies_in_place() -> None:
    V, _ = _grid()
    X = np.repeat(V[None], 5, axis=0)
    out = multiples(X, np.zeros((5, V.shape[0])))
    assert (out.opacity == 0).all()
    np.testing.assert_array_equal(out.positions, np.broadcast_to(X[:, None], out.positions.shape))
    assert np.isfinite(out.positions).all()


def test_multiples_start_from_the_shown_surface_and_honor_held_frames() -> None:
    V, _ = _grid(3, 2)
    X = _linear(V, [0.0, 2.0, 0.0], 6)
    beta = np.full((6, V.shape[0]), -0.5)
    frames = np.array([0, 0, 2, 2, 4, 4])
    out = multiples(X, beta, frames, Multiples(copies=2, span=1.0), start=beta)
    # copy j at f + beta + (j/2) * beta
    for j in (1, 2):
        tau = frames[:, None] - 0.5 - (j / 2) * 0.5
        np.testing.assert_allclose(out.positions[:, j - 1, :, 1], V[None, :, 1] + 2.0 * tau)
    np.testing.assert_array_equal(out.positions[0], out.positions[1])


def test_multiples_are_bit_identical_on_rerun() -> None:
    V, _ = _grid()
    X = _linear(V, [0.2, 0.1, 0.0], 5) + np.sin(np.arange(5))[:, None, None] * 0.1
    beta = np.random.default_rng(0).normal(size=(5, V.shape[0]))
    a, b = multiples(X, beta), multiples(X, beta)
    for x, y in zip(a, b, strict=True):
        assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"copies": 0},
        {"copies": 2.5},
        {"copies": True},
        {"span": 0},
        {"span": float("nan")},
        {"direction": "sideways"},
        {"falloff": "cubic"},
        {"threshold": -1},
    ],
)
def test_multiples_bad_parameters(kwargs: dict) -> None:
    with pytest.raises(EffectError):
        Multiples(**kwargs)


# --------------------------------------------------------------------------- lines


def test_line_seeds_are_on_the_surface_deterministic_and_spaced() -> None:
    V, F = _grid(11, 11)
    faces, bary = line_seeds(V, F, 60, seed=1)
    assert faces.shape == (60,) and bary.shape == (60, 3)
    assert (bary >= 0).all()
    np.testing.assert_allclose(bary.sum(axis=1), 1.0)
    again = line_seeds(V, F, 60, seed=1)
    assert np.array_equal(faces, again[0]) and np.array_equal(bary, again[1])
    other = line_seeds(V, F, 60, seed=2)
    assert not np.array_equal(bary, other[1])
    P = np.einsum("sk,skd->sd", bary, V[F[faces]])

    def min_gap(Q: np.ndarray) -> float:
        d = np.linalg.norm(Q[:, None] - Q[None], axis=2)
        return float(d[~np.eye(len(Q), dtype=bool)].min())

    # blue noise: far better spaced than the same number of uniform random points
    rng = np.random.default_rng(0)
    uniform = np.stack([rng.uniform(0, 10, 60), rng.uniform(0, 10, 60), np.zeros(60)], 1)
    assert min_gap(P) > 3.0 * min_gap(uniform)
    # area-uniform: both halves of the square get about half of the seeds
    assert 20 <= int((P[:, 0] < 5).sum()) <= 40


def test_line_seeds_on_a_surface_without_area() -> None:
    V = np.zeros((3, 3))
    faces, bary = line_seeds(V, np.array([[0, 1, 2]]), 10)
    assert faces.size == 0 and bary.shape == (0, 3)


def test_lines_trail_back_along_linear_motion() -> None:
    V, F = _grid()
    v = np.array([0.5, 0.0, 0.0])
    T = 6
    X = _linear(V, v, T)
    beta = np.full((T, V.shape[0]), -0.5)
    p = Lines(count=20, length=2.0, threshold=0.1, width=0.01, taper=0.75, samples=5)
    out = motion_lines(X, F, beta, params=p)
    M = p.samples
    assert out.frame_offsets.tolist() == [20 * t for t in range(T + 1)]
    assert out.line_offsets[-1] == out.points.shape[0] == 20 * T * M
    diag = float(np.linalg.norm(np.ptp(V, axis=0)))
    u = np.linspace(0, 1, M)
    seeds0 = np.einsum("sk,skd->sd", out.seed_bary, V[F[out.seed_faces]])
    for t in range(T):
        for line in range(out.frame_offsets[t], out.frame_offsets[t + 1]):
            pts = out.points[out.line_offsets[line] : out.line_offsets[line + 1]]
            s = out.seed_ids[line]
            tau = np.clip(t - u * 2.0 * 0.5, -1.0, T)  # reach = length * |beta|
            np.testing.assert_allclose(pts, seeds0[s] + tau[:, None] * v, atol=1e-12)
            w = out.width[out.line_offsets[line] : out.line_offsets[line + 1]]
            np.testing.assert_allclose(w, 0.01 * diag * (1 - 0.75 * u))
            o = out.opacity[out.line_offsets[line] : out.line_offsets[line + 1]]
            np.testing.assert_allclose(o, 1.0 * (1 - u))  # |beta| = 0.5 >= 2 thr: full


def test_lines_only_where_the_surface_trails_and_moves() -> None:
    V, F = _grid()
    T = 5
    X = _linear(V, [0.0, 1.0, 0.0], T)
    # leading everywhere: no line
    out = motion_lines(X, F, np.full((T, V.shape[0]), 0.7), params=Lines(count=15))
    assert out.points.shape == (0, 3) and out.frame_offsets.tolist() == [0] * (T + 1)
    # trailing only within the threshold: no line
    out = motion_lines(X, F, np.full((T, V.shape[0]), -0.05), params=Lines(threshold=0.1))
    assert out.line_offsets.tolist() == [0]
    # a still input: no line, whatever beta says
    still = np.repeat(V[None], T, axis=0)
    out = motion_lines(still, F, np.full((T, V.shape[0]), -1.0))
    assert out.points.size == 0 and out.frame_offsets[-1] == 0


def test_lines_seeds_ride_the_deforming_mesh() -> None:
    V, F = _grid()
    T = 7
    t = np.arange(T, dtype=float)
    X = V[None] + np.stack(
        [
            np.sin(t)[:, None] * V[None, :, 1],
            t[:, None] * 0.4 + 0 * V[None, :, 0],
            0.1 * t[:, None] ** 2 * np.ones((1, V.shape[0])),
        ],
        axis=2,
    )
    beta = np.full((T, V.shape[0]), -0.8)
    out = motion_lines(X, F, beta, params=Lines(count=12, min_speed=0.0, threshold=0.0))
    for f in range(T):
        heads = out.points[out.line_offsets[out.frame_offsets[f] : out.frame_offsets[f + 1]]]
        s = out.seed_ids[out.frame_offsets[f] : out.frame_offsets[f + 1]]
        expect = np.einsum("sk,skd->sd", out.seed_bary[s], X[f][F[out.seed_faces[s]]])
        np.testing.assert_allclose(heads, expect, atol=1e-12)
    again = motion_lines(X, F, beta, params=Lines(count=12, min_speed=0.0, threshold=0.0))
    for x, y in zip(out, again, strict=True):
        assert x.tobytes() == y.tobytes()


@pytest.mark.parametrize(
    "kwargs",
    [
        {"count": 0},
        {"count": 10**9},
        {"length": 0},
        {"width": float("inf")},
        {"taper": 1.5},
        {"seed": -1},
        {"samples": 1},
        {"min_speed": -0.1},
        {"threshold": "x"},
    ],
)
def test_lines_bad_parameters(kwargs: dict) -> None:
    with pytest.raises(EffectError):
        Lines(**kwargs)


def test_effects_refuse_non_finite_offsets() -> None:
    V, F = _grid(3, 2)
    X = _linear(V, [1.0, 0, 0], 3)
    beta = np.zeros((3, V.shape[0]))
    beta[1, 2] = np.nan
    with pytest.raises(EffectError, match="NaN"):
        multiples(X, beta)
    with pytest.raises(EffectError, match="NaN"):
        motion_lines(X, F, beta)


@pytest.mark.parametrize("per_vertex", [False, True])
def test_stretch_scaled_equals_one_stretch_per_copy(per_vertex: bool) -> None:
    rng = np.random.default_rng(5)
    T, n = 7, 50
    X = rng.normal(size=(T, n, 3)).cumsum(axis=0)
    g = rng.uniform(-0.9, 0.9, size=(T, n))
    g[3, :5] = [1.5, -2.2, 0.999, -1.0, 3.0]  # offsets past the five-frame window
    if per_vertex:
        a = rng.uniform(0.0, 1.8, size=(3, T, n))
    else:
        a = np.array([0.0, 0.5, 1.25])
    out = stretch_scaled(X, g, a, block=16)  # several blocks, a partial last one
    for k in range(3):
        ak = a[k]
        np.testing.assert_allclose(out[:, k], stretch(X, ak * g), rtol=0, atol=1e-12)
    frames = np.array([0, 2, 2, 6])
    held = stretch_scaled(X, g[:4], a[:, :4] if per_vertex else a, frames=frames)
    for k in range(3):
        ak = a[k, :4] if per_vertex else a[k]
        np.testing.assert_allclose(
            held[:, k], stretch(X, ak * g[:4], frames=frames), rtol=0, atol=1e-12
        )


def test_multiples_with_an_unrelated_start_take_one_pass_per_copy() -> None:
    V, _ = _grid(3, 2)
    X = _linear(V, [1.0, 0.0, 0.0], 6)
    beta = np.full((6, V.shape[0]), -0.4)
    start = np.full((6, V.shape[0]), 0.3)
    out = multiples(X, beta, params=Multiples(copies=2, span=1.0, threshold=0.0), start=start)
    for j in (1, 2):
        tau = np.arange(6)[:, None] + 0.3 - (j / 2) * 0.4
        np.testing.assert_allclose(out.positions[:, j - 1, :, 0], V[None, :, 0] + tau)
        np.testing.assert_allclose(out.times[:, j - 1], np.broadcast_to(tau, (6, V.shape[0])))


def test_lines_start_from_the_elongated_surface() -> None:
    V, F = _grid()
    X = _linear(V, [0.5, 0.0, 0.0], 6)
    beta = np.full((6, V.shape[0]), -0.5)
    p = Lines(count=5, length=2.0, samples=3)
    out = motion_lines(X, F, beta, params=p, start=beta)
    seeds0 = np.einsum("sk,skd->sd", out.seed_bary, V[F[out.seed_faces]])
    line = out.frame_offsets[3]  # first line of frame 3
    pts = out.points[out.line_offsets[line] : out.line_offsets[line + 1]]
    tau = 3 - 0.5 - np.linspace(0, 1, 3) * 1.0
    np.testing.assert_allclose(pts, seeds0[out.seed_ids[line]] + tau[:, None] * [0.5, 0, 0])
