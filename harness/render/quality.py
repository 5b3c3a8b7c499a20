"""Quality presets: ``draft``, ``default``, ``final``.

A preset sets the sampling and denoising keys of ``[render]`` and a resolution default;
everything else of the scene stays as configured. Measured PSNR and seconds of each preset
(``smear bench --quality``) are in the README.

=======  ==============================  =======  =============  ==========  ============
preset   spp (+ adaptive, on average)    aux_spp  denoise        resolution  figure scale
=======  ==============================  =======  =============  ==========  ============
draft    4                               1        yes, ``fast``  256         0.5
default  4 + 16 on the noisiest 20%      (fused)  yes, ``fast``  512         1
final    16 + 64 on the noisiest 20%     (fused)  yes, ``high``  1024        2 (>= 1024)
=======  ==============================  =======  =============  ==========  ============

``+ N on the noisiest P%``: adaptive sampling (:mod:`harness.render.adaptive`), a second
pass for the pixels whose estimated noise as displayed is largest after the first pass,
in two tiers: the noisiest quarter of them 2.5 times the others' samples, ``N`` on
average (30 and 12 for 16; 120 and 48 for 64, as the multijitter sampler rounds 118
and 47).
``(fused)``: with ``studio_direct`` the denoiser's albedo and normals come from the first
pass's own samples (and the second pass's, where it samples), not from a pass of their
own (``aux_spp`` is then not used; it is where Mitsuba's ``volpath`` renders). No preset
prefilters the guides; ``default`` takes them as clean (``render.aux_clean``: no fine
grain with ``fast`` on smooth clay; :mod:`harness.render.denoise`).

``fast`` is OIDN's quality for previews; on this project's 2-core machine it denoises a
512x512 frame in 0.22 s against 0.43 s for ``high`` (one-off timing, 2026-12-24). On the
Knight frame of ``smear bench --quality`` with the default sampling it scores 0.4 dB
less than ``high``. With the two tiers of the second pass the ``default`` preset still
scores above what it did with ``high`` and one tier (README, *Quality presets*), and only
with ``fast`` does a frame fit in a second here, so ``default`` takes it; ``final`` keeps
``high``. With ``fast``, ``default`` takes the guides as clean (``aux_clean``): taken as
noisy they left a fine grain on smooth lit clay, for 0.1-0.2 dB more on the Knight.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from harness.render.scene import SceneSpec


@dataclass(frozen=True)
class Quality:
    """One preset.

    Attributes
    ----------
    name : str
    spp, aux_spp : int
        Samples of the beauty and of the denoiser's albedo + normal pass.
    denoise, aux_prefilter : bool
    denoise_quality : str
        OIDN's filter quality (``render.denoise_quality``).
    aux_clean : bool
        Whether OIDN takes the guides as noise-free (``render.aux_clean``).
    size : int
        Default square resolution of ``smear render`` and ``smear compare``.
    figure_scale : float
        Factor on the panel sizes of figure configs (which are written for ``default``).
    min_panel : int
        Smallest panel side in figures at this preset.
    """

    name: str
    spp: int
    aux_spp: int
    denoise: bool
    aux_prefilter: bool
    size: int
    figure_scale: float
    min_panel: int = 0
    denoise_quality: str = "high"
    adaptive_spp: int = 0
    adaptive_fraction: float = 0.0
    aux_clean: bool = False

    def render_keys(self) -> dict[str, object]:
        """The ``[render]`` keys the preset sets (sampling and denoising)."""
        return {
            "spp": self.spp,
            "adaptive_spp": self.adaptive_spp,
            "adaptive_fraction": self.adaptive_fraction,
            "aux_spp": self.aux_spp,
            "denoise": self.denoise,
            "aux_prefilter": self.aux_prefilter,
            "denoise_quality": self.denoise_quality,
            "aux_clean": self.aux_clean,
        }


PRESETS: dict[str, Quality] = {
    "draft": Quality("draft", 4, 1, True, False, 256, 0.5, denoise_quality="fast"),
    "default": Quality(
        "default",
        4,
        4,
        True,
        False,
        512,
        1.0,
        denoise_quality="fast",
        adaptive_spp=16,
        adaptive_fraction=0.2,
        aux_clean=True,
    ),
    "final": Quality(
        "final",
        16,
        16,
        True,
        False,
        1024,
        2.0,
        min_panel=1024,
        adaptive_spp=64,
        adaptive_fraction=0.2,
    ),
}

QUALITY_NAMES = tuple(PRESETS)


def get_quality(name: str) -> Quality:
    try:
        return PRESETS[name]
    except KeyError:
        raise ValueError(f"quality must be one of {QUALITY_NAMES}, got {name!r}") from None


def apply_quality(
    spec: SceneSpec, name: str, *, resolution: bool = False, figure: bool = False
) -> SceneSpec:
    """``spec`` with the preset's sampling and denoising keys.

    With ``resolution`` the film becomes the preset's square ``size``; with ``figure`` the
    configured width and height are scaled by ``figure_scale`` (and raised so the shorter
    side is at least ``min_panel``, keeping the aspect).
    """
    q = get_quality(name)
    render = q.render_keys()
    if resolution:
        render |= {"width": q.size, "height": q.size}
    elif figure:
        w, h = spec.render.width, spec.render.height
        k = q.figure_scale
        if q.min_panel and min(w, h) * k < q.min_panel:
            k = q.min_panel / min(w, h)
        render |= {"width": max(16, math.ceil(w * k)), "height": max(16, math.ceil(h * k))}
    return spec.replace(render=render)
