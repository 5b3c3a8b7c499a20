"""The effects figure (issue 10): original | elongated | motion lines | multiples | swept
volume on the Knight and on the thrown object, in quick mode."""

from __future__ import annotations

import dataclasses
import json

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.io.assets import ASSETS_ENV, knight_path
from harness.render.images import read_image
from harness.workflows.figures import FIGURE_DIR, _Figure, load_figure, make_figure

NAMES = ("effects", "effects_thrown")
ORIGINAL, ELONGATED, LINES, MULTIPLES, SWEPT = range(5)


def _panels(image: np.ndarray, size: int, n: int) -> list[np.ndarray]:
    """The ``n`` panels of a one-row figure grid of ``size`` px cells (layout of
    :func:`harness.render.images.grid`: 8 px padding, a label band of max(16, 10 %))."""
    pad, band = 8, max(16, round(0.1 * size))
    return [
        image[
            pad + band : pad + band + size,
            pad + c * (size + pad) : pad + c * (size + pad) + size,
            :3,
        ]
        for c in range(n)
    ]


def test_effects_configs():
    for name in NAMES:
        spec = load_figure(FIGURE_DIR / f"{name}.toml")
        assert spec.group == "effects" and spec.video and spec.title and len(spec.paper) > 60
        shows = [p.show for p in spec.panels]
        assert shows == ["original", "smear", "smear", "smear", "swept"]
        ops = [[op["op"] for op in p.style.get("ops", [])] for p in spec.panels]
        assert "lines" in ops[LINES] and "multiples" in ops[MULTIPLES]
        # lines and ghosts on the input pose, so they are the only difference to (a)
        assert spec.panels[LINES].style["elongate"] is False
        assert spec.panels[MULTIPLES].style["elongate"] is False
        assert not spec.panels[SWEPT].video and spec.video_scale < 1
        # the Knight's sword, thinner than a cell, is swept edge-on: contoured a cell out
        assert spec.swept_iso == (1.0 if name == "effects" else 0.0)
    assert load_figure(FIGURE_DIR / "effects.toml").input == str(knight_path())


def test_swept_panels_are_contoured_at_the_figures_iso(tmp_path, monkeypatch):
    import harness.baselines.swept as swept

    p = tmp_path / "iso.toml"
    p.write_text(
        'name = "x"\ntitle = "t"\npaper = "p"\ninput = "builtin:thrown"\nframe = 6\n'
        'swept_iso = 0.75\n[[panels]]\nshow = "swept"\n'
    )
    spec = load_figure(p)
    seen = []
    real = swept.swept_baseline

    def spy(*args, **kw):
        seen.append(kw.get("iso"))
        return real(*args, **kw)

    monkeypatch.setattr(swept, "swept_baseline", spy)
    fig = _Figure(spec, quick=True)
    geo = fig.panel_geometry(spec.panels[0], fig.f)
    assert seen == [0.75] and geo["F"].shape[1] == 3


@pytest.mark.slow
def test_effects_figure_quick(tmp_path):
    """``--only effects`` renders the group; the effect panels differ from the original
    where the effects are, on the trailing side, and nowhere else."""
    r = CliRunner().invoke(
        main, ["figures", "--quick", "--only", "effects", "--out", str(tmp_path)]
    )
    assert r.exit_code == 0, r.output
    from harness.render.video import video_info

    names = [n for n in NAMES if (tmp_path / f"{n}.png").is_file()]
    assert "effects_thrown" in names  # the Knight's needs the shared assets
    assert ("effects" in names) == knight_path().is_file()
    for name in names:
        spec = load_figure(FIGURE_DIR / f"{name}.toml")
        size = spec.quick_scene.render.width
        panels = _panels(read_image(tmp_path / f"{name}.png"), size, 5)
        diff = [np.abs(p - panels[ORIGINAL]).max(axis=-1) for p in panels]
        for i in (ELONGATED, LINES, MULTIPLES, SWEPT):
            assert (diff[i] > 0.05).mean() > 0.005, f"{name}: panel {i} looks like the original"
        for i in (LINES, MULTIPLES):
            # the same render of the subject underneath: most pixels identical
            assert (diff[i] < 1e-3).mean() > 0.6, f"{name}: panel {i} differs everywhere"
        if name == "effects_thrown":  # flies to the right: lines and ghosts trail on the left
            cols = np.arange(size)[None, :]
            for i in (LINES, MULTIPLES):
                w = diff[i] > 0.05
                assert (cols * w).sum() / w.sum() < 0.5 * size
        info = video_info(tmp_path / f"{name}.mp4")
        assert info.n_frames == spec.quick_frames  # a short video around the frame
        assert info.width >= 4 * size and info.width < 5 * size  # no swept panel
        meta = json.loads((tmp_path / f"{name}.json").read_text())
        assert meta["quick"] is True and len(meta["panels"]) == 5
    assert "effects_thrown" in r.output


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_shared_subject_render_matches_own_render():
    """A multiples panel drawn over the original's render equals the panel rendered alone."""
    spec = load_figure(FIGURE_DIR / "effects_thrown.toml")
    fixed = {"camera": {"path": "fixed"}}  # the framing of both figures is then the same
    spec = dataclasses.replace(
        spec, scene=spec.scene.replace(**fixed), quick_scene=spec.quick_scene.replace(**fixed)
    )
    both = dataclasses.replace(spec, panels=(spec.panels[ORIGINAL], spec.panels[MULTIPLES]))
    alone = dataclasses.replace(spec, panels=(spec.panels[MULTIPLES],))
    fb, fa = _Figure(both, quick=True), _Figure(alone, quick=True)
    frames = [fb.f, fb.f + 1]
    ib, ia = fb.render(frames, video=True), fa.render(frames, video=True)
    for k in range(len(frames)):
        assert np.abs(ib[k][1] - ia[k][0]).max() < 1e-4
        assert np.abs(ib[k][1] - ib[k][0]).max() > 0.1  # and the ghosts are there


def test_missing_asset_skips(tmp_path, monkeypatch):
    monkeypatch.setenv(ASSETS_ENV, str(tmp_path / "nowhere"))
    spec = load_figure(FIGURE_DIR / "effects.toml")
    result = make_figure(spec, tmp_path / "out", quick=True)
    assert result.image is None and "Knight.glb not found" in result.skipped
    assert ASSETS_ENV in result.skipped
    assert not (tmp_path / "out" / "effects.png").exists()
    r = CliRunner().invoke(
        main, ["figures", "--quick", "--only", "fig5", "--out", str(tmp_path / "cli")]
    )
    assert r.exit_code == 0, r.output
    assert "fig5" in r.output and "skipped" in r.output


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ("[quick]\nframe = 3\n", "unknown key 'frame' in \\[quick\\]"),
        ("[quick]\nframes = 2\n", "quick.frames must be an integer >= 3"),
        ("video = { scale = 2.0 }\n", "video.scale must be a number in"),
        ("video = { fps = 12 }\n", "unknown key 'fps' in video"),
        ('swept_path = "fast"\n', "swept_path must be"),
        ("group = 3\n", "group must be a string"),
        ("swept_iso = 3.0\n", r"swept_iso: iso must be a finite number of grid cells in \[0, 2\]"),
        ('swept_iso = "1"\n', "swept_iso: iso must be a finite number"),
    ],
)
def test_figure_config_new_keys_checked(tmp_path, extra, message):
    p = tmp_path / "bad.toml"
    head = 'name = "x"\ntitle = "t"\npaper = "p"\ninput = "builtin:thrown"\n'
    p.write_text(head + extra + '[[panels]]\nshow = "original"\n')
    with pytest.raises(InputError, match=message):
        load_figure(p)


def test_figure_config_panel_video_and_assets_checked(tmp_path):
    p = tmp_path / "bad.toml"
    head = 'name = "x"\ntitle = "t"\npaper = "p"\n'
    p.write_text(head + 'input = "builtin:thrown"\n[[panels]]\nshow = "swept"\nvideo = 1\n')
    with pytest.raises(InputError, match=r"panels\[0\]: video must be true or false"):
        load_figure(p)
    p.write_text(head + 'input = "assets:../secret.glb"\n[[panels]]\nshow = "original"\n')
    with pytest.raises(InputError, match="inside the shared assets"):
        load_figure(p)
