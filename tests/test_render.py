"""Mitsuba rendering: determinism, a golden image, weight colors, textures, sequences, MP4.

Render tests stay tiny (<= 64x64) so the suite stays fast.
"""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from conftest import GOLDEN_DIR

from harness.cli import main
from harness.errors import InputError
from harness.io.assets import shared_assets_dir
from harness.io.load import load_animation
from harness.render.colors import weight_colors, weights_to_display
from harness.render.images import compare_images, image_digest, read_image, write_exr
from harness.render.mitsuba_backend import MitsubaRenderer, RenderPart, single_part
from harness.render.pipeline import render_frames
from harness.render.scene import (
    SceneSpec,
    bounding_sphere,
    camera_path,
    load_scene,
    parse_scene,
    turntable_cameras,
)
from harness.render.video import video_info
from smear import smear_animation

#: Raw radiance, nothing on top: no denoising, exposure or tone curve.
PHYSICAL = {"denoise": False, "exposure": 0.0, "tone": "standard"}
#: Lit by a uniform environment of radiance 1 only (a diffuse surface that sees only the
#: sky shows its albedo).
UNIFORM_SKY = {
    "key_intensity": 0.0,
    "fill_intensity": 0.0,
    "rim_intensity": 0.0,
    "env_intensity": 1.0,
    "environment": "uniform",
}
TINY = SceneSpec().replace(render={"width": 48, "height": 48, "spp": 16, "seed": 0})


@pytest.fixture(scope="module")
def capsule():
    anim = load_animation("builtin:capsule_bend")
    return anim, smear_animation(anim)


def _render_once(capsule, spec=TINY):
    anim, res = capsule
    return render_frames(res.positions[20:21], anim.F, spec=spec).images[0]


# ----------------------------------------------------------------------------- colors


def test_weight_colors_map_exactly():
    c = weight_colors(np.array([1.0, -1.0, 0.0, 2.0, -5.0]))
    np.testing.assert_array_equal(c[0], [1.0, 1.0, 1.0])  # +1 white
    np.testing.assert_array_equal(c[1], [0.0, 0.0, 0.0])  # -1 black
    np.testing.assert_allclose(weights_to_display(np.array([0.0]))[0], [0.5, 0.5, 0.5])  # gray
    np.testing.assert_array_equal(c[3], c[0])  # saturates
    np.testing.assert_array_equal(c[4], c[1])
    d = weights_to_display(np.array([-1.0, 0.0, 1.0]), colormap="diverging")
    assert d[0, 2] > d[0, 0] and d[2, 0] > d[2, 2]  # blue for -1, red for +1
    np.testing.assert_allclose(d[1], [0.865] * 3)
    with pytest.raises(ValueError):
        weight_colors(np.zeros(2), colormap="rainbow")


def test_rendered_weight_colors_are_ordered(capsule):
    """White vertices render brighter than black ones under the same light."""
    anim, res = capsule
    spec = TINY.replace(
        material={"mode": "weights"},
        light={"key_intensity": 0.0},
        ground={"enabled": False},
        render={"background": "transparent"},
    )
    V = res.positions[20]
    r = MitsubaRenderer(
        spec=spec,
        parts=[single_part(anim.F, anim.n_vertices, color=(0.8,) * 3)],
        extent=V,
        vertex_colors=True,
    )
    r.set_positions(V)
    r.set_camera(camera_path(V[None], spec.camera)[0])
    means = []
    for w in (-1.0, 0.0, 1.0):
        r.set_colors(weight_colors(np.full(anim.n_vertices, w)))
        img = r.render()
        hit = img[..., 3] > 0.99
        means.append(float(img[hit][:, :3].mean()))
    # black reflects nothing (OIDN's fast filter, the default's, leaves about 1e-11 there)
    assert 0.0 <= means[0] < 1e-9 and means[0] < means[1] < means[2]


# ----------------------------------------------------------------------------- scene


def test_scene_file_parsing(tmp_path):
    p = tmp_path / "scene.toml"
    p.write_text(
        "[render]\nspp = 8\nwidth = 32\n[camera]\npath = 'follow'\n[material]\nmode = 'weights'\n"
    )
    s = load_scene(p)
    assert s.render.spp == 8 and s.render.width == 32 and s.render.height == 512
    assert s.camera.path == "follow" and s.material.mode == "weights"
    for text, msg in [
        ("[renderer]\nspp = 1", "unknown section [renderer]"),
        ("[render]\nsamples = 4", "unknown key 'samples' in [render]"),
        ("[render]\nspp = 0", "[render] spp must be an integer in [1, 1048576], got 0"),
        ("[render]\nfilter = 'lanczos'", "filter must be one of"),
        ("[camera]\nfov = 200", "fov must be a finite number in [0.01, 179], got 200"),
        (
            "[ground]\ncolor = [2, 0, 0]",
            "[ground] color[0] must be a finite number in [0, 1], got 2",
        ),
    ]:
        p.write_text(text)
        with pytest.raises(InputError) as err:
            load_scene(p)
        assert str(p) in str(err.value) and msg in str(err.value)
    assert parse_scene({}) == SceneSpec()


def test_cameras_frame_the_animation(capsule):
    anim, res = capsule
    cams = camera_path(res.positions, TINY.camera)
    assert len(cams) == anim.n_frames and len({c.origin for c in cams}) == 1  # fixed
    c, r = bounding_sphere(res.positions)
    d = np.linalg.norm(np.array(cams[0].origin) - c)
    assert d > r  # outside the bounding sphere
    follow = camera_path(res.positions, TINY.camera.__class__(path="follow"))
    assert len({f.origin for f in follow}) > 1
    # the follow camera keeps the centroid at one depth along the view axis (constant size)
    depth = []
    for k, pose in enumerate(follow):
        f = np.array(pose.target) - np.array(pose.origin)
        f /= np.linalg.norm(f)
        depth.append(float(np.dot(res.positions[k].mean(axis=0) - np.array(pose.origin), f)))
    np.testing.assert_allclose(depth, depth[0], rtol=1e-9)
    tt = turntable_cameras(res.positions[10], TINY.camera, 4)
    dists = [np.linalg.norm(np.array(t.origin) - np.array(t.target)) for t in tt]
    np.testing.assert_allclose(dists, dists[0])
    assert len({t.origin for t in tt}) == 4


# ----------------------------------------------------------------------------- determinism, golden


def test_determinism_in_process(capsule):
    a = _render_once(capsule)
    b = _render_once(capsule)
    assert a.shape == (48, 48, 4) and a.dtype == np.float32
    assert image_digest(a) == image_digest(b)


_PROC = """
import numpy as np
from harness.io.load import load_animation
from harness.render.images import image_digest
from harness.render.pipeline import render_frames
from harness.render.scene import SceneSpec
from smear import smear_animation
anim = load_animation("builtin:capsule_bend")
res = smear_animation(anim)
spec = SceneSpec().replace(render={"width": 48, "height": 48, "spp": 16, "seed": 0})
print("DIGEST", image_digest(render_frames(res.positions[20:21], anim.F, spec=spec).images[0]))
"""


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_determinism_across_processes(capsule):
    root = Path(__file__).resolve().parents[1]
    out = [
        subprocess.run(
            [sys.executable, "-c", _PROC], cwd=root, capture_output=True, text=True, check=True
        ).stdout
        for _ in range(2)
    ]
    digests = [line.split()[1] for o in out for line in o.splitlines() if line.startswith("DIGEST")]
    assert len(digests) == 2 and digests[0] == digests[1] == image_digest(_render_once(capsule))


def test_golden_image(capsule, tmp_path, update_golden):
    """The studio scene of the bending capsule against a stored 48x48 golden render.

    The render is deterministic for a given variant and Mitsuba/Dr.Jit build, so on the
    machine that made the golden the difference is 0. Other CPUs or LLVM versions may
    round differently (a few ulps per sample, well under 1e-4 per pixel), while a real
    change (moved light or camera, other material, other geometry) moves the mean error
    above 5e-3 and a visible fraction of pixels past 2/255. The thresholds sit between
    the two: mean abs error <= 1e-3, at most 0.5% of the pixels off by more than 2/255.
    """
    img = _render_once(capsule)
    golden = GOLDEN_DIR / "capsule_bend_f20_48.exr"
    meta = GOLDEN_DIR / "capsule_bend_f20_48.json"
    from harness.render.variant import init_mitsuba

    _, choice = init_mitsuba()
    if update_golden:
        GOLDEN_DIR.mkdir(exist_ok=True)
        write_exr(golden, img)
        r = TINY.render
        meta.write_text(
            json.dumps(
                {
                    "variant": choice.variant,
                    "spp": r.spp,
                    "adaptive_spp": r.adaptive_spp,
                    "adaptive_fraction": r.adaptive_fraction,
                    "seed": r.seed,
                }
            )
            + "\n"
        )
        pytest.skip("golden regenerated")
    info = json.loads(meta.read_text())
    ref = read_image(golden)
    diff = compare_images(img, ref, threshold=2.0 / 255.0)
    if info["variant"] != choice.variant:
        # Another variant (a GPU, or scalar_rgb) traces other samples: no bit match, but the
        # same scene within sampling noise, compared instead of skipped. A moved light,
        # camera, material or mesh moves the mean error far beyond this.
        assert diff.mean_abs <= 0.02, (
            f"{choice.variant} render differs from the {info['variant']} golden ({diff})"
        )
        return
    # The same numbers through OpenImageIO's own comparison (ImageBufAlgo.compare).
    import OpenImageIO as oiio

    result = oiio.ImageBufAlgo.compare(_imagebuf(img), oiio.ImageBuf(str(golden)), 2.0 / 255.0, 1.0)
    assert result.meanerror == pytest.approx(diff.mean_abs, rel=1e-3, abs=1e-9)
    n_pixels = img.shape[0] * img.shape[1]
    assert result.nfail / n_pixels == pytest.approx(diff.fail_fraction, abs=1.0 / n_pixels)
    if diff.mean_abs > 1e-3 or diff.fail_fraction > 0.005:
        from harness.render.images import difference_image, write_png

        write_png(tmp_path / "new.png", img)
        write_png(tmp_path / "golden.png", ref)
        write_png(tmp_path / "diff.png", difference_image(img, ref))
        pytest.fail(f"render differs from golden ({diff}); images in {tmp_path}")


def _imagebuf(img: np.ndarray):
    import OpenImageIO as oiio

    spec = oiio.ImageSpec(img.shape[1], img.shape[0], img.shape[2], oiio.FLOAT)
    buf = oiio.ImageBuf(spec)
    buf.set_pixels(oiio.ROI(), np.ascontiguousarray(img, dtype=np.float32))
    return buf


def test_planted_change_is_detected(capsule):
    """The golden thresholds catch a moved key light."""
    a = _render_once(capsule)
    b = _render_once(capsule, TINY.replace(light={"key_azimuth": 60.0}))
    diff = compare_images(a, b, threshold=2.0 / 255.0)
    assert diff.mean_abs > 1e-3 or diff.fail_fraction > 0.005


# ----------------------------------------------------------------------------- textures


@pytest.mark.skipif(
    not (shared_assets_dir() / "KayKit_Knight" / "Knight.glb").is_file(),
    reason="shared assets not found",
)
def test_texture_lookup_on_knight():
    """The Knight rendered with its glTF texture under a uniform environment shows the
    texture's colors: the image matches (in mean color over the character) a render where
    each vertex carries the texture color at its UV, sampled on the
    CPU by :func:`harness.render.materials.sample_texture`, and differs from clay."""
    from harness.render.materials import read_gltf_materials, vertex_base_colors

    anim = load_animation(shared_assets_dir() / "KayKit_Knight" / "Knight.glb", clip="Idle")
    spec = SceneSpec().replace(
        render={"width": 64, "height": 64, "spp": 16, "background": "transparent"} | PHYSICAL,
        light=UNIFORM_SKY,
        ground={"enabled": False},
        material={"mode": "gltf", "unlit_weights": False},
    )
    V = anim.X[0]
    textured = render_frames(V[None], anim.F, spec=spec, anim=anim).images[0]
    base = vertex_base_colors(anim, read_gltf_materials(anim.source))[:, :3]
    r = MitsubaRenderer(
        spec=spec,
        parts=[single_part(anim.F, anim.n_vertices, color=(0.8,) * 3)],
        extent=V,
        vertex_colors=True,
    )
    r.set_positions(V)
    r.set_colors(base)
    r.set_camera(camera_path(V[None], spec.camera)[0])
    per_vertex = r.render()
    clay = render_frames(V[None], anim.F, spec=spec.replace(material={"mode": "clay"})).images[0]
    mask = (textured[..., 3] > 0.99) & (per_vertex[..., 3] > 0.99)
    assert mask.sum() > 200
    t, p, c = (img[mask][:, :3].mean(0) for img in (textured, per_vertex, clay))
    # Vertex colors are a low-pass version of the texture: means agree to a few percent.
    np.testing.assert_allclose(t, p, atol=0.03)
    assert np.abs(t - c).min() > 0.1  # far from clay: the texture is dark metal and skin


def test_textured_quad_matches_texture():
    """A textured square facing the camera under a uniform environment of radiance 1 shows
    albedo exactly (a diffuse plane seeing only the sky reflects its albedo): each quadrant
    of a 2x2 texture appears in the glTF orientation (uv (0,0) at the image's top-left)."""
    tex = np.zeros((2, 2, 4), np.float32)
    tex[..., 3] = 1
    tex[0, 0, :3] = [0.8, 0.1, 0.1]  # top-left: red
    tex[0, 1, :3] = [0.1, 0.8, 0.1]  # top-right: green
    tex[1, 0, :3] = [0.1, 0.1, 0.8]  # bottom-left: blue
    tex[1, 1, :3] = [0.8, 0.8, 0.1]  # bottom-right: yellow
    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], float)
    uv = np.array([[0, 1], [1, 1], [1, 0], [0, 0]], float)  # glTF: v grows downward
    F = np.array([[0, 1, 2], [0, 2, 3]])
    part = RenderPart(
        "quad", np.arange(4), F, uv=uv, base_color=(1, 1, 1), texture=tex, filter="nearest"
    )
    spec = SceneSpec().replace(
        render={"width": 32, "height": 32, "spp": 256} | PHYSICAL,
        light=UNIFORM_SKY,
        ground={"enabled": False},
        camera={"azimuth": 0.0, "elevation": 0.0, "fov": 20.0, "margin": 0.6},
    )
    r = MitsubaRenderer(spec=spec, parts=[part], extent=V)
    r.set_positions(V)
    r.set_camera(camera_path(V[None], spec.camera)[0])
    img = r.render()
    q = {"tl": img[10, 10, :3], "tr": img[10, 21, :3], "bl": img[21, 10, :3], "br": img[21, 21, :3]}
    np.testing.assert_allclose(q["tl"], tex[0, 0, :3], atol=0.02)
    np.testing.assert_allclose(q["tr"], tex[0, 1, :3], atol=0.02)
    np.testing.assert_allclose(q["bl"], tex[1, 0, :3], atol=0.02)
    np.testing.assert_allclose(q["br"], tex[1, 1, :3], atol=0.02)


# ----------------------------------------------------------------------------- sequences, CLI


def test_sequence_reuses_scene_and_kernel(capsule, monkeypatch):
    import drjit as dr
    import mitsuba as mi

    anim, res = capsule
    loads = []
    real_load = mi.load_dict
    monkeypatch.setattr(mi, "load_dict", lambda *a, **k: loads.append(1) or real_load(*a, **k))
    render_frames(res.positions[10:12], anim.F, spec=TINY)  # warm: kernels compiled
    builds_for_two = len(loads)
    loads.clear()
    dr.set_flag(dr.JitFlag.KernelHistory, True)
    dr.kernel_history()  # clear
    try:
        out = render_frames(res.positions[10:16], anim.F, spec=TINY)
        history = dr.kernel_history()
    finally:
        dr.set_flag(dr.JitFlag.KernelHistory, False)
    assert len(out.images) == 6
    # frames differ (the mesh moves) but the scene was built once: six frames load as many
    # Mitsuba objects as two did
    assert image_digest(out.images[0]) != image_digest(out.images[5])
    assert len(loads) == builds_for_two
    # and every kernel of the six frames came from the cache (none compiled again)
    launched = [k for k in history if k.get("type") == dr.KernelType.JIT]
    assert launched and all(k.get("cache_hit") or k.get("cache_disk") for k in launched)


def test_render_cli_names_frames_by_source_frame(tmp_path):
    """``--frames 3:5`` writes frame_0003 and frame_0004 (the manifest's frames), not
    frame_0000 and frame_0001."""
    out = tmp_path / "r"
    r = CliRunner().invoke(
        main,
        [
            "render",
            "builtin:capsule_bend",
            "--frames",
            "3:5",
            "--out",
            str(out),
            "--res",
            "16",
            "--spp",
            "1",
            "--no-denoise",
        ],
    )
    assert r.exit_code == 0, r.output
    names = sorted(p.name for p in (out / "frames").iterdir())
    assert names == ["frame_0003.exr", "frame_0003.png", "frame_0004.exr", "frame_0004.png"]
    m = json.loads((out / "manifest.json").read_text())
    assert m["frames"] == [3, 4]
    assert sorted(f for f in m["outputs"] if f.startswith("frames/")) == [
        f"frames/{n}" for n in names
    ]


def test_render_cli_bake_dir_sequence_turntable_mp4(tmp_path):
    bake_dir = tmp_path / "bake"
    r = CliRunner().invoke(
        main,
        [
            "bake",
            "builtin:capsule_translate",
            "--frames",
            "10:16",
            "--out",
            str(bake_dir),
            "--no-ply",
        ],
    )
    assert r.exit_code == 0, r.output
    out = tmp_path / "render"
    r = CliRunner().invoke(
        main, ["render", str(bake_dir), "--out", str(out), "--res", "32", "--spp", "4", "--weights"]
    )
    assert r.exit_code == 0, r.output
    assert "rendered 6 image(s)" in r.stdout
    assert len(sorted((out / "frames").glob("frame_*.png"))) == 6
    assert len(sorted((out / "frames").glob("frame_*.exr"))) == 6
    exr = read_image(out / "frames" / "frame_0000.exr")
    assert exr.shape == (32, 32, 4) and exr.dtype == np.float32
    info = video_info(out / "sequence.mp4")
    assert (info.n_frames, info.width, info.height) == (6, 32, 32)
    assert info.codec == "h264" and info.pix_fmt == "yuv420p"
    assert (out / "sequence.gif").is_file()
    m = json.loads((out / "manifest.json").read_text())
    assert (
        m["variant"]
        and m["scene"]["material"]["mode"] == "weights"
        and m["frames"] == list(range(6))
    )
    tt = tmp_path / "tt"
    r = CliRunner().invoke(
        main,
        [
            "render",
            str(bake_dir),
            "--out",
            str(tt),
            "--res",
            "32",
            "--spp",
            "4",
            "--turntable",
            "4",
            "--original",
        ],
    )
    assert r.exit_code == 0, r.output
    assert len(sorted((tt / "turntable").glob("view_*.png"))) == 4
    assert video_info(tt / "turntable.mp4").n_frames == 4


def test_render_cli_errors(tmp_path):
    r = CliRunner().invoke(main, ["render", "builtin:thrown", "--out", str(tmp_path), "--beta"])
    assert r.exit_code == 2 and "no beta to paint" in r.stderr
    r = CliRunner().invoke(
        main,
        [
            "render",
            "builtin:thrown",
            "--out",
            str(tmp_path),
            "--variant",
            "cuda_ad_rgb",
            "--res",
            "8",
            "--spp",
            "1",
        ],
    )
    from harness.render.variant import cuda_usable

    if cuda_usable():
        assert r.exit_code == 0, r.output
    else:  # this machine: no GPU answers, so the forced variant is refused in one line
        assert r.exit_code == 2, r.output
        assert "needs an NVIDIA GPU" in r.stderr
