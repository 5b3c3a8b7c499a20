"""User-study stimuli: blinding, orders (Williams, shuffle), validation, determinism, resume."""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import tomllib
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from harness.errors import InputError
from harness.render.video import video_info
from harness.workflows.stimuli import (
    canonical_condition,
    frame_indices,
    generate_stimuli,
    load_design,
    participant_orders,
    shuffle_order,
    williams_rows,
)

REPO = Path(__file__).resolve().parents[1]

# 3 styles x 2 intensities x 2 animations = 12 conditions; parsed only (nothing rendered).
FACTORIAL = """
name = "factorial"
seed = {seed}
participants = 12
repetitions = 2

[[factors]]
name = "style"
levels = ["none", "ours", "speedy"]

[[factors]]
name = "intensity"
levels = [0.5, 1.5]

[[factors]]
name = "animation"
levels = ["bend", "thrown"]

[presentation]
order = "{order}"
{extra}

[styles.none]
ops = [{{ op = "scale", length = 0.0 }}]

[styles.ours]

[styles.speedy]
ops = [{{ op = "speed", alpha = 1.5 }}]

[animations.bend]
source = "builtin:capsule_bend"

[animations.thrown]
source = "builtin:thrown"
"""

# Rendered: 2 styles x 2 stepped levels on a 4-frame clip looped to round(24 * 0.25) = 6.
TINY = """
name = "tiny"
seed = 3
participants = 2
repetitions = 1

[video]
width = 32
height = 32
fps = 24
duration = 0.25
spp = 4

[[factors]]
name = "style"
levels = ["plain", "smeared"]

[[factors]]
name = "stepped"
levels = [1, 2]

[presentation]
order = "latin"

[styles.plain]
ops = [{ op = "scale", length = 0.0 }]

[styles.smeared]

[animations.ball]
source = "builtin:thrown"
frames = "6:10"

[cameras.side]
azimuth = 90.0
path = "follow"
"""


def _write(tmp_path: Path, text: str, name: str = "design.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _factorial(tmp_path: Path, *, seed: int = 0, order: str = "latin", extra: str = "") -> Path:
    return _write(
        tmp_path,
        FACTORIAL.format(seed=seed, order=order, extra=extra),
        f"factorial_{seed}_{order}.toml",
    )


# ----------------------------------------------------------------------------- blinding


def test_blind_ids_reveal_nothing_and_are_stable(tmp_path):
    d = load_design(_factorial(tmp_path))
    ids = [s.blind_id for s in d.stimuli]
    assert len(ids) == 12 and len(set(ids)) == 12
    assert all(len(i) == 10 and set(i) <= set("0123456789abcdef") for i in ids)
    names = {str(level) for f in d.factors for level in f.levels}
    for s in d.stimuli:
        for text in (s.blind_id, s.video, s.poster):
            assert not any(n in text for n in names), (text, names)
    # keyed: not an unkeyed hash of the condition, and not in condition order
    plain = [hashlib.sha256(canonical_condition(s.condition)).hexdigest()[:10] for s in d.stimuli]
    assert not set(plain) & set(ids)
    assert sorted(ids) != ids
    # stable for the same design and seed, different for another seed
    again = load_design(_factorial(tmp_path))
    assert [s.blind_id for s in again.stimuli] == ids
    other = load_design(_factorial(tmp_path, seed=1))
    assert not set(s.blind_id for s in other.stimuli) & set(ids)
    # the same condition keeps its id when the design's other parts change
    more = _write(
        tmp_path,
        FACTORIAL.format(seed=0, order="shuffle", extra="").replace(
            "levels = [0.5, 1.5]", "levels = [0.5, 1.5, 3.0]"
        ),
        "more.toml",
    )
    by_cond = {json.dumps(dict(s.condition)): s.blind_id for s in load_design(more).stimuli}
    assert all(by_cond[json.dumps(dict(s.condition))] == s.blind_id for s in d.stimuli)


def test_seed_zero_is_valid_and_differs_from_one(tmp_path):
    a = load_design(_factorial(tmp_path, seed=0))
    b = load_design(_factorial(tmp_path, seed=1))
    assert a.seed == 0 and a.render_seed != b.render_seed


# ----------------------------------------------------------------------------- orders


def _pairs(rows):
    return Counter((r[i], r[i + 1]) for r in rows for i in range(len(r) - 1))


@pytest.mark.parametrize("n", [2, 4, 6, 12])
def test_williams_even_is_latin_and_carryover_balanced(n):
    rows = williams_rows(n)
    assert len(rows) == n
    assert all(sorted(r) == list(range(n)) for r in rows)
    assert all(sorted(col) == list(range(n)) for col in zip(*rows, strict=True))
    pairs = _pairs(rows)
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert set(pairs.values()) == {1}


@pytest.mark.parametrize("n", [3, 5, 7])
def test_williams_odd_uses_mirrored_rows(n):
    rows = williams_rows(n)
    assert len(rows) == 2 * n
    assert all(sorted(col) == list(range(n)) for col in zip(*rows[:n], strict=True))
    pairs = _pairs(rows)
    assert set(pairs) == {(a, b) for a in range(n) for b in range(n) if a != b}
    assert set(pairs.values()) == {2}


def test_williams_small_cases():
    assert williams_rows(1) == [[0]]
    assert williams_rows(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]


def test_latin_design_orders(tmp_path):
    d = load_design(_factorial(tmp_path))
    orders = participant_orders(d)
    n = len(d.stimuli)
    assert len(orders) == d.participants == n
    for trials in orders:
        assert [t.trial for t in trials] == list(range(n * d.repetitions))
        assert Counter(t.condition for t in trials) == {c: d.repetitions for c in range(n)}
        for rep in range(d.repetitions):  # each repetition block shows every condition once
            block = [t.condition for t in trials if t.repetition == rep]
            assert sorted(block) == list(range(n))
    # every condition once per position across the n participants, carry-over balanced
    for pos in range(n * d.repetitions):
        assert sorted(o[pos].condition for o in orders) == list(range(n))
    first_block = [[t.condition for t in o[:n]] for o in orders]
    assert set(_pairs(first_block).values()) == {1}
    assert orders[0][0].blind_id == d.stimuli[orders[0][0].condition].blind_id


def test_shuffle_no_repeat_and_determinism(tmp_path):
    extra = (
        "no_repeat = true\nscheme = 'subset'\nconditions = ["
        + ", ".join(
            f"{{style = '{s}', intensity = 0.5, animation = 'bend'}}" for s in ("none", "ours")
        )
        + "]"
    )
    path = _factorial(tmp_path, order="shuffle", extra=extra)
    text = path.read_text().replace("repetitions = 2", "repetitions = 6")
    path.write_text(text)
    d = load_design(path)
    assert len(d.stimuli) == 2
    orders = participant_orders(d)
    for trials in orders:
        seq = [t.condition for t in trials]
        assert all(a != b for a, b in itertools.pairwise(seq)), seq
        assert Counter(seq) == {0: 6, 1: 6}
    again = participant_orders(load_design(path))
    assert [[t.blind_id for t in o] for o in again] == [[t.blind_id for t in o] for o in orders]
    assert len({tuple(t.condition for t in o) for o in orders}) > 1  # participants differ
    other = load_design(_write(tmp_path, text.replace("seed = 0", "seed = 5"), "s5.toml"))
    assert [[t.condition for t in o] for o in participant_orders(other)] != [
        [t.condition for t in o] for o in orders
    ]


def test_shuffle_order_uniform_blocks_and_bounds():
    rng = np.random.default_rng(0)
    seq = shuffle_order(5, repetitions=3, rng=rng, no_repeat=True)
    assert [r for _, r in seq] == [0] * 5 + [1] * 5 + [2] * 5
    assert all(sorted(c for c, r in seq if r == j) == list(range(5)) for j in range(3))
    with pytest.raises(ValueError, match="impossible"):
        shuffle_order(1, repetitions=2, rng=rng, no_repeat=True)
    assert shuffle_order(1, repetitions=2, rng=rng) == [(0, 0), (0, 1)]


def test_frame_indices():
    assert frame_indices(10, 4).tolist() == [0, 1, 2, 3]
    assert frame_indices(3, 7, fit="loop").tolist() == [0, 1, 2, 0, 1, 2, 0]
    assert frame_indices(3, 5, fit="hold").tolist() == [0, 1, 2, 2, 2]
    with pytest.raises(ValueError, match="strict"):
        frame_indices(3, 5, fit="strict")


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("change", "message"),
    [
        (('name = "style"', 'name = "colour"'), "unknown factor 'colour'"),
        (("repetitions = 2", "repetitions = 2\nrepetitons = 3"), "unknown key 'repetitons'"),
        (("[presentation]", "[video]\nwidht = 3\n[presentation]"), "unknown key 'widht'"),
        (("[animations.bend]", "[animations.bend]\nclips = 1"), "unknown key 'clips'"),
        (('"speedy"]', '"fancy"]'), "'fancy' is not a [styles.NAME] table"),
        (("alpha = 1.5", "alpha = 1.5, sped = 1"), "unknown key 'sped'"),
        (
            ("levels = [0.5, 1.5]", "levels = [0.5, -1.0]"),
            "intensity must be a finite number >= 0, got -1.0",
        ),
        (("[presentation]", "[video]\nwidth = 33\n[presentation]"), "even integer"),
    ],
)
def test_design_errors_name_file_and_key(tmp_path, change, message):
    text = FACTORIAL.format(seed=0, order="latin", extra="").replace(*change, 1)
    path = _write(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_design(path)
    assert message in str(err.value)
    assert str(err.value).startswith(str(path))


def test_subset_condition_with_unknown_level(tmp_path):
    extra = (
        "scheme = 'subset'\nconditions = [{style = 'ours', intensity = 2.0, animation = 'bend'}]"
    )
    path = _factorial(tmp_path, extra=extra)
    with pytest.raises(InputError, match=r"conditions\[0\]: intensity = 2.0 is not one of"):
        load_design(path)
    extra = "scheme = 'subset'\nconditions = [{style = 'ours', animation = 'bend', speed = 1}]"
    with pytest.raises(InputError, match="unknown factor 'speed'"):
        load_design(_factorial(tmp_path, extra=extra))
    extra = "scheme = 'subset'\nconditions = [{style = 'ours', animation = 'bend'}]"
    with pytest.raises(InputError, match="no level for factor 'intensity'"):
        load_design(_factorial(tmp_path, extra=extra))


def test_impossible_no_repeat(tmp_path):
    extra = (
        "no_repeat = true\nscheme = 'subset'\n"
        "conditions = [{style = 'ours', intensity = 0.5, animation = 'bend'}]"
    )
    path = _factorial(tmp_path, order="shuffle", extra=extra)
    with pytest.raises(InputError, match="no_repeat is impossible"):
        load_design(path)


def test_demo_design_loads():
    path = REPO / "experiments" / "study_demo.toml"
    d = load_design(path)
    assert len(d.stimuli) >= 12 and len(d.factors) >= 3 and d.participants == 4
    with path.open("rb") as fh:
        doc = tomllib.load(fh)
    # the full design: one stimulus per combination of the file's factor levels
    assert [(f.name, list(f.levels)) for f in d.factors] == [
        (f["name"], f["levels"]) for f in doc["factors"]
    ]
    names = [f["name"] for f in doc["factors"]]
    combos = set(itertools.product(*(f["levels"] for f in doc["factors"])))
    assert len(d.stimuli) == len(combos) == 12
    assert {tuple(s.condition[n] for n in names) for s in d.stimuli} == combos
    assert d.participants == doc["participants"]
    assert len({s.blind_id for s in d.stimuli}) == len(d.stimuli)


# ----------------------------------------------------------------------------- full runs


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


def _digests(root: Path) -> dict[str, str]:
    """sha256 of every output file, except the manifests and log (times, command lines)."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in ("manifest.json", "run.log")
    }


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("stimuli")
    design = _write(base, TINY)
    first = generate_stimuli(design, base / "a", workers=0)
    second = generate_stimuli(design, base / "b", workers=2)  # other processes, same bytes
    resumed = generate_stimuli(design, base / "a", workers=0)
    return design, first, second, resumed


def _reused(root: Path) -> dict[str, bool]:
    return {
        p.parent.name: bool(json.loads(p.read_text())["scene_reused"])
        for p in (root / "jobs").glob("*/manifest.json")
    }


@pytest.mark.slow  # shares the 8 s tiny_runs
def test_runs_are_identical(tiny_runs):
    _, first, second, _ = tiny_runs
    a, b = _digests(first.out_dir), _digests(second.out_dir)
    assert a == b
    # one process reuses its scene for the later stimuli of the clip
    assert sum(_reused(first.out_dir).values()) == 3
    assert len([k for k in a if k.startswith("stimuli/")]) == 2 * 4
    assert {"manifest.csv", "design.json"} <= set(a)


@pytest.mark.slow  # shares the 8 s tiny_runs
def test_a_reused_scene_renders_the_bytes_of_a_fresh_one(tiny_runs, tmp_path, monkeypatch):
    import harness.workflows.stimuli as stimuli

    design, first, _, _ = tiny_runs
    monkeypatch.setattr(stimuli, "_RENDERER_CACHE", 0)
    monkeypatch.setattr(stimuli, "_RENDERERS", {})
    fresh = generate_stimuli(design, tmp_path / "fresh", workers=0)
    assert not any(_reused(fresh.out_dir).values())
    assert _digests(fresh.out_dir) == _digests(first.out_dir)


@pytest.mark.slow  # shares the 8 s tiny_runs
def test_resume_skips_every_job(tiny_runs):
    _, first, _, resumed = tiny_runs
    assert [o.status for o in first.outcomes] == ["done"] * 4
    assert [o.status for o in resumed.outcomes] == ["skipped"] * 4
    assert not resumed.failed


@pytest.mark.slow  # shares the 8 s tiny_runs
def test_videos_and_manifest(tiny_runs):
    _, first, _, _ = tiny_runs
    out = first.out_dir
    rows = _read_csv(out / "manifest.csv")
    assert len(rows) == 4 and len({r["blind_id"] for r in rows}) == 4
    for r in rows:
        mp4, png = out / "stimuli" / r["video"], out / "stimuli" / r["poster"]
        info = video_info(mp4)
        assert (info.n_frames, info.width, info.height) == (6, 32, 32)
        assert (info.codec, info.pix_fmt) == ("h264", "yuv420p")
        assert info.fps == pytest.approx(24.0)
        assert r["mp4_sha256"] == hashlib.sha256(mp4.read_bytes()).hexdigest()
        assert r["png_sha256"] == hashlib.sha256(png.read_bytes()).hexdigest()
        assert r["style"] in ("plain", "smeared") and r["stepped"] in ("1", "2")
        assert json.loads(r["camera_json"])["azimuth"] == 90.0
        assert r["animation_source"] == "builtin:thrown" and r["animation_frames"] == "6:10"
        ops = json.loads(r["style_json"]).get("ops", [])
        assert ops[-1] == {"op": "stepped", "every": int(r["stepped"])}
    by_style = {(r["style"], r["stepped"]): r["mp4_sha256"] for r in rows}
    assert by_style[("plain", "1")] != by_style[("smeared", "1")]  # the smear shows
    job = json.loads(next((out / "jobs").glob("*/manifest.json")).read_text())
    assert job["frames_shown"] == [0, 1, 2, 3, 0, 1]  # a 4-frame clip looped to 6
    top = json.loads((out / "manifest.json").read_text())
    assert top["seed"] == 3 and top["stimuli"] == 4 and top["versions"]["numpy"]


@pytest.mark.slow  # shares the 8 s tiny_runs
def test_order_files_are_blinded(tiny_runs):
    _, first, _, _ = tiny_runs
    out = first.out_dir
    files = sorted((out / "orders").glob("participant_*.csv"))
    assert [f.name for f in files] == ["participant_000.csv", "participant_001.csv"]
    ids = {r["blind_id"] for r in _read_csv(out / "manifest.csv")}
    for f in files:
        rows = _read_csv(f)
        assert set(rows[0]) == {"participant", "trial", "blind_id", "repetition", "video", "poster"}
        assert {r["blind_id"] for r in rows} == ids
        text = f.read_text()
        assert not any(w in text for w in ("plain", "smeared", "stepped", "style"))
    design = json.loads((out / "design.json").read_text())
    assert design["video"]["n_frames"] == 6 and design["video"]["fit"] == "loop"
    assert len(design["presentation"]["conditions"]) == 4


@pytest.mark.slow  # shares the 8 s tiny_runs
def test_no_file_but_the_unblinding_ones_names_a_condition(tiny_runs):
    # The unblinding material (documented in harness/workflows/stimuli.py): manifest.csv,
    # design.json and the job folders' manifest.json. Every other file the command writes
    # (run.log, the run's manifest.json, orders, videos, posters) must not hold the style
    # levels' names, which tell the conditions apart in this design.
    _, first, _, _ = tiny_runs
    out = first.out_dir
    key = {out / "manifest.csv", out / "design.json"} | set(out.glob("jobs/*/manifest.json"))
    checked = [p for p in sorted(out.rglob("*")) if p.is_file() and p not in key]
    names = {p.relative_to(out).as_posix() for p in checked}
    assert {"run.log", "manifest.json"} <= names
    assert any(n.startswith("orders/") for n in names) and any(n.endswith(".mp4") for n in names)
    for p in checked:
        data = p.read_bytes()
        for token in (b"plain", b"smeared"):
            assert token not in data, f"{p.relative_to(out)} names the condition {token!r}"
    # and the key files do name them (the check above looks for the right words)
    assert b"smeared" in (out / "manifest.csv").read_bytes()
