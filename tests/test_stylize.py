"""Stylization functions (Eqs. 5, 7, 8), stepped timing and the whole pipeline."""

from __future__ import annotations

import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from harness.procedural import capsule_bend_translate, thrown_object
from smear import (
    Clamp,
    Custom,
    Identity,
    Lengths,
    Noise,
    Painted,
    Scale,
    Speed,
    Stepped,
    Style,
    StyleContext,
    StyleError,
    WeightOptions,
    Weights,
    compute_weights,
    smear_animation,
    speeds,
    stepped_frames,
    stretch,
    stylize,
    velocities,
    worley_f1,
)


def _ctx(T: int = 6, n: int = 50, seed: int = 0) -> StyleContext:
    rng = np.random.default_rng(seed)
    X = np.cumsum(rng.normal(size=(T, n, 3)), axis=0)
    return StyleContext(delta_bar=rng.uniform(-1, 1, size=(T, n)), X=X, fps=24.0)


def test_identity_is_delta_bar():
    ctx = _ctx()
    out = stylize(Style((Identity(),)), ctx)
    np.testing.assert_array_equal(out.beta, ctx.delta_bar)
    np.testing.assert_array_equal(out.frames, np.arange(6))
    np.testing.assert_array_equal(stylize(Style(), ctx).beta, ctx.delta_bar)
    # shared, not copied (a long clip holds no third (T,n) array), and read-only
    assert np.shares_memory(out.beta, ctx.delta_bar) and not out.beta.flags.writeable
    scaled = stylize(Style((Identity(), Scale(2.0))), ctx)
    assert not np.shares_memory(scaled.beta, ctx.delta_bar)
    np.testing.assert_array_equal(scaled.beta, 2.0 * ctx.delta_bar)


def test_scale_lengths_and_clamps():
    ctx = _ctx()
    d = ctx.delta_bar
    np.testing.assert_allclose(stylize(Style((Scale(2.5),)), ctx).beta, 2.5 * d)
    beta = stylize(Style((Lengths(past=0.5, future=3.0),)), ctx).beta
    np.testing.assert_allclose(beta, np.where(d < 0, 0.5 * d, 3.0 * d))
    np.testing.assert_array_equal(stylize(Style((Clamp("past"),)), ctx).beta, np.minimum(d, 0))
    np.testing.assert_array_equal(stylize(Style((Clamp("future"),)), ctx).beta, np.maximum(d, 0))
    with pytest.raises(StyleError):
        Clamp("sideways")  # type: ignore[arg-type]


def test_speed_weighting_eq7():
    # S_speed = alpha * ||v_i|| * delta_bar, with v in units per second.
    P = np.random.default_rng(0).normal(size=(30, 3))
    v = np.array([0.0, 0.0, 0.25])  # units per frame
    X = P[None] + np.arange(5)[:, None, None] * v
    d = np.full((5, 30), 0.5)
    ctx = StyleContext(delta_bar=d, X=X, fps=24.0)
    beta = stylize(Style((Speed(alpha=0.1),)), ctx).beta
    np.testing.assert_allclose(beta, 0.1 * (0.25 * 24.0) * 0.5)
    beta = stylize(Style((Speed(alpha=2.0, normalize=True),)), ctx).beta
    np.testing.assert_allclose(beta, 1.0)
    np.testing.assert_allclose(speeds(X, fps=24.0), np.linalg.norm(velocities(X, fps=24.0), axis=2))


def test_speeds_match_velocities_for_both_methods():
    X = _ctx(T=7).X
    for method in ("central", "forward"):
        np.testing.assert_allclose(
            speeds(X, fps=30.0, method=method, chunk=3),
            np.linalg.norm(velocities(X, fps=30.0, method=method), axis=2),
        )


def test_worley_f1_properties():
    rng = np.random.default_rng(7)
    P = rng.uniform(-2, 2, size=(2000, 3))
    a = worley_f1(P, scale=0.5, rng=np.random.default_rng(0))
    b = worley_f1(P, scale=0.5, rng=np.random.default_rng(0))
    c = worley_f1(P, scale=0.5, rng=np.random.default_rng(1))
    np.testing.assert_array_equal(a, b)  # same generator, same noise
    assert not np.allclose(a, c)
    assert a.min() >= 0 and a.max() <= np.sqrt(3)
    assert a.min() < 0.1 and a.max() > 0.5  # has both cell centres and cell borders
    # F1 is 1-Lipschitz in cell units: a continuous field.
    Q = P + rng.normal(scale=1e-3, size=P.shape)
    aq = worley_f1(Q, scale=0.5, rng=np.random.default_rng(0))
    assert (np.abs(aq - a) <= np.linalg.norm(Q - P, axis=1) / 0.5 + 1e-12).all()
    # Brute force: distance to the nearest feature point among many cells.
    jitter = np.random.default_rng(0).random((4096, 3))
    cells = np.stack(np.meshgrid(*[np.arange(-6, 6)] * 3, indexing="ij"), -1).reshape(-1, 3)
    h = np.bitwise_xor.reduce(cells * np.array([73856093, 19349663, 83492791]), axis=1) & 4095
    feats = (cells + jitter[h]) * 0.5
    d = np.sqrt(((P[:50, None, :] - feats[None]) ** 2).sum(-1)).min(1) / 0.5
    np.testing.assert_allclose(a[:50], d, atol=1e-12)


def test_noise_eq8_uses_first_frame_positions():
    ctx = _ctx()
    op = Noise(scale=0.7, weight=2.0, seed=0)
    beta = stylize(Style((op,)), ctx).beta
    F1 = worley_f1(ctx.X[0], scale=0.7, rng=np.random.default_rng(np.random.SeedSequence(0)))
    np.testing.assert_allclose(beta, 2.0 * F1[None] * ctx.delta_bar)
    with pytest.raises(StyleError):
        Noise(scale=0.0)


def test_painted_weights():
    ctx = _ctx()
    w = np.linspace(0, 1, 50)
    np.testing.assert_allclose(stylize(Style((Painted(w),)), ctx).beta, ctx.delta_bar * w)
    with pytest.raises(StyleError, match="50 vertices"):
        stylize(Style((Painted(np.ones(3)),)), ctx)
    with pytest.raises(StyleError):
        Painted(np.array([1.0, np.nan]))


def test_stepped_on_twos_and_threes():
    np.testing.assert_array_equal(stepped_frames(7, every=2), [0, 0, 2, 2, 4, 4, 6])
    np.testing.assert_array_equal(stepped_frames(7, every=3), [0, 0, 0, 3, 3, 3, 6])
    np.testing.assert_array_equal(stepped_frames(5, every=2, offset=1), [0, 1, 1, 3, 3])
    ctx = _ctx(T=7)
    out = stylize(Style((Stepped(every=3),)), ctx)
    np.testing.assert_array_equal(out.frames, [0, 0, 0, 3, 3, 3, 6])
    # Kept frames are held and their beta scaled to cover the dropped frames.
    np.testing.assert_allclose(out.beta, 3.0 * ctx.delta_bar[out.frames])
    with pytest.raises(StyleError):
        Stepped(every=0)


def test_custom_function_signature():
    def wobble(beta, ctx, *, gain):
        return beta * gain + 0.0 * ctx.delta_bar

    ctx = _ctx()
    beta = stylize(Style((Custom(wobble, {"gain": 3.0}),)), ctx).beta
    np.testing.assert_allclose(beta, 3.0 * ctx.delta_bar)
    with pytest.raises(StyleError, match="shape"):
        stylize(Style((Custom(lambda beta, ctx: beta[:1]),)), ctx)
    with pytest.raises(StyleError, match="NaN"):
        stylize(Style((Custom(lambda beta, ctx: beta * np.nan),)), ctx)


def test_chain_composes_in_order():
    ctx = _ctx()
    chain = Style((Clamp("past"), Scale(2.0), Lengths(past=0.5, future=9.0)))
    np.testing.assert_allclose(stylize(chain, ctx).beta, np.minimum(ctx.delta_bar, 0) * 2 * 0.5)


def test_pipeline_on_builtin_capsule():
    anim = capsule_bend_translate(n_frames=16)
    res = smear_animation(anim)
    assert res.positions.shape == anim.X.shape
    assert np.isfinite(res.positions).all()
    assert np.abs(res.delta_bar).max() <= 1.0
    np.testing.assert_array_equal(res.beta, res.delta_bar)
    # Leading vertices (ahead of the plane, along +x) go to the future: delta > 0.
    f = 8
    ahead = anim.X[f, :, 0] > anim.skeleton.heads[f, 0, 0] + 0.2
    assert res.delta_hat[f, ahead].mean() > 0.2
    # A zero style reproduces the input exactly.
    pre = Weights(res.delta_hat, res.delta_bar)
    zero = smear_animation(anim, style=Style((Scale(0.0),)), precomputed=pre)
    np.testing.assert_array_equal(zero.positions, anim.X)


def test_pipeline_stepped_holds_frames():
    anim = capsule_bend_translate(n_frames=12)
    res = smear_animation(anim, style=Style((Stepped(every=2),)))
    np.testing.assert_array_equal(res.frames, stepped_frames(12, every=2))
    np.testing.assert_array_equal(res.positions[0], res.positions[1])
    ref = stretch(anim.X, 2.0 * res.delta_bar)
    np.testing.assert_allclose(res.positions[2], ref[2], atol=1e-12)


def test_weight_options_ablations_and_naive():
    anim = capsule_bend_translate(n_frames=12)
    base = compute_weights(anim)
    for opt in (
        WeightOptions(bone_axis=False),
        WeightOptions(collinearity=False),
        WeightOptions(use_skeleton=False),
        WeightOptions(method="naive"),
        WeightOptions(velocity="forward", smoothing=0),
    ):
        w = compute_weights(anim, opt)
        assert np.isfinite(w.delta_bar).all() and np.abs(w.delta_bar).max() <= 1
        assert not np.allclose(w.delta_bar, base.delta_bar)
    with pytest.raises(ValueError):
        WeightOptions(smoothing=-1)
    with pytest.raises(ValueError):
        WeightOptions(velocity="backward")  # type: ignore[arg-type]


def test_rigid_object_weights_are_spatially_smooth_unlike_naive():
    # The paper's argument for the secant plane: on a detailed mesh n.v is noisy.
    anim = thrown_object(n_frames=8, resolution=48)
    ours = compute_weights(anim, WeightOptions(smoothing=0)).delta_hat[4]
    naive = compute_weights(anim, WeightOptions(method="naive", smoothing=0)).delta_hat[4]
    E = np.vstack([anim.F[:, [0, 1]], anim.F[:, [1, 2]], anim.F[:, [2, 0]]])
    jump_ours = np.abs(ours[E[:, 0]] - ours[E[:, 1]]).mean()
    jump_naive = np.abs(naive[E[:, 0]] - naive[E[:, 1]]).mean()
    assert jump_naive > 3 * jump_ours


def test_smear_package_is_pure(tmp_path: Path):
    code = (
        "import sys, smear, builtins\n"
        "bad = [m for m in ('mitsuba','drjit','OpenImageIO','pandas','harness','igl','pygltflib')"
        " if m in sys.modules]\n"
        "assert not bad, bad\n"
    )
    subprocess.run([sys.executable, "-c", code], check=True, cwd=tmp_path)
    root = Path(__file__).resolve().parents[1] / "smear"
    for path in sorted(root.glob("*.py")):
        text = path.read_text()
        for forbidden in ("print(", "open(", "import logging", "np.load", "np.save"):
            assert forbidden not in text, f"{path.name} uses {forbidden}"
