"""Adaptive sampling: every pixel gets ``render.spp`` samples, the noisiest pixels more.

Most of a studio frame is backdrop, whose light varies slowly and which the denoiser
cleans from a few samples; the noise that is left after denoising is on the subject (its
soft shadows, the terminator, the textures) and in the subject's shadows on the floor.
:func:`render_adaptive` renders the frame in two passes of the scene's own integrator:

1. **every pixel**, ``spp`` samples (within a wavefront, the samples :func:`mitsuba.render`
   takes: the same sampler, seed, positions and ray differentials; see
   :func:`sample_pass`), keeping each pixel's mean and the mean of its luminance squared;
2. the share ``fraction`` of the pixels whose estimated *relative* noise is largest (the
   variance of the pixel's mean over its squared luminance, ``var / (Y^2 + eps)``, averaged
   over a 5x5 window so that a noisy region is chosen whole, not its brightest samples),
   ``extra`` samples more each, from a sampler seeded apart; their mean is combined with
   the first pass's by sample count.

Both passes build wavefronts of exactly the pixels they sample (the second one's rays are
built for its pixels only), so the second costs about ``fraction * extra / spp`` of the
first, more where the chosen pixels are the subject's (whose rays cost more than the
backdrop's). Each pixel's samples are summed in one fixed order (``drjit.block_sum`` of
consecutive lanes), so the same input gives the same bits, as a render whose sample count
is a power of two does.

Measured on the Knight frame of ``smear bench --quality`` (512x512, denoised, against its
4096-spp reference; README, *Quality presets*): 4 spp + 16 on 20% of the pixels (the
``default`` preset) 42.6 dB with 0.70-0.74 s of rendering, where 16 spp everywhere scored
43.0 dB in 0.9-1.1 s; 16 spp + 64 on 20% (``final``) 47.7 dB in 2.5-3.5 s, where 64
everywhere scored 47.9 dB in 3.6-3.9 s.
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Rec. 709 luminance of linear RGB (the noise estimate's).
LUMINANCE = (0.2126, 0.7152, 0.0722)
#: Side of the window the relative noise is averaged over, in pixels.
WINDOW = 5
#: The noise estimate's floor, as a share of the frame's mean luminance: below it a dark
#: pixel's relative noise does not grow without bound.
DARK_FLOOR = 0.05
#: Seed offset of the second pass (its samples are apart from the first pass's).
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
    Over a subset of pixels the sampler's sequences are those of the subset's own
    wavefronts. ``aovs`` is the number of extra channels the integrator returns (as its
    third result) to average too.
    """
    sensor = scene.sensors()[0]
    sampler = sensor.sampler().clone()
    sampler.set_sample_count(int(spp))
    k = int(sampler.sample_count())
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
        chunk_seed = (int(seed) + c * CHUNK_SEED) & 0xFFFFFFFF
        out[start:stop] = _wavefront(mi, scene, sampler, k, chunk_seed, start, stop, part, aovs)
    # Dr.Jit keeps freed buffers for reuse; the next pass's wavefronts have other sizes, so
    # give them back (smear bench --render's peak: 507 MB without, 500 MB with, at 2^19
    # lanes)
    import drjit as dr

    dr.flush_malloc_cache()
    return PassResult(out, k)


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
    sampler.set_samples_per_wavefront(k)
    sampler.seed(seed, n * k)
    lane = dr.arange(mi.UInt32, n * k)
    if k & (k - 1) == 0:
        idx = lane >> int(math.log2(k))
    else:
        idx = lane // dr.opaque(mi.UInt32, k)
    if pixels is not None:
        idx = dr.gather(mi.UInt32, mi.UInt32(pixels), idx)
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


def noisy_pixels(
    means: NDArray[np.float32], spp: int, shape: tuple[int, int], fraction: float
) -> NDArray[np.int64]:
    """Flat indices (sorted) of the ``fraction`` of the pixels whose estimated relative
    noise (module notes) is largest, from a first pass's :attr:`PassResult.means`."""
    from scipy.ndimage import uniform_filter

    H, W = shape
    count = round(float(fraction) * H * W)
    if count <= 0:
        return np.zeros(0, dtype=np.int64)
    if count >= H * W:
        return np.arange(H * W, dtype=np.int64)
    lum = means[:, :3].astype(np.float64) @ np.asarray(LUMINANCE)
    var = np.maximum(means[:, 4] - lum * lum, 0.0) / max(int(spp), 1)
    floor = (DARK_FLOOR * float(np.mean(np.abs(lum)))) ** 2 + 1e-30
    rel = var / (lum * lum + floor)
    est = uniform_filter(rel.reshape(H, W), WINDOW, mode="nearest").ravel()
    top = np.argpartition(-est, count - 1)[:count]
    return np.sort(top).astype(np.int64)


@dataclass
class AdaptiveFrame:
    """A frame of :func:`render_adaptive`: ``rgba`` ``(H,W,4)`` float32, the first pass's
    AOVs ``(H,W,aovs)`` (or None), the second pass's pixels, and the samples taken."""

    rgba: NDArray[np.float32]
    aovs: NDArray[np.float32] | None
    pixels: NDArray[np.int64]
    spp: int
    extra_spp: int
    second_seconds: float = 0.0  # the second pass's (and the choice of its pixels')


def render_adaptive(
    mi: Any,
    scene: Any,
    *,
    spp: int,
    extra_spp: int,
    fraction: float,
    seed: int,
    aovs: int = 0,
) -> AdaptiveFrame:
    """The two passes of the module notes, combined: ``(H,W,4)`` linear RGBA."""
    film = scene.sensors()[0].film()
    W, H = (int(v) for v in film.crop_size())
    first = sample_pass(mi, scene, spp=spp, seed=seed, aovs=aovs)
    t0 = time.perf_counter()
    rgba = first.means[:, :4].copy()
    pixels = noisy_pixels(first.means, first.spp, (H, W), fraction)
    k = 0
    if pixels.size and extra_spp > 0:
        second = sample_pass(mi, scene, spp=extra_spp, seed=int(seed) + EXTRA_SEED, pixels=pixels)
        k = second.spp
        a, b = np.float32(first.spp), np.float32(k)
        rgba[pixels] = (a * rgba[pixels] + b * second.means[:, :4]) / (a + b)
    aux = first.means[:, 5:].reshape(H, W, aovs) if aovs else None
    return AdaptiveFrame(rgba.reshape(H, W, 4), aux, pixels, first.spp, k, time.perf_counter() - t0)


def uniform_equivalent(spp: int, extra_spp: int, fraction: float) -> int:
    """The power of two at or above the mean samples per pixel of an adaptive render: what
    a renderer that cannot sample adaptively (the ``scalar_rgb`` variant) takes instead."""
    mean = int(spp) + int(extra_spp) * float(fraction)
    return 1 << max(0, math.ceil(math.log2(max(mean, 1.0))))
