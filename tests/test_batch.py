"""Batch runs: config expansion and errors, resume, failure isolation, SIGKILL, Dask."""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pandas as pd
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.workflows.batch import job_done, run_batch
from harness.workflows.runconfig import load_run_config

REPO = Path(__file__).resolve().parents[1]

SMALL = """
name = "small"
seed = 0
[[inputs]]
source = "builtin:capsule_translate"
frames = "0:8"
[[inputs]]
source = "builtin:thrown"
frames = "0:6"
[[styles]]
name = "ours"
[[styles]]
name = "long"
[[styles.ops]]
op = "scale"
length = [1.5, 3.0]
[metrics]
intersections = false
"""


def _config(tmp_path: Path, text: str = SMALL, name: str = "run.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_expansion_and_ids(tmp_path):
    cfg = load_run_config(_config(tmp_path))
    assert len(cfg.jobs) == 2 * 3  # 2 inputs x (ours + a sweep of 2)
    names = [j.style["name"] for j in cfg.jobs[:3]]
    assert names == ["ours", "long[scale.length=1.5]", "long[scale.length=3.0]"]
    assert len({j.job_id for j in cfg.jobs}) == 6
    again = load_run_config(_config(tmp_path))
    assert [j.job_id for j in again.jobs] == [j.job_id for j in cfg.jobs]  # stable
    changed = load_run_config(_config(tmp_path, SMALL.replace("0:8", "0:7"), "b.toml"))
    assert changed.jobs[0].job_id != cfg.jobs[0].job_id  # identity follows the config
    assert changed.jobs[3].job_id == cfg.jobs[3].job_id  # the other input's jobs do not move
    one = load_run_config(_config(tmp_path), inputs=["builtin:capsule_bend"])
    assert len(one.jobs) == 3 and one.jobs[0].input["source"] == "builtin:capsule_bend"


def test_baselines_add_styles_and_swept_jobs(tmp_path):
    text = (
        SMALL
        + "[baselines]\nnaive = true\nablations = true\nswept = { frames = [3], grid_res = 24 }\n"
    )
    cfg = load_run_config(_config(tmp_path, text))
    per_input = [j for j in cfg.jobs if j.input["source"] == "builtin:thrown"]
    assert [j.style["name"] if j.style else "swept" for j in per_input][-4:] == [
        "naive",
        "no_bone_axis",
        "no_collinearity",
        "swept",
    ]
    assert per_input[-1].swept["method"] == "sdf"  # the default, resolved into the job


def test_swept_method_is_validated_and_changes_the_job_id(tmp_path):
    from harness.baselines.swept import METHODS
    from harness.workflows.runconfig import SWEPT_METHODS

    assert SWEPT_METHODS == METHODS
    base = SMALL + "[baselines]\nswept = { frames = [3], grid_res = 24%s }\n"
    ids = {}
    for method in ("", ", method = 'sdf'", ", method = 'igl'"):
        cfg = load_run_config(_config(tmp_path, base % method, f"m{len(ids)}.toml"))
        swept = [j for j in cfg.jobs if j.kind == "swept"]
        ids[method] = [j.job_id for j in swept]
        assert {j.swept["method"] for j in swept} == {"igl" if "igl" in method else "sdf"}
    assert ids[""] == ids[", method = 'sdf'"] != ids[", method = 'igl'"]
    p = _config(tmp_path, base % ", method = 'fast'", "bad.toml")
    with pytest.raises(InputError, match=r'swept\.method must be one of "sdf", "igl", got "fast"'):
        load_run_config(p)


def test_swept_iso_is_validated_and_kept_out_of_jobs_without_it(tmp_path):
    from harness.baselines.swept import MAX_ISO
    from harness.workflows.runconfig import SWEPT_MAX_ISO

    assert SWEPT_MAX_ISO == MAX_ISO
    base = SMALL + "[baselines]\nswept = { frames = [3], grid_res = 24%s }\n"
    ids = {}
    for iso in ("", ", iso = 0.5"):
        cfg = load_run_config(_config(tmp_path, base % iso, f"i{len(ids)}.toml"))
        swept = [j for j in cfg.jobs if j.kind == "swept"]
        ids[iso] = [j.job_id for j in swept]
        # absent, it stays out of the job (whose id is the same as before the key existed)
        assert {j.swept.get("iso") for j in swept} == {0.5 if iso else None}
    assert not set(ids[""]) & set(ids[", iso = 0.5"])
    p = _config(tmp_path, base % ", iso = 2.5", "bad.toml")
    message = r"swept\.iso must be a finite number in \[0, 2\], got 2\.5"
    with pytest.raises(InputError, match=message):
        load_run_config(p)


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (
            "colour = 1\n[[inputs]]\nsource = 'builtin:thrown'",
            "unknown key 'colour' in the run config",
        ),
        ("[[inputs]]\nsorce = 'x'", "unknown key 'sorce' in inputs[0]"),
        ("name = 'x'", "needs at least one [[inputs]]"),
        (
            "[[inputs]]\nsource = 'builtin:thrown'\n[[styles]]\nnom = 'a'",
            "unknown key 'nom' in styles[0]",
        ),
        (
            "[[inputs]]\nsource = 'builtin:thrown'\n[[styles]]\n[[styles.ops]]\nop = 'blur'",
            "unknown op 'blur'",
        ),
        (
            "[[inputs]]\nsource = 'builtin:thrown'\n[metrics]\nevery = 0",
            "[metrics] every must be an integer >= 1, got 0",
        ),
        (
            "[[inputs]]\nsource = 'builtin:thrown'\n[baselines]\nswept = { grid = 3 }",
            "unknown key 'grid'",
        ),
        ("[[inputs]]\nsource = 'builtin:thrown'\nclip = 'x'", "built-in inputs have no clips"),
        (
            "seed = -1\n[[inputs]]\nsource = 'builtin:thrown'",
            "seed must be an integer >= 0, got -1",
        ),
    ],
)
def test_config_errors_name_key_and_file(tmp_path, text, message):
    p = _config(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_run_config(p)
    assert str(p) in str(err.value) and message in str(err.value)


@pytest.mark.plots
@pytest.mark.slow
def test_run_resume_and_force(tmp_path):
    cfg = load_run_config(_config(tmp_path))
    out = tmp_path / "out"
    first = run_batch(cfg, out, workers=0)
    assert [o.status for o in first] == ["done"] * 6
    for job in cfg.jobs:
        folder = out / "jobs" / job.job_id
        assert (folder / "manifest.json").is_file() and (folder / "metrics.parquet").is_file()
        assert (folder / "smear.npz").is_file()
    df = pd.read_parquet(out / "metrics.parquet")
    assert set(df.columns) >= {"input", "clip", "style", "params_hash", "frame", "metric", "value"}
    assert set(df["style"]) == {"ours", "long[scale.length=1.5]", "long[scale.length=3.0]"}
    assert {"volume_ratio", "edge_stretch_max", "jitter", "time_weights"} <= set(df["metric"])
    assert (out / "summary.csv").is_file() and (out / "jobs.csv").is_file()
    assert list((out / "plots").glob("*.png"))
    stamps = {
        j.job_id: (out / "jobs" / j.job_id / "manifest.json").stat().st_mtime_ns for j in cfg.jobs
    }
    second = run_batch(cfg, out, workers=0)
    assert [o.status for o in second] == ["skipped"] * 6
    assert stamps == {
        j.job_id: (out / "jobs" / j.job_id / "manifest.json").stat().st_mtime_ns for j in cfg.jobs
    }
    third = run_batch(cfg, out, force=True, workers=0)
    assert [o.status for o in third] == ["done"] * 6


@pytest.mark.plots
@pytest.mark.slow
def test_rerun_with_no_changed_result_keeps_tables_and_plots(tmp_path, monkeypatch):
    import harness.metrics as metrics

    cfg = load_run_config(_config(tmp_path))
    out = tmp_path / "out"
    run_batch(cfg, out, workers=0)
    plots = {p.name: p.stat().st_mtime_ns for p in (out / "plots").glob("*.png")}
    table = (out / "metrics.parquet").stat().st_mtime_ns
    drawn = []
    real = metrics.plot_metrics
    monkeypatch.setattr(metrics, "plot_metrics", lambda *a, **k: drawn.append(1) or real(*a, **k))
    run_batch(cfg, out, workers=0)  # nothing to do
    assert drawn == []
    assert {p.name: p.stat().st_mtime_ns for p in (out / "plots").glob("*.png")} == plots
    assert (out / "metrics.parquet").stat().st_mtime_ns == table
    # one job redone: everything is rebuilt, and its new rows are in the table
    victim = cfg.jobs[0].job_id
    import shutil

    shutil.rmtree(out / "jobs" / victim)
    run_batch(cfg, out, workers=0)
    assert drawn == [1]
    assert victim in set(pd.read_parquet(out / "metrics.parquet")["job_id"])
    # a lost plot folder is drawn again even though no result changed
    shutil.rmtree(out / "plots")
    run_batch(cfg, out, workers=0)
    assert drawn == [1, 1] and list((out / "plots").glob("*.png"))


@pytest.mark.slow
def test_failing_job_is_isolated(tmp_path):
    (tmp_path / "bad.py").write_text("def explode(beta, ctx):\n    raise RuntimeError('kaboom')\n")
    text = (
        SMALL
        + "[[styles]]\nname = 'bad'\n[[styles.ops]]\nop = 'custom'\nfunction = 'bad.py:explode'\n"
    )
    p = _config(tmp_path, text)
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(p), "--out", str(out), "--workers", "0"])
    assert r.exit_code == 1
    assert "2 job(s) failed" in r.stderr and "capsule_translate/bad" in r.stderr
    cfg = load_run_config(p)
    good = [j for j in cfg.jobs if j.style["name"] != "bad"]
    bad = [j for j in cfg.jobs if j.style["name"] == "bad"]
    assert all(job_done(out, j.job_id) for j in good)
    assert not any(job_done(out, j.job_id) for j in bad)
    rec = (out / "failed" / f"{bad[0].job_id}.json").read_text()
    assert "kaboom" in rec and "Traceback" in rec
    jobs = pd.read_csv(out / "jobs.csv")
    assert (jobs["status"] == "failed").sum() == 2
    assert "kaboom" in (out / "run.log").read_text()
    assert not list((out / "jobs").glob(".*tmp*"))  # no half-written folder left


@pytest.mark.slow
def test_a_job_whose_beta_overflows_float32_fails_with_the_style_named(tmp_path):
    text = SMALL + "[[styles]]\nname = 'huge'\n[[styles.ops]]\nop = 'scale'\nlength = 1e39\n"
    p = _config(tmp_path, text)
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(p), "--out", str(out), "--workers", "0"])
    assert r.exit_code == 1 and "huge" in r.stderr
    jobs = pd.read_csv(out / "jobs.csv")
    failed = jobs[jobs["status"] == "failed"]
    assert len(failed) >= 1
    assert failed["error"].astype(str).str.contains("float32").all()
    assert not (out / "jobs" / failed["job_id"].iloc[0] / "smear.npz").exists()


def _per_frame(df: pd.DataFrame) -> pd.DataFrame:
    """Metric rows of frames (timings, which differ run to run, are frame -1)."""
    rows = df[df["frame"] >= 0]
    return rows.sort_values(["job_id", "frame", "metric"]).reset_index(drop=True)


@pytest.mark.slow
def test_dask_path_equals_local(tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg = load_run_config(_config(tmp_path))
    local_out, dask_out = tmp_path / "local", tmp_path / "dask"
    run_batch(cfg, local_out, workers=0)
    with (
        distributed.LocalCluster(
            n_workers=1, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        outcomes = run_batch(cfg, dask_out, scheduler=client)
    assert [o.status for o in outcomes] == ["done"] * 6
    a = pd.read_parquet(local_out / "metrics.parquet")
    b = pd.read_parquet(dask_out / "metrics.parquet")
    pd.testing.assert_frame_equal(_per_frame(a), _per_frame(b))


@pytest.mark.slow
def test_local_workers_equal_serial(tmp_path):
    cfg = load_run_config(_config(tmp_path))
    run_batch(cfg, tmp_path / "one", workers=0)
    run_batch(cfg, tmp_path / "two", workers=2)
    a = pd.read_parquet(tmp_path / "one" / "metrics.parquet")
    b = pd.read_parquet(tmp_path / "two" / "metrics.parquet")
    pd.testing.assert_frame_equal(_per_frame(a), _per_frame(b))


@pytest.mark.slow
def test_sigkill_halfway_then_resume(tmp_path):
    """Kill a run with SIGKILL after some jobs finished; the restart redoes no finished job
    and loses none."""
    text = (
        SMALL.replace('frames = "0:8"', 'frames = "0:40"')
        .replace('frames = "0:6"', 'frames = "0:24"')
        .replace("intersections = false", "intersections = true")
    )
    p = _config(tmp_path, text)
    out = tmp_path / "out"
    cfg = load_run_config(p)
    env = {**os.environ, "PYTHONUNBUFFERED": "1"}
    proc = subprocess.Popen(
        [sys.executable, "-m", "harness.cli", "run", str(p), "--out", str(out)],
        cwd=REPO,
        env=env,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,
    )
    deadline = time.time() + 120
    while time.time() < deadline:
        done = [j for j in cfg.jobs if job_done(out, j.job_id)]
        if len(done) >= 2:
            break
        if proc.poll() is not None:
            break
        time.sleep(0.05)
    os.killpg(proc.pid, signal.SIGKILL)
    proc.wait()
    done_before = {
        j.job_id: (out / "jobs" / j.job_id / "manifest.json").stat().st_mtime_ns
        for j in cfg.jobs
        if job_done(out, j.job_id)
    }
    assert 2 <= len(done_before) < len(cfg.jobs), "the kill must land half-way"
    outcomes = run_batch(cfg, out, workers=0)
    skipped = {o.job_id for o in outcomes if o.status == "skipped"}
    assert skipped == set(done_before)  # no finished job redone
    assert all(job_done(out, j.job_id) for j in cfg.jobs)  # none lost
    for job_id, stamp in done_before.items():
        assert (out / "jobs" / job_id / "manifest.json").stat().st_mtime_ns == stamp
    df = pd.read_parquet(out / "metrics.parquet")
    assert set(df["job_id"]) == {j.job_id for j in cfg.jobs}
