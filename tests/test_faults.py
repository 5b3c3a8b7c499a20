"""Faults: a job that crashes or loses its worker, signals to the main process, a Dask
scheduler without workers, inputs of one file name, and a full disk."""

from __future__ import annotations

import contextlib
import os
import shutil
import signal
import subprocess
import sys
import threading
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
_CLI = (sys.executable, "-m", "harness.cli")
_NO_SCHEDULER = ("--scheduler", "tcp://127.0.0.1:9", "--scheduler-timeout", "1")

BASE = """
name = "faults"
[[inputs]]
source = "builtin:capsule_translate"
frames = "0:6"
[[styles]]
name = "bad"
[[styles.ops]]
op = "custom"
function = "plugin.py:{func}"
[[styles]]
name = "ours"
[[styles]]
name = "long"
[[styles.ops]]
op = "scale"
length = 2.0
[metrics]
intersections = false
"""

PLUGIN = """
import os, signal, time
from pathlib import Path


def segv(beta, ctx):
    os.kill(os.getpid(), signal.SIGSEGV)


def null_read(beta, ctx):
    import ctypes
    ctypes.string_at(0)


def wait_for_kill(beta, ctx):
    here = Path(__file__).parent
    (here / f"worker-{os.getpid()}.pid").write_text(str(os.getpid()))
    time.sleep(120)
    return beta
"""


def _config(tmp_path: Path, func: str, text: str = BASE) -> Path:
    (tmp_path / "plugin.py").write_text(PLUGIN)
    p = tmp_path / "run.toml"
    p.write_text(text.format(func=func))
    return p


def _alive(pid: int) -> bool:
    """Whether ``pid`` runs (a zombie counts as dead)."""
    try:
        stat = Path(f"/proc/{pid}/stat").read_text()
    except OSError:
        return False
    return stat.rpartition(")")[2].split()[0] != "Z"


@pytest.mark.slow
@pytest.mark.parametrize("func", ["segv", "null_read"])
def test_segfaulting_job_is_recorded_and_the_run_goes_on(tmp_path, func):
    cfg_path = _config(tmp_path, func)
    out = tmp_path / "out"
    r = CliRunner().invoke(main, ["run", str(cfg_path), "--out", str(out), "--workers", "2"])
    assert r.exit_code == 1, r.output
    assert "1 job(s) failed" in r.stderr and "capsule_translate/bad" in r.stderr
    cfg = load_run_config(cfg_path)
    good = [j for j in cfg.jobs if j.style["name"] != "bad"]
    (bad,) = [j for j in cfg.jobs if j.style["name"] == "bad"]
    assert all(job_done(out, j.job_id) for j in good)  # every other job finished
    jobs = pd.read_csv(out / "jobs.csv").set_index("job_id")
    assert jobs.loc[bad.job_id, "status"] == "failed"
    assert jobs.loc[bad.job_id, "error"] == "worker killed by SIGSEGV"
    assert set(jobs.loc[[j.job_id for j in good], "status"]) == {"done"}
    assert "worker killed by SIGSEGV" in (out / "failed" / f"{bad.job_id}.json").read_text()
    assert "worker killed by SIGSEGV" in (out / "run.log").read_text()
    assert not list((out / "jobs").glob(".*"))  # no temporary folder of the dead worker
    assert pd.read_parquet(out / "metrics.parquet")["job_id"].nunique() == len(good)


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_killing_a_worker_mid_batch_is_recorded(tmp_path):
    cfg_path = _config(tmp_path, "wait_for_kill")
    cfg = load_run_config(cfg_path)
    killed: list[int] = []

    def killer() -> None:
        deadline = time.time() + 60
        while time.time() < deadline and not killed:
            for f in tmp_path.glob("worker-*.pid"):
                pid = int(f.read_text() or 0)
                if pid:
                    os.kill(pid, signal.SIGKILL)
                    killed.append(pid)
                    break
            time.sleep(0.05)

    t = threading.Thread(target=killer, daemon=True)
    t.start()
    outcomes = run_batch(cfg, tmp_path / "out", workers=1)
    t.join()
    assert killed, "the job never started"
    by_style = {o.label.rpartition("/")[2]: o for o in outcomes}
    assert by_style["bad"].status == "failed"
    assert by_style["bad"].error == "worker killed by SIGKILL"
    assert by_style["ours"].status == by_style["long"].status == "done"  # a new worker went on
    jobs = pd.read_csv(tmp_path / "out" / "jobs.csv")
    assert (jobs["error"] == "worker killed by SIGKILL").sum() == 1


_TWO_SLOW = """
name = "slow"
[[inputs]]
source = "builtin:capsule_translate"
frames = "0:6"
[[styles]]
name = "a"
[[styles.ops]]
op = "custom"
function = "plugin.py:wait_for_kill"
[[styles]]
name = "b"
[[styles.ops]]
op = "custom"
function = "plugin.py:wait_for_kill"
"""


def _default_sigint() -> None:
    signal.signal(signal.SIGINT, signal.SIG_DFL)


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
@pytest.mark.parametrize("sig", [signal.SIGTERM, signal.SIGINT, signal.SIGKILL])
def test_signal_to_the_main_process_stops_its_workers(tmp_path, sig):
    cfg_path = _config(tmp_path, "", _TWO_SLOW)
    proc = subprocess.Popen(
        [*_CLI, "run", str(cfg_path), "--workers", "2", "--out", str(tmp_path / "o")],
        cwd=REPO,
        stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL,
        start_new_session=True,  # the signal goes to the main process only
        # a test run started in the background (``cmd &``) ignores SIGINT, and the child
        # would inherit that: give it the default, as a terminal's Ctrl-C would find it
        preexec_fn=_default_sigint,
    )
    try:
        deadline = time.time() + 60
        pids: list[int] = []
        while time.time() < deadline and len(pids) < 2:
            pids = [int(f.read_text() or 0) for f in tmp_path.glob("worker-*.pid")]
            pids = [p for p in pids if p]
            time.sleep(0.05)
        assert len(pids) == 2, "the workers never started"
        proc.send_signal(sig)
        proc.wait(30)
        deadline = time.time() + 15
        while time.time() < deadline and any(_alive(p) for p in pids):
            time.sleep(0.05)
        assert not any(_alive(p) for p in pids), "orphan workers"
    finally:
        with contextlib.suppress(ProcessLookupError):
            os.killpg(proc.pid, signal.SIGKILL)
        proc.wait()
    if sig == signal.SIGTERM:
        assert proc.returncode == 128 + signal.SIGTERM


def test_same_file_name_in_two_folders_gives_two_rows(tmp_path):
    from harness.io.npzcache import save_npz
    from harness.procedural import capsule_translate

    for sub in ("a", "b"):
        (tmp_path / sub).mkdir()
        save_npz(capsule_translate(n_frames=5), tmp_path / sub / "walk.npz")
    (tmp_path / "run.toml").write_text(
        '[[inputs]]\nsource = "a/walk.npz"\n[[inputs]]\nsource = "b/walk.npz"\n'
        "[metrics]\nintersections = false\n"
    )
    cfg = load_run_config(tmp_path / "run.toml")
    run_batch(cfg, tmp_path / "out", workers=0)
    jobs = pd.read_csv(tmp_path / "out" / "jobs.csv")
    assert len(jobs) == 2 and jobs["job_id"].nunique() == 2
    summary = pd.read_csv(tmp_path / "out" / "summary.csv")
    inputs = set(summary["input"])
    assert inputs == {str(tmp_path / "a" / "walk.npz"), str(tmp_path / "b" / "walk.npz")}


# ----------------------------------------------------------------------------- Dask


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_dask_without_workers_times_out_clearly(tmp_path):
    distributed = pytest.importorskip("distributed")
    cfg = load_run_config(_config(tmp_path, "segv"))
    with (
        distributed.LocalCluster(n_workers=0, processes=False, dashboard_address=None) as cluster,
        distributed.Client(cluster) as client,
    ):
        with pytest.raises(InputError, match=r"no Dask worker joined the scheduler within 1 s"):
            run_batch(cfg, tmp_path / "out", scheduler=client, scheduler_timeout=1.0)
    assert not any(job_done(tmp_path / "out", j.job_id) for j in cfg.jobs)


def test_dask_unreachable_scheduler_is_one_line(tmp_path):
    pytest.importorskip("distributed")
    cfg_path = _config(tmp_path, "segv")
    r = CliRunner().invoke(
        main,
        ["run", str(cfg_path), "--out", str(tmp_path / "o"), *_NO_SCHEDULER],
    )
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: tcp://127.0.0.1:9: cannot connect")


# ----------------------------------------------------------------------------- full disk


@pytest.fixture
def tiny_disk(tmp_path):
    """A 512 KiB tmpfs (skipped where mounting is not possible)."""
    mnt = tmp_path / "disk"
    mnt.mkdir()
    if shutil.which("mount") is None:
        pytest.skip("no mount command")
    r = subprocess.run(
        ["mount", "-t", "tmpfs", "-o", "size=512k", "tmpfs", str(mnt)],
        capture_output=True,
        text=True,
    )
    if r.returncode != 0:
        pytest.skip(f"cannot mount a tmpfs here: {r.stderr.strip() or r.returncode}")
    try:
        yield mnt
    finally:
        subprocess.run(["umount", "-l", str(mnt)], check=False)


def test_full_disk_is_one_line_and_keeps_the_previous_bake(tiny_disk):
    out = tiny_disk  # the mount point itself: the re-bake stages inside it
    runner = CliRunner()
    small = ["bake", "builtin:capsule_bend", "--frames", "0:2", "--no-ply", "--out", str(out)]
    r = runner.invoke(main, small)
    assert r.exit_code == 0, r.output
    before = {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()}
    assert set(before) == {"smear.npz", "manifest.json"}
    r = runner.invoke(main, ["bake", "builtin:capsule_bend", "--out", str(out)])  # ~3 MB of PLY
    assert r.exit_code == 2, r.output
    lines = r.stderr.strip().splitlines()
    assert len(lines) == 1, r.stderr
    assert lines[0].startswith(f"error: {out}: no space left on device")
    assert "Traceback" not in r.stderr
    assert {p.name: p.read_bytes() for p in out.iterdir() if p.is_file()} == before
    assert sorted(p.name for p in out.iterdir()) == ["manifest.json", "smear.npz"]
