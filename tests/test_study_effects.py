"""The effects study (experiments/study_effects.toml): conditions that draw multiples and
motion lines, the swept-volume baseline as a stimulus, what the intensity scales, the
Latin-square order with no_repeat, and blinding (file names, orders, run log)."""

from __future__ import annotations

import csv
import itertools
import json
import re
from pathlib import Path

import numpy as np
import pytest

from harness.errors import InputError
from harness.render.video import video_info
from harness.workflows.stimuli import generate_stimuli, load_design, participant_orders

# the whole module is slow (run in CI, deselected by a plain `pytest`)
pytestmark = pytest.mark.slow

REPO = Path(__file__).resolve().parents[1]
DESIGN = REPO / "experiments" / "study_effects.toml"
STYLES = ("none", "elongated", "multiples", "lines", "swept")

# Every condition of the study on one fast clip, rendered tiny: 5 styles at intensity 2 on
# 4 frames of the thrown object (the swept volume on a coarse grid).
TINY = """
name = "tiny-study"
seed = 11
participants = 10
repetitions = 2

[video]
width = 64
height = 48
fps = 24
duration = 0.1667
spp = 2

[[factors]]
name = "style"
levels = ["none", "elongated", "multiples", "lines", "swept"]

[[factors]]
name = "intensity"
levels = [2.0]

[presentation]
order = "latin"
no_repeat = true

[styles.none]
ops = [{ op = "scale", length = 0.0 }]
intensity = "none"

[styles.elongated]

[styles.multiples]
elongate = false
ops = [{ op = "multiples", copies = 3, span = 1.0 }]
intensity = "multiples.span"

[styles.lines]
elongate = false
ops = [{ op = "lines", count = 60, length = 3.0, width = 0.03, samples = 4 }]
intensity = "lines.length"

[styles.swept]
baseline = "swept"
grid_res = 16

[animations.ball]
source = "builtin:thrown"
frames = "6:10"

[scene.camera]
path = "follow"
margin = 1.6
"""


def _write(tmp_path: Path, text: str, name: str = "design.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


# ----------------------------------------------------------------------------- the design


def test_effects_design_parses_with_what_each_intensity_scales():
    d = load_design(DESIGN)
    assert [f.name for f in d.factors] == ["style", "intensity", "animation"]
    assert {f.name: f.levels for f in d.factors}["style"] == STYLES
    assert len(d.stimuli) == 5 * 2 * 2 and d.participants == 20 and d.repetitions == 2
    assert d.presentation.order == "latin" and d.presentation.no_repeat
    by = {(s.style_name, s.intensity, s.animation_name): s for s in d.stimuli}
    for anim in ("thrown", "bend"):
        lo, hi = by[("none", 1.0, anim)], by[("none", 2.0, anim)]
        assert lo.style == hi.style and lo.intensity_scales == ("none",)  # a control
        assert by[("elongated", 2.0, anim)].style["ops"] == [{"op": "scale", "length": 2.0}]
        for lvl in (1.0, 2.0):
            (m,) = by[("multiples", lvl, anim)].style["ops"]
            assert m["op"] == "multiples" and m["span"] == lvl and m["copies"] == 4
            assert by[("multiples", lvl, anim)].style["elongate"] is False
            (li,) = by[("lines", lvl, anim)].style["ops"]
            assert li["op"] == "lines" and li["length"] == 3.0 * lvl
            sw = by[("swept", lvl, anim)].style
            assert sw["baseline"] == "swept" and sw["window"] == int(lvl)
            assert sw["grid_res"] <= 64  # affordable
    # built-in animations only: the design runs without shared assets
    assert all(s.animation["source"].startswith("builtin:") for s in d.stimuli)


def test_effects_design_orders_are_balanced_and_never_repeat():
    d = load_design(DESIGN)
    orders = participant_orders(d)
    n = len(d.stimuli)
    assert len(orders) == 20
    for trials in orders:
        seq = [t.condition for t in trials]
        assert len(seq) == 2 * n and all(a != b for a, b in itertools.pairwise(seq))
        assert sorted(seq[:n]) == sorted(seq[n:]) == list(range(n))
    for pos in range(n):  # a Latin square: every condition once per position
        assert sorted(o[pos].condition for o in orders) == list(range(n))


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (
            ('intensity = "multiples.span"', 'intensity = "multiples.falloff"'),
            "set falloff explicitly to a number",
        ),
        (('intensity = "lines.length"', 'intensity = "multiples.span"'), "exactly one"),
        (('intensity = "lines.length"', 'intensity = "lines"'), "is not 'beta', 'none' or"),
        (('intensity = "none"', 'intensity = ["none", "beta"]'), "stand alone"),
        (
            ('intensity = "lines.length"', 'intensity = ["lines.length", "lines.length"]'),
            "names a target twice",
        ),
        (("grid_res = 16", "grid_res = 16\nops = []"), "unknown key 'ops'"),
        (("grid_res = 16", "grid_res = 16\nintensity = 'beta'"), "scales 'window'"),
        (("grid_res = 16", "grid_res = 4"), "grid_res"),
        (("grid_res = 16", "grid_res = 16\niso = -0.5"), "iso must be a finite number in [0, 2]"),
        (("levels = [2.0]", "levels = [1.5]"), "a swept window must be a whole number"),
    ],
)
def test_effect_style_errors(tmp_path, change, message):
    path = _write(tmp_path, TINY.replace(*change, 1))
    with pytest.raises(InputError) as err:
        load_design(path)
    assert message in str(err.value) and str(err.value).startswith(str(path))


def test_integer_keys_stay_integers(tmp_path):
    text = (
        TINY.replace("levels = [2.0]", "levels = [1.5, 2.0]")
        .replace('intensity = "multiples.span"', 'intensity = "multiples.copies"')
        .replace("grid_res = 16", "grid_res = 16\nintensity = 'none'")
    )
    with pytest.raises(InputError, match=re.escape("copies = 3 x intensity 1.5 = 4.5 is not an")):
        load_design(_write(tmp_path, text))
    text = text.replace("[1.5, 2.0]", "[2.0]").replace(
        'intensity = "lines.length"', 'intensity = ["beta", "lines.length", "lines.count"]'
    )
    d = load_design(_write(tmp_path, text, "ok.toml"))
    by = {s.style_name: s for s in d.stimuli}
    (m,) = by["multiples"].style["ops"]
    assert m["copies"] == 6 and isinstance(m["copies"], int)
    lines, scale = by["lines"].style["ops"]
    assert (lines["length"], lines["count"]) == (6.0, 120) and isinstance(lines["count"], int)
    assert scale == {"op": "scale", "length": 2.0}
    assert by["lines"].intensity_scales == ("beta", "lines.length", "lines.count")


def test_latin_no_repeat_is_checked(tmp_path):
    # 3 conditions: the mirrored Williams rows 3 and 4 meet on the same condition
    text = TINY.replace(
        'levels = ["none", "elongated", "multiples", "lines", "swept"]',
        'levels = ["none", "elongated", "multiples"]',
    )
    with pytest.raises(InputError, match="no_repeat: participant 3 sees condition"):
        load_design(_write(tmp_path, text))
    fewer = text.replace("participants = 10", "participants = 3")
    assert len(load_design(_write(tmp_path, fewer, "fewer.toml")).stimuli) == 3


def test_swept_window_widens_the_sweep():
    from harness.baselines.swept import subframe_poses, sweep_window, swept_baseline
    from harness.io.load import load_animation

    assert sweep_window(10, 5) == (4, 6) and sweep_window(10, 5, window=2) == (3, 7)
    assert sweep_window(10, 1, window=3) == (0, 4)
    with pytest.raises(ValueError, match="window"):
        sweep_window(10, 5, window=0)
    anim = load_animation("builtin:thrown", fps=24.0)
    times, _ = subframe_poses(anim.X, 8, steps=2, window=2)
    assert times[0] == 6.0 and times[-1] == 10.0 and times.size == 9
    one = swept_baseline(anim, 8, grid_res=16, rigid=False)
    two = swept_baseline(anim, 8, grid_res=16, rigid=False, window=2)
    c = anim.X.mean(axis=1)  # centroids: the throw's motion
    u = (c[9] - c[7]) / np.linalg.norm(c[9] - c[7])
    extra = np.linalg.norm(c[10] - c[9]) + np.linalg.norm(c[7] - c[6])
    along1, along2 = np.ptp(one.V @ u), np.ptp(two.V @ u)
    assert along2 - along1 > 0.5 * extra  # two more frames of motion swept
    cell = np.ptp(two.V, axis=0).max() / 16
    assert (two.V.min(axis=0) <= one.V.min(axis=0) + cell).all()
    assert (two.V.max(axis=0) >= one.V.max(axis=0) - cell).all()
    assert np.isfinite(two.V).all()


# ----------------------------------------------------------------------------- renders


@pytest.fixture(scope="module")
def tiny_run(tmp_path_factory):
    base = tmp_path_factory.mktemp("study")
    design = _write(base, TINY)
    return generate_stimuli(design, base / "out", workers=0)


def _poster(out: Path, row: dict[str, str]) -> np.ndarray:
    from PIL import Image

    return np.asarray(Image.open(out / "stimuli" / row["poster"]).convert("RGB"), np.float64)


def test_every_condition_renders_and_effects_differ_from_none(tiny_run):
    out = tiny_run.out_dir
    assert not tiny_run.failed
    rows = {r["style"]: r for r in _read_csv(out / "manifest.csv")}
    assert set(rows) == set(STYLES)
    for r in rows.values():
        info = video_info(out / "stimuli" / r["video"])
        assert (info.n_frames, info.width, info.height) == (4, 64, 48)
    assert rows["multiples"]["intensity_scales"] == "multiples.span"
    assert rows["swept"]["intensity_scales"] == "window"
    none = _poster(out, rows["none"])
    for style in STYLES[1:]:
        diff = np.abs(_poster(out, rows[style]) - none).mean(axis=2)
        assert (diff > 8).mean() > 0.005, style  # visibly different pixels
        assert rows[style]["mp4_sha256"] != rows["none"]["mp4_sha256"]
    jobs = {
        json.loads(p.read_text())["job"]["condition"]["style"]: json.loads(p.read_text())
        for p in (out / "jobs").glob("*/manifest.json")
    }
    assert jobs["multiples"]["effects"]["copies"] == 3
    assert jobs["multiples"]["effects"]["elongate"] is False
    assert sum(jobs["lines"]["effects"]["lines_per_frame"]) > 0
    sw = jobs["swept"]["swept"]
    assert sw["window"] == 2 and sw["grid_res"] == 16 and sw["method"] == ["sdf"]
    assert len(sw["seconds_per_frame"]) == 4 and "swept" in jobs["swept"]["timings_s"]
    assert "effects" not in jobs["none"] and "swept" not in jobs["none"]


def test_blinding_holds_in_file_names_orders_and_log(tiny_run):
    out = tiny_run.out_dir
    d = tiny_run.design
    words = {str(level) for f in d.factors for level in f.levels} | {
        "ball",
        "thrown",
        "elongat",
        "multiple",
        "line",
        "swept",
        "sweep",
        "baseline",
        "ghost",
        "intensity",
    }
    # A numeric level (2.0) counts only as a whole number: the log's timings
    # ("done in 2.01 s") are not the level leaking.
    alternatives = [
        rf"(?<![\d.]){re.escape(w)}(?![\d])" if re.fullmatch(r"[\d.]+", w) else re.escape(w)
        for w in sorted(words)
    ]
    pattern = re.compile("|".join(alternatives), re.IGNORECASE)
    names = [p.name for p in (out / "stimuli").iterdir()]
    names += [p.name for p in (out / "orders").iterdir()]
    names += [p.name for p in (out / "jobs").iterdir()]
    assert len(names) == 2 * 5 + 10 + 5
    assert not [n for n in names if pattern.search(n)], names
    for f in (out / "orders").glob("*.csv"):
        assert not pattern.search(f.read_text()), f
    log = (out / "run.log").read_text().replace(str(out), "OUT")
    assert "stim_" in log and not pattern.search(log), log
    # jobs ran (and are logged) in id order, not in the design's condition order
    logged = re.findall(r"job stim_([0-9a-f]{10}) done", log)
    assert logged == sorted(logged) and len(logged) == 5
