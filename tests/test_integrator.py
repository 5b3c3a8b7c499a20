"""``studio_direct`` (every light sampled at every hit) against Mitsuba's ``volpath``.

Both integrate the same direct light (``max_depth = 2``, hidden emitters, lights that
cast no shadow; shadow rays from the flat triangles, ``shadow_terminator = "none"``: the
offset is tested in ``test_terminator.py``), so converged renders must agree; at equal
samples ``studio_direct`` must be clearly less noisy (it does not choose one light per
sample). Images are 48x48 so the tests stay fast.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.io.load import load_animation
from harness.render.integrator import studio_integrator_reason
from harness.render.mitsuba_backend import MitsubaRenderer, RenderPart, single_part
from harness.render.scene import SceneSpec, camera_path
from harness.workflows.bench_quality import psnr
from smear import smear_animation

SIZE = 48
# one uniform pass (adaptive sampling, tested in test_adaptive.py, would choose its second
# pass's pixels from each image, so two integrators' images would differ beyond their own)
RAW = {
    "denoise": False,
    "width": SIZE,
    "height": SIZE,
    "seed": 0,
    "shadow_terminator": "none",
    "adaptive_spp": 0,
}


@pytest.fixture(scope="module")
def pose():
    anim = load_animation("builtin:capsule_bend")
    V = smear_animation(anim).positions[20]
    return V, anim.F


def _renderer(pose, spec, *, integrator="auto", parts=None):
    V, F = pose
    r = MitsubaRenderer(
        spec=spec,
        parts=parts or [single_part(F, V.shape[0], color=spec.material.color)],
        extent=V,
        integrator=integrator,
    )
    r.set_positions(V)
    r.set_camera(camera_path(V[None], spec.camera, aspect=1.0)[0])
    return r


def _mean_image(r, passes):
    return np.mean([r.render(frame=k) for k in range(passes)], axis=0, dtype=np.float64)


@pytest.fixture(scope="module")
def converged(pose):
    """Each integrator at 1024 spp (16 passes of 64, seeds 0..15)."""
    spec = SceneSpec().replace(render=RAW | {"spp": 64, "seed_policy": "frame"})
    out = {}
    for name in ("auto", "volpath"):
        r = _renderer(pose, spec, integrator=name)
        out[name] = (_mean_image(r, 16), r.integrator_note)
    return out


def test_studio_is_chosen_for_direct_light(converged):
    assert converged["auto"][1].startswith("studio_direct")
    assert converged["volpath"][1] == "volpath (requested)"


def test_studio_and_volpath_converge_to_the_same_image(converged):
    studio, path = converged["auto"][0], converged["volpath"][0]
    # the same film sample positions: the same coverage, but for the few camera samples
    # that slip through a crack between two triangles of the backdrop (studio_direct
    # traces them again, volpath sees nothing there)
    a_s, a_p = studio[..., 3], path[..., 3]
    assert np.all(a_s >= a_p)
    assert np.all(a_s[a_s != a_p] == 1.0)
    assert (a_s != a_p).sum() <= 5
    rgb_s, rgb_p = studio[..., :3], path[..., :3]
    assert abs(rgb_s.mean() / rgb_p.mean() - 1.0) < 0.01
    # what is left is the path image's own noise at 1024 spp
    assert psnr(rgb_s, rgb_p) > 40.0


def test_studio_is_less_noisy_at_equal_samples(pose, converged):
    """Against the converged volpath image, 16 spp of studio_direct beat 16 spp of volpath
    by several dB (one light sampled at random per sample is most of volpath's noise)."""
    spec = SceneSpec().replace(render=RAW | {"spp": 16})
    ref = converged["volpath"][0][..., :3]
    scores = {}
    for name in ("auto", "volpath"):
        img = _renderer(pose, spec, integrator=name).render(frame=0)
        scores[name] = psnr(img[..., :3], ref)
    assert scores["auto"] > scores["volpath"] + 3.0, scores


def test_studio_render_is_deterministic(pose):
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "seed": 3})
    a = _renderer(pose, spec).render(frame=0)
    b = _renderer(pose, spec).render(frame=0)
    np.testing.assert_array_equal(a, b)


def test_skipped_rays_change_no_pixel(pose):
    """Shadow rays toward lights that give nothing there, and sky rays toward black sky,
    are not traced: the image equals the one that traces them all, bit for bit."""
    spec = SceneSpec().replace(render=RAW | {"spp": 16, "seed": 5})
    r = _renderer(pose, spec)
    r.update()
    mi = r.mi
    images = {}
    for skip in (True, False):
        integrator = r.studio_integrator(skip_dark=skip)
        images[skip] = np.array(mi.render(r.scene, integrator=integrator, seed=5, spp=16))
    np.testing.assert_array_equal(images[True], images[False])
    # the subject is in the picture (it has sides that face away from each light)
    assert images[True][..., 3].mean() > 0.05
    # and the renderer's own integrator is the one that skips
    r.render(frame=0)
    np.testing.assert_array_equal(r.last.raw, images[True].astype(np.float32))


def test_transparent_background_has_the_same_alpha(pose):
    spec = SceneSpec().replace(render=RAW | {"spp": 4, "background": "transparent"})
    s = _renderer(pose, spec).render(frame=0)
    p = _renderer(pose, spec, integrator="volpath").render(frame=0)
    np.testing.assert_array_equal(s[..., 3], p[..., 3])
    assert (s[..., 3] == 0).mean() > 0.3  # the subject does not fill the frame
    assert np.all(s[s[..., 3] == 0][:, :3] == 0)  # nothing behind: black, transparent


def test_visible_sky_is_shown_like_path(pose):
    """No backdrop and a visible environment: pixels that miss everything show the sky,
    and every pixel is covered."""
    spec = SceneSpec().replace(
        render=RAW | {"spp": 4}, ground={"enabled": False}, camera={"elevation": -20.0}
    )
    s = _renderer(pose, spec)
    assert s.integrator_note.startswith("studio_direct")
    si = s.render(frame=0)
    p = _renderer(pose, spec, integrator="volpath").render(frame=0)
    np.testing.assert_array_equal(si[..., 3], np.ones((SIZE, SIZE), np.float32))
    np.testing.assert_array_equal(p[..., 3], si[..., 3])
    # looking up, the top row sees only sky (above the horizon): the same radiance with
    # either integrator
    np.testing.assert_allclose(si[0, :, :3], p[0, :, :3], rtol=1e-5)
    assert si[0, :, :3].min() > 0.0


def test_other_cases_keep_path(pose):
    V, F = pose
    deep = SceneSpec().replace(render=RAW | {"spp": 1, "max_depth": 3})
    assert _renderer(pose, deep).integrator_note.startswith("volpath (max_depth = 3")
    see_through = [
        single_part(F, V.shape[0], color=(0.8, 0.8, 0.8)),
        RenderPart("overlay", np.arange(V.shape[0]), F, opacity=0.5),
    ]
    spec = SceneSpec().replace(render=RAW | {"spp": 1})
    r = _renderer(pose, spec, parts=see_through)
    assert r.integrator_note.startswith("volpath (a see-through part")
    with pytest.raises(ValueError, match="does not use studio_direct"):
        r.studio_integrator()
    ok, why = studio_integrator_reason(variant="scalar_rgb", max_depth=2, opaque=True)
    assert not ok and why.startswith("volpath (scalar variant")
    ok, _ = studio_integrator_reason(variant="cuda_ad_rgb", max_depth=2, opaque=True)
    assert ok
    with pytest.raises(ValueError, match="integrator must be"):
        _renderer(pose, spec, integrator="bdpt")


def test_studio_traces_no_light_sphere(pose):
    """The lights are sampled from a scene of their own: the traced scene holds the subject
    and the backdrop only (and volpath's holds the spheres, which its rays cross)."""
    spec = SceneSpec().replace(render=RAW | {"spp": 1})
    s = _renderer(pose, spec)
    assert not any(shape.is_emitter() for shape in s.scene.shapes())
    assert len(s.studio_integrator().lights) == 3
    p = _renderer(pose, spec, integrator="volpath")
    assert sum(shape.is_emitter() for shape in p.scene.shapes()) == 3


def test_lights_turn_with_the_camera(pose):
    """The spheres studio_direct samples (a scene of their own) follow the rig when the
    camera turns (turntables), as volpath's in-scene spheres do."""
    from harness.render.scene import turntable_cameras

    V, _ = pose
    spec = SceneSpec().replace(render=RAW | {"spp": 1, "width": 16, "height": 16})
    r = _renderer(pose, spec)
    seen = []
    for cam in turntable_cameras(V, spec.camera, 4)[:3]:
        r.set_camera(cam)
        r.render(frame=0)
        lights = r.studio_integrator().lights
        got = [np.array(e.get_shape().bbox().center()).ravel() for e in lights]
        want = [r._light_centers[i] for i in range(3)]
        np.testing.assert_allclose(got, want, atol=1e-5)
        seen.append(np.round(got, 3).tobytes())
    assert len(set(seen)) == 3  # three views, three placements


@pytest.mark.parametrize("integrator", ["auto", "volpath"])
def test_a_light_casts_no_shadow_of_another(pose, integrator):
    """A dim rim light put right between the subject and the key (same direction, nearer,
    and wider than the key seen from the subject) does not shadow the key's light: the
    image is the one without it. (With the spheres among the occluders, the subject lost
    the key.)"""
    lit = {"key_azimuth": -55.0, "key_elevation": 40.0, "fill_intensity": 0.0}
    blocker = lit | {"rim_intensity": 1e-6, "rim_azimuth": -55.0, "rim_elevation": 40.0}
    spec = SceneSpec().replace(render=RAW | {"spp": 64})
    alone = _renderer(pose, spec.replace(light=lit | {"rim_intensity": 0.0}), integrator=integrator)
    both = _renderer(pose, spec.replace(light=blocker), integrator=integrator)
    a = _mean_image(alone, 4)[..., :3]
    b = _mean_image(both, 4)[..., :3]
    assert abs(b.mean() / a.mean() - 1.0) < 0.01
    assert psnr(b, a) > 35.0


@pytest.mark.parametrize("integrator", ["auto", "volpath"])
def test_intensities_below_float32_are_off(pose, integrator):
    """An intensity that is 0 in Mitsuba's float32 (1e-320) is a light that is off: the
    scene loads (a scene whose emitters all weigh 0 would not) and that light adds nothing."""
    spec = SceneSpec().replace(render=RAW | {"spp": 4})
    off = {"env_intensity": 0.0, "fill_intensity": 0.0, "rim_intensity": 0.0}
    ref = _renderer(pose, spec.replace(light=off), integrator=integrator).render(frame=0)
    tiny = off | {"env_intensity": 1e-320, "rim_intensity": 1e-320}
    img = _renderer(pose, spec.replace(light=tiny), integrator=integrator).render(frame=0)
    np.testing.assert_array_equal(img, ref)
    dark = tiny | {"key_intensity": 1e-320}
    img = _renderer(pose, spec.replace(light=dark), integrator=integrator).render(frame=0)
    assert np.all(img[..., :3] == 0.0)


def test_spp_not_a_power_of_two_is_warned(pose, caplog):
    """Mitsuba accumulates such sample counts in no fixed order (measured: 49 spp differ
    by an ulp between two renders, 64 do not), so the user is told once."""
    import logging

    spec = SceneSpec().replace(render=RAW | {"spp": 9, "width": 16, "height": 16})
    with caplog.at_level(logging.WARNING, logger="harness.render.mitsuba_backend"):
        _renderer(pose, spec)
    assert any("9 spp is not a power of two" in m for m in caplog.messages)
    caplog.clear()
    spec = SceneSpec().replace(render=RAW | {"spp": 16, "width": 16, "height": 16})
    with caplog.at_level(logging.WARNING, logger="harness.render.mitsuba_backend"):
        _renderer(pose, spec)
    assert not any("power of two" in m for m in caplog.messages)
