"""Adaptive sampling: every pixel gets ``render.spp`` samples, the noisiest pixels more.

Most of a studio frame is backdrop, whose light varies slowly and which the denoiser
cleans from a few samples; the noise that is left after denoising is on the subject (its
soft shadows, the terminator, the textures), in the subject's shadows on the floor, and
along edges, where the denoiser keeps what the guides show as detail. On the Knight frame
of ``smear bench --quality`` (default preset, denoised, against its 4096-spp reference,
errors of the sRGB values) 1% of the pixels held 69% of the squared error, nearly all of
them on edges of dark parts. :func:`render_adaptive` renders the frame in passes of the
scene's own integrator:

1. **every pixel**, ``spp`` samples (within a wavefront, the samples :func:`mitsuba.render`
   takes: the same sampler, seed, positions and ray differentials; see
   :func:`sample_pass`), keeping each pixel's mean and the mean of its luminance squared;
2. the share ``fraction`` of the pixels whose estimated noise *as displayed* is largest
   (:func:`noise_scores`: the variance of the pixel's mean luminance times the squared
   slope of the display transform there, exposure, tone curve and sRGB encoding, so that
   the noise of a dark part counts as much as it shows; each pixel takes the largest
   value of its 3x3 window, so that an edge a pixel's few samples missed is still chosen,
   then the mean of those over its 5x5 window)
   get more samples, in two tiers (:func:`tier_plan`): the noisiest quarter of them 2.5
   times as many as the others, ``extra`` on average (30 and 12 for 16), each tier from a
   sampler seeded apart; each pixel's means are combined by sample count, the
   integrator's AOVs (the denoiser's guides) as its beauty: where the second pass
   sampled an edge more, the guides the denoiser follows show it as the beauty does
   (on the Knight frame of ``smear bench --quality``, default preset: 42.89 dB against
   42.83 with the first pass's guides, and 42.67 against 42.47 with the guides taken as
   clean, ``render.aux_clean``; one-off script, 2026-12-24).

Two tiers stand for an allocation in proportion to each pixel's noise, which minimizes the
summed variance for a given number of samples (Neyman's allocation); more tiers each cost
their own wavefronts (about 10 ms each). Measured with one-off scripts (2026-12-24, 4 spp
first; PSNR against references of 4096 spp at 512x512 and 1024 spp at 320x320, OIDN
``high``), with about the same mean samples as one tier of 16 in 20% chosen by relative
noise averaged over 5x5 (what came before): the Knight frame of the bench 43.28 dB
against 42.56, Knight frames 12 and 45 42.30 and 43.16 against 41.65 and 42.51, the
built-in capsule (smooth, far above the others) 51.50 against 51.60. Taking the 5x5 window's
largest value instead of the 3x3 one's averaged over 5x5 scored about the same but left
plateaus of equal scores: with the vertices jittered by 1e-6 (the regression suite's proxy
for another machine's rounding, 64x64, 16 spp) 16-24 pixels of the thrown object changed
by more than 2/255, where the 3x3-then-5x5 scores change 1-2 (eight jitters).

Every pass builds wavefronts of exactly the pixels it samples (the later ones' rays are
built for their pixels only), so a tier costs about ``share * k / spp`` of the first pass,
more where its pixels are the subject's (whose rays cost about twice the backdrop's). Each
pixel's samples are summed in one fixed order (``drjit.block_sum`` of consecutive lanes),
so the same input gives the same bits, as a render whose sample count is a power of two
does.

The later passes sample with :class:`PixelKeyedSampler` (correlated multi-jitter, as
Mitsuba's ``multijitter``, whatever ``render.sampler`` says) so that a pixel's samples do
not depend on which other pixels its tier holds: with Mitsuba's samplers, seeded by
wavefront lane, a pixel that joined or left a tier gave every later pixel of the tier
other samples. Under the regression suite's proxy for another machine's rounding (every
vertex moved by up to one float32 rounding, 1.2e-7 of the largest coordinate, four
jitters per case, then eight, 64x64 images; one-off script, 2026-12-24) up to 84 of a
Knight turntable view's 4096 pixels and 34 of the capsule's moved past 2/255 that way
(the suite fails a case past 20); keyed by pixel, at most 2 of any case's of the 9; with
1e-6 (ten roundings) 152 of the thrown object's then, at most 6 now. The Knight frame
of ``smear bench --quality`` scores 42.65 dB with it against 42.67 (one-off script).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Rec. 709 luminance of linear RGB (the noise estimate's).
LUMINANCE = (0.2126, 0.7152, 0.0722)
#: Side of the window over which a pixel first takes the largest noise of its neighbours
#: (an edge that a pixel's few samples missed is still chosen), then of the window over
#: which those values are averaged (so that the scores have no plateaus: a tier's border
#: then moves by a pixel or two, not by a whole block, when the geometry moves by a
#: rounding error), in pixels.
PEAK_WINDOW = 3
WINDOW = 5
#: Share of the chosen pixels (the noisiest) in the first tier of the second pass ...
TOP_SHARE = 0.25
#: ... and how many times the other tier's samples each of them gets.
TOP_RATIO = 2.5
#: Luminances at which the display transform's slope is computed (:func:`display_slope`),
#: and the smallest of them.
SLOPE_GRID = 256
SLOPE_FLOOR = 1e-6
#: Seed offset of the later passes (tier ``t`` at ``seed + (t + 1) * EXTRA_SEED``: their
#: samples are apart from the first pass's and from each other's).
EXTRA_SEED = 0x9E3779B9
#: Seed offset between the wavefronts of one pass (odd, so that no two of 2^32 coincide).
CHUNK_SEED = 0x85EBCA6B
#: Samples per wavefront. A wavefront holds its per-sample values (4 bytes per sample and
#: channel: 5, and 6 more with the guides) and, in Dr.Jit's LLVM backend, the rays it
#: traces. The peak resident memory of ``smear bench --render`` (24 frames of 512x512 with
#: the default preset) was 549 MB with one wavefront of 2^20 samples, 500 MB with 2^19 (and
#: the cache flushed), 492-494 MB with 2^18 (482 MB with one uniform 16-spp pass), and
#: 518-538 MB with the second pass in wavefronts of 2^19. Each more wavefront costs about
#: 5 ms, so a wavefront takes at least one sample per pixel of the film: a 1024x1024
#: ``final`` frame of the Knight (2^20 then) rendered in 7.9-10.4 s with a 983 MB peak,
#: against 7.8-9.1 s and 1009-1011 MB with 2^21 and 8.4-8.6 s and 1033 MB with 2^18 (one-off
#: script, two warm frames per run, three, three and one runs: within this machine's noise).
MAX_LANES = 1 << 18


@dataclass
class PassResult:
    """The per-pixel means of one sample pass (``(N,C)`` float32, C: R, G, B, alpha, then
    the mean luminance squared, then the integrator's AOVs if asked for)."""

    means: NDArray[np.float32]
    spp: int  # samples per pixel taken (the sampler may round the count)


def sample_pass(
    mi: Any,
    scene: Any,
    *,
    spp: int,
    seed: int,
    pixels: NDArray[np.int64] | None = None,
    aovs: int = 0,
) -> PassResult:
    """``spp`` samples of the scene's integrator in each of ``pixels`` (flat indices into
    the film, row-major; default every pixel), their means per pixel.

    The samples are those :func:`mitsuba.render` takes for the whole film with the same
    ``seed`` and ``spp`` (the sensor's sampler type, positions jittered in the pixel, ray
    differentials scaled by ``1/sqrt(spp)``) where the pass fits one wavefront of
    :data:`MAX_LANES` samples (or the film's pixel count, if larger); a larger one goes in
    wavefronts of whole pixels, each seeded apart (so that no two share their sequences).
    Over a subset of pixels the samples are :class:`PixelKeyedSampler`'s (of
    :func:`keyed_sample_count` samples per pixel): each pixel's depend on the pixel and
    ``seed`` alone, not on the others of the subset nor on its wavefront. ``aovs`` is the
    number of extra channels the integrator returns (as its third result) to average too.
    """
    sensor = scene.sensors()[0]
    sampler = None
    if pixels is None:
        sampler = sensor.sampler().clone()
        sampler.set_sample_count(int(spp))
        k = int(sampler.sample_count())
    else:
        k = keyed_sample_count(spp)
    film = sensor.film()
    W, H = (int(v) for v in film.crop_size())
    n = W * H if pixels is None else int(pixels.size)
    out = np.empty((n, 5 + aovs), dtype=np.float32)
    # pixels per wavefront: MAX_LANES samples, or one per pixel of the film if that is more
    # (a larger frame holds larger buffers anyway)
    step = max(1, max(MAX_LANES, W * H) // k)
    for c, start in enumerate(range(0, n, step)):  # a loop over wavefronts (a few)
        stop = min(n, start + step)
        part = None if pixels is None else np.asarray(pixels[start:stop], dtype=np.uint32)
        # a subset's samples are keyed by pixel, whatever wavefront the pixel falls in
        chunk_seed = (int(seed) + (c * CHUNK_SEED if pixels is None else 0)) & 0xFFFFFFFF
        out[start:stop] = _wavefront(mi, scene, sampler, k, chunk_seed, start, stop, part, aovs)
    # Dr.Jit keeps freed buffers for reuse; the next pass's wavefronts have other sizes, so
    # give them back (smear bench --render's peak: 507 MB without, 500 MB with, at 2^19
    # lanes)
    import drjit as dr

    dr.flush_malloc_cache()
    return PassResult(out, k)


def keyed_sample_count(spp: int) -> int:
    """The samples per pixel :class:`PixelKeyedSampler` takes for ``spp``: the smallest
    grid of ``rx x ry`` cells at or above it, ``ry = isqrt(spp)`` (the rounding of
    Mitsuba's ``multijitter``: 30 and 12 stay, 118 and 47 become 120 and 48)."""
    k = max(1, int(spp))
    ry = math.isqrt(k)
    return -(-k // ry) * ry


class PixelKeyedSampler:
    """Correlated multi-jittered samples (Kensler, "Correlated Multi-Jittered Sampling",
    Pixar Technical Memo 13-01, 2013; what Mitsuba's ``multijitter`` computes) whose every
    value is a function of the seed, the pixel, the sample's index in the pixel and the
    dimension alone, not of the sample's place in the wavefront.

    A pass over a subset of the pixels lays their samples out one after the other, so
    with a sampler seeded by wavefront lane (Mitsuba's) a pixel that joins or leaves the
    subset would give every later pixel other samples: a change of the geometry by one
    float32 rounding moved up to 84 of the 4096 pixels of a 64x64 regression image by
    more than 2/255 that way (one-off script, 2026-12-24). Here pixel ``p``'s permutation
    key is ``tea(seed, p)`` and its sample ``j``'s jitter stream is PCG32 seeded with
    ``tea(key, j)``; dimension ``d`` permutes the ``k = rx * ry`` samples by Kensler's
    ``permute`` with the seed ``key + d`` (:func:`keyed_sample_count`). In 2D, sample
    ``s`` (after the permutation) takes cell ``(s mod rx, s div rx)`` of the ``rx x ry``
    grid and, within it, the substratum that the permutations of its column and row give,
    so that each axis alone is stratified in ``k`` as well (the N-rooks property).

    Only the methods :class:`harness.render.integrator.StudioDirect` and
    :func:`_wavefront` call (``next_1d``, ``next_2d``) exist: it is not a Mitsuba plugin.
    """

    def __init__(self, mi: Any, seed: int, pixel: Any, sample: Any, k: int) -> None:
        if keyed_sample_count(k) != k:
            raise ValueError(f"{k} samples per pixel is not a grid (keyed_sample_count)")
        self.mi, self.k = mi, int(k)
        self.ry = math.isqrt(self.k)
        self.rx = self.k // self.ry
        self.sample = sample
        self.key = mi.sample_tea_32(mi.UInt32(int(seed) & 0xFFFFFFFF), pixel)[0]
        v0, v1 = mi.sample_tea_32(self.key, sample)
        self.rng = mi.PCG32()
        self.rng.seed(mi.UInt64(v0), mi.UInt64(v1))  # seed(): no offset by lane
        self.dimension = 0

    def _next_seed(self) -> Any:
        seed = self.key + self.dimension
        self.dimension += 1
        return seed

    def next_1d(self, active: Any = True) -> Any:
        mi = self.mi
        seed = self._next_seed()
        p = mi.permute_kensler(self.sample, self.k, seed * 0x45FBE943, active)
        return (mi.Float(p) + self.rng.next_float32(active)) * (1.0 / self.k)

    def next_2d(self, active: Any = True) -> Any:
        mi = self.mi
        rx, ry = self.rx, self.ry
        seed = self._next_seed()
        s = mi.permute_kensler(self.sample, self.k, seed * 0x51633E2D, active)
        y = s // rx
        x = s - y * rx
        sx = mi.permute_kensler(x, rx, seed * 0x68BC21EB, active)
        sy = mi.permute_kensler(y, ry, seed * 0x02E5BE93, active)
        jx, jy = self.rng.next_float32(active), self.rng.next_float32(active)
        return mi.Point2f(
            (mi.Float(x) + (mi.Float(sy) + jx) * (1.0 / ry)) * (1.0 / rx),
            (mi.Float(y) + (mi.Float(sx) + jy) * (1.0 / rx)) * (1.0 / ry),
        )


def _wavefront(
    mi: Any,
    scene: Any,
    sampler: Any,
    k: int,
    seed: int,
    start: int,
    stop: int,
    pixels: NDArray[np.uint32] | None,
    aovs: int,
) -> NDArray[np.float32]:
    """The means of ``k`` samples in each pixel of one wavefront: the pixels ``start`` to
    ``stop`` of the film (``pixels`` None) or ``pixels`` themselves."""
    import drjit as dr

    sensor = scene.sensors()[0]
    film = sensor.film()
    W, H = (int(v) for v in film.crop_size())
    ox, oy = (int(v) for v in film.crop_offset())
    n = stop - start
    if sampler is not None:
        sampler.set_samples_per_wavefront(k)
        sampler.seed(seed, n * k)
    lane = dr.arange(mi.UInt32, n * k)
    if k & (k - 1) == 0:
        idx = lane >> int(math.log2(k))
    else:
        idx = lane // dr.opaque(mi.UInt32, k)
    if pixels is not None:
        j = lane - idx * k  # the sample's index in its pixel
        idx = dr.gather(mi.UInt32, mi.UInt32(pixels), idx)
        sampler = PixelKeyedSampler(mi, seed, idx, j, k)
    elif start:
        idx += start
    py = idx // W
    px = idx - py * W
    pos = mi.Vector2f(mi.Float(px + ox), mi.Float(py + oy)) + sampler.next_2d()
    scale = mi.ScalarVector2f(1.0 / W, 1.0 / H)
    offset = -mi.ScalarVector2f(ox, oy) * scale
    adjusted = dr.fma(pos, scale, offset)
    aperture = sampler.next_2d() if sensor.needs_aperture_sample() else mi.Point2f(0.5)
    when = mi.Float(sensor.shutter_open())
    if sensor.shutter_open_time() > 0:
        when += sampler.next_1d() * sensor.shutter_open_time()
    ray, weight = sensor.sample_ray_differential(
        time=when, sample1=0.0, sample2=adjusted, sample3=aperture
    )
    ray.scale_differential(1.0 / math.sqrt(k))
    L, valid, extra = scene.integrator().sample(scene, sampler, ray, None, mi.Bool(True))
    L = L * weight
    lum = LUMINANCE[0] * L[0] + LUMINANCE[1] * L[1] + LUMINANCE[2] * L[2]
    channels = [L[0], L[1], L[2], dr.select(valid, 1.0, 0.0), lum * lum]
    channels += list(extra)[:aovs]
    if len(channels) != 5 + aovs:
        raise RuntimeError(f"the integrator returned {len(channels) - 5} AOVs, expected {aovs}")
    # every channel one value per sample (a constant one, e.g. an alpha of 1 where the sky
    # is seen, comes back as a single value)
    zero = dr.zeros(mi.Float, n * k)
    channels = [mi.Float(c) + zero if dr.width(c) != n * k else mi.Float(c) for c in channels]
    dr.eval(*channels)  # one kernel for every channel
    sums = [dr.block_sum(c, k) for c in channels]
    dr.eval(*sums)
    means = np.stack([np.asarray(s, dtype=np.float32) for s in sums], axis=1)
    means *= np.float32(1.0 / k)
    return means


def tier_plan(extra_spp: int, fraction: float) -> list[tuple[float, int]]:
    """The second pass's tiers, ``(share of the frame, samples per pixel)``, noisiest first:
    the noisiest :data:`TOP_SHARE` of the ``fraction`` of the pixels chosen get
    :data:`TOP_RATIO` times the samples of the others, ``extra_spp`` on average over the
    chosen pixels, rounded (30 and 12 for 16 in 20%: 5% of the frame and 15%). Empty
    without a second pass."""
    extra, share = int(extra_spp), float(fraction)
    if extra <= 0 or share <= 0.0:
        return []
    low = max(1, round(extra / (TOP_SHARE * TOP_RATIO + 1.0 - TOP_SHARE)))
    high = max(low, round(TOP_RATIO * low))
    return [(share * TOP_SHARE, high), (share * (1.0 - TOP_SHARE), low)]


def _srgb_of_linear(y: NDArray[np.float64]) -> NDArray[np.float64]:
    from harness.render.images import linear_to_srgb

    return np.asarray(linear_to_srgb(np.clip(y, 0.0, 1.0)), dtype=np.float64)


def display_slope(
    lum: NDArray[np.float64], display: Callable[[NDArray[Any]], NDArray[Any]] | None = None
) -> NDArray[np.float64]:
    """``dD/dY``: how fast the displayed value ``D`` (``display``: linear luminance to the
    encoded value in [0, 1], the renderer's exposure, tone curve and sRGB encoding; default
    the sRGB encoding of ``Y`` clipped to [0, 1]) changes with the linear luminance.

    The slope is a central difference of relative step 1e-3 on :data:`SLOPE_GRID`
    luminances log-spaced from :data:`SLOPE_FLOOR` to the largest of ``lum``, interpolated
    linearly in ``log Y`` (below the floor, the floor's): ``display`` runs on the grid
    only, and the grid's index of a luminance is its logarithm's (4-5 ms for the 262,144
    pixels of a 512x512 frame, against 20-30 ms for ``display`` at every pixel and 13 ms
    for :func:`numpy.interp`'s search)."""
    f = _srgb_of_linear if display is None else display
    y = np.nan_to_num(np.asarray(lum, dtype=np.float64), nan=0.0, posinf=0.0, neginf=0.0)
    y = np.maximum(y, SLOPE_FLOOR)
    n = SLOPE_GRID
    top = max(float(y.max()) if y.size else 0.0, 10.0 * SLOPE_FLOOR)
    grid = np.geomspace(SLOPE_FLOOR, top, n)
    h = 1e-3 * grid
    d = np.asarray(f(np.concatenate([grid + h, grid - h])), dtype=np.float64)
    slope = np.abs(d[:n] - d[n:]) / (2.0 * h)
    u = np.log(y)
    u -= math.log(SLOPE_FLOOR)
    u *= (n - 1) / math.log(top / SLOPE_FLOOR)
    np.clip(u, 0.0, n - 1.0, out=u)
    i = np.minimum(u.astype(np.int64), n - 2)
    u -= i  # the fraction past grid point i
    return np.asarray(slope[i] + u * (slope[i + 1] - slope[i]), dtype=np.float64)


def noise_scores(
    means: NDArray[np.float32],
    spp: int,
    shape: tuple[int, int],
    display: Callable[[NDArray[Any]], NDArray[Any]] | None = None,
) -> NDArray[np.float64]:
    """Each pixel's estimated noise as displayed (module notes), from a first pass's
    :attr:`PassResult.means`: the variance of its mean luminance times the squared slope
    of the display transform there (:func:`display_slope`), the largest over the
    :data:`PEAK_WINDOW`-wide window around each pixel, averaged over the :data:`WINDOW`-wide
    one. ``(H*W,)`` float64. A pixel whose samples are not finite (a NaN from the
    integrator) counts as noiseless: more samples would not mend it."""
    from scipy.ndimage import maximum_filter, uniform_filter

    H, W = shape
    lum = means[:, :3].astype(np.float64) @ np.asarray(LUMINANCE)
    var = np.maximum(means[:, 4] - lum * lum, 0.0) / max(int(spp), 1)
    shown = var * display_slope(lum, display) ** 2
    shown[~np.isfinite(shown)] = 0.0
    peak = maximum_filter(shown.reshape(H, W), PEAK_WINDOW, mode="nearest")
    return np.asarray(uniform_filter(peak, WINDOW, mode="nearest").ravel())


def choose_tiers(scores: NDArray[np.float64], shares: list[float]) -> list[NDArray[np.int64]]:
    """The pixels of each tier (flat indices, sorted): the ``shares[0]`` of the pixels with
    the largest ``scores``, then the next ``shares[1]``, and so on (tier boundaries at the
    rounded cumulative shares, within the frame)."""
    n = int(scores.size)
    bounds = [min(n, max(0, round(float(s) * n))) for s in np.cumsum(shares)]
    total = bounds[-1] if bounds else 0
    if total <= 0:
        return [np.zeros(0, dtype=np.int64) for _ in shares]
    neg = -np.asarray(scores, dtype=np.float64)
    top = np.arange(n) if total >= n else np.argpartition(neg, total - 1)[:total]
    top = top[np.argsort(neg[top], kind="stable")]  # noisiest first
    out, start = [], 0
    for stop in bounds:
        out.append(np.sort(top[start:stop]).astype(np.int64))
        start = max(start, stop)
    return out


@dataclass
class AdaptiveFrame:
    """A frame of :func:`render_adaptive`: ``rgba`` ``(H,W,4)`` float32, the first pass's
    AOVs ``(H,W,aovs)`` (or None), each tier's pixels and samples, and the first pass's
    samples."""

    rgba: NDArray[np.float32]
    aovs: NDArray[np.float32] | None
    tiers: list[tuple[NDArray[np.int64], int]]
    spp: int
    second_seconds: float = 0.0  # the later passes' (and the choice of their pixels')


def render_adaptive(
    mi: Any,
    scene: Any,
    *,
    spp: int,
    tiers: list[tuple[float, int]],
    seed: int,
    aovs: int = 0,
    display: Callable[[NDArray[Any]], NDArray[Any]] | None = None,
) -> AdaptiveFrame:
    """The passes of the module notes, combined: ``(H,W,4)`` linear RGBA. ``tiers`` are
    ``(share of the frame, samples)``, noisiest first (:func:`tier_plan`); ``display``
    maps linear luminance to the displayed value (:func:`display_slope`)."""
    film = scene.sensors()[0].film()
    W, H = (int(v) for v in film.crop_size())
    first = sample_pass(mi, scene, spp=spp, seed=seed, aovs=aovs)
    t0 = time.perf_counter()
    acc = first.means  # every channel, combined in place by sample count below
    done: list[tuple[NDArray[np.int64], int]] = []
    wanted = [(share, int(k)) for share, k in tiers if int(k) > 0 and share > 0]
    if wanted:
        scores = noise_scores(first.means, first.spp, (H, W), display)
        chosen = choose_tiers(scores, [share for share, _ in wanted])
        a = np.float32(first.spp)
        for t, (pixels, (_, k)) in enumerate(zip(chosen, wanted, strict=True)):
            if not pixels.size:
                continue
            tier_seed = (int(seed) + (t + 1) * EXTRA_SEED) & 0xFFFFFFFF
            more = sample_pass(mi, scene, spp=k, seed=tier_seed, pixels=pixels, aovs=aovs)
            b = np.float32(more.spp)
            acc[pixels] = (a * acc[pixels] + b * more.means) / (a + b)
            done.append((pixels, more.spp))
    rgba = np.ascontiguousarray(acc[:, :4]).reshape(H, W, 4)
    aux = np.ascontiguousarray(acc[:, 5:]).reshape(H, W, aovs) if aovs else None
    return AdaptiveFrame(rgba, aux, done, first.spp, time.perf_counter() - t0)


def uniform_equivalent(spp: int, tiers: list[tuple[float, int]]) -> int:
    """The power of two at or above the mean samples per pixel of an adaptive render
    (``tiers`` as :func:`tier_plan` gives them): what a renderer that cannot sample
    adaptively (the ``scalar_rgb`` variant) takes instead."""
    mean = int(spp) + sum(float(share) * int(k) for share, k in tiers)
    return 1 << max(0, math.ceil(math.log2(max(mean, 1.0))))
