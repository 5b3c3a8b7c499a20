"""Paper figures: every config loads; quick figures render; secant planes are right."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.io.assets import shared_assets_dir
from harness.io.load import load_animation
from harness.render.images import read_image
from harness.workflows.figures import (
    FIGURE_DIR,
    figure_configs,
    load_figure,
    make_figure,
    painted_ramp,
    secant_plane_quads,
)

EXPECTED = {"fig3", "fig4", "fig5", "fig6", "fig7", "stepped", "naive", "effects", "effects_thrown"}


def test_every_figure_config_loads_and_states_the_paper():
    specs = {load_figure(p).name: load_figure(p) for p in figure_configs()}
    assert EXPECTED <= set(specs)
    for spec in specs.values():
        assert spec.title and len(spec.paper) > 60  # says what the paper's figure shows
        assert spec.panels
    assert any(p.show == "planes" for p in specs["fig3"].panels)
    assert any(p.show == "swept" for p in specs["fig6"].panels)
    assert specs["stepped"].video and specs["fig5"].video


def test_figure_config_errors(tmp_path):
    p = tmp_path / "bad.toml"
    p.write_text(
        'name = "x"\ntitle = "t"\npaper = "p"\ninput = "builtin:thrown"\ncolour = 1\npanels = []\n'
    )
    with pytest.raises(InputError, match="unknown key 'colour'"):
        load_figure(p)
    head = 'name = "x"\ntitle = "t"\npaper = "p"\ninput = "builtin:thrown"\n'
    p.write_text(head + '[[panels]]\nshow = "hologram"\n')
    with pytest.raises(InputError, match="show must be one of"):
        load_figure(p)


def test_secant_planes_contain_the_bone_axis():
    anim = load_animation("builtin:capsule_bend")
    f = 16
    V, F = secant_plane_quads(anim, f, bone_axis=True)
    assert V.shape == (8, 3) and F.shape == (4, 3)  # one quad per bone
    for b in range(2):
        quad = V[4 * b : 4 * b + 4]
        n = np.cross(quad[1] - quad[0], quad[3] - quad[0])
        n /= np.linalg.norm(n)
        head, tail = anim.skeleton.heads[f, b], anim.skeleton.tails[f, b]
        # both bone extremities lie in the plane of the quad
        assert abs((head - quad[0]) @ n) < 1e-9 and abs((tail - quad[0]) @ n) < 1e-9


def test_painted_ramp():
    anim = load_animation("builtin:capsule_translate")
    w = painted_ramp(anim, axis="y", low=0.2, high=0.9)
    assert w.min() == pytest.approx(0.2) and w.max() == pytest.approx(0.9)
    assert np.corrcoef(w, anim.rest[:, 1])[0, 1] > 0.999


@pytest.mark.parametrize("name", ["fig3", "fig7", "naive"])
def test_quick_figure_renders(tmp_path, name):
    result = make_figure(load_figure(FIGURE_DIR / f"{name}.toml"), tmp_path, quick=True)
    img = read_image(result.image)
    spec = load_figure(FIGURE_DIR / f"{name}.toml")
    cols = spec.columns or len(spec.panels)
    assert img.shape[1] > cols * 96  # panels side by side, with labels
    info = json.loads((tmp_path / f"{name}.json").read_text())
    assert info["paper"] == spec.paper and info["quick"] is True


def test_quick_video_figure_and_cli(tmp_path):
    r = CliRunner().invoke(
        main, ["figures", "--quick", "--only", "stepped", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    from harness.render.video import video_info

    info = video_info(tmp_path / "stepped.mp4")
    assert info.n_frames == 12 and info.codec == "h264"
    assert (tmp_path / "contact_sheet.png").is_file()
    r = CliRunner().invoke(main, ["figures", "--quick", "--only", "fig99", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "unknown figure" in r.stderr


@pytest.mark.skipif(
    not (shared_assets_dir() / "KayKit_Knight" / "Knight.glb").is_file(),
    reason="shared assets not found",
)
def test_quick_character_figure(tmp_path):
    spec = load_figure(FIGURE_DIR / "fig5.toml")
    spec = type(spec)(**{**spec.__dict__, "video": False})
    result = make_figure(spec, tmp_path, quick=True)
    assert Path(result.image).is_file()
