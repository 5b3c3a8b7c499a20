"""Metrics of the other smear effects in batch runs (issue 10, item 5): copies drawn, ghost
opacity, line count and length, image coverage, and per-effect timings, checked against
the job's own multiples.npz / lines.npz and against a still input."""

from __future__ import annotations

import itertools
import tomllib
from pathlib import Path

import numpy as np
import pandas as pd
import pytest

from harness.errors import InputError
from harness.metrics import lines_metrics, multiples_metrics, polyline_lengths
from harness.workflows.batch import run_batch
from harness.workflows.runconfig import load_run_config, parse_run_config

FX_OPS = """
[[styles.ops]]
op = "multiples"
copies = 3
span = 1.5
[[styles.ops]]
op = "lines"
count = 60
threshold = 0.05
"""

CONFIG = f"""
name = "fx-metrics"
[[inputs]]
source = "builtin:capsule_bend"
frames = "8:12"
[[inputs]]
source = "still.npz"
[[styles]]
name = "plain"
[[styles]]
name = "fx"
{FX_OPS}
[[styles]]
name = "fx_alone"
elongate = false
{FX_OPS}
[metrics]
intersections = false
effect_coverage = true
effect_coverage_size = 48
"""


EFFECT_METRICS = (
    "copies_drawn",
    "ghost_opacity_mean",
    "ghost_opacity_max",
    "line_count",
    "line_length_total",
    "multiples_coverage",
    "lines_coverage",
)


def _lengths_by_loop(points: np.ndarray, offsets: np.ndarray) -> list[float]:
    """Independent reference: each line's length, one segment at a time."""
    out = []
    for a, b in itertools.pairwise(offsets):
        total = 0.0
        for k in range(int(a), int(b) - 1):
            total += float(np.sqrt(((points[k + 1] - points[k]) ** 2).sum()))
        out.append(total)
    return out


@pytest.fixture(scope="module")
def run(tmp_path_factory):
    from harness.io.load import load_animation

    tmp = tmp_path_factory.mktemp("fx_metrics")
    X = load_animation("builtin:capsule_bend").X
    F = load_animation("builtin:capsule_bend").F
    np.savez(tmp / "still.npz", positions=np.repeat(X[:1], 4, axis=0), faces=F)
    (tmp / "run.toml").write_text(CONFIG)
    cfg = load_run_config(tmp / "run.toml")
    out = tmp / "out"
    import harness.metrics

    plot = harness.metrics.plot_metrics

    def effect_plots(df, out_dir, metrics=None):  # the other plots are tested elsewhere
        return plot(df, out_dir, metrics=[m for m in EFFECT_METRICS if m in set(df["metric"])])

    with pytest.MonkeyPatch.context() as mp:  # keeps the test fast: ~30 plots fewer
        mp.setattr(harness.metrics, "plot_metrics", effect_plots)
        outcomes = run_batch(cfg, out, workers=0)
    assert [o.status for o in outcomes] == ["done"] * 6, [o.error for o in outcomes]
    df = pd.read_parquet(out / "metrics.parquet")
    return cfg, out, df


def _job(cfg, input_name: str, style: str):
    (job,) = [j for j in cfg.jobs if j.input["name"] == input_name and j.style["name"] == style]
    return job


def _values(df, style: str, input_part: str, metric: str) -> pd.Series:
    sub = df[
        (df["style"] == style)
        & df["input"].str.contains(input_part, regex=False)
        & (df["metric"] == metric)
    ]
    return sub.set_index("frame")["value"].sort_index()


def test_metrics_match_the_jobs_npz_files(run) -> None:
    cfg, out, df = run
    for style in ("fx", "fx_alone"):
        folder = out / "jobs" / _job(cfg, "capsule_bend", style).job_id
        with np.load(folder / "multiples.npz") as z:
            opacity = z["opacity"]
        with np.load(folder / "lines.npz") as z:
            points, lo, fo = z["points"], z["line_offsets"], z["frame_offsets"]
        T, K, _ = opacity.shape
        assert T == 4 and K == 3
        frames = list(range(T))
        copies = _values(df, style, "capsule_bend", "copies_drawn")
        assert list(copies.index) == frames
        for t in frames:
            drawn = sum(bool((opacity[t, k] > 0).any()) for k in range(K))
            assert copies[t] == drawn
        np.testing.assert_allclose(
            _values(df, style, "capsule_bend", "ghost_opacity_mean"), opacity.mean(axis=(1, 2))
        )
        np.testing.assert_allclose(
            _values(df, style, "capsule_bend", "ghost_opacity_max"), opacity.max(axis=(1, 2))
        )
        count = _values(df, style, "capsule_bend", "line_count")
        np.testing.assert_array_equal(count, np.diff(fo))
        assert count.sum() > 0  # the bend draws lines
        length = _values(df, style, "capsule_bend", "line_length_total")
        for t in frames:
            a, b = fo[t], fo[t + 1]
            expect = sum(_lengths_by_loop(points, lo[a : b + 1]))
            assert length[t] == pytest.approx(expect, rel=1e-12, abs=1e-15)
            assert (length[t] > 0) == (count[t] > 0)


def test_coverage_is_a_fraction_and_positive_where_drawn(run) -> None:
    _, _, df = run
    for style in ("fx", "fx_alone"):
        for name, drawn_by in (
            ("multiples_coverage", "copies_drawn"),
            ("lines_coverage", "line_count"),
        ):
            cov = _values(df, style, "capsule_bend", name)
            drawn = _values(df, style, "capsule_bend", drawn_by)
            assert len(cov) == 4 and ((cov >= 0) & (cov <= 1)).all()
            assert ((cov > 0) == (drawn > 0)).all(), (style, name)
    # the ghosts of 3 copies cover much more of the image than thin lines
    assert (
        _values(df, "fx", "capsule_bend", "multiples_coverage")
        > _values(df, "fx", "capsule_bend", "lines_coverage")
    ).all()


def test_a_still_input_draws_nothing(run) -> None:
    _, _, df = run
    for style in ("fx", "fx_alone"):
        for metric in EFFECT_METRICS:
            v = _values(df, style, "still.npz", metric)
            assert len(v) == 4 and (v == 0).all(), (style, metric)


def test_elongate_false_shows_the_input_pose(run) -> None:
    _, _, df = run
    assert (_values(df, "fx_alone", "capsule_bend", "displacement_max") == 0).all()
    assert (_values(df, "fx", "capsule_bend", "displacement_max") > 0).any()


def test_timings_per_effect_and_no_effect_rows_for_plain_styles(run) -> None:
    cfg, out, df = run
    timing = df[df["frame"] == -1]
    for style in ("fx", "fx_alone"):
        names = set(timing[timing["style"] == style]["metric"])
        assert {
            "time_multiples",
            "time_lines",
            "time_effect_coverage",
            "time_coverage_multiples",
            "time_coverage_lines",
        } <= names
        t = timing[(timing["style"] == style) & timing["metric"].str.startswith("time_")]
        assert (t["value"] >= 0).all()
    plain = set(df[df["style"] == "plain"]["metric"])
    assert not plain & {"copies_drawn", "line_count", "multiples_coverage", "time_multiples"}
    # a style without effects does not draw the coverage pass, and its job id ignores it
    assert "effect_coverage" not in _job(cfg, "capsule_bend", "plain").metrics
    folder = out / "jobs" / _job(cfg, "capsule_bend", "fx").job_id
    assert {"multiples.npz", "lines.npz"} <= {p.name for p in folder.iterdir()}


@pytest.mark.plots
def test_summary_aggregates_the_effect_metrics(run) -> None:
    _, out, df = run
    s = pd.read_csv(out / "summary.csv")
    fx = s[(s["style"] == "fx") & s["input"].str.contains("capsule_bend")].set_index("metric")
    for metric in (
        "copies_drawn",
        "ghost_opacity_mean",
        "line_count",
        "line_length_total",
        "multiples_coverage",
        "lines_coverage",
    ):
        v = _values(df, "fx", "capsule_bend", metric)
        assert fx.loc[metric, "count"] == 4
        assert fx.loc[metric, "mean"] == pytest.approx(v.mean())
        assert fx.loc[metric, "max"] == pytest.approx(v.max())
    assert {f"{m}.png" for m in EFFECT_METRICS} <= {p.name for p in (out / "plots").iterdir()}


def test_coverage_option_only_changes_effect_jobs(tmp_path) -> None:
    def jobs(extra: str):
        text = (
            "[[inputs]]\nsource = 'builtin:thrown'\n[[styles]]\nname = 'plain'\n"
            f"[[styles]]\nname = 'fx'\n{FX_OPS}\n[metrics]\nintersections = false\n{extra}"
        )
        import tomllib

        return parse_run_config(tomllib.loads(text), source=str(tmp_path / "r.toml")).jobs

    off, on = jobs(""), jobs("effect_coverage = true\n")
    assert off[0].job_id == on[0].job_id  # the plain style
    assert off[1].job_id != on[1].job_id
    assert on[1].metrics["effect_coverage"] is True and on[1].metrics["effect_coverage_size"] == 128
    assert jobs("effect_coverage = false\n")[1].job_id == off[1].job_id
    with pytest.raises(InputError, match="effect_coverage_size"):
        jobs("effect_coverage = true\neffect_coverage_size = 2\n")
    with pytest.raises(InputError, match="effect_coverage"):
        jobs("effect_coverage = 'yes'\n")


def test_stills_draw_the_effects_and_record_their_coverage(tmp_path, monkeypatch) -> None:
    import harness.metrics

    monkeypatch.setattr(harness.metrics, "plot_metrics", lambda *a, **k: [])  # fast
    text = (
        "[[inputs]]\nsource = 'builtin:capsule_bend'\nframes = '8:11'\n"
        f"[[styles]]\nname = 'fx'\n{FX_OPS}\n[metrics]\nintersections = false\n"
        "[render]\nframes = [1]\nwidth = 40\nheight = 40\nspp = 1\n"
    )
    (tmp_path / "r.toml").write_text(text)
    cfg = load_run_config(tmp_path / "r.toml")
    out = tmp_path / "out"
    assert [o.status for o in run_batch(cfg, out, workers=0)] == ["done"]
    df = pd.read_parquet(out / "metrics.parquet")
    still = df[df["metric"].str.startswith("still_")].set_index("metric")
    assert set(still.index) == {"still_multiples_coverage", "still_lines_coverage"}
    assert (still["frame"] == 1).all()
    assert 0 < still.loc["still_multiples_coverage", "value"] <= 1
    names = set(df[df["frame"] == -1]["metric"])
    assert {"time_render", "time_render_multiples", "time_render_lines"} <= names
    assert "multiples_coverage" not in set(df["metric"])  # no coverage pass unless asked
    assert (out / "jobs" / cfg.jobs[0].job_id / "render_0001.png").is_file()


def test_polyline_lengths_and_frame_metrics_by_hand() -> None:
    P = np.array([[0, 0, 0], [3, 4, 0], [3, 4, 2], [9, 9, 9], [10, 9, 9], [7, 7, 7.0]])
    # line 0: 5 + 2; line 1: empty; line 2: 1 (no segment from point 2 to point 3);
    # line 3: a single point
    off = np.array([0, 3, 3, 5, 6])
    np.testing.assert_allclose(polyline_lengths(P, off), [7.0, 0.0, 1.0, 0.0])
    assert lines_metrics(P, off) == {"line_count": 4.0, "line_length_total": 8.0}
    assert lines_metrics(np.zeros((0, 3)), np.array([0])) == {
        "line_count": 0.0,
        "line_length_total": 0.0,
    }
    # an empty first line must not cut the last segment
    np.testing.assert_allclose(polyline_lengths(P[:3], np.array([0, 0, 3])), [0.0, 7.0])
    with pytest.raises(ValueError):
        polyline_lengths(P, np.array([0, 4, 3]))
    op = np.array([[0.0, 0.0, 0.0], [0.0, 0.5, 0.0], [1.0, 0.25, 0.0]])
    assert multiples_metrics(op) == {
        "copies_drawn": 2.0,
        "ghost_opacity_mean": pytest.approx(1.75 / 9),
        "ghost_opacity_max": 1.0,
    }
    assert multiples_metrics(np.zeros((3, 5)))["copies_drawn"] == 0.0
    assert multiples_metrics(np.zeros((0, 5))) == dict.fromkeys(
        ("copies_drawn", "ghost_opacity_mean", "ghost_opacity_max"), 0.0
    )


def test_batch_demo_effects_config_loads() -> None:
    path = Path(__file__).resolve().parents[1] / "experiments" / "batch_effects.toml"
    cfg = load_run_config(path)
    assert any(j.metrics.get("effect_coverage") for j in cfg.jobs)
    # one job per input and style of the file, in its order, each with the file's options
    with path.open("rb") as fh:
        doc = tomllib.load(fh)
    names = [i["source"].removeprefix("builtin:") for i in doc["inputs"]]
    styles = doc["styles"]
    assert cfg.name == doc["name"]
    assert [j.label for j in cfg.jobs] == [f"{n}/{s['name']}" for n in names for s in styles]
    for job in cfg.jobs:
        style = next(s for s in styles if s["name"] == job.style["name"])
        assert job.style.get("ops", []) == style.get("ops", [])
        assert job.style.get("elongate", True) == style.get("elongate", True)
        # the coverage pass is for the jobs that draw an effect
        assert bool(job.metrics.get("effect_coverage")) == bool(style.get("ops"))
        assert job.metrics["every"] == doc["metrics"]["every"]
        if style.get("ops"):
            assert job.metrics["effect_coverage_size"] == doc["metrics"]["effect_coverage_size"]
