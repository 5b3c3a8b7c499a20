"""Batch runs: resumable, failure-isolated jobs on local processes or a Dask cluster.

Run folder::

    OUT/run.json                 resolved config and the job list
    OUT/run.log                  log of the run (appended by every invocation)
    OUT/jobs/<job_id>/           one finished job (renamed into place when complete):
        manifest.json            resolved job, seed, input checksum, versions, git commit,
                                 timings, peak memory
        metrics.parquet/.csv     long-form metrics of the job
        smear.npz | swept_*.ply  results (stretched positions, or swept-volume surfaces)
    OUT/failed/<job_id>.json     error and traceback of a failed job (removed on success)
    OUT/jobs.csv                 one row per job: status, seconds, error
    OUT/metrics.parquet/.csv     every finished job's metrics together
    OUT/summary.csv              per input x style x metric: mean, min, max, std
    OUT/plots/*.png              each metric over frames, one line per style

A job is done when ``jobs/<job_id>/manifest.json`` exists. Job folders are written under a
temporary name and renamed when complete, so a killed run leaves nothing that counts as
done; a re-run skips finished jobs (``force`` redoes them). The same function runs every
job whether it executes in a local worker process or on a Dask worker, so both write the
same results.
"""

from __future__ import annotations

import logging
import os
import shutil
import time
import traceback
from collections.abc import Callable, Iterable
from concurrent.futures import FIRST_COMPLETED, ProcessPoolExecutor, wait
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from harness.io.manifest import base_manifest, write_json
from harness.workflows.runconfig import Job, RunConfig, params_hash

log = logging.getLogger(__name__)

#: Thread pools of the libraries a job uses; each worker process gets one thread, so that
#: the number of workers is the parallelism (and N workers run N jobs at once).
_THREAD_VARS = ("OMP_NUM_THREADS", "OPENBLAS_NUM_THREADS", "MKL_NUM_THREADS", "IGL_NUM_THREADS")


@dataclass
class JobOutcome:
    job_id: str
    label: str
    status: str  # "done", "skipped", "failed"
    seconds: float = 0.0
    error: str = ""


def job_done(run_dir: Path, job_id: str) -> bool:
    return (run_dir / "jobs" / job_id / "manifest.json").is_file()


def execute_job(job_dict: dict[str, Any], run_dir: str) -> dict[str, Any]:
    """Run one job and write its folder atomically. Never raises: a failure is recorded
    in ``failed/<job_id>.json`` and returned.

    ``job_dict`` needs ``job_id`` and ``label``; ``runner`` (``"module:function"``, default
    the config jobs of :mod:`harness.workflows.runconfig`) names the function called as
    ``function(job_dict, folder)`` to fill the temporary job folder, which must end with a
    ``manifest.json``.
    """
    import importlib

    out = Path(run_dir)
    job_id, label = job_dict["job_id"], job_dict["label"]
    final = out / "jobs" / job_id
    tmp = out / "jobs" / f".{job_id}.tmp-{os.getpid()}"
    t0 = time.perf_counter()
    try:
        if tmp.exists():
            shutil.rmtree(tmp)
        tmp.mkdir(parents=True)
        module, _, name = job_dict.get(
            "runner", "harness.workflows.batch:run_config_job"
        ).partition(":")
        getattr(importlib.import_module(module), name)(job_dict, tmp)
        if not (tmp / "manifest.json").is_file():
            raise RuntimeError(f"job runner {job_dict.get('runner')} wrote no manifest.json")
        if final.exists():  # --force: replace the old result
            shutil.rmtree(final)
        os.replace(tmp, final)
        (out / "failed" / f"{job_id}.json").unlink(missing_ok=True)
        return {
            "job_id": job_id,
            "label": label,
            "status": "done",
            "seconds": time.perf_counter() - t0,
            "error": "",
        }
    except Exception as err:  # a job may fail in any way; record it and go on
        shutil.rmtree(tmp, ignore_errors=True)
        tb = traceback.format_exc()
        (out / "failed").mkdir(exist_ok=True)
        write_json(
            out / "failed" / f"{job_id}.json",
            {"job": job_dict, "error": f"{type(err).__name__}: {err}", "traceback": tb},
        )
        return {
            "job_id": job_id,
            "label": label,
            "status": "failed",
            "seconds": time.perf_counter() - t0,
            "error": f"{type(err).__name__}: {err}",
            "traceback": tb,
        }


def run_config_job(job_dict: dict[str, Any], folder: Path) -> None:
    """Runner of the jobs of a run config (smear a style, or a swept-volume baseline)."""
    fields = {k: v for k, v in job_dict.items() if k != "runner"}
    _run_job(Job(**fields), folder)


def _run_job(job: Job, folder: Path) -> None:
    """The work of one job, written into ``folder``."""
    import resource

    from harness.io.load import load_animation, parse_frame_range, source_checksum
    from harness.metrics import baseline_metrics, frame_metrics, long_table, save_table
    from harness.styles import build_style, parse_style
    from smear import compute_weights, smear_animation

    timings: dict[str, float] = {}
    t = time.perf_counter()
    inp = job.input
    frames = parse_frame_range(inp["frames"]) if inp.get("frames") else None
    anim = load_animation(inp["source"], clip=inp.get("clip"), fps=inp.get("fps"), frames=frames)
    timings["load"] = time.perf_counter() - t
    identity = {
        "input": inp["name"],
        "clip": anim.clip or "",
        "style": job.style["name"] if job.style else "swept_volume",
        "params_hash": params_hash(job.style if job.style else job.swept),
    }
    records: list[dict[str, Any]] = []
    every = int(job.metrics.get("every", 1))
    want_metrics = bool(job.metrics.get("enabled", True))
    intersections = bool(job.metrics.get("intersections", True))
    outputs: list[str] = []
    if job.kind == "style":
        assert job.style is not None
        spec = parse_style(job.style, source=f"job {job.label}", base_dir=job.base_dir)
        t = time.perf_counter()
        weights = compute_weights(anim, spec.weights)
        timings["weights"] = time.perf_counter() - t
        t = time.perf_counter()
        res = smear_animation(
            anim, weights=spec.weights, style=build_style(spec, anim), precomputed=weights
        )
        timings["stylize"] = time.perf_counter() - t
        np.savez_compressed(
            folder / "smear.npz",
            positions=res.positions.astype(np.float32),
            faces=anim.F,
            weights=res.delta_bar[res.frames].astype(np.float32),
            beta=res.beta.astype(np.float32),
            frames=res.frames,
        )
        outputs.append("smear.npz")
        t = time.perf_counter()
        if want_metrics:
            for f in range(0, anim.n_frames, every):
                m = frame_metrics(
                    anim.X[res.frames[f]],
                    res.positions[f],
                    anim.F,
                    beta=res.beta[f],
                    beta_prev=res.beta[f - 1] if f > 0 else None,
                    intersections=intersections,
                )
                records.append({**identity, "frame": f, "metrics": m})
        timings["metrics"] = time.perf_counter() - t
        if job.render:
            t = time.perf_counter()
            outputs += _render_stills(job, anim, res.positions, res.delta_bar, folder)
            timings["render"] = time.perf_counter() - t
    else:
        from harness.baselines.swept import swept_baseline
        from harness.io.ply import write_ply

        assert job.swept is not None
        ours = smear_animation(anim)
        t = time.perf_counter()
        for f in job.swept["frames"]:
            if not 0 <= f < anim.n_frames:
                raise ValueError(f"swept frame {f} outside [0, {anim.n_frames})")
            sv = swept_baseline(
                anim, f, grid_res=int(job.swept.get("grid_res", 128)), steps=job.swept.get("steps")
            )
            write_ply(folder / f"swept_{f:04d}.ply", sv.V, sv.F)
            outputs.append(f"swept_{f:04d}.ply")
            m = {"seconds": sv.seconds, "steps": float(sv.steps)}
            if want_metrics:
                m |= baseline_metrics(sv.V, sv.F, ours.positions[f], anim.F)
            records.append({**identity, "frame": f, "metrics": m})
        timings["baseline"] = time.perf_counter() - t
    peak_mb = resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0
    timing_metrics = {f"time_{k}": v for k, v in timings.items()} | {"peak_rss_mb": peak_mb}
    records.append({**identity, "frame": -1, "metrics": timing_metrics})
    table = long_table(records)
    table.insert(0, "job_id", job.job_id)
    save_table(table, folder / "metrics")
    outputs += ["metrics.parquet", "metrics.csv"]
    manifest = base_manifest("run job")
    manifest.update(
        {
            "job": job.to_dict(),
            "seed": job.seed,
            "input": {
                "source": anim.source,
                "sha256": source_checksum(anim),
                "clip": anim.clip,
                "frames": anim.n_frames,
                "vertices": anim.n_vertices,
            },
            "timings_s": timings,
            "peak_rss_mb": peak_mb,
            "outputs": outputs,
        }
    )
    write_json(folder / "manifest.json", manifest)


def _render_stills(job: Job, anim: Any, positions: Any, weights: Any, folder: Path) -> list[str]:
    from harness.render.images import write_png
    from harness.render.pipeline import render_frames
    from harness.render.scene import SceneSpec

    r = job.render or {}
    spec = SceneSpec().replace(
        render={
            "width": int(r.get("width", 256)),
            "height": int(r.get("height", 256)),
            "spp": int(r.get("spp", 16)),
            "seed": int(job.seed),
        },
        material={"mode": "weights"} if r.get("weights") else {},
    )
    frames = [int(f) for f in r.get("frames", [anim.n_frames // 2])]
    out = []
    for f in frames:
        res = render_frames(
            positions[f : f + 1],
            anim.F,
            spec=spec,
            anim=anim,
            weights=weights[f : f + 1] if r.get("weights") else None,
        )
        name = f"render_{f:04d}.png"
        write_png(folder / name, res.images[0])
        out.append(name)
    return out


# ----------------------------------------------------------------------------- the run


def run_batch(
    config: RunConfig,
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    force: bool = False,
    progress: bool = False,
    on_outcome: Callable[[JobOutcome], None] | None = None,
) -> list[JobOutcome]:
    """Run every job of ``config`` not yet done in ``out_dir``; then combine the tables.

    Parameters
    ----------
    workers : int
        Local worker processes, each single-threaded (ignored with ``scheduler``); 0 runs
        the jobs one after the other in this process, with the libraries' own threads.
    scheduler : str, optional
        Address of a Dask distributed scheduler (``tcp://host:8786``), or a
        ``distributed.Client`` / ``LocalCluster`` object.
    force : bool
        Redo finished jobs.
    """
    out = Path(out_dir)
    (out / "jobs").mkdir(parents=True, exist_ok=True)
    _log_to_file(out / "run.log")
    run_info = base_manifest("run")
    run_info.update(
        {
            "config": config.resolved,
            "source": config.source,
            "jobs": [j.to_dict() for j in config.jobs],
        }
    )
    write_json(out / "run.json", run_info)
    # Longest jobs first (swept volumes are the slowest by far): with several workers the
    # short ones then fill in around them instead of one long job finishing last alone.
    payloads = sorted((j.to_dict() for j in config.jobs), key=lambda p: p["kind"] != "swept")
    t_jobs = time.perf_counter()
    outcomes = run_payloads(
        payloads,
        out,
        workers=workers,
        scheduler=scheduler,
        force=force,
        progress=progress,
        on_outcome=on_outcome,
        name=config.name,
    )
    todo = [o for o in outcomes if o.status != "skipped"]
    jobs_s = time.perf_counter() - t_jobs
    t_combine = time.perf_counter()
    combine_results(config, out, outcomes)
    write_json(
        out / "timing.json",
        {
            "jobs_run": len(todo),
            "jobs_phase_s": jobs_s,
            "combine_s": time.perf_counter() - t_combine,
            "workers": workers,
            "scheduler": str(scheduler) if scheduler else None,
        },
    )
    return outcomes


def run_payloads(
    payloads: list[dict[str, Any]],
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: Any = None,
    force: bool = False,
    progress: bool = False,
    on_outcome: Callable[[JobOutcome], None] | None = None,
    name: str = "run",
) -> list[JobOutcome]:
    """Execute job dicts (see :func:`execute_job`) not yet done in ``out_dir``.

    The execution part of :func:`run_batch`, shared with other job sources (e.g. user-study
    stimuli): skip finished jobs, show a progress bar with done / failed / remaining and
    ETA, log every outcome, run on worker processes or a Dask cluster.
    """
    from tqdm import tqdm

    out = Path(out_dir)
    (out / "jobs").mkdir(parents=True, exist_ok=True)
    _log_to_file(out / "run.log")
    outcomes: list[JobOutcome] = []
    todo = []
    for p in payloads:
        if not force and job_done(out, p["job_id"]):
            outcomes.append(JobOutcome(p["job_id"], p["label"], "skipped"))
        else:
            todo.append(p)
    total = len(payloads)
    log.info(
        "run %s: %d jobs, %d done already, %d to run", name, total, total - len(todo), len(todo)
    )
    bar = tqdm(
        total=total, initial=total - len(todo), desc="jobs", unit="job", disable=not progress
    )
    failed = 0

    def record(result: dict[str, Any]) -> None:
        nonlocal failed
        o = JobOutcome(
            result["job_id"],
            result["label"],
            result["status"],
            result["seconds"],
            result.get("error", ""),
        )
        outcomes.append(o)
        if o.status == "failed":
            failed += 1
            log.error("job %s failed: %s\n%s", o.label, o.error, result.get("traceback", ""))
        else:
            log.info("job %s done in %.2f s", o.label, o.seconds)
        bar.update(1)
        bar.set_postfix(
            done=sum(x.status != "failed" for x in outcomes),
            failed=failed,
            remaining=total - len(outcomes),
        )
        if on_outcome:
            on_outcome(o)

    try:
        if scheduler is not None:
            _run_dask(todo, str(out), scheduler, record)
        elif workers <= 0:
            for p in todo:
                record(execute_job(p, str(out)))
        else:
            _run_local(todo, str(out), workers, record)
    finally:
        bar.close()
    return outcomes


def _run_local(
    payloads: list[dict[str, Any]], out: str, workers: int, record: Callable[[dict[str, Any]], None]
) -> None:
    import multiprocessing

    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:  # one BLAS thread per worker: the workers are the parallelism
        os.environ[k] = "1"
    try:
        ctx = multiprocessing.get_context("spawn")
        with ProcessPoolExecutor(max_workers=workers, mp_context=ctx) as pool:
            pending = {pool.submit(execute_job, p, out) for p in payloads}
            while pending:
                finished, pending = wait(pending, return_when=FIRST_COMPLETED)
                for fut in finished:
                    record(fut.result())
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


def _run_dask(
    payloads: list[dict[str, Any]],
    out: str,
    scheduler: Any,
    record: Callable[[dict[str, Any]], None],
) -> None:
    from distributed import Client, as_completed

    client = scheduler if isinstance(scheduler, Client) else Client(scheduler)
    try:
        futures = [client.submit(execute_job, p, out, pure=False) for p in payloads]
        for fut in as_completed(futures):
            record(fut.result())
    finally:
        if client is not scheduler:
            client.close()


def combine_results(config: RunConfig, out: Path, outcomes: Iterable[JobOutcome]) -> None:
    """Write ``jobs.csv``, the combined ``metrics`` table, ``summary.csv`` and plots."""
    import pandas as pd

    from harness.metrics import plot_metrics, read_table, save_table, summary_table

    by_id = {o.job_id: o for o in outcomes}
    rows = []
    for job in config.jobs:
        o = by_id.get(job.job_id)
        status = "done" if job_done(out, job.job_id) else (o.status if o else "pending")
        if o and o.status == "skipped":
            status = "done (earlier run)"
        rows.append(
            {
                "job_id": job.job_id,
                "label": job.label,
                "kind": job.kind,
                "status": status if not (o and o.status == "failed") else "failed",
                "seconds": o.seconds if o else float("nan"),
                "error": o.error if o else "",
            }
        )
    jobs_tmp = out / "jobs.csv.tmp"
    pd.DataFrame(rows).to_csv(jobs_tmp, index=False)
    os.replace(jobs_tmp, out / "jobs.csv")
    tables = [
        read_table(out / "jobs" / j.job_id / "metrics.parquet")
        for j in config.jobs
        if job_done(out, j.job_id)
    ]
    if not tables:
        return
    df = pd.concat(tables, ignore_index=True)
    save_table(df, out / "metrics")
    per_frame = df[df["frame"] >= 0]
    summary = summary_table(per_frame)
    tmp = out / "summary.csv.tmp"
    summary.to_csv(tmp, index=False)
    os.replace(tmp, out / "summary.csv")
    plot_metrics(per_frame, out / "plots")


def _log_to_file(path: Path) -> None:
    root = logging.getLogger("harness")
    for h in root.handlers:
        if isinstance(h, logging.FileHandler) and Path(h.baseFilename) == path.resolve():
            return
    handler = logging.FileHandler(path)
    handler.setFormatter(logging.Formatter("%(asctime)s %(levelname)s %(name)s: %(message)s"))
    root.addHandler(handler)
    root.setLevel(min(root.level or logging.INFO, logging.INFO))


def format_summary(outcomes: list[JobOutcome], out: Path) -> str:
    """The final summary: jobs by status and a few metrics per style."""
    import pandas as pd

    done = sum(o.status == "done" for o in outcomes)
    skipped = sum(o.status == "skipped" for o in outcomes)
    failed = [o for o in outcomes if o.status == "failed"]
    lines = [f"{len(outcomes)} jobs: {done} run, {skipped} already done, {len(failed)} failed"]
    timing = out / "timing.json"
    if timing.is_file():
        import json

        t = json.loads(timing.read_text())
        if t["jobs_run"]:
            rate = t["jobs_run"] / t["jobs_phase_s"]
            lines.append(
                f"jobs phase {t['jobs_phase_s']:.1f} s ({rate:.2f} jobs/s), "
                f"tables and plots {t['combine_s']:.1f} s"
            )
    summary = out / "summary.csv"
    if summary.is_file():
        s = pd.read_csv(summary)
        keep = ["self_intersections_added", "volume_ratio", "edge_stretch_max", "displacement_max"]
        s = s[s["metric"].isin(keep)]
        if not s.empty:
            pivot = s.pivot_table(index=["input", "style"], columns="metric", values="mean")
            lines.append(pivot.to_string(float_format=lambda x: f"{x:.3f}"))
    for o in failed:
        lines.append(f"FAILED {o.label} ({o.job_id}): {o.error}")
    return "\n".join(lines)
