"""``studio_direct``: direct light of the studio rig, every light sampled at every hit.

Mitsuba's ``path`` and ``volpath`` integrators take one light sample per camera sample and
*choose* which light they sample (in proportion to the lights' sampling weights). In a
studio with a key, a fill, a rim and a sky, that choice is most of the noise: a pixel lit
by the key gets the key's light times 1/0.56 when the key is picked and nothing from it
otherwise. Measured on the Knight frame of ``smear bench --quality`` (512x512, 16 spp,
multijitter): the raw image's noise alone is 29 dB PSNR with the four emitters together,
against 37-48 dB for each of them alone.

This integrator computes the same direct illumination without that choice:

* at the first surface hit, **each** area light is sampled once (its own 2D sample, so the
  sampler stratifies every light's soft shadow over the pixel's samples) with a shadow ray;
* the **sky** (the environment emitter) is sampled through the BSDF (a cosine-weighted
  direction for the diffuse clay and glTF materials, the best match to a smooth sky) with a
  shadow ray toward it.

**The lights are not in the scene it traces.** Their spheres live in a scene of their own
(:attr:`StudioDirect.lights`, set by the renderer), so they are sampled but never hit: a
light casts no shadow of another light (with the spheres among the occluders, the rim's
sphere cast a soft shadow of the key over the backdrop behind the subject, 23% of the
key's samples there) and does not hide the sky behind it. This is what ``volpath`` computes
with the spheres in its scene, since their ``null`` BSDF lets its rays through; it is the
reference of the tests and of ``smear bench --quality``. Without the two Embree user
shapes in the traced scene, a 16-spp Knight frame also renders in 1.15 s against 1.41 s
(one-off timing, 2026-12-24).

Two things keep the rays to those that can change the pixel, without changing it:

* a light's shadow ray is traced only where its unshadowed contribution (BSDF x cosine x
  the light's weight) is not zero, and the sky's only where the sky is not black in the
  sampled direction (it is black below the horizon): elsewhere the ray's answer is
  multiplied by zero. The image is bit-identical to tracing every ray (tested with
  ``skip_dark = false``);
* camera rays are traced as *coherent* (Embree's mode for rays of neighbouring pixels, as
  Mitsuba's ``path`` does for its first bounce).

Both estimators are unbiased for the same integral as ``volpath`` with ``max_depth = 2``
and hidden emitters, so converged renders agree (tested; 52 dB between 512-spp
``studio_direct`` and 4096-spp ``volpath`` on a 128x128 Knight frame, one-off script).

It is chosen by :class:`harness.render.mitsuba_backend.MitsubaRenderer` for direct light
(``max_depth = 2``) on the JIT variants when every part is opaque; see
:func:`studio_integrator_reason`. Interreflections (``max_depth >= 3``), see-through parts
(``mask`` BSDFs) and ``scalar_rgb`` (where a Python integrator runs once per sample) use
Mitsuba's ``volpath``, with the light spheres in the scene.
"""

from __future__ import annotations

from typing import Any

NAME = "studio_direct"
#: Mitsuba's integrator for what ``studio_direct`` does not do (its rays pass through the
#: lights' ``null`` spheres, so the light is the same).
FALLBACK = "volpath"
_REGISTERED: set[str] = set()


def studio_integrator_reason(*, variant: str, max_depth: int, opaque: bool) -> tuple[bool, str]:
    """``(use studio_direct, why)`` for a scene."""
    if max_depth != 2:
        return False, f"{FALLBACK} (max_depth = {max_depth}: interreflections)"
    if not opaque:
        return False, f"{FALLBACK} (a see-through part needs its null interactions)"
    if variant.startswith("scalar"):
        return False, f"{FALLBACK} (scalar variant: a Python integrator would run once per sample)"
    return True, f"{NAME} (direct light, every light sampled at every hit)"


def register(mi: Any) -> None:
    """Register ``studio_direct`` with the current Mitsuba variant (once per variant)."""
    variant = str(mi.variant())
    if variant in _REGISTERED:
        return
    import drjit as dr

    class StudioDirect(mi.SamplingIntegrator):
        def __init__(self, props: Any) -> None:
            super().__init__(props)
            self.hide_emitters = bool(props.get("hide_emitters", True))
            self.skip_dark = bool(props.get("skip_dark", True))
            #: The area lights to sample (emitters of another scene, whose shapes the
            #: traced scene does not hold); ``None``: the traced scene's own.
            self.lights: list[Any] | None = None

        def sample(
            self, scene: Any, sampler: Any, ray: Any, medium: Any = None, active: Any = True
        ) -> tuple[Any, Any, list[Any]]:
            si = scene.ray_intersect(
                ray, ray_flags=mi.RayFlags.All, coherent=mi.Bool(True), active=active
            )
            valid = active & si.is_valid()
            bsdf = si.bsdf(ray)
            ctx = mi.BSDFContext()
            L = mi.Color3f(0.0)
            lights = self.lights
            if lights is None:
                lights = [em for em in scene.emitters() if not em.is_environment()]
            env = scene.environment()
            for em in lights:  # traced once per render: a few lights
                ds, weight = em.sample_direction(si, sampler.next_2d(valid), valid)
                ok = valid & (ds.pdf > 0.0)
                c = bsdf.eval(ctx, si, si.to_local(ds.d), ok) * weight  # BSDF x cosine
                if self.skip_dark:
                    ok &= dr.max(c) > 0.0
                lit = ok & ~scene.ray_test(si.spawn_ray_to(ds.p), ok)
                L += dr.select(lit, c, 0.0)
            if env is not None:
                bs, bsdf_weight = bsdf.sample(
                    ctx, si, sampler.next_1d(valid), sampler.next_2d(valid), valid
                )
                d = si.to_world(bs.wo)
                ok = valid & (bs.pdf > 0.0)
                toward = dr.zeros(mi.SurfaceInteraction3f)
                toward.wi = -d
                c = bsdf_weight * env.eval(toward, ok)
                if self.skip_dark:
                    ok &= dr.max(c) > 0.0
                open_sky = ok & ~scene.ray_test(si.spawn_ray(d), ok)
                L += dr.select(open_sky, c, 0.0)
                if not self.hide_emitters:
                    miss = active & ~si.is_valid()
                    seen = dr.zeros(mi.SurfaceInteraction3f)
                    seen.wi = -ray.d
                    L += dr.select(miss, env.eval(seen, miss), 0.0)
                    # the sky is seen: every pixel is covered (as with ``path``)
                    valid = mi.Bool(active)
            return L, valid, []

        def to_string(self) -> str:
            n = "scene" if self.lights is None else len(self.lights)
            return (
                f"StudioDirect[hide_emitters={self.hide_emitters}, "
                f"skip_dark={self.skip_dark}, lights={n}]"
            )

    mi.register_integrator(NAME, lambda props: StudioDirect(props))
    _REGISTERED.add(variant)
