"""Paper figures: every config loads; quick figures render; secant planes are right."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from image_checks import assert_shows_subject, grid_cells

from harness.cli import main
from harness.errors import InputError
from harness.io.assets import shared_assets_dir
from harness.io.load import load_animation
from harness.render.images import linear_to_srgb, read_image
from harness.workflows.figures import (
    FIGURE_DIR,
    figure_configs,
    load_figure,
    make_figure,
    painted_ramp,
    secant_plane_quads,
)

EXPECTED = {
    "fig3",
    "fig4",
    "fig5",
    "fig6",
    "fig7",
    "stepped",
    "naive",
    "effects",
    "effects_thrown",
    "generations",
}

KNIGHT = shared_assets_dir() / "KayKit_Knight" / "Knight.glb"
needs_knight = pytest.mark.skipif(not KNIGHT.is_file(), reason="shared assets not found")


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
    assert info["figure"] == name and len(info["panels"]) == len(spec.panels)
    # the 96-pixel panels of the grid (with the weights' colour bar below it), each showing
    # the subject
    n = len(spec.panels)
    grid_h = -(-n // cols) * (16 + 96 + 8) + 8
    assert img.shape[0] > grid_h  # the colour bar: every one of these paints weights
    for i, cell in enumerate(grid_cells(img[:grid_h], n, (96, 96), columns=cols)):
        assert_shows_subject(cell, f"{name} panel {i} ({spec.panels[i].show})")


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_quick_video_figure_and_cli(tmp_path):
    r = CliRunner().invoke(
        main, ["figures", "--quick", "--only", "stepped", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    from harness.render.video import video_info

    info = video_info(tmp_path / "stepped.mp4")
    assert info.n_frames == 12 and info.codec == "h264"
    assert (tmp_path / "contact_sheet.png").is_file()
    still = read_image(tmp_path / "stepped.png")
    assert (info.width, info.height) == (still.shape[1], still.shape[0])  # the still's grid
    for i, cell in enumerate(grid_cells(still, 4, (96, 96), columns=4)):
        assert_shows_subject(cell, f"stepped panel {i}")
    # the contact sheet shows the one figure made, labelled
    (sheet_cell,) = grid_cells(
        read_image(tmp_path / "contact_sheet.png"), 1, still.shape[:2], padding=8
    )
    assert np.abs(linear_to_srgb(sheet_cell) - linear_to_srgb(still)).max() <= 1 / 255
    r = CliRunner().invoke(main, ["figures", "--quick", "--only", "fig99", "--out", str(tmp_path)])
    assert r.exit_code == 2 and "unknown figure" in r.stderr


@needs_knight
def test_quick_character_figure(tmp_path):
    spec = load_figure(FIGURE_DIR / "fig5.toml")
    spec = type(spec)(**{**spec.__dict__, "video": False})
    result = make_figure(spec, tmp_path, quick=True)
    assert Path(result.image).is_file()
    assert result.video is None and result.panels == len(spec.panels) == 4
    # four 96-pixel panels in a row (no painted weights: no colour bar), the Knight in each
    cells = grid_cells(read_image(result.image), 4, (96, 96), columns=spec.columns)
    for i, cell in enumerate(cells):
        assert_shows_subject(cell, f"fig5 panel {i} ({spec.panels[i].show})")
    assert [spec.panels[i].show for i in range(4)] == ["original", "smear", "smear", "smear"]
    for i in (1, 2, 3):  # each smear changes the picture of the original
        assert np.abs(cells[i] - cells[0]).max() > 0.05
    info = json.loads((tmp_path / "fig5.json").read_text())
    assert info["figure"] == "fig5" and info["quick"] is True
    assert info["input"].endswith("Knight.glb") and not (tmp_path / "fig5.mp4").exists()


@needs_knight
def test_quick_generations_figure(tmp_path):
    """The 2023 and 2024 weights side by side: five panels, the two methods' weights and
    smears differ, and the caption's numbers are the ribbon weights' at the frame."""
    from smear import WeightOptions, compute_weights

    spec = load_figure(FIGURE_DIR / "generations.toml")
    assert [p.show for p in spec.panels] == ["original", "weights", "weights", "smear", "smear"]
    result = make_figure(spec, tmp_path, quick=True)
    img = read_image(result.image)
    grid_h = 16 + 96 + 8 + 8  # one row of 96-pixel panels, the colour bar below
    cells = grid_cells(img[:grid_h], 5, (96, 96), columns=5)
    for i, cell in enumerate(cells):
        assert_shows_subject(cell, f"generations panel {i} ({spec.panels[i].show})")
    assert np.abs(cells[2] - cells[1]).max() > 0.05  # the weights differ
    assert np.abs(cells[4] - cells[3]).max() > 0.05  # and so do the smears
    info = json.loads((tmp_path / "generations.json").read_text())
    assert [p.get("style", {}).get("weights", {}).get("method") for p in info["panels"]] == [
        None,
        None,
        "ribbon",
        None,
        "ribbon",
    ]
    # the caption: -3.9 and +3.6 in frame 16, -4.4 and +4.5 over the clip, 4% past +-1
    anim = load_animation(KNIGHT, clip=spec.clip)
    w = compute_weights(anim, WeightOptions(method="ribbon")).delta_bar
    assert spec.frame == 16
    assert (round(w[16].min(), 1), round(w[16].max(), 1)) == (-3.9, 3.6)
    assert (round(w.min(), 1), round(w.max(), 1)) == (-4.4, 4.5)
    assert round(100 * np.mean(np.abs(w[16]) > 1)) == 4
    assert "-3.9 and +3.6" in spec.paper and "-4.4 and +4.5" in spec.paper
