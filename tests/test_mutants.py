"""Independent checks written against the mutants a review left alive (issue 15): each test
computes its expected value another way than the code does, and none needs ../shared."""

from __future__ import annotations

import itertools

import numpy as np

from smear import Noise, Speed, Style, StyleContext, stylize
from smear.weights import temporal_smoothing

# ----------------------------------------------------------------------- noise (Eq. 8)


def _worley_by_hand(P: np.ndarray, scale: float, seed: int) -> np.ndarray:
    """F1 by plain loops: one feature point per cell, at ``cell + jitter[hash(cell)]``
    with the jitter table the seed's generator draws, the 27 cells around each point."""
    jitter = np.random.default_rng(np.random.SeedSequence(seed)).random((4096, 3))
    primes = (73856093, 19349663, 83492791)
    out = np.empty(len(P))
    for n, p in enumerate(np.asarray(P, dtype=np.float64) / scale):
        base = [int(np.floor(c)) for c in p]
        best = np.inf
        for off in itertools.product((-1, 0, 1), repeat=3):
            cell = [b + o for b, o in zip(base, off, strict=True)]
            h = (cell[0] * primes[0]) ^ (cell[1] * primes[1]) ^ (cell[2] * primes[2])
            feature = np.asarray(cell, dtype=np.float64) + jitter[h & 4095]
            best = min(best, float(np.sum((p - feature) ** 2)))
        out[n] = np.sqrt(best)
    return out


def test_noise_style_uses_its_seed():
    P = np.random.default_rng(3).uniform(-1.5, 1.5, size=(300, 3))
    fields = {seed: Noise(scale=0.4, weight=1.5, seed=seed).field(P) for seed in (0, 1, 7)}
    for seed, f in fields.items():  # each seed reproducible
        np.testing.assert_array_equal(f, Noise(scale=0.4, weight=1.5, seed=seed).field(P))
    assert not np.allclose(fields[0], fields[1]) and not np.allclose(fields[1], fields[7])
    for seed in (1, 7):  # against the hand evaluation, for seeds other than 0
        expected = 1.5 * _worley_by_hand(P[:60], 0.4, seed)
        np.testing.assert_allclose(fields[seed][:60], expected, rtol=0, atol=1e-12)


# --------------------------------------------------------------------- speed (Eq. 7)


def test_speed_normalized_over_the_whole_animation():
    # vertex 0 accelerates along x (positions 0, 1, 3, 6, 10), vertex 1 moves at 1 per
    # frame along y, vertex 2 stays: central speeds (one-sided at the ends), per frame
    x = np.array([0.0, 1.0, 3.0, 6.0, 10.0])
    X = np.zeros((5, 3, 3))
    X[:, 0, 0] = x
    X[:, 1, 1] = np.arange(5.0)
    fps = 10.0
    s0 = np.array([1.0, 1.5, 2.5, 3.5, 4.0]) * fps
    s1 = np.full(5, 1.0) * fps
    d = np.full((5, 3), 0.8)
    ctx = StyleContext(delta_bar=d, X=X, fps=fps)
    beta = stylize(Style((Speed(alpha=2.0, normalize=True),)), ctx).beta
    peak = 4.0 * fps  # the fastest vertex over the whole animation (frame 4)
    np.testing.assert_allclose(beta[:, 0], 2.0 * s0 / peak * 0.8)
    np.testing.assert_allclose(beta[:, 1], 2.0 * s1 / peak * 0.8)
    np.testing.assert_array_equal(beta[:, 2], 0.0)
    # e.g. frame 1: vertex 0 at 15 units/s of a 40 peak (a per-frame peak would give 1)
    assert abs(beta[1, 0] - 2.0 * 15.0 / 40.0 * 0.8) < 1e-12


# ------------------------------------------------------------ smoothing (Eq. 4), ends


def test_smoothing_clamps_to_the_end_frames():
    # k = 2: weights (1 - (j/3)^2)^2 = 25/81, 64/81, 1, 64/81, 25/81, sum 259/81
    D = np.zeros((5, 2))
    D[4, 0] = 1.0  # a spike on the last frame
    D[0, 1] = 1.0  # and one on the first
    out = temporal_smoothing(D, k=2)
    # at the last frame the offsets +1 and +2 read the last frame again (clamped)
    np.testing.assert_allclose(out[:, 0], np.array([0, 0, 25, 64 + 25, 81 + 64 + 25]) / 259)
    np.testing.assert_allclose(out[:, 1], np.array([81 + 64 + 25, 64 + 25, 25, 0, 0]) / 259)
