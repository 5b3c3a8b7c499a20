"""The publication look: denoising and its fallback, quality presets, exact weight views,
the studio sweep and light rig, no horizon, contrast and framing, tone curves, seeds, EXR
layers and the colorbar.

Renders stay tiny (32-128 px, few spp) except the Knight contrast check (slow, assets).
"""

from __future__ import annotations

import json
import logging
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import harness.render.mitsuba_backend as backend
from harness.cli import main
from harness.errors import InputError
from harness.io.assets import knight_path
from harness.io.load import load_animation
from harness.render.colors import weight_colors, weights_to_display
from harness.render.denoise import denoiser_status
from harness.render.framing import projected_fill
from harness.render.images import (
    read_exr_layers,
    read_image,
    to_srgb8,
    weight_colorbar,
    write_exr,
)
from harness.render.job import RenderSource, run_render
from harness.render.mitsuba_backend import MitsubaRenderer, RenderPart, single_part, tone_map
from harness.render.pipeline import render_frames
from harness.render.quality import PRESETS, apply_quality
from harness.render.scene import (
    SceneSpec,
    camera_path,
    parse_scene,
    turntable_cameras,
    up_vector,
    view_direction,
)
from harness.render.studio import light_position, rig_frame, sky_image, sweep_mesh
from smear import smear_animation

ROOT = Path(__file__).resolve().parents[1]
FRAME = 20  # the capsule's bent frame, as in test_render.py


@pytest.fixture(scope="module")
def capsule():
    anim = load_animation("builtin:capsule_bend")
    return anim, smear_animation(anim)


def _renderer_at(F, V, spec: SceneSpec, **kw) -> MitsubaRenderer:
    """A renderer of the mesh ``(V, F)`` in one part, framed by the spec's camera."""
    r = MitsubaRenderer(
        spec=spec,
        parts=[single_part(F, V.shape[0], color=spec.material.color)],
        extent=V,
        **kw,
    )
    r.set_positions(V)
    aspect = spec.render.width / spec.render.height
    r.set_camera(camera_path(V[None], spec.camera, aspect=aspect)[0])
    return r


def _capsule_renderer(capsule, spec: SceneSpec, **kw) -> MitsubaRenderer:
    """A renderer of the smeared capsule's frame 20, framed by the spec's camera."""
    anim, res = capsule
    return _renderer_at(anim.F, res.positions[FRAME], spec, **kw)


def _tone(spec: SceneSpec, rgb: np.ndarray) -> np.ndarray:
    return tone_map(rgb, exposure=spec.render.exposure, tone=spec.render.tone)


needs_oidn = pytest.mark.skipif(not denoiser_status()[0], reason=denoiser_status()[1])


# ----------------------------------------------------------------------------- 1. denoising

DENOISED = SceneSpec().replace(render={"width": 64, "height": 64, "spp": 4, "denoise": True})

_DENOISED_PROC = """
import sys
import numpy as np
from harness.io.load import load_animation
from harness.render.mitsuba_backend import MitsubaRenderer, single_part
from harness.render.scene import SceneSpec, camera_path
from smear import smear_animation
anim = load_animation("builtin:capsule_bend")
V = smear_animation(anim).positions[20]
spec = SceneSpec().replace(render={"width": 64, "height": 64, "spp": 4, "denoise": True})
r = MitsubaRenderer(
    spec=spec,
    parts=[single_part(anim.F, anim.n_vertices, color=spec.material.color)],
    extent=V,
)
r.set_positions(V)
r.set_camera(camera_path(V[None], spec.camera, aspect=1.0)[0])
assert r.denoised, r.denoise_note
np.save(sys.argv[1], r.render())
"""


@needs_oidn
def test_denoised_frame_buffers_and_noise(capsule):
    r = _capsule_renderer(capsule, DENOISED)
    assert r.denoised is True and "OIDN" in r.denoise_note
    assert r.spp == 4
    shown = r.render()
    b = r.last
    assert b is not None and b.shown is not None
    np.testing.assert_array_equal(shown, b.shown)
    assert shown.shape == b.raw.shape == (64, 64, 4)
    assert not np.array_equal(b.raw, b.shown)
    assert b.albedo is not None and b.normal is not None
    assert b.albedo.shape == (64, 64, 3) and b.normal.shape == (64, 64, 3)
    assert b.albedo.min() >= 0.0 and b.albedo.max() <= 1.0
    assert b.normal.min() >= -1.0 and b.normal.max() <= 1.0
    assert set(b.layers()) == {"raw", "albedo", "normal"}
    np.testing.assert_array_equal(shown[..., 3], b.raw[..., 3])  # denoising keeps alpha
    # Against a 1024-spp raw reference of the same scene, tone-mapped the same way, the
    # denoised image is closer than the 4-spp raw one by more than 1.5 dB (2.2 dB here: on
    # a 64x64 frame most pixels are edges, and studio_direct's raw is already clean; a
    # denoiser that returned its input would score 0 dB).
    ref_spec = DENOISED.replace(render={"spp": 1024, "denoise": False})
    ref_r = _capsule_renderer(capsule, ref_spec)
    assert not ref_r.denoised
    ref = ref_r.render()[..., :3]
    err_raw = float(np.square(_tone(DENOISED, b.raw[..., :3]) - ref).mean())
    err_den = float(np.square(shown[..., :3] - ref).mean())
    assert 10.0 * np.log10(err_raw / err_den) > 1.5, (err_den, err_raw)


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
@needs_oidn
def test_denoised_render_is_deterministic(capsule, tmp_path):
    r = _capsule_renderer(capsule, DENOISED)
    a = r.render().copy()
    b = r.render()
    c = _capsule_renderer(capsule, DENOISED).render()
    out = tmp_path / "shown.npy"
    subprocess.run(
        [sys.executable, "-c", _DENOISED_PROC, str(out)],
        cwd=ROOT,
        capture_output=True,
        text=True,
        check=True,
    )
    d = np.load(out)
    assert a.dtype == d.dtype == np.float32
    assert np.array_equal(a, b) and np.array_equal(a, c) and np.array_equal(a, d)


@needs_oidn
def test_denoise_quality_reaches_the_filter(capsule):
    """``render.denoise_quality`` picks OIDN's filter: ``fast`` gives another image than
    ``high`` from the same buffers, the same one each time."""
    shown = {}
    for q in ("high", "fast", "fast"):
        r = _capsule_renderer(capsule, DENOISED.replace(render={"denoise_quality": q}))
        img = r.render()
        if q in shown:
            np.testing.assert_array_equal(img, shown[q])  # deterministic
        shown[q] = img
        raw = r.last.raw
    assert not np.array_equal(shown["high"], shown["fast"])
    np.testing.assert_array_equal(shown["fast"][..., 3], raw[..., 3])
    # both denoise: closer to each other than either is to the raw frame
    tone_raw = _tone(DENOISED, raw[..., :3])
    d_hf = float(np.abs(shown["high"][..., :3] - shown["fast"][..., :3]).mean())
    d_raw = float(np.abs(shown["fast"][..., :3] - tone_raw).mean())
    assert d_hf < d_raw


@needs_oidn
def test_fast_denoise_leaves_no_grain_on_smooth_clay():
    """OIDN's ``fast`` filter with guides it takes as noisy (``render.aux_clean = false``)
    leaves a fine grain on smooth lit clay, where ``high`` is smooth (seen on the capsule
    of Figs. 4 and 7); with the guides taken as clean (the default) ``fast`` is as smooth.
    Grain: the high-pass (pixel minus its 3x3 mean) of the 8-bit luminance, RMS over 9x9
    windows, in the subject's pixels where ``high``'s is under 0.3 levels; at 256x256 the
    99th percentile of it is 0.32 levels with clean guides and 1.56 with noisy ones."""
    from scipy.ndimage import minimum_filter, uniform_filter

    from harness.render.images import to_srgb8

    anim = load_animation("builtin:capsule_translate")
    V = anim.X[anim.n_frames // 2]
    base = SceneSpec().replace(
        render={"width": 256, "height": 256}, camera={"azimuth": 25.0, "elevation": 15.0}
    )
    assert base.render.aux_clean and base.render.denoise_quality == "fast"
    energy, smooth = {}, None
    for name, keys in {
        "high": {"aux_clean": False, "denoise_quality": "high"},
        "clean": {},
        "noisy": {"aux_clean": False},
    }.items():
        r = _renderer_at(anim.F, V, base.replace(render=keys))
        y = to_srgb8(r.render()[..., :3]).astype(np.float64) @ [0.2126, 0.7152, 0.0722]
        hf = y - uniform_filter(y, 3)
        energy[name] = np.maximum(uniform_filter(hf * hf, 9), 0.0)
        if smooth is None:  # high's: the subject (its clay albedo) where it is smooth
            subject = minimum_filter(np.abs(r.last.albedo[..., 1] - 0.8) < 1e-3, 7)
            smooth = subject & (energy[name] < 0.3**2)
    assert smooth.mean() > 0.05  # a real share of the frame
    grain = {k: float(np.sqrt(np.percentile(e[smooth], 99))) for k, e in energy.items()}
    assert grain["clean"] < 0.6, grain
    assert grain["noisy"] > 1.0, grain  # what the test would see of the grain


# ----------------------------------------------------------------------------- 2. fallback

REASON = "pyoidn missing (test)"


def test_denoiser_fallback_warns_once_and_records_why(capsule, monkeypatch, caplog, tmp_path):
    monkeypatch.setattr(backend, "denoiser_status", lambda: (False, REASON))
    monkeypatch.setattr(backend, "_warned", set())
    spec = SceneSpec().replace(render={"width": 32, "height": 32, "spp": 4, "denoise": True})
    with caplog.at_level(logging.WARNING, logger=backend.__name__):
        r1 = _capsule_renderer(capsule, spec)
        r2 = _capsule_renderer(capsule, spec)
        for r in (r1, r2):
            assert r.denoised is False
            assert REASON in r.denoise_note
        shown = r1.render()
        b = r1.last
        assert b is not None and b.albedo is None and b.normal is None
        assert set(b.layers()) == {"raw"}
        np.testing.assert_array_equal(shown[..., :3], _tone(spec, b.raw[..., :3]))
        np.testing.assert_array_equal(shown[..., 3], b.raw[..., 3])
        # the job records it in the manifest (and warns no more: same reason)
        anim, res = capsule
        src = RenderSource(res.positions, anim.F, anim.fps, "capsule_bend (smeared)")
        m = run_render(src, tmp_path / "out", scene=spec, frames=(FRAME, FRAME + 1), video=False)
    warnings = [
        rec
        for rec in caplog.records
        if rec.name == backend.__name__ and rec.levelno == logging.WARNING
    ]
    assert len(warnings) == 1, [rec.getMessage() for rec in warnings]
    assert REASON in warnings[0].getMessage()
    assert m["denoised"] is False and REASON in m["denoiser"]
    on_disk = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert on_disk["denoised"] is False and REASON in on_disk["denoiser"]
    layers = read_exr_layers(tmp_path / "out" / "frames" / f"frame_{FRAME:04d}.exr")
    assert set(layers) == {"", "raw"}


# ----------------------------------------------------------------------------- 3. CLI look


@pytest.mark.parametrize(
    ("flags", "denoise", "spp"),
    [
        (["--quality", "draft"], True, PRESETS["draft"].spp),
        (["--no-denoise"], False, SceneSpec().render.spp),
    ],
)
def test_cli_quality_and_no_denoise(tmp_path, flags, denoise, spp):
    out = tmp_path / "out"
    args = ["render", "builtin:capsule_bend", "--out", str(out), "--frames", "20:21"]
    r = CliRunner().invoke(main, [*args, "--res", "32", "--no-video", *flags])
    assert r.exit_code == 0, r.output
    m = json.loads((out / "manifest.json").read_text())
    assert m["scene"]["render"]["denoise"] is denoise
    assert m["scene"]["render"]["spp"] == spp and m["spp_used"] == spp
    # the draft preset samples uniformly; the scene's default adds the adaptive pass
    adaptive = flags[0] != "--quality"
    assert m["adaptive_spp_used"] == ([30, 12] if adaptive else [])  # 16 on average
    assert m["adaptive_shares"] == ([pytest.approx(0.05), pytest.approx(0.15)] if adaptive else [])
    assert m["adaptive_fraction"] == (SceneSpec().render.adaptive_fraction if adaptive else 0.0)
    assert (m["scene"]["render"]["width"], m["scene"]["render"]["height"]) == (32, 32)
    assert m["denoised"] is (denoise and denoiser_status()[0])
    if flags == ["--quality", "draft"]:
        assert m["scene"]["render"]["aux_spp"] == PRESETS["draft"].aux_spp
    exr = out / "frames" / "frame_0020.exr"
    layers = read_exr_layers(exr)
    expected = {"", "raw"} | ({"albedo", "normal"} if m["denoised"] else set())
    assert set(layers) == expected
    assert layers[""].shape == layers["raw"].shape == (32, 32, 4)
    for name in expected - {"", "raw"}:
        assert layers[name].shape == (32, 32, 3)
    img = read_image(exr)
    assert img.shape == (32, 32, 4)
    np.testing.assert_array_equal(img, layers[""])
    if not m["denoised"]:
        # without denoising the shown image is the tone-mapped raw beauty
        spec = SceneSpec()
        np.testing.assert_array_equal(img[..., :3], _tone(spec, layers["raw"][..., :3]))


# ----------------------------------------------------------------------------- 4. weight views

QUAD_V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
QUAD_F = np.array([[0, 1, 2], [0, 2, 3]], dtype=np.int64)


@pytest.mark.parametrize("w", [1.0, -1.0, 0.0])
def test_weight_views_are_exact_under_studio_lights(w):
    """A quad facing the camera (azimuth 0, elevation 0, margin 1: it fills the frame),
    painted with one weight, lit by the default studio: the 8-bit values of its pixels are
    the colormap's display values, +1 -> 255, -1 -> 0, 0 -> 128."""
    spec = SceneSpec().replace(
        render={"width": 32, "height": 32, "spp": 4},
        camera={"azimuth": 0.0, "elevation": 0.0, "margin": 1.0},
        material={"mode": "weights", "colormap": "gray", "unlit_weights": True},
    )
    weights = np.full((1, 4), w)
    img = render_frames(QUAD_V[None], QUAD_F, spec=spec, weights=weights).images[0]
    inner = img[3:-3, 3:-3]  # well inside the quad (its edges touch the frame)
    assert (inner[..., 3] == 1.0).all()
    q = to_srgb8(inner[..., :3]).astype(int)
    expected = int(np.floor(weights_to_display(np.array([w]))[0, 0] * 255.0 + 0.5))
    assert expected == {1.0: 255, -1.0: 0, 0.0: 128}[w]
    assert np.abs(q - expected).max() <= 2, (q.min(), q.max(), expected)


def test_lit_weight_view_differs_from_unlit():
    """Control: with unlit_weights false the same quad is shaded (not the exact value)."""
    spec = SceneSpec().replace(
        render={"width": 32, "height": 32, "spp": 4},
        camera={"azimuth": 0.0, "elevation": 0.0, "margin": 1.0},
        material={"mode": "weights", "colormap": "gray", "unlit_weights": False},
    )
    r = MitsubaRenderer(
        spec=spec,
        parts=[RenderPart("quad", np.arange(4), QUAD_F)],
        extent=QUAD_V,
        vertex_colors=True,
    )
    r.set_positions(QUAD_V)
    r.set_camera(camera_path(QUAD_V[None], spec.camera)[0])
    r.set_colors(weight_colors(np.zeros(4)))
    q = to_srgb8(r.render()[3:-3, 3:-3, :3]).astype(int)
    assert np.abs(q - 128).max() > 2


# ----------------------------------------------------------------------------- 5. studio


def _rig_coords(rig, V):
    rel = V - rig.origin
    return rel @ rig.h, rel @ rig.side, rel @ rig.up


@pytest.mark.parametrize("up", ["y", "z"])
def test_sweep_mesh_geometry(up):
    u = up_vector(up)
    center = np.array([0.3, -0.2, 0.5])
    floor = -1.25
    rig = rig_frame(center, floor, view_direction(35.0, 18.0, up), u)
    np.testing.assert_allclose(rig.origin @ u, floor)
    back, curve, front, hw, height = 3.0, 1.0, 40.0, 50.0, 30.0
    V, F = sweep_mesh(rig, back=back, curve=curve, front=front, half_width=hw, height=height)
    s, lat, y = _rig_coords(rig, V)
    tol = 1e-9 * height
    # lateral extent: columns of the profile from -hw to +hw, the same profile in each
    assert lat.min() == pytest.approx(-hw) and lat.max() == pytest.approx(hw)
    assert (lat < -1e-9 * hw).sum() == (lat > 1e-9 * hw).sum()
    assert ((lat < -hw + 1e-9) & (s == s[np.argmin(lat)])).any()
    # bounds: floor at 0 and nothing below it, the wall at depth -back, nothing behind it
    assert y.min() >= -tol and y.max() == pytest.approx(height)
    assert s.min() >= -back - tol and s.max() == pytest.approx(front)
    floor_part = s >= -back + curve - tol
    assert floor_part.sum() >= 4
    np.testing.assert_allclose(y[floor_part], 0.0, atol=tol)
    wall = y >= curve - tol
    assert wall.sum() >= 4
    np.testing.assert_allclose(s[wall], -back, atol=tol)
    # the profile rises monotonically from front to back
    left = np.abs(lat + hw) < 1e-9  # the first column
    order = np.lexsort((y[left], -s[left]))  # by depth from the front, then height
    assert (np.diff(y[left][order]) >= -tol).all()
    # every face faces the subject: normal toward +up and/or +h, never away
    A, B, C = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    n = np.cross(B - A, C - A)
    norm = np.linalg.norm(n, axis=1)
    assert (norm > 0).all()  # no degenerate faces with a curve
    n /= norm[:, None]
    np.testing.assert_allclose(n @ rig.side, 0.0, atol=1e-9)
    assert (n @ rig.up >= -1e-9).all() and (n @ rig.h >= -1e-9).all()
    assert (n @ rig.up + n @ rig.h > 0.5).all()
    # floor faces point straight up, wall faces straight at the camera side
    tri_y = np.stack([y[F[:, 0]], y[F[:, 1]], y[F[:, 2]]], axis=1)
    tri_s = np.stack([s[F[:, 0]], s[F[:, 1]], s[F[:, 2]]], axis=1)
    on_floor = (np.abs(tri_y) < tol).all(axis=1)
    on_wall = (np.abs(tri_s + back) < tol).all(axis=1)
    assert on_floor.any() and on_wall.any()
    np.testing.assert_allclose(n[on_floor] @ rig.up, 1.0)
    np.testing.assert_allclose(n[on_wall] @ rig.h, 1.0)
    with pytest.raises(ValueError):
        sweep_mesh(rig, back=back, curve=2.0, front=front, half_width=hw, height=1.0)


@pytest.mark.parametrize("up", ["y", "z"])
def test_light_position_and_rig_frame(up):
    u = up_vector(up)
    center = np.array([1.0, 2.0, -0.5])
    rig = rig_frame(center, -3.0, view_direction(20.0, 30.0, up), u)
    # h is the horizontal part of the view direction
    d = view_direction(20.0, 30.0, up)
    h = d - (d @ u) * u
    np.testing.assert_allclose(rig.h, h / np.linalg.norm(h), atol=1e-12)
    p = light_position(rig, center, azimuth=0.0, elevation=0.0, distance=5.0)
    np.testing.assert_allclose(p, center + 5.0 * rig.h, atol=1e-12)
    p = light_position(rig, center, azimuth=90.0, elevation=0.0, distance=2.0)
    np.testing.assert_allclose(p, center + 2.0 * rig.side, atol=1e-12)
    p = light_position(rig, center, azimuth=-30.0, elevation=90.0, distance=2.0)
    np.testing.assert_allclose(p, center + 2.0 * u, atol=1e-12)
    # azimuth 0 is toward the camera, +90 toward the camera's right
    cam_right = np.cross(-d, u)  # forward x up
    assert (rig.side @ cam_right) > 0
    for direction in (-u, u, d):  # straight down, straight up, oblique
        rig = rig_frame(center, -3.0, direction, u)
        M = np.stack([rig.h, rig.side, rig.up])
        np.testing.assert_allclose(M @ M.T, np.eye(3), atol=1e-12)
        assert np.linalg.det(M) == pytest.approx(1.0)
        np.testing.assert_allclose(rig.up, u)
        assert np.isfinite(M).all()
        np.testing.assert_allclose(rig.origin @ u, -3.0)


def test_sky_image_upper_hemisphere_only():
    img = sky_image(1.0, 0.55, width=64, height=32)
    assert img.shape == (32, 64, 3) and img.dtype == np.float32
    rows = img[..., 0].mean(axis=1)
    assert (img[16:] == 0.0).all()
    assert (img[:16] > 0.0).all()
    assert rows[0] == rows.max() and rows[0] <= 1.0
    assert (np.diff(rows[:16]) <= 0).all()  # falls from the zenith to the horizon
    assert rows[15] >= 0.55
    for c in range(3):  # gray, constant along each row
        np.testing.assert_array_equal(img[..., c], img[..., 0])
    assert (img == img[:, :1]).all()


# ----------------------------------------------------------------------------- 6. no horizon

LOW = SceneSpec().replace(render={"width": 64, "height": 48, "spp": 4}, camera={"elevation": 2.0})


def test_low_camera_sees_no_sky(capsule):
    """With the camera 2 degrees above the floor the upper rays go above the horizon: the
    sweep's wall catches them all, in every view of a turntable (the rig turns with the
    camera). No pixel is sky (alpha 0) and the denoiser's normal buffer is set everywhere.
    """
    r = _capsule_renderer(capsule, LOW)
    img = r.render()
    assert img[..., 3].min() > 0.0
    assert (img[..., 3] == 1.0).mean() > 0.98
    assert r.last is not None
    if r.denoised:
        assert r.last.normal is not None
        assert np.linalg.norm(r.last.normal, axis=2).min() > 0.0
    _, res = capsule
    poses = turntable_cameras(res.positions[FRAME], LOW.camera, 4, aspect=64 / 48)
    for k, pose in enumerate(poses):
        r.set_camera(pose)
        view = r.render(frame=k)
        assert view[..., 3].min() > 0.0, f"view {k} sees the sky"
        assert (view[..., 3] == 1.0).mean() > 0.98, f"view {k}"


def test_low_camera_every_sample_hits_the_backdrop(capsule):
    r = _capsule_renderer(capsule, LOW)
    img = r.render()
    bad = np.argwhere(img[..., 3] < 1.0)
    assert bad.size == 0, f"alpha < 1 at {bad.tolist()}: min {img[..., 3].min()}"


def test_default_turntable_every_sample_hits_the_backdrop(capsule):
    spec = SceneSpec().replace(render={"width": 64, "height": 48, "spp": 16, "denoise": False})
    r = _capsule_renderer(capsule, spec)
    _, res = capsule
    bad = {}
    for k, pose in enumerate(turntable_cameras(res.positions[FRAME], spec.camera, 4, aspect=4 / 3)):
        r.set_camera(pose)
        a = r.render(frame=k)[..., 3]
        if (a < 1.0).any():
            bad[k] = np.argwhere(a < 1.0).tolist()
    assert not bad, f"alpha < 1 in views {bad}"


def test_sweep_is_watertight(capsule):
    """With the fill and rim lights off (no light sphere near the frame) every camera
    sample of the default view hits something: the sweep has no cracks."""
    spec = SceneSpec().replace(
        render={"width": 128, "height": 128, "spp": 64, "denoise": False},
        light={"fill_intensity": 0.0, "rim_intensity": 0.0},
    )
    img = _capsule_renderer(capsule, spec).render()
    bad = np.argwhere(img[..., 3] < 1.0)
    assert bad.size == 0, f"alpha < 1 at {bad.tolist()}"


# ----------------------------------------------------------------------------- 7. contrast


@pytest.mark.slow
@pytest.mark.assets
@pytest.mark.skipif(
    not knight_path().is_file(), reason=f"shared asset missing: {knight_path()} (set SMEAR_ASSETS)"
)
def test_knight_contrast_and_framing():
    anim = load_animation(knight_path(), clip="2H_Melee_Attack_Spin")
    res = smear_animation(anim)
    P = res.positions[30:31]
    spec = SceneSpec().replace(render={"width": 256, "height": 256})
    assert spec.material.mode == "clay"
    out = render_frames(P, anim.F, spec=spec, anim=anim)
    q = to_srgb8(out.images[0][..., :3])
    lo, hi = np.percentile(q, 1), np.percentile(q, 99)
    assert lo <= 20, f"1st percentile {lo}: shadows not deep enough"
    assert hi >= 235, f"99th percentile {hi}: highlights not bright enough"
    pose = camera_path(P, spec.camera, aspect=1.0)[0]
    fx, fy = projected_fill(P, pose, aspect=1.0)
    assert max(fx, fy) >= 0.7, (fx, fy)
    assert max(fx, fy) <= 1.0  # and nothing is cut off


# ----------------------------------------------------------------------------- 8. tone map


def test_tone_map_curves():
    x = np.linspace(0.0, 10.0, 2001, dtype=np.float32)
    np.testing.assert_array_equal(tone_map(x, exposure=0.0, tone="standard"), x)
    np.testing.assert_array_equal(tone_map(x, exposure=1.0, tone="standard"), 2.0 * x)
    np.testing.assert_allclose(tone_map(x, exposure=-2.0, tone="standard"), x / 4.0)
    assert tone_map(x, exposure=0.0, tone="standard").dtype == np.float32
    y = tone_map(x, exposure=0.0, tone="filmic")
    assert y.dtype == np.float32 and y.shape == x.shape
    assert y[0] == 0.0
    assert (np.diff(y) >= 0).all()  # monotone
    assert (np.diff(y[y < 0.99]) > 0).all()  # strictly, below the shoulder
    assert y.min() >= 0.0 and y.max() <= 1.0
    assert y[-1] > 0.98
    assert tone_map(np.float32([1e6]), exposure=0.0, tone="filmic")[0] == 1.0
    assert tone_map(np.float32([-1.0]), exposure=0.0, tone="filmic")[0] == 0.0
    # the toe: darker than linear in the shadows
    assert tone_map(np.float32([0.02]), exposure=0.0, tone="filmic")[0] < 0.02
    # exposure acts before the curve
    np.testing.assert_array_equal(
        tone_map(x, exposure=1.0, tone="filmic"), tone_map(2.0 * x, exposure=0.0, tone="filmic")
    )


# ------------------------------------------------------------------- 9. presets, validation


def test_quality_presets():
    base = SceneSpec().replace(render={"width": 320, "height": 320})
    final = apply_quality(base, "final", figure=True)
    assert final.render.width >= 1024 and final.render.height >= 1024
    assert final.render.spp == 16 and final.render.aux_prefilter is False
    assert (final.render.adaptive_spp, final.render.adaptive_fraction) == (64, 0.2)
    default = apply_quality(base, "default").render
    assert (default.spp, default.adaptive_spp, default.adaptive_fraction) == (4, 16, 0.2)
    wide = apply_quality(
        SceneSpec().replace(render={"width": 320, "height": 240}), "final", figure=True
    )
    assert min(wide.render.width, wide.render.height) >= 1024
    assert wide.render.width / wide.render.height == pytest.approx(320 / 240, abs=2e-3)
    draft = apply_quality(base, "draft")
    assert draft.render.spp == 4 and draft.render.aux_spp == 1 and draft.render.denoise
    assert draft.render.adaptive_spp == 0  # one uniform pass
    assert draft.render.denoise_quality == "fast"  # OIDN's preview quality
    assert final.render.denoise_quality == "high"
    assert apply_quality(base, "default").render.denoise_quality == "fast"
    # the guides are taken as clean where fast denoises them (no grain), not by high
    # (whose clean-guide network takes 2.4x the time) nor from draft's 1-spp aux pass
    assert apply_quality(base, "default").render.aux_clean is True
    assert draft.render.aux_clean is False and final.render.aux_clean is False
    assert (draft.render.width, draft.render.height) == (320, 320)  # resolution untouched
    assert apply_quality(base, "draft", resolution=True).render.width == PRESETS["draft"].size
    half = apply_quality(base, "draft", figure=True)
    assert (half.render.width, half.render.height) == (160, 160)
    # the rest of the scene stays as configured
    lit = base.replace(light={"key_intensity": 1.5})
    assert apply_quality(lit, "final").light == lit.light
    with pytest.raises(ValueError, match="quality"):
        apply_quality(base, "ultra")


@pytest.mark.parametrize(
    ("data", "words"),
    [
        ({"render": {"exposure": "x"}}, ["exposure"]),
        ({"light": {"key_intensity": -1}}, ["key_intensity"]),
        ({"render": {"tone": "weird"}}, ["tone", "weird"]),
        ({"ground": {"backdrop": "dome"}}, ["backdrop", "dome"]),
        ({"render": {"exposure": 50.0}}, ["exposure"]),
        ({"render": {"denoise": "yes"}}, ["denoise"]),
        ({"render": {"aux_spp": 0}}, ["aux_spp"]),
        ({"render": {"denoise_quality": "ultra"}}, ["denoise_quality", "ultra"]),
        ({"light": {"environment": "hdri"}}, ["environment"]),
    ],
)
def test_scene_validation_names_the_key(data, words):
    with pytest.raises(InputError) as err:
        parse_scene(data, source="look.toml")
    msg = str(err.value)
    assert "look.toml" in msg
    for word in words:
        assert word in msg


# ----------------------------------------------------------------------------- 10. seeds


def test_seed_policy(capsule):
    base = SceneSpec().replace(render={"width": 32, "height": 32, "spp": 4})
    r = _capsule_renderer(capsule, base.replace(render={"seed_policy": "frame"}))
    r.render(frame=0)
    a = r.last
    r.render(frame=1)
    b = r.last
    assert a is not None and b is not None
    assert not np.array_equal(a.raw, b.raw)
    r = _capsule_renderer(capsule, base.replace(render={"seed_policy": "fixed"}))
    r.render(frame=0)
    a = r.last
    r.render(frame=1)
    b = r.last
    assert a is not None and b is not None
    assert np.array_equal(a.raw, b.raw) and np.array_equal(a.shown, b.shown)


def test_every_frame_renders_at_the_configured_spp(capsule):
    """The aux pass (aux_spp samples) must not change the beauty's sample count for later
    frames (``mi.render(spp=N)`` sets the sampler's count): with a fixed seed, frames 0..2 of
    a still scene are bit-identical, and the sampler still takes ``render.spp``."""
    spec = SceneSpec().replace(render={"width": 32, "height": 32, "spp": 16, "aux_spp": 1})
    r = _capsule_renderer(capsule, spec)
    raws = []
    for k in range(3):
        r.render(frame=k)
        assert r.last is not None
        raws.append(r.last.raw)
    assert np.array_equal(raws[0], raws[1]) and np.array_equal(raws[1], raws[2])
    assert r.scene.sensors()[0].sampler().sample_count() == r.spp == 16


def test_stimuli_default_to_720p():
    from harness.workflows.stimuli import VideoSpec

    v = VideoSpec()
    assert v.width >= 1280 and v.height >= 720


# ----------------------------------------------------------------------------- 11. EXR layers


def test_exr_layers_round_trip(tmp_path):
    import OpenImageIO as oiio

    rng = np.random.default_rng(7)
    main_img = rng.random((12, 10, 4), dtype=np.float32)
    layers = {
        "raw": rng.random((12, 10, 4), dtype=np.float32) * 5.0,
        "albedo": rng.random((12, 10, 3), dtype=np.float32),
        "normal": rng.random((12, 10, 3), dtype=np.float32) * 2.0 - 1.0,
    }
    path = tmp_path / "frame.exr"
    write_exr(path, main_img, layers=layers)
    back = read_exr_layers(path)
    assert set(back) == {"", "raw", "albedo", "normal"}
    np.testing.assert_array_equal(back[""], main_img)
    for name, values in layers.items():
        assert back[name].dtype == np.float32
        np.testing.assert_array_equal(back[name], values)
    inp = oiio.ImageInput.open(str(path))
    try:
        names = list(inp.spec().channelnames)
    finally:
        inp.close()
    assert {"normal.X", "normal.Y", "normal.Z"} <= set(names)
    assert not any(n.startswith("normal.") and n[-1] in "RGB" for n in names)
    assert {"albedo.R", "albedo.G", "albedo.B", "raw.A"} <= set(names)
    only_main = read_image(path)
    assert only_main.shape == (12, 10, 4)
    np.testing.assert_array_equal(only_main, main_img)
    with pytest.raises(ValueError):
        write_exr(tmp_path / "bad.exr", main_img, layers={"bad name": layers["albedo"]})
    with pytest.raises(ValueError):
        write_exr(tmp_path / "bad.exr", main_img, layers={"a.b": layers["albedo"]})
    with pytest.raises(ValueError):
        write_exr(tmp_path / "bad.exr", main_img, layers={"albedo": np.zeros((6, 10, 3))})


# ----------------------------------------------------------------------------- 12. colorbar


def test_weight_colorbar_ends_are_exact():
    bar = weight_colorbar(400)
    assert bar.ndim == 3 and bar.shape[1] == 400 and bar.shape[2] == 3
    g = to_srgb8(bar)[..., 0].astype(int)
    edge = int(to_srgb8(np.full((1, 1, 3), 0.25, np.float32))[0, 0, 0])
    # the bar's rows and its frame's: long runs of non-white pixels (text rows have far
    # fewer); the first and last are the frame, one gray line each
    framed = np.flatnonzero((g < 255).sum(axis=1) > 400 // 4)
    assert framed.size >= 10 and (np.diff(framed) == 1).all()
    rows = framed[1:-1]
    row = g[rows[rows.size // 2]]
    left = int(np.flatnonzero(row < 255)[0])  # the frame's left side, after the margin
    assert row[left] == edge and row[left - 1] == 255
    c0 = left + 1  # leftmost bar pixel: black
    assert row[c0] == 0
    right = int(np.flatnonzero(row < 255)[-1])  # the frame's right side
    assert row[right] == edge and row[right + 1] == 255
    c1 = right - 1  # rightmost bar pixel: white
    assert row[c1] == 255
    for r in (framed[0], framed[-1]):  # the frame's top and bottom lines span it
        np.testing.assert_array_equal(g[r, left : right + 1], edge)
    ramp = row[c0 : c1 + 1]
    assert (np.diff(ramp) > 0).all()  # strictly increasing from -1 to +1
    assert 0.4 * 400 <= ramp.size <= 0.6 * 400
    assert abs(int(ramp[ramp.size // 2]) - 128) <= 2  # 0 in the middle
    for r in rows:  # every bar row is the same gradient
        np.testing.assert_array_equal(g[r, c0 : c1 + 1], ramp)


def test_weight_colorbar_text_height_sets_its_size():
    """Given a text height (a figure's label band), the colorbar's bands and bar keep that
    size on any width, and its text is about as tall as a label of that band; without one
    it grows with the width."""
    sized = weight_colorbar(1600, text_height=30)
    assert sized.shape[0] == 30 + round(30 / 1.6) + 30 + 8
    assert weight_colorbar(800, text_height=30).shape[0] == sized.shape[0]
    assert weight_colorbar(1600).shape[0] > 1.4 * sized.shape[0]  # 46-row bands by default
    title = to_srgb8(sized)[:30, :, 0] < 128  # the title's ink, in its band
    rows = np.flatnonzero(title.any(axis=1))
    assert 10 <= rows[-1] - rows[0] + 1 <= 24  # "displacement weight" at 21 px (0.7 x 30)
    with pytest.raises(ValueError, match="text_height"):
        weight_colorbar(400, text_height=0)


def test_turntable_whose_sweep_changes_layout_has_no_hole():
    """The sweep's depth follows the subject's extent along each view, so its rows (and
    vertex and face counts) change from view to view for a spiky, off-center subject: the
    demo's 12-view turntable of the thrown object (views 1, 5, 7 and 11 have 1,728
    vertices, the others 1,760). Every sample of every view still hits the backdrop (with
    the old faces kept on a new layout, a quarter of the floor under the subject was a
    hole in those four views)."""
    from harness.workflows.demo import SHOWCASE

    anim = load_animation("builtin:thrown")
    V = smear_animation(anim).positions[round(SHOWCASE["thrown"] * (anim.n_frames - 1))]
    spec = SceneSpec().replace(
        render={"width": 64, "height": 64, "spp": 1, "denoise": False}, camera={"azimuth": 20.0}
    )
    r = MitsubaRenderer(
        spec=spec, parts=[single_part(anim.F, len(V), color=(0.8, 0.8, 0.8))], extent=V
    )
    r.set_positions(V)
    counts, bad = set(), {}
    for k, pose in enumerate(turntable_cameras(V, spec.camera, 12, aspect=1.0)):
        r.set_camera(pose)
        counts.add(len(r._backdrop_mesh()[0]))
        a = r.render(frame=k)[..., 3]
        if (a < 1.0).any():
            bad[k] = int((a < 1.0).sum())
    assert len(counts) > 1  # the layout does change between views
    assert not bad, f"pixels with alpha < 1 per view: {bad}"
