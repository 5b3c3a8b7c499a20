"""Adaptive sampling (``harness.render.adaptive``): a first pass at ``spp`` everywhere,
``adaptive_spp`` more on average in the noisiest ``adaptive_fraction`` of the pixels, in
two tiers.

The first pass must be the render Mitsuba would make (the same samples), the choice of
pixels must follow the estimated noise as displayed, the passes must combine by sample
count, the result must be bit-stable and converge to the same image as a uniform render,
and the denoiser's guides taken from the passes' own samples must be those of Mitsuba's
``aov`` integrator, combined over the passes as the beauty is. Images are 48x48 so the
tests stay fast.
"""

from __future__ import annotations

import logging

import numpy as np
import pytest

from harness.io.load import load_animation
from harness.render import adaptive
from harness.render.mitsuba_backend import MitsubaRenderer, single_part
from harness.render.quality import PRESETS
from harness.render.scene import SceneSpec, camera_path
from smear import smear_animation

SIZE = 48
RAW = {"denoise": False, "width": SIZE, "height": SIZE, "seed": 0}


@pytest.fixture(scope="module")
def pose():
    anim = load_animation("builtin:capsule_bend")
    V = smear_animation(anim).positions[20]
    return V, anim.F


def _renderer(pose, spec, **kw):
    V, F = pose
    r = MitsubaRenderer(
        spec=spec, parts=[single_part(F, V.shape[0], color=spec.material.color)], extent=V, **kw
    )
    r.set_positions(V)
    r.set_camera(camera_path(V[None], spec.camera, aspect=1.0)[0])
    return r


def _chosen(r, first):
    """The noise scores of a renderer's first pass and the tiers' pixels they choose, as
    :func:`adaptive.render_adaptive` computes them."""
    shape = (r.spec.render.height, r.spec.render.width)
    scores = adaptive.noise_scores(first.means, first.spp, shape, r._display_luminance)
    return scores, adaptive.choose_tiers(scores, [share for share, _ in r.extra_tiers])


def _combined(r, first, tiers, aovs=0):
    """The first pass's means with each tier's own pass (seeded as the renderer seeds it,
    with seed 0) combined in by sample count: every channel."""
    want = first.means.copy()
    for t, (px, (_, k)) in enumerate(zip(tiers, r.extra_tiers, strict=True)):
        seed = (t + 1) * adaptive.EXTRA_SEED
        more = adaptive.sample_pass(r.mi, r.scene, spp=k, seed=seed, pixels=px, aovs=aovs)
        want[px] = (first.spp * want[px] + k * more.means) / (first.spp + k)
    return want


def test_defaults_are_the_default_preset():
    r = SceneSpec().render
    q = PRESETS["default"]
    assert (r.spp, r.adaptive_spp, r.adaptive_fraction) == (
        q.spp,
        q.adaptive_spp,
        q.adaptive_fraction,
    )
    assert q.adaptive_spp > 0 and 0 < q.adaptive_fraction < 1
    assert PRESETS["final"].adaptive_spp > 0


def test_first_pass_is_mitsubas_render(pose):
    """Over every pixel, the pass takes the samples mi.render takes (same sampler, seed,
    positions, ray differentials): the images agree to float rounding."""
    spec = SceneSpec().replace(render=RAW | {"spp": 8, "adaptive_spp": 0})
    r = _renderer(pose, spec)
    r.render()  # pushes the pose and camera into the scene
    ref = np.array(r.mi.render(r.scene, seed=3, spp=8), dtype=np.float32)
    got = adaptive.sample_pass(r.mi, r.scene, spp=8, seed=3)
    assert got.spp == 8 and got.means.shape == (SIZE * SIZE, 5)
    img = got.means[:, :4].reshape(SIZE, SIZE, 4)
    assert np.abs(img - ref).max() < 1e-5
    # the fifth channel is the mean of the squared luminance: at least the squared mean
    lum = got.means[:, :3] @ np.asarray(adaptive.LUMINANCE, dtype=np.float32)
    assert np.all(got.means[:, 4] >= lum * lum * (1 - 1e-4) - 1e-9)
    # somewhere the samples of a pixel differ (noise), so the moment exceeds the square
    assert np.any(got.means[:, 4] > lum * lum * 1.01 + 1e-6)


def test_subset_pass_samples_only_its_pixels(pose):
    spec = SceneSpec().replace(render=RAW | {"spp": 8, "adaptive_spp": 0})
    r = _renderer(pose, spec)
    r.render()
    px = np.array([0, 5, SIZE * SIZE // 2 + SIZE // 2, SIZE * SIZE - 1], dtype=np.int64)
    a = adaptive.sample_pass(r.mi, r.scene, spp=16, seed=9, pixels=px)
    b = adaptive.sample_pass(r.mi, r.scene, spp=16, seed=9, pixels=px)
    assert a.means.shape == (4, 5)
    assert np.array_equal(a.means, b.means)  # bit-stable
    full = adaptive.sample_pass(r.mi, r.scene, spp=256, seed=1).means
    # each pixel's mean estimates that pixel (its own sequences, not the full frame's)
    assert np.abs(a.means[:, :3] - full[px, :3]).max() < 0.05
    assert adaptive.sample_pass(r.mi, r.scene, spp=4, seed=0, pixels=px[:0]).means.shape == (0, 5)


def test_a_pixels_samples_do_not_depend_on_the_others(pose, monkeypatch):
    """Over a subset, a pixel's samples are keyed by the pixel: the same means whatever
    other pixels the pass takes and in whatever wavefront it falls (a pixel that joins or
    leaves a tier changes no other pixel)."""
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "adaptive_spp": 0})
    r = _renderer(pose, spec)
    r.render()
    n = SIZE * SIZE
    a = np.array([10, 200, n // 2 + 7, n - 1], dtype=np.int64)
    b = np.array([3, 10, 77, 200, 1000, n // 2 + 7, n - 1], dtype=np.int64)
    ma = adaptive.sample_pass(r.mi, r.scene, spp=12, seed=7, pixels=a).means
    mb = adaptive.sample_pass(r.mi, r.scene, spp=12, seed=7, pixels=b).means
    assert np.array_equal(ma, mb[np.searchsorted(b, a)])
    monkeypatch.setattr(adaptive, "MAX_LANES", 12 * 2)  # two pixels per wavefront
    split = adaptive.sample_pass(r.mi, r.scene, spp=12, seed=7, pixels=b).means
    assert np.array_equal(split, mb)
    # another seed, other samples
    other = adaptive.sample_pass(r.mi, r.scene, spp=12, seed=8, pixels=a).means
    assert not np.array_equal(other, ma)


@pytest.mark.parametrize("k", [1, 2, 12, 30, 48])
def test_pixel_keyed_sampler_is_correlated_multijitter(k):
    """Each pixel's ``k`` samples are stratified as Mitsuba's multijitter's: in 2D one per
    cell of the ``rx x ry`` grid and one per 1/k band along each axis; in 1D one per 1/k
    band; every value in [0, 1); another pixel, another permutation."""
    import drjit as dr
    import mitsuba as mi

    from harness.render.variant import init_mitsuba

    init_mitsuba(None)
    assert adaptive.keyed_sample_count(k) == k
    pixels = 3
    lane = dr.arange(mi.UInt32, pixels * k)
    pixel = lane // k + 100
    sampler = adaptive.PixelKeyedSampler(mi, 5, pixel, lane - (lane // k) * k, k)
    ry = int(np.sqrt(k))
    rx = k // ry
    p2 = np.array(sampler.next_2d()).T.reshape(pixels, k, 2)
    p1 = np.array(sampler.next_1d()).reshape(pixels, k)
    assert ((p2 >= 0) & (p2 < 1)).all() and ((p1 >= 0) & (p1 < 1)).all()
    for q in range(pixels):
        cells = np.floor(p2[q, :, 0] * rx) + rx * np.floor(p2[q, :, 1] * ry)
        assert sorted(cells) == list(range(k))
        for axis in range(2):
            assert sorted(np.floor(p2[q, :, axis] * k)) == list(range(k))
        assert sorted(np.floor(p1[q] * k)) == list(range(k))
    if k > 2:
        assert not np.array_equal(np.argsort(p1[0]), np.argsort(p1[1]))
    with pytest.raises(ValueError, match="grid"):
        adaptive.PixelKeyedSampler(mi, 0, pixel, lane, 7)


def test_keyed_sample_count():
    assert [adaptive.keyed_sample_count(k) for k in (1, 2, 3, 7, 12, 30, 47, 118)] == [
        1,
        2,
        3,
        8,
        12,
        30,
        48,
        120,
    ]


def test_a_rounding_of_the_geometry_moves_no_tier(pose):
    """A change of every vertex by about one float32 rounding (what another CPU's or
    build's ray-triangle test may give) leaves the adaptive image as it is, to a pixel or
    two, even where it moves pixels into or out of a tier: before the second pass was
    keyed by pixel, such a pixel gave every later pixel of its tier other samples (34 of
    these 4096 pixels moved past 2/255, the regression suite's threshold, in the fifth of
    these jitters: the suite's capsule_bend case)."""
    V = pose[0]
    spec = SceneSpec().replace(
        render={"width": 64, "height": 64, "spp": 16, "seed": 0}, camera={"path": "fixed"}
    )
    r = _renderer(pose, spec)

    def tiers():
        return np.concatenate(_chosen(r, adaptive.sample_pass(r.mi, r.scene, spp=16, seed=0))[1])

    base, base_tiers = r.render(frame=0).copy(), tiers()
    rng = np.random.default_rng(0)
    eps = 1.2e-7 * float(np.abs(V).max())
    moved, changed = [], 0
    for _ in range(6):
        r.set_positions(V + rng.uniform(-eps, eps, V.shape))
        d = np.abs(r.render(frame=0) - base).max(axis=2)
        moved.append(int((d > 2 / 255).sum()))
        changed += not np.array_equal(tiers(), base_tiers)
    assert max(moved) <= 3, moved
    if not changed:
        pytest.skip("no jitter moved a pixel into or out of a tier on this CPU")


def _means(values, second):
    """A first pass's means for ``values`` (N,) with per-pixel second moments ``second``."""
    m = np.zeros((values.size, 5), dtype=np.float32)
    m[:, :3] = values[:, None]
    m[:, 3] = 1.0
    m[:, 4] = second
    return m


def test_tier_plan():
    """Two tiers: the noisiest quarter of the chosen pixels 2.5x the others' samples,
    ``extra`` on average over the chosen pixels (rounded)."""
    assert adaptive.tier_plan(16, 0.2) == [(pytest.approx(0.05), 30), (pytest.approx(0.15), 12)]
    plan = adaptive.tier_plan(64, 0.2)
    assert [k for _, k in plan] == [118, 47]
    assert sum(s for s, _ in plan) == pytest.approx(0.2)
    for extra in (1, 2, 5, 16, 64, 100):
        (s1, k1), (s2, k2) = adaptive.tier_plan(extra, 0.4)
        assert k1 >= k2 >= 1 and s1 == pytest.approx(0.1) and s2 == pytest.approx(0.3)
        mean = (s1 * k1 + s2 * k2) / 0.4
        assert abs(mean - extra) <= 1.0 + 0.05 * extra
    assert adaptive.tier_plan(0, 0.2) == [] and adaptive.tier_plan(16, 0.0) == []


def test_display_slope_is_the_derivative_of_the_display():
    """The slope of the display transform, interpolated on a log grid: the sRGB curve's
    (12.92 on its linear segment, 1.055/2.4 x^(1/2.4 - 1) above), 0 past the clip."""
    y = np.array([0.0, 1e-7, 1e-3, 0.002, 0.01, 0.1, 0.5, 0.9, 1.5, 3.0])
    got = adaptive.display_slope(y)
    want = np.where(y <= 0.0031308, 12.92, 1.055 / 2.4 * np.maximum(y, 1e-9) ** (1 / 2.4 - 1))
    want[y > 1.0] = 0.0
    assert np.allclose(got, want, rtol=2e-3)
    # a custom display (here, twice the linear value): slope 2 everywhere
    assert np.allclose(adaptive.display_slope(y, lambda v: 2.0 * v), 2.0)
    assert adaptive.display_slope(np.zeros(0)).shape == (0,)


def test_noise_scores_weigh_noise_as_displayed():
    H, W = 20, 30
    v = np.full(H * W, 0.5)
    second = v * v  # no noise
    img = second.reshape(H, W).copy()
    img[8, 12] = 0.5 * 0.5 * 1.5  # one noisy pixel
    s = adaptive.noise_scores(_means(v, img.ravel()), 4, (H, W))
    grid = s.reshape(H, W)
    # the variance of the mean luminance times the squared slope, the largest of each 3x3
    # window (a 3x3 block here), averaged over 5x5: at a pixel, the share of its 5x5 window
    # that the block covers
    want = 0.5 * 0.5 * 0.5 / 4 * adaptive.display_slope(np.array([0.5]))[0] ** 2
    block = np.zeros((H, W))
    block[7:10, 11:14] = 1.0
    dy, dx = np.mgrid[-2:3, -2:3]
    cover = np.zeros((H, W))
    for oy, ox in zip(dy.ravel(), dx.ravel(), strict=True):  # 25 shifts
        cover += np.roll(np.roll(block, oy, axis=0), ox, axis=1)
    assert np.allclose(grid, want * cover / 25.0, rtol=1e-5, atol=1e-12)
    assert np.isclose(grid[8, 12], want * 9 / 25, rtol=1e-5)
    assert np.all(grid[:4] == 0.0) and grid[5:12, 9:16].min() > 0.0
    # the same variance counts more where the display is steeper (a dark row)
    v2 = np.full(H * W, 0.5)
    v2[:W] = 0.02
    s2 = adaptive.noise_scores(_means(v2, v2 * v2 + 1e-4), 4, (H, W)).reshape(H, W)
    assert s2[0].min() > s2[10].max() > 0.0
    # a pixel with a NaN sample counts as noiseless; the others are scored as before
    bad = _means(v, img.ravel())
    bad[0, :] = np.nan
    s_bad = adaptive.noise_scores(bad, 4, (H, W)).reshape(H, W)
    assert np.isfinite(s_bad).all() and np.allclose(s_bad, grid, rtol=1e-5, atol=1e-12)
    assert np.isfinite(adaptive.display_slope(np.array([np.nan, np.inf, -1.0, 0.5]))).all()
    # through the renderer's display (a tone curve), values past its clip count for nothing
    clip = adaptive.noise_scores(_means(v, img.ravel()), 4, (H, W), lambda y: np.minimum(y, 0.4))
    assert np.all(clip == 0.0)


def test_choose_tiers():
    scores = np.array([5.0, 0.0, 9.0, 1.0, 7.0, 3.0, 8.0, 2.0, 6.0, 4.0])
    a, b = adaptive.choose_tiers(scores, [0.2, 0.3])
    assert a.tolist() == [2, 6] and b.tolist() == [0, 4, 8]
    assert all(t.dtype == np.int64 for t in (a, b))
    (every,) = adaptive.choose_tiers(scores, [1.0])
    assert every.tolist() == list(range(10))
    assert [t.size for t in adaptive.choose_tiers(scores, [0.0, 0.0])] == [0, 0]
    # shares past the frame stop at its pixels
    a, b = adaptive.choose_tiers(scores, [0.8, 0.8])
    assert a.size == 8 and b.size == 2 and np.intersect1d(a, b).size == 0


def test_uniform_equivalent():
    assert adaptive.uniform_equivalent(4, adaptive.tier_plan(16, 0.2)) == 8  # 7.3 -> 8
    assert adaptive.uniform_equivalent(16, adaptive.tier_plan(64, 0.2)) == 32  # 29.0 -> 32
    assert adaptive.uniform_equivalent(8, []) == 8
    assert adaptive.uniform_equivalent(1, []) == 1


def test_adaptive_render_combines_the_passes(pose):
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "adaptive_spp": 16})
    r = _renderer(pose, spec)
    img = r.render(frame=0)
    assert r.adaptive and [k for _, k in r.extra_tiers] == [30, 12]
    assert r.extra_spp == pytest.approx(16.5)
    n = SIZE * SIZE
    assert r.extra_tier_pixels == [round(0.05 * n), round(0.2 * n) - round(0.05 * n)]
    assert r.extra_pixels == round(0.2 * n)
    first = adaptive.sample_pass(r.mi, r.scene, spp=4, seed=0)
    scores, (top, rest) = _chosen(r, first)
    # the noisiest tier's pixels are noisier (as displayed) than the other tier's
    assert scores[top].min() >= scores[rest].max()
    want = _combined(r, first, [top, rest])[:, :4]
    raw = r.last.raw.reshape(-1, 4)
    assert np.array_equal(raw, want)
    others = np.setdiff1d(np.arange(n), np.concatenate([top, rest]))
    assert np.array_equal(raw[others], first.means[others, :4])
    assert r.sampling_info() == {
        "spp_used": 4,
        "adaptive_spp_used": [30, 12],
        "adaptive_shares": [pytest.approx(0.05), pytest.approx(0.15)],
        "adaptive_fraction": 0.2,
    }
    # bit-stable: the same frame again, and a new renderer
    again = r.render(frame=0)
    assert np.array_equal(img, again)
    assert np.array_equal(_renderer(pose, spec).render(frame=0), img)


def test_adaptive_converges_to_the_uniform_image(pose):
    """Unbiased: averaged over seeds, the adaptive image is as close to the converged one
    as uniform renders are; and the second pass goes where the first pass alone is noisy
    (its noisiest fifth of the pixels gets at least twice less error)."""
    spec = SceneSpec().replace(render=RAW | {"spp": 1024, "adaptive_spp": 0})
    ref = _renderer(pose, spec).render(frame=0)[..., :3].astype(np.float64)

    def seeds(extra):
        r = _renderer(pose, SceneSpec().replace(render=RAW | extra | {"seed_policy": "frame"}))
        return np.array([r.render(frame=k)[..., :3] for k in range(12)], dtype=np.float64)

    ad = seeds({"spp": 4, "adaptive_spp": 16, "adaptive_fraction": 0.2})
    u4 = seeds({"spp": 4, "adaptive_spp": 0})
    u8 = seeds({"spp": 8, "adaptive_spp": 0})
    # the means over seeds agree with the converged image alike (no bias)
    err_ad = np.abs(ad.mean(axis=0) - ref).mean()
    assert err_ad < 2.0 * np.abs(u8.mean(axis=0) - ref).mean() + 1e-3
    mse_ad = ((ad - ref) ** 2).mean(axis=(0, 3))
    mse_u4 = ((u4 - ref) ** 2).mean(axis=(0, 3))
    worst = mse_u4 >= np.quantile(mse_u4, 0.8)
    assert mse_ad[worst].mean() < 0.5 * mse_u4[worst].mean()
    assert mse_ad.mean() < 0.6 * mse_u4.mean()


def test_guides_come_from_the_first_pass(pose):
    """With studio_direct, the denoiser's albedo and normals are the passes' own: those
    of Mitsuba's aov integrator (the separate pass otherwise), to sampling noise."""
    base = SceneSpec().replace(
        render={"width": SIZE, "height": SIZE, "seed": 0, "spp": 16, "aux_spp": 16}
    )
    fused = _renderer(pose, base)
    fused.render()
    sep = _renderer(pose, base.replace(render={"adaptive_spp": 0}))
    sep.render()
    if not (fused.denoised and sep.denoised):
        pytest.skip(f"OIDN unavailable: {fused.denoise_note}")
    assert fused._fused_guides and not sep._fused_guides
    for name in ("albedo", "normal"):
        a, b = getattr(fused.last, name), getattr(sep.last, name)
        assert a.shape == b.shape == (SIZE, SIZE, 3)
        assert np.abs(a - b).mean() < 0.02, name
        assert np.abs(a - b).max() <= 2.0 + 1e-6
    # the clay subject's albedo is its color where the pixel is covered by it alone
    assert np.isclose(np.median(fused.last.albedo[SIZE // 2, SIZE // 2 - 2 : SIZE // 2 + 2]), 0.8)


def test_guides_are_combined_over_the_passes(pose):
    """The guides of a pixel of a tier are the means of all its samples, the first pass's
    and the tier's, as its beauty is: an edge the second pass sampled more is as sharp in
    the guides the denoiser follows (OIDN takes them as clean: render.aux_clean)."""
    spec = SceneSpec().replace(render={"width": SIZE, "height": SIZE, "seed": 0, "spp": 4})
    r = _renderer(pose, spec)
    r.render(frame=0)
    if not r.denoised:
        pytest.skip(f"OIDN unavailable: {r.denoise_note}")
    assert r._fused_guides and [k for _, k in r.extra_tiers] == [30, 12]
    integrator = r.scene.integrator()
    integrator.guides = True
    try:
        first = adaptive.sample_pass(r.mi, r.scene, spp=4, seed=0, aovs=6)
        want = _combined(r, first, _chosen(r, first)[1], aovs=6)[:, 5:]
    finally:
        integrator.guides = False
    got = np.concatenate([r.last.albedo, r.last.normal], axis=2).reshape(-1, 6)
    assert np.array_equal(got, want)
    # the tiers changed the guides of some pixels (their edges' coverage)
    assert not np.array_equal(got, first.means[:, 5:])


def test_volpath_takes_twice_the_uniform_equivalent(pose):
    """Where volpath renders (here: one bounce of interreflection), every pixel gets what
    the presets took before adaptive sampling: 2 x 8 = 16 for 4 + 16 in 20%."""
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "adaptive_spp": 16, "max_depth": 3})
    r = _renderer(pose, spec)
    assert r.integrator_note.startswith("volpath")
    assert not r.adaptive and r.spp == 16 and r.extra_spp == 0 and r.extra_tiers == []
    assert r.sampling_info() == {
        "spp_used": 16,
        "adaptive_spp_used": [],
        "adaptive_shares": [],
        "adaptive_fraction": 0.0,
    }


def test_adaptive_off(pose):
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "adaptive_spp": 0})
    r = _renderer(pose, spec)
    r.render()
    assert not r.adaptive and r.extra_tiers == [] and r.extra_pixels == 0
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "adaptive_fraction": 0.0})
    assert not _renderer(pose, spec).adaptive


SCALAR = """
import logging, sys
logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="%(message)s")
import logging

import numpy as np
from harness.render.mitsuba_backend import MitsubaRenderer, single_part
from harness.render.scene import SceneSpec
from harness.render.variant import init_mitsuba
mi, choice = init_mitsuba("scalar_rgb")
spec = SceneSpec().replace(render={"width": 8, "height": 8, "denoise": False})
V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=float)
F = np.array([[0, 1, 2]])
r = MitsubaRenderer(spec=spec, parts=[single_part(F, 3, color=(0.8, 0.8, 0.8))], extent=V,
                    variant="scalar_rgb")
print("RESULT", r.adaptive, r.spp, r.extra_tiers)
"""


def test_scalar_variant_takes_the_uniform_equivalent():
    """scalar_rgb has no studio_direct (and no wavefronts): its volpath renders every pixel
    at twice the power of two at or above the adaptive render's mean samples (4 + 30 x 0.05
    + 12 x 0.15 = 7.3 -> 8 -> 16), and says so."""
    import subprocess
    import sys

    out = subprocess.run(
        [sys.executable, "-c", SCALAR], capture_output=True, text=True, timeout=300
    )
    if "RESULT" not in out.stdout:
        pytest.skip(f"scalar_rgb unavailable here: {out.stderr.strip()[-300:]}")
    assert "RESULT False 16 []" in out.stdout
    assert "adaptive sampling needs studio_direct" in out.stdout


def test_any_sample_count_is_bit_stable(pose, caplog):
    """The passes sum each pixel's samples in one order, so counts that are not powers of
    two (which Mitsuba's film adds in no fixed order) give the same bits, unwarned."""
    spec = SceneSpec().replace(render=RAW | {"spp": 9, "adaptive_spp": 14})
    with caplog.at_level(logging.WARNING, logger="harness.render.mitsuba_backend"):
        r = _renderer(pose, spec)
    assert not any("power of two" in m for m in caplog.messages)
    a = r.render(frame=0)
    # tiers of 25 and 10, the keyed sampler's 10 rounded to a grid of 3 x 4
    assert r.spp == 9 and [k for _, k in r.extra_tiers] == [25, 12]
    for _ in range(3):
        assert np.array_equal(r.render(frame=0), a)


def test_a_large_pass_goes_in_wavefronts(pose, monkeypatch):
    """Past MAX_LANES samples a pass goes in wavefronts of whole pixels, each seeded apart:
    the first wavefront is the one-wavefront pass's, the others are new samples of the same
    pixels (no two wavefronts share sequences), and the whole is still bit-stable."""
    spec = SceneSpec().replace(render=RAW | {"spp": 8, "adaptive_spp": 0})
    r = _renderer(pose, spec)
    r.render()
    whole = adaptive.sample_pass(r.mi, r.scene, spp=8, seed=3).means
    n = SIZE * SIZE
    monkeypatch.setattr(adaptive, "MAX_LANES", 8 * (n // 3 + 1))  # three wavefronts
    split = adaptive.sample_pass(r.mi, r.scene, spp=8, seed=3).means
    assert np.array_equal(adaptive.sample_pass(r.mi, r.scene, spp=8, seed=3).means, split)
    first = n // 3 + 1
    assert np.array_equal(split[:first], whole[:first])
    rest = slice(first, n)
    assert not np.array_equal(split[rest], whole[rest])
    # the same pixels' light, within sampling noise
    assert abs(float(split[rest, :3].mean() - whole[rest, :3].mean())) < 0.01
    # a subset goes in wavefronts too
    px = np.arange(0, n, 2, dtype=np.int64)
    sub = adaptive.sample_pass(r.mi, r.scene, spp=8, seed=5, pixels=px).means
    assert sub.shape == (px.size, 5) and np.isfinite(sub).all()


def test_the_same_bits_on_one_thread(pose):
    """Each pixel's samples are summed by one thread in one order: Dr.Jit's thread count
    does not change the image (the first pass, the choice of pixels, the second pass)."""
    import drjit as dr

    spec = SceneSpec().replace(render=RAW | {"spp": 4, "adaptive_spp": 16})
    r = _renderer(pose, spec)
    before = dr.thread_count()
    a = r.render(frame=0)
    try:
        dr.set_thread_count(1)
        b = r.render(frame=0)
    finally:
        dr.set_thread_count(before)
    assert before >= 1
    assert np.array_equal(a, b)


def test_samples_text():
    """The line ``smear render`` and ``smear bench --render`` print about the samples."""
    from harness.render.pipeline import samples_text

    info = {
        "spp_used": 4,
        "adaptive_spp_used": [30, 12],
        "adaptive_shares": [0.05, 0.15],
        "adaptive_fraction": 0.2,
    }
    assert samples_text(info) == "4 spp + 30 in the noisiest 5% of pixels and 12 in the next 15%"
    flat = {"spp_used": 16, "adaptive_spp_used": [], "adaptive_shares": [], "adaptive_fraction": 0}
    assert samples_text(flat) == "16 spp"
