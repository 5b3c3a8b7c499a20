"""Paired-comparison studies (2AFC, sequential): pairs, balanced orders, catch trials,
validation, composed side-by-side videos, blinding and the trial list (trials.json)."""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
import re
from collections import Counter
from pathlib import Path

import numpy as np
import pytest

from harness.errors import InputError
from harness.render.video import read_frames, video_info, write_lossless
from harness.workflows.pairs import (
    obvious_levels,
    pair_latin_rows,
    pair_orders,
    trials_document,
)
from harness.workflows.stimuli import (
    generate_stimuli,
    load_design,
    participant_orders,
    shuffle_order,
)

REPO = Path(__file__).resolve().parents[1]

# 3 styles x 2 animations = 6 conditions; all pairs of styles per animation = 6 pairs,
# 12 presentations; parsed only (nothing rendered).
PAIRS = """
name = "pairs"
seed = {seed}
participants = {participants}
repetitions = {repetitions}

[[factors]]
name = "style"
levels = ["none", "ours", "speedy"]

[[factors]]
name = "animation"
levels = ["bend", "thrown"]

[presentation]
task = "2afc"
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

# Rendered: 3 styles on a 4-frame clip (round(24 * 0.1667) = 4), each against "flat",
# both ways round, plus one identical catch trial per repetition; 2 participants.
TINY = """
name = "tiny-2afc"
seed = 5
participants = 2
repetitions = 2

[video]
width = 32
height = 32
fps = 24
duration = 0.1667
spp = 4

[[factors]]
name = "style"
levels = ["flat", "smeared", "hurried"]

[presentation]
task = "2afc"
pairs = "reference"
reference = "flat"
gap = 8
gap_color = [10, 200, 30]
order = "latin"
no_repeat = true
catch = 1

[styles.flat]
ops = [{ op = "scale", length = 0.0 }]

[styles.smeared]

[styles.hurried]
ops = [{ op = "speed", alpha = 1.5 }]

[animations.ballistic]
source = "builtin:thrown"
frames = "6:10"

[cameras.side]
azimuth = 90.0
path = "follow"
"""
# Words that name a condition of TINY: none may appear outside the unblinding key.
TINY_WORDS = ("flat", "smeared", "hurried", "ballistic", "thrown", "style", "speed", "scale")


def _write(tmp_path: Path, text: str, name: str = "design.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def _design(
    tmp_path: Path,
    *,
    seed: int = 0,
    order: str = "latin",
    extra: str = "",
    participants: int = 12,
    repetitions: int = 2,
):
    text = PAIRS.format(
        seed=seed, order=order, extra=extra, participants=participants, repetitions=repetitions
    )
    name = hashlib.sha256(text.encode()).hexdigest()[:8] + ".toml"
    return load_design(_write(tmp_path, text, name))


def _regular(trials):
    return [t for t in trials if t.item.kind == "pair"]


# ----------------------------------------------------------------------------- pairs


def test_pairs_differ_in_the_compared_factor_only(tmp_path):
    d = _design(tmp_path)
    assert len(d.stimuli) == 6 and len(d.pairs) == 6 and len(d.presentations) == 12
    for a, b in d.pairs:
        ca, cb = d.stimuli[a].condition, d.stimuli[b].condition
        assert ca["animation"] == cb["animation"] and ca["style"] != cb["style"]
    P = len(d.pairs)
    for x, it in enumerate(d.presentations):  # x < P: (a, b); x >= P: (b, a)
        a, b = d.pairs[x % P]
        assert (it.left, it.right) == ((a, b) if x < P else (b, a)) and it.pair == x % P
    ids = [it.id for it in d.presentations]
    assert len(set(ids) | {s.blind_id for s in d.stimuli}) == 12 + 6
    ref = _design(tmp_path, extra='pairs = "reference"\nreference = "ours"')
    assert len(ref.pairs) == 4
    assert all(ref.stimuli[a].condition["style"] == "ours" for a, _ in ref.pairs)
    by_animation = _design(tmp_path, extra='compare = "animation"')
    assert len(by_animation.pairs) == 3  # one per style
    assert obvious_levels(("a", "b", "c")) == ("a", "c")
    assert obvious_levels(("a", "b", "c"), "c") == ("c", "a")


@pytest.mark.parametrize("n_pairs", [1, 2, 3, 4, 5, 6])
def test_pair_latin_rows_are_a_latin_square_over_presentations(n_pairs):
    rows = pair_latin_rows(n_pairs)
    n = 2 * n_pairs
    assert len(rows) == n
    assert all(sorted(r) == list(range(n)) for r in rows)
    assert all(sorted(col) == list(range(n)) for col in zip(*rows, strict=True))
    if n_pairs >= 2:  # never the same pair twice in a row inside a row
        assert all(a % n_pairs != b % n_pairs for r in rows for a, b in itertools.pairwise(r))
    assert pair_latin_rows(2) == [[0, 1, 2, 3], [3, 2, 1, 0], [2, 3, 0, 1], [1, 0, 3, 2]]


# ----------------------------------------------------------------------------- orders


@pytest.mark.parametrize("order", ["latin", "shuffle"])
def test_every_pair_both_ways_equally_often(tmp_path, order):
    d = _design(tmp_path, order=order, extra="catch = 2", repetitions=3)
    ids = [it.id for it in d.presentations]
    for trials in pair_orders(d):
        shown = Counter(t.item.id for t in _regular(trials))
        assert shown == dict.fromkeys(ids, 3)  # every ordered pair `repetitions` times
        for rep in range(3):  # each block: every pair once each way round
            block = [t.item.id for t in _regular(trials) if t.repetition == rep]
            assert sorted(block) == sorted(ids)
        sides = Counter((t.item.pair, t.item.left) for t in _regular(trials))
        assert set(sides.values()) == {3}  # both sides of every pair equally often
        assert [t.trial for t in trials] == list(range(len(trials)))


def test_latin_positions_are_balanced_across_participants(tmp_path):
    d = _design(tmp_path, participants=24, repetitions=2)  # 2 x 12 presentations
    n = len(d.presentations)
    orders = pair_orders(d)
    for k in range(2 * n):  # every presentation twice at every position
        assert Counter(o[k].item.id for o in orders) == {it.id: 2 for it in d.presentations}
    # with catch trials (never first) the first trials stay a Latin square
    d = _design(tmp_path, extra="catch = 3", participants=12)
    firsts = [o[0].item for o in pair_orders(d)]
    assert {it.kind for it in firsts} == {"pair"}
    assert sorted(it.id for it in firsts) == sorted(it.id for it in d.presentations)


def _no_immediate_repeat(trials) -> bool:
    shown = [t.item.shown for t in trials]
    return all(a != b for a, b in itertools.pairwise(shown))


@pytest.mark.parametrize("order", ["latin", "shuffle"])
@pytest.mark.parametrize("kind", ["identical", "obvious"])
def test_no_repeat_holds_with_catch_trials(tmp_path, order, kind):
    extra = f'no_repeat = true\ncatch = 4\ncatch_kind = "{kind}"'
    if kind == "obvious":
        extra += '\ncatch_expect = "none"'
    d = _design(tmp_path, order=order, extra=extra, repetitions=3)
    for trials in pair_orders(d):
        assert _no_immediate_repeat(trials)
    # two pairs (a reference design of 3 levels), several repetitions: the latin design
    # moves two rows on per block, so the block boundaries never repeat a pair either
    text = PAIRS.format(
        seed=0,
        order=order,
        participants=5,
        repetitions=4,
        extra='no_repeat = true\npairs = "reference"\nreference = "none"',
    ).replace('levels = ["bend", "thrown"]', 'levels = ["bend"]')
    two = load_design(_write(tmp_path, text, "two.toml"))
    assert len(two.pairs) == 2
    for trials in pair_orders(two):
        assert _no_immediate_repeat(trials)


def test_no_repeat_with_one_pair_is_refused(tmp_path):
    for order in ("latin", "shuffle"):
        text = PAIRS.format(
            seed=0,
            order=order,
            participants=2,
            repetitions=1,
            extra='no_repeat = true\ncompare = "animation"',
        ).replace('levels = ["none", "ours", "speedy"]', 'levels = ["ours"]')
        path = _write(tmp_path, text, f"one_{order}.toml")
        with pytest.raises(InputError, match="no_repeat is impossible with one pair"):
            load_design(path)


def test_catch_trials_count_positions_and_answers(tmp_path):
    d = _design(tmp_path, extra='catch = 3\ncatch_kind = "identical"', repetitions=2)
    for trials in pair_orders(d):
        assert trials[0].item.kind == "pair"
        kinds = [t.item.kind for t in trials]
        assert not any(a == b == "catch" for a, b in itertools.pairwise(kinds))
        for rep in range(2):
            block = [t.item for t in trials if t.repetition == rep]
            assert sum(it.kind == "catch" for it in block) == 3
            assert block[0].kind == block[-1].kind == "pair"  # never at a block's ends
        for t in trials:
            if t.item.kind == "catch":
                assert t.item.left == t.item.right and t.item.expected == "same"
                assert t.item.id not in {it.id for it in d.presentations}
            else:
                assert t.item.expected is None
    extra = 'catch = 4\ncatch_kind = "obvious"\ncatch_expect = "speedy"'
    d = _design(tmp_path, extra=extra, repetitions=2)
    low, high = obvious_levels(("none", "ours", "speedy"))
    assert (low, high) == ("none", "speedy")
    assert len(d.catch_items) == 2 * 2  # 2 animations x 2 sides
    for trials in pair_orders(d):
        for rep in range(2):
            catch = [t.item for t in trials if t.repetition == rep and t.item.kind == "catch"]
            assert len(catch) == 4
            assert Counter(it.expected for it in catch) == {"left": 2, "right": 2}
            for it in catch:
                a, b = d.stimuli[it.left].condition, d.stimuli[it.right].condition
                assert {a["style"], b["style"]} == {low, high}
                assert a["animation"] == b["animation"]
                assert (a if it.expected == "left" else b)["style"] == "speedy"
    # catch positions are drawn: they differ between participants
    positions = {tuple(t.trial for t in o if t.item.kind == "catch") for o in pair_orders(d)}
    assert len(positions) > 1


def test_orders_are_deterministic_and_change_with_the_seed(tmp_path):
    def summary(d):
        return [[(t.item.kind, t.item.pair, t.item.left) for t in o] for o in pair_orders(d)]

    extra = "catch = 2\nno_repeat = true"
    for order in ("latin", "shuffle"):
        a = _design(tmp_path, order=order, extra=extra)
        b = _design(tmp_path, order=order, extra=extra)
        assert [[t.item.id for t in o] for o in pair_orders(a)] == [
            [t.item.id for t in o] for o in pair_orders(b)
        ]
        c = _design(tmp_path, order=order, extra=extra, seed=7)
        assert summary(c) != summary(a)  # catch positions (and shuffled orders) differ
        assert not {it.id for it in c.presentations} & {it.id for it in a.presentations}
    shuffled = pair_orders(_design(tmp_path, order="shuffle"))
    assert len({tuple(t.item.id for t in o) for o in shuffled}) > 1  # participants differ


def test_shuffle_groups_keep_the_draws_of_singletons():
    plain = shuffle_order(6, repetitions=4, rng=np.random.default_rng(3), no_repeat=True)
    same = shuffle_order(
        6, repetitions=4, rng=np.random.default_rng(3), no_repeat=True, groups=range(6)
    )
    assert plain == same
    groups = [0, 1, 2, 0, 1, 2]  # pairs shown both ways
    seq = shuffle_order(
        6, repetitions=5, rng=np.random.default_rng(3), no_repeat=True, groups=groups
    )
    assert all(groups[a] != groups[b] for (a, _), (b, _) in itertools.pairwise(seq))
    with pytest.raises(ValueError, match="impossible"):
        shuffle_order(2, repetitions=1, rng=np.random.default_rng(0), no_repeat=True, groups=[0, 0])


# ----------------------------------------------------------------------------- validation


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('compare = "colour"', '[presentation] compare: "colour" is not a factor'),
        ('pairs = "reference"', "pairs = 'reference' needs reference = LEVEL"),
        ('pairs = "reference"\nreference = "fancy"', '[presentation] reference: "fancy" is not'),
        ('reference = "none"', "[presentation] reference needs pairs = 'reference'"),
        ('pairs = "some"', "[presentation] pairs must be one of"),
        ('layout = "stacked"', "[presentation] layout must be one of"),
        ("gap = 3", "[presentation] gap must be an even integer"),
        ("gap = -2", "[presentation] gap must be an integer in [0, 4096]"),
        ("gap_color = [1, 2]", "[presentation] gap_color must be a list of 3 items"),
        ("gap_color = [1, 2, 300]", "[presentation] gap_color[2] must be an integer"),
        ('layout = "separate"\ngap = 4', "[presentation] gap needs layout = 'side_by_side'"),
        ("catch = 12", "catch = 12: at most 11 catch trials fit"),
        ("catch = -1", "[presentation] catch must be an integer"),
        ('catch = 1\ncatch_kind = "odd"', "[presentation] catch_kind must be one of"),
        ('catch = 1\ncatch_kind = "obvious"', "catch_kind = 'obvious' needs catch_expect"),
        ('catch_kind = "obvious"\ncatch_expect = "ours"', "'ours' is neither"),
        ('catch_kind = "obvious"\ncatch_expect = "fancy"', '"fancy" is not a level of style'),
        ('catch_expect = "none"', "catch_expect needs catch_kind = 'obvious'"),
        ("rating = { min = 1, max = 5 }", "[presentation] rating is for task = 'rating'"),
        ('question = ""', "[presentation] question must be a non-empty string"),
        ('loop = "yes"', "[presentation] loop must be true or false"),
        ("catches = 2", "unknown key 'catches' in [presentation]"),
    ],
)
def test_pair_design_errors_name_file_and_key(tmp_path, extra, message):
    path = _write(
        tmp_path, PAIRS.format(seed=0, order="latin", participants=2, repetitions=1, extra=extra)
    )
    with pytest.raises(InputError) as err:
        load_design(path)
    assert message in str(err.value)
    assert str(err.value).startswith(str(path))


@pytest.mark.parametrize(
    ("extra", "message"),
    [
        ('compare = "style"', "[presentation] compare is for task = '2afc' or 'sequential'"),
        ("catch = 1", "[presentation] catch is for task = '2afc' or 'sequential'"),
        ("rating = { min = 3, max = 2 }", "rating.max (2) must be greater than rating.min (3)"),
        ("rating = { max = 200 }", "at most 100 steps"),
        ('rating = { labels = ["a", "b", "c"] }', "rating.labels: 2 labels (the ends) or 7"),
        ("rating = { labels = [1, 2] }", "[presentation] rating.labels[0] must be a non-empty"),
        ("rating = { mid = 2 }", "unknown key 'mid' in [presentation] rating"),
        ("rating = 3", "[presentation] rating must be a table"),
    ],
)
def test_rating_task_errors(tmp_path, extra, message):
    text = PAIRS.format(seed=0, order="latin", participants=2, repetitions=1, extra=extra)
    path = _write(tmp_path, text.replace('task = "2afc"', 'task = "rating"'))
    with pytest.raises(InputError) as err:
        load_design(path)
    assert message in str(err.value) and str(err.value).startswith(str(path))


def test_unknown_task(tmp_path):
    text = PAIRS.format(seed=0, order="latin", participants=2, repetitions=1, extra="")
    path = _write(tmp_path, text.replace('task = "2afc"', 'task = "3afc"'))
    with pytest.raises(InputError, match=r"\[presentation\] task must be one of"):
        load_design(path)


def test_sequential_task_needs_separate_files(tmp_path):
    text = PAIRS.format(
        seed=0, order="latin", participants=2, repetitions=1, extra='layout = "side_by_side"'
    ).replace('task = "2afc"', 'task = "sequential"')
    with pytest.raises(InputError, match="task = 'sequential' shows the two stimuli"):
        load_design(_write(tmp_path, text))


# ----------------------------------------------------------------------------- trial lists

TRIAL_KEYS = {"trial", "id", "kind", "videos", "left", "right", "expected"}
DOC_KEYS = {"task", "design", "layout", "video", "question", "choices", "rating", "participants"}


def test_sequential_trial_list_names_both_files_in_order(tmp_path):
    text = PAIRS.format(
        seed=0,
        order="shuffle",
        participants=3,
        repetitions=1,
        extra='catch = 2\ncatch_kind = "obvious"\ncatch_expect = "none"\nloop = false',
    ).replace('task = "2afc"', 'task = "sequential"')
    d = load_design(_write(tmp_path, text))
    assert d.task.layout == "separate"
    doc = trials_document(d, pair_trials=pair_orders(d))
    assert set(doc) == DOC_KEYS and doc["choices"] == ["first", "second"]
    assert doc["layout"] == "separate" and doc["rating"] is None
    assert doc["video"] == {"width": 1280, "height": 720, "fps": 24.0, "loop": False, "muted": True}
    stim = {s.blind_id: s for s in d.stimuli}
    assert sorted(doc["participants"]) == ["1", "2", "3"]
    for trials in doc["participants"].values():
        for t in trials:
            assert set(t) == TRIAL_KEYS
            files = [f"stimuli/stim_{t[side]}.mp4" for side in ("left", "right")]
            assert t["videos"] == files
            if t["kind"] == "catch":
                first = stim[t["left"]].condition["style"]
                assert t["expected"] == ("left" if first == "none" else "right")


def test_rating_trial_list(tmp_path):
    text = PAIRS.format(
        seed=0,
        order="latin",
        participants=2,
        repetitions=1,
        extra='question = "How smooth?"\nrating = { min = 0, max = 4, labels = ["no", "yes"] }',
    ).replace('task = "2afc"', 'task = "rating"')
    d = load_design(_write(tmp_path, text))
    doc = trials_document(d, rating_orders=participant_orders(d))
    assert doc["task"] == "rating" and doc["layout"] == "single" and doc["choices"] is None
    assert doc["rating"] == {"min": 0, "max": 4, "labels": ["no", "yes"]}
    assert doc["question"] == "How smooth?"
    first = doc["participants"]["1"]
    assert [t["trial"] for t in first] == list(range(1, 7))
    assert {t["kind"] for t in first} == {"stimulus"}
    assert all(t["videos"] == [f"stimuli/stim_{t['id']}.mp4"] for t in first)
    assert d.resolved["task"]["rating"]["max"] == 4  # given keys are resolved in design.json
    plain = load_design(REPO / "experiments" / "study_demo.toml")
    assert "task" not in plain.resolved  # a design without task keys: design.json as before


def test_demo_2afc_design():
    d = load_design(REPO / "experiments" / "study_2afc.toml")
    assert d.task.task == "2afc" and d.task.layout == "side_by_side"
    assert d.participants == 4 and len(d.stimuli) == 10 and len(d.pairs) == 8
    styles = {d.stimuli[b].condition["style"] for _, b in d.pairs}
    assert styles == {"elongated", "multiples", "lines", "swept"}
    assert {d.stimuli[a].condition["style"] for a, _ in d.pairs} == {"none"}
    for trials in pair_orders(d):
        assert len(trials) == 16 + 2 and _no_immediate_repeat(trials)


# ----------------------------------------------------------------------------- video helpers


def test_lossless_frames_round_trip(tmp_path):
    rng = np.random.default_rng(0)
    frames = [rng.integers(0, 256, (6, 10, 3), dtype=np.uint8) for _ in range(3)]
    write_lossless(tmp_path / "a.mkv", frames, fps=24)
    write_lossless(tmp_path / "b.mkv", frames, fps=24)
    assert (tmp_path / "a.mkv").read_bytes() == (tmp_path / "b.mkv").read_bytes()
    back = list(read_frames(tmp_path / "a.mkv", width=10, height=6))
    assert len(back) == 3 and all((a == b).all() for a, b in zip(frames, back, strict=True))
    with pytest.raises(RuntimeError, match="inside a frame"):
        list(read_frames(tmp_path / "a.mkv", width=7, height=6))
    with pytest.raises(InputError, match="no such file"):
        next(read_frames(tmp_path / "missing.mkv", width=10, height=6))


# ----------------------------------------------------------------------------- full runs


def _digests(root: Path) -> dict[str, str]:
    """sha256 of every output file, except the manifests and log (times, command lines)."""
    return {
        str(p.relative_to(root)): hashlib.sha256(p.read_bytes()).hexdigest()
        for p in sorted(root.rglob("*"))
        if p.is_file() and p.name not in ("manifest.json", "run.log")
    }


def _read_csv(path: Path) -> list[dict[str, str]]:
    with path.open(newline="") as fh:
        return list(csv.DictReader(fh))


@pytest.fixture(scope="module")
def tiny_runs(tmp_path_factory):
    base = tmp_path_factory.mktemp("study")
    design = _write(base, TINY)
    first = generate_stimuli(design, base / "a", workers=0)
    second = generate_stimuli(design, base / "b", workers=0)
    resumed = generate_stimuli(design, base / "a", workers=0)
    return first, second, resumed


@pytest.mark.slow  # shares the 3 s tiny_runs
def test_runs_are_identical_and_resume(tiny_runs):
    first, second, resumed = tiny_runs
    assert not first.failed
    assert _digests(first.out_dir) == _digests(second.out_dir)
    assert _digests(resumed.out_dir) == _digests(second.out_dir)
    assert {o.status for o in (*resumed.outcomes, *resumed.pair_outcomes)} == {"skipped"}
    assert "2afc: 2 pairs shown both ways" in first.summary()


@pytest.mark.slow  # shares the 3 s tiny_runs
def test_pair_videos_are_composed_side_by_side(tiny_runs):
    from PIL import Image

    out = tiny_runs[0].out_dir
    rows = _read_csv(out / "pairs.csv")
    stim = {r["blind_id"]: r for r in _read_csv(out / "manifest.csv")}
    assert {r["kind"] for r in rows} == {"pair", "catch"}
    assert sum(r["kind"] == "pair" for r in rows) == 4  # 2 pairs x 2 ways
    for r in rows:
        mp4, png = out / "pairs" / r["video"], out / "pairs" / r["poster"]
        info = video_info(mp4)
        assert (info.n_frames, info.width, info.height) == (4, 2 * 32 + 8, 32)
        assert info.fps == pytest.approx(24.0)
        assert r["mp4_sha256"] == hashlib.sha256(mp4.read_bytes()).hexdigest()
        poster = np.asarray(Image.open(png).convert("RGB"))
        left = np.asarray(Image.open(out / "stimuli" / stim[r["left_id"]]["poster"]).convert("RGB"))
        right = np.asarray(
            Image.open(out / "stimuli" / stim[r["right_id"]]["poster"]).convert("RGB")
        )
        # the frame N // 2 exactly: the two stimuli's posters with the gap between them
        assert (poster[:, :32] == left).all() and (poster[:, 40:] == right).all()
        assert (poster[:, 32:40] == (10, 200, 30)).all()
        if r["kind"] == "catch":
            assert r["left_id"] == r["right_id"] and r["expected"] == "same"
        else:
            assert r["left_level"] != r["right_level"] and "flat" in (
                r["left_level"],
                r["right_level"],
            )


@pytest.mark.slow  # shares the 3 s tiny_runs
def test_trial_list_schema_and_files(tiny_runs):
    out = tiny_runs[0].out_dir
    doc = json.loads((out / "trials.json").read_text())
    assert set(doc) == DOC_KEYS
    assert doc["task"] == "2afc" and doc["design"] == "tiny-2afc"
    assert doc["layout"] == "side_by_side" and doc["choices"] == ["left", "right"]
    assert doc["video"] == {"width": 72, "height": 32, "fps": 24.0, "loop": True, "muted": True}
    assert doc["rating"] is None and isinstance(doc["question"], str)
    stim_ids = {r["blind_id"] for r in _read_csv(out / "manifest.csv")}
    pair_rows = {r["pair_id"]: r for r in _read_csv(out / "pairs.csv")}
    assert sorted(doc["participants"]) == ["1", "2"]
    for p, trials in doc["participants"].items():
        assert [t["trial"] for t in trials] == list(range(1, 2 * (4 + 1) + 1))
        order = _read_csv(out / "orders" / f"participant_{int(p) - 1:03d}.csv")
        assert [(r["id"], r["kind"]) for r in order] == [(t["id"], t["kind"]) for t in trials]
        for t in trials:
            assert set(t) == TRIAL_KEYS and t["kind"] in ("pair", "catch")
            assert t["videos"] == [f"pairs/pair_{t['id']}.mp4"]
            assert all((out / v).is_file() for v in t["videos"])
            assert {t["left"], t["right"]} <= stim_ids
            row = pair_rows[t["id"]]
            assert (row["left_id"], row["right_id"]) == (t["left"], t["right"])
            assert t["expected"] == (row["expected"] or None)
            assert (t["expected"] is None) == (t["kind"] == "pair")


@pytest.mark.slow  # shares the 3 s tiny_runs
def test_blinding_holds_outside_the_key(tiny_runs):
    out = tiny_runs[0].out_dir
    key = {out / "manifest.csv", out / "pairs.csv", out / "design.json"}
    key |= set((out / "jobs").glob("*/manifest.json"))  # the resolved jobs, as for ratings
    pattern = re.compile("|".join(TINY_WORDS).encode(), re.IGNORECASE)
    files = [p for p in sorted(out.rglob("*")) if p.is_file() and p not in key]
    assert {"trials.json", "run.log", "manifest.json"} <= {p.name for p in files}
    assert any(p.parent.name == "pairs" for p in files)
    for p in files:
        data = p.read_bytes().replace(str(out).encode(), b"OUT")
        assert not pattern.search(data), p
        assert not pattern.search(str(p.relative_to(out)).encode()), p
    # the key does name them
    assert b"smeared" in (out / "pairs.csv").read_bytes()
