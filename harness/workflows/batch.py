"""Batch runs: resumable, failure-isolated jobs on local processes or a Dask cluster.

Run folder::

    OUT/run.json                 resolved config and the job list
    OUT/run.log                  log of the run (appended by every invocation)
    OUT/jobs/<job_id>/           one finished job (renamed into place when complete):
        manifest.json            resolved job, seed, input checksum, versions, git commit,
                                 timings, peak memory
        metrics.parquet/.csv     long-form metrics of the job
        smear.npz | swept_*.ply  results (stretched positions, or swept-volume surfaces)
        multiples.npz, lines.npz the style's other effects, if it draws them (the arrays
                                 of a bake's, ghost positions and times in float32)
        render_<frame>.png       ``[render]`` stills, effects drawn
    OUT/failed/<job_id>.json     error and traceback of a failed job (removed on success)
    OUT/jobs.csv                 one row per job: status, seconds, error
    OUT/metrics.parquet/.csv     every finished job's metrics together
    OUT/summary.csv              per input x style x metric: mean, min, max, std
    OUT/plots/*.png              each metric over frames, one line per style
    OUT/combined.json            fingerprint of the job results the tables and plots were
                                 built from: a re-run where no job result changed keeps them

A job is done when ``jobs/<job_id>/manifest.json`` exists. Job folders are written under a
temporary name (``jobs/.<job_id>.tmp-<pid>``) and renamed when complete, so a killed run
leaves nothing that counts as done; a re-run skips finished jobs (``force`` redoes them) and
removes the temporary folders of killed runs. The same function runs every job whether it
executes in a local worker process or on a Dask worker, so both write the same results.

Isolation. Every local worker is a process of its own, running one job at a time; a job
that kills its worker (a segfaulting plug-in, the OOM killer, ``kill -9``) is recorded as
failed with the signal (``worker killed by SIGSEGV``) in ``jobs.csv`` and ``failed/``, a new
worker takes its place and the run goes on. Ctrl-C or SIGTERM of the main process stops the
workers (and they die with it on SIGKILL). A lock (``.<OUT>.smear.lock`` beside the run
folder, :func:`harness.io.atomic.output_lock`) stops a second run on the same folder. With
a Dask scheduler, the run waits at most ``scheduler_timeout`` seconds for the scheduler and
a first worker, then ends with an error saying so.
"""

from __future__ import annotations

import contextlib
import json
import logging
import os
import shutil
import signal
import sys
import threading
import time
import traceback
from collections import deque
from collections.abc import Callable, Iterable, Iterator
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import InputError
from harness.io.atomic import (
    check_output_dir,
    cleanup_leftovers,
    holds_lock,
    output_lock,
    replace_dir,
    write_text,
)
from harness.io.manifest import base_manifest, write_json
from harness.workflows.runconfig import Job, RunConfig, params_hash

log = logging.getLogger(__name__)

#: Thread pools of the libraries a job uses; each worker process gets one thread, so that
#: the number of workers is the parallelism (and N workers run N jobs at once).
_THREAD_VARS = (
    "OMP_NUM_THREADS",
    "OPENBLAS_NUM_THREADS",
    "MKL_NUM_THREADS",
    "IGL_NUM_THREADS",
    "SMEAR_THREADS",  # smear.parallel
)

#: Seconds a run waits for a Dask scheduler to answer and for a first worker to join.
DASK_TIMEOUT_S = 60.0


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
        replace_dir(tmp, final)  # --force: the old result goes only now
        (out / "failed" / f"{job_id}.json").unlink(missing_ok=True)
        return {
            "job_id": job_id,
            "label": label,
            "status": "done",
            "seconds": time.perf_counter() - t0,
            "error": "",
        }
    except BaseException as err:  # a job may fail in any way; record it, go on
        shutil.rmtree(tmp, ignore_errors=True)
        if not isinstance(err, Exception | SystemExit):  # Ctrl-C: stop the run
            raise
        return _failed(
            out,
            job_dict,
            f"{type(err).__name__}: {err}",
            seconds=time.perf_counter() - t0,
            tb=traceback.format_exc(),
        )


def _failed(
    out: Path, job_dict: dict[str, Any], error: str, *, seconds: float, tb: str = ""
) -> dict[str, Any]:
    """Record a failed job in ``failed/<job_id>.json``; the outcome dict of the failure."""
    job_id = job_dict["job_id"]
    try:
        (out / "failed").mkdir(exist_ok=True)
        write_json(
            out / "failed" / f"{job_id}.json", {"job": job_dict, "error": error, "traceback": tb}
        )
    except OSError as err:  # e.g. a full disk: the outcome still says why
        log.error("cannot record the failure of job %s: %s", job_id, err)
    return {
        "job_id": job_id,
        "label": job_dict["label"],
        "status": "failed",
        "seconds": seconds,
        "error": error,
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
    from harness.metrics import (
        COVERAGE_METRICS,
        baseline_metrics,
        frame_metrics,
        long_table,
        save_table,
    )
    from harness.styles import (
        apply_style_effects,
        build_effects,
        build_style,
        check_beta,
        parse_style,
        style_errors,
    )
    from smear import compute_weights, smear_animation
    from smear.pipeline import result_to_world

    timings: dict[str, float] = {}
    t = time.perf_counter()
    inp = job.input
    frames = parse_frame_range(inp["frames"]) if inp.get("frames") else None
    anim = load_animation(inp["source"], clip=inp.get("clip"), fps=inp.get("fps"), frames=frames)
    timings["load"] = time.perf_counter() - t
    identity = {  # the full path: two inputs of one file name stay apart
        "input": inp["source"],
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
        world_anim, camera = anim, None
        if spec.weights.camera_space:  # computed in the studio camera's frame
            from harness.render.camera_space import scene_camera
            from smear.camera import to_camera_space

            camera, _ = scene_camera(anim)
            anim = to_camera_space(anim, camera)
        t = time.perf_counter()
        weights = compute_weights(anim, spec.weights)
        timings["weights"] = time.perf_counter() - t
        t = time.perf_counter()
        effects = build_effects(spec)
        with style_errors(spec):  # a style's failure names its file
            res = smear_animation(
                anim,
                weights=spec.weights,
                style=build_style(spec, anim),
                precomputed=weights,
                effects=replace(effects, multiples=None, lines=None),
            )
        check_beta(spec, res.beta)
        timings["stylize"] = time.perf_counter() - t
        if effects.any:
            res = apply_style_effects(anim, spec, effects, res, timings)
        if camera is not None:
            res = result_to_world(res, camera)
            anim = world_anim
        if effects.any:
            outputs += _write_effects(folder, res, anim.F)
        np.savez_compressed(
            folder / "smear.npz",
            positions=res.positions.astype(np.float32),
            faces=anim.F,
            weights=res.delta_bar[res.frames].astype(np.float32),
            beta=res.beta.astype(np.float32),
            frames=res.frames,
        )
        outputs.append("smear.npz")
        metric_frames = list(range(0, anim.n_frames, every))
        coverage = None
        if want_metrics and effects.any and job.metrics.get("effect_coverage", False):
            from harness.render.coverage import effect_coverage

            t = time.perf_counter()
            coverage = effect_coverage(
                res.positions,
                anim.F,
                res.multiples,
                res.lines,
                frames=metric_frames,
                size=int(job.metrics.get("effect_coverage_size", 128)),
                seed=int(job.seed),
                anim=anim,
            )
            timings["effect_coverage"] = time.perf_counter() - t
            for k, v in coverage.seconds.items():
                timings[f"coverage_{k}"] = v
        t = time.perf_counter()
        if want_metrics:
            for i, f in enumerate(metric_frames):
                m = frame_metrics(
                    anim.X[res.frames[f]],
                    res.positions[f],
                    anim.F,
                    beta=res.beta[f],
                    beta_prev=res.beta[f - 1] if f > 0 else None,
                    intersections=intersections,
                )
                m |= _effect_metrics(res, f)
                if coverage is not None:
                    cov = coverage.per_frame[i]
                    m |= {k: cov[k] for k in COVERAGE_METRICS if k in cov}
                records.append({**identity, "frame": f, "metrics": m})
        timings["metrics"] = time.perf_counter() - t
        if job.render:
            t = time.perf_counter()
            files, stills = _render_stills(job, anim, res, folder)
            outputs += files
            timings["render"] = time.perf_counter() - t
            drawn = [k for k in ("multiples", "lines") if getattr(res, k) is not None]
            for k in drawn:  # seconds drawing each effect over the frame, all stills
                timings[f"render_{k}"] = sum(s.get(f"{k}_s", 0.0) for _, s in stills)
            if want_metrics and drawn:  # the stills' coverage, at their frames
                for f, s in stills:
                    m = {f"still_{k}_coverage": s.get(f"{k}_coverage", 0.0) for k in drawn}
                    records.append({**identity, "frame": f, "metrics": m})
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
                anim,
                f,
                grid_res=int(job.swept.get("grid_res", 128)),
                steps=job.swept.get("steps"),
                method=job.swept.get("method", "sdf"),
                iso=float(job.swept.get("iso", 0.0)),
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


def _write_effects(folder: Path, res: Any, faces: Any) -> list[str]:
    """``multiples.npz`` and ``lines.npz`` of a job (the arrays of a bake's, compressed;
    ghost positions and times as float32 like ``smear.npz``, opacities in float64)."""
    from harness.io.effects_npz import LINES_FILE, MULTIPLES_FILE, lines_arrays, multiples_arrays

    out = []
    if res.multiples is not None:
        arrays = multiples_arrays(res.multiples, faces)
        for k in ("positions", "times"):
            arrays[k] = arrays[k].astype(np.float32)
        np.savez_compressed(folder / MULTIPLES_FILE, allow_pickle=False, **arrays)
        out.append(MULTIPLES_FILE)
    if res.lines is not None:
        np.savez_compressed(folder / LINES_FILE, allow_pickle=False, **lines_arrays(res.lines))
        out.append(LINES_FILE)
    return out


def _effect_metrics(res: Any, f: int) -> dict[str, float]:
    """The multiples and lines metrics of output frame ``f`` (none for an effect the style
    does not draw)."""
    from harness.io.effects_npz import frame_lines
    from harness.metrics import lines_metrics, multiples_metrics

    m: dict[str, float] = {}
    if res.multiples is not None:
        m |= multiples_metrics(res.multiples.opacity[f])
    if res.lines is not None:
        points, _, _, offsets = frame_lines(res.lines, f)
        m |= lines_metrics(points, offsets)
    return m


def _render_stills(
    job: Job, anim: Any, res: Any, folder: Path
) -> tuple[list[str], list[tuple[int, dict[str, float]]]]:
    """PNG stills of ``[render] frames``, with the style's effects drawn; the files and,
    per still, its frame and the effects' statistics (``FrameBuffers.effects``)."""
    from harness.render.effects import effect_frames
    from harness.render.images import write_png
    from harness.render.pipeline import render_frames
    from harness.render.scene import RenderSettings, SceneSpec

    r = job.render or {}
    spec = SceneSpec().replace(
        render={
            "width": int(r.get("width", 256)),
            "height": int(r.get("height", 256)),
            # the scene's sampling by default (the default preset's, adaptive)
            "spp": int(r.get("spp", RenderSettings.spp)),
            "seed": int(job.seed),
        },
        material={"mode": "weights"} if r.get("weights") else {},
    )
    frames = [int(f) for f in r.get("frames", [anim.n_frames // 2])]
    out = []
    seen: list[dict[str, float]] = []  # one frame per call: one entry per still
    for f in frames:
        rendered = render_frames(
            res.positions[f : f + 1],
            anim.F,
            spec=spec,
            anim=anim,
            weights=res.delta_bar[f : f + 1] if r.get("weights") else None,
            effects=effect_frames(res.multiples, res.lines, [f]),
            on_frame=lambda k, buffers: seen.append(dict(buffers.effects)),
        )
        name = f"render_{f:04d}.png"
        write_png(folder / name, rendered.images[0])
        out.append(name)
    return out, list(zip(frames, seen, strict=True))


# ----------------------------------------------------------------------------- the run


def run_batch(
    config: RunConfig,
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: str | None = None,
    scheduler_timeout: float = DASK_TIMEOUT_S,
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
    scheduler_timeout : float
        Seconds to wait for the scheduler to answer and for a first worker to join.
    force : bool
        Redo finished jobs.

    Raises
    ------
    InputError
        The run folder cannot be written or is in use by another run (the lock), or the
        Dask scheduler cannot be reached or has no worker within ``scheduler_timeout``.
    """
    out = check_output_dir(out_dir)
    with output_lock(out, command="run"):
        return _run_batch_locked(
            config,
            out,
            workers=workers,
            scheduler=scheduler,
            scheduler_timeout=scheduler_timeout,
            force=force,
            progress=progress,
            on_outcome=on_outcome,
        )


def _run_batch_locked(
    config: RunConfig,
    out: Path,
    *,
    workers: int,
    scheduler: str | None,
    scheduler_timeout: float,
    force: bool,
    progress: bool,
    on_outcome: Callable[[JobOutcome], None] | None,
) -> list[JobOutcome]:
    cleanup_leftovers(out)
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
        scheduler_timeout=scheduler_timeout,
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
    scheduler_timeout: float = DASK_TIMEOUT_S,
    force: bool = False,
    progress: bool = False,
    on_outcome: Callable[[JobOutcome], None] | None = None,
    name: str = "run",
) -> list[JobOutcome]:
    """Execute job dicts (see :func:`execute_job`) not yet done in ``out_dir``.

    The execution part of :func:`run_batch`, shared with other job sources (e.g. user-study
    stimuli): skip finished jobs, show a progress bar with done / failed / remaining and
    ETA, log every outcome, run on worker processes or a Dask cluster. It holds the lock of
    ``out_dir`` (re-entrant: callers may hold it already) and removes the temporary folders
    of killed runs first.
    """
    out = check_output_dir(out_dir)
    fresh = not holds_lock(out)
    with output_lock(out, command=name):
        if fresh:
            cleanup_leftovers(out)
        return _run_payloads_locked(
            payloads,
            out,
            workers=workers,
            scheduler=scheduler,
            scheduler_timeout=scheduler_timeout,
            force=force,
            progress=progress,
            on_outcome=on_outcome,
            name=name,
        )


def _run_payloads_locked(
    payloads: list[dict[str, Any]],
    out: Path,
    *,
    workers: int,
    scheduler: Any,
    scheduler_timeout: float,
    force: bool,
    progress: bool,
    on_outcome: Callable[[JobOutcome], None] | None,
    name: str,
) -> list[JobOutcome]:
    from tqdm import tqdm

    (out / "jobs").mkdir(parents=True, exist_ok=True)
    _log_to_file(out / "run.log")
    outcomes: list[JobOutcome] = []
    todo = []
    for p in payloads:
        if not force and job_done(out, p["job_id"]):
            outcomes.append(JobOutcome(p["job_id"], p["label"], "skipped"))
        else:
            todo.append(p)
    # connect first: a scheduler that does not answer or has no worker ends the run here,
    # before anything is logged or run
    client, own = (None, False)
    if scheduler is not None and todo:
        client, own = _connect_dask(scheduler, scheduler_timeout)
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
        if client is not None:
            _run_dask(todo, str(out), client, record)
        elif workers <= 0:
            for p in todo:
                record(execute_job(p, str(out)))
        else:
            _run_local(todo, str(out), workers, record)
    finally:
        bar.close()
        if own and client is not None:
            client.close()
    return outcomes


# ----------------------------------------------------------------------------- local workers


def _exit_reason(exitcode: int | None) -> str:
    """Why a worker process ended: ``worker killed by SIGSEGV``, ``worker exited with
    status 3``."""
    if exitcode is None:
        return "worker lost"
    if exitcode < 0:
        try:
            return f"worker killed by {signal.Signals(-exitcode).name}"
        except ValueError:
            return f"worker killed by signal {-exitcode}"
    return f"worker exited with status {exitcode}"


def _die_with_parent(parent: int) -> None:
    """Ask Linux to SIGKILL this process when its parent dies (no orphans after a SIGKILL of
    the main process); elsewhere the closed pipe ends idle workers."""
    if sys.platform.startswith("linux"):
        try:
            import ctypes

            ctypes.CDLL(None, use_errno=True).prctl(1, signal.SIGKILL)  # PR_SET_PDEATHSIG
        except (OSError, AttributeError):  # pragma: no cover
            pass
    if os.getppid() != parent:  # the parent died before the request
        os._exit(1)


def _worker_main(conn: Any, out: str, parent: int) -> None:
    """Loop of a local worker process: receive a job dict, run it, send its outcome."""
    signal.signal(signal.SIGINT, signal.SIG_IGN)  # the main process handles Ctrl-C
    _die_with_parent(parent)
    while True:
        try:
            job = conn.recv()
        except (EOFError, OSError):  # the main process is gone
            return
        if job is None:
            return
        conn.send(execute_job(job, out))


class _Worker:
    """One local worker process, running the jobs sent over its pipe one at a time."""

    def __init__(self, ctx: Any, out: str) -> None:
        self.conn, child = ctx.Pipe()
        self.proc = ctx.Process(
            target=_worker_main,
            args=(child, out, os.getpid()),
            daemon=True,
            name="smear-job-worker",
        )
        self.proc.start()
        child.close()
        self.job: dict[str, Any] | None = None
        self.t0 = 0.0

    def send(self, job: dict[str, Any]) -> None:
        self.job, self.t0 = job, time.perf_counter()
        with contextlib.suppress(OSError):  # a dead worker shows up in the wait loop
            self.conn.send(job)

    def receive(self) -> dict[str, Any] | None:
        """The outcome of the current job, or None when the worker died."""
        try:
            if self.conn.poll():
                result: dict[str, Any] = self.conn.recv()
                return result
        except (EOFError, OSError):
            pass
        return None

    def stop(self) -> None:
        with contextlib.suppress(OSError):
            self.conn.send(None)

    def crashed(self, out: Path) -> dict[str, Any]:
        """Record the current job of this dead worker as failed, with the signal."""
        self.proc.join(5)
        if self.proc.is_alive():  # pragma: no cover - its pipe broke but it lives on
            self.proc.kill()
            self.proc.join()
        assert self.job is not None
        reason = _exit_reason(self.proc.exitcode)
        shutil.rmtree(
            out / "jobs" / f".{self.job['job_id']}.tmp-{self.proc.pid}", ignore_errors=True
        )
        seconds = time.perf_counter() - self.t0
        log.error("job %s: %s (pid %s)", self.job["label"], reason, self.proc.pid)
        result = _failed(out, self.job, reason, seconds=seconds)
        self.job = None
        return result

    def close(self, *, kill: bool = False, out: Path | None = None) -> None:
        """End the process: politely when idle, with SIGTERM (then SIGKILL) when ``kill``."""
        if kill and self.proc.is_alive():
            self.proc.terminate()
        self.proc.join(10 if not kill else 5)
        if self.proc.is_alive():
            self.proc.kill()
            self.proc.join()
        if kill and self.job is not None and out is not None:
            shutil.rmtree(
                out / "jobs" / f".{self.job['job_id']}.tmp-{self.proc.pid}", ignore_errors=True
            )
        self.conn.close()


@contextlib.contextmanager
def _single_threaded_children() -> Iterator[None]:
    """One BLAS (and :mod:`smear.parallel`) thread per worker: the workers are the
    parallelism."""
    saved = {k: os.environ.get(k) for k in _THREAD_VARS}
    for k in _THREAD_VARS:
        os.environ[k] = "1"
    try:
        yield
    finally:
        for k, v in saved.items():
            if v is None:
                os.environ.pop(k, None)
            else:
                os.environ[k] = v


@contextlib.contextmanager
def _sigterm_as_exit() -> Iterator[None]:
    """SIGTERM of the main process raises ``SystemExit(143)``, so that the workers are
    stopped on the way out (only in the main thread, where handlers can be set)."""
    if threading.current_thread() is not threading.main_thread():
        yield
        return

    def handler(signum: int, frame: Any) -> None:
        raise SystemExit(128 + signum)

    old = signal.signal(signal.SIGTERM, handler)
    try:
        yield
    finally:
        signal.signal(signal.SIGTERM, old)


def _run_local(
    payloads: list[dict[str, Any]], out: str, workers: int, record: Callable[[dict[str, Any]], None]
) -> None:
    """Run the jobs on ``workers`` processes; a dead worker's job is recorded as failed and
    a new worker takes its place."""
    import multiprocessing
    from multiprocessing.connection import wait

    ctx = multiprocessing.get_context("spawn")
    run_dir = Path(out)
    queue = deque(payloads)
    pool: list[_Worker] = []
    clean = False
    with _single_threaded_children(), _sigterm_as_exit():
        try:
            for _ in range(min(workers, len(queue))):
                w = _Worker(ctx, out)
                pool.append(w)
                w.send(queue.popleft())
            while any(w.job is not None for w in pool):
                busy = [w for w in pool if w.job is not None]
                ready = set(wait([w.conn for w in busy] + [w.proc.sentinel for w in busy]))
                for w in busy:
                    if w.conn not in ready and w.proc.sentinel not in ready:
                        continue
                    result = w.receive()
                    if result is not None:
                        w.job = None
                        record(result)
                        if queue:
                            w.send(queue.popleft())
                        else:
                            w.stop()
                        continue
                    record(w.crashed(run_dir))
                    w.close()
                    pool.remove(w)
                    if queue:  # a new worker in place of the dead one
                        fresh = _Worker(ctx, out)
                        pool.append(fresh)
                        fresh.send(queue.popleft())
            clean = True
        finally:
            for w in pool:
                if clean:
                    w.stop()
                w.close(kill=not clean, out=run_dir)


# ----------------------------------------------------------------------------- Dask


def _connect_dask(scheduler: Any, timeout: float) -> tuple[Any, bool]:
    """A client of ``scheduler`` (an address, a ``Client`` or a cluster) with at least one
    worker, and whether it was opened here (to be closed by the caller).

    Raises
    ------
    InputError
        ``distributed`` is not installed, the scheduler does not answer within ``timeout``
        seconds, or no worker joins it within ``timeout`` seconds.
    """
    where = scheduler if isinstance(scheduler, str) else f"Dask scheduler {scheduler!r}"
    try:
        from distributed import Client
    except ImportError:
        raise InputError(
            where, "a Dask scheduler needs the 'distributed' package (pip install distributed)"
        ) from None
    own = not isinstance(scheduler, Client)
    if own:
        try:
            client = Client(scheduler, timeout=timeout, set_as_default=False)
        except (OSError, ValueError, TypeError, TimeoutError) as err:
            raise InputError(
                where, f"cannot connect to the Dask scheduler within {timeout:g} s: {err}"
            ) from None
    else:
        client = scheduler
    try:
        client.wait_for_workers(1, timeout=timeout)
    except (TimeoutError, OSError):
        if own:
            client.close()
        raise InputError(
            where,
            f"no Dask worker joined the scheduler within {timeout:g} s (start one, e.g. "
            "`dask worker ADDRESS`, or raise --scheduler-timeout)",
        ) from None
    return client, own


def _run_dask(
    payloads: list[dict[str, Any]],
    out: str,
    client: Any,
    record: Callable[[dict[str, Any]], None],
) -> None:
    """Run the jobs on the cluster of a connected ``client`` (see :func:`_connect_dask`); a
    job whose worker died (``KilledWorker``) or that failed in Dask itself is recorded as
    failed and the others go on."""
    from distributed import as_completed

    futures = {client.submit(execute_job, p, out, pure=False): p for p in payloads}
    t0 = time.perf_counter()
    for fut in as_completed(list(futures)):
        try:
            result = fut.result()
        except Exception as err:  # KilledWorker, a lost connection...
            job = futures[fut]
            name = type(err).__name__
            reason = "worker killed" if name == "KilledWorker" else "Dask error"
            log.error("job %s: %s (%s: %s)", job["label"], reason, name, err)
            result = _failed(
                Path(out), job, f"{reason} ({name}: {err})", seconds=time.perf_counter() - t0
            )
        record(result)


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
    write_text(out / "jobs.csv", pd.DataFrame(rows).to_csv(index=False))
    done = [j for j in config.jobs if job_done(out, j.job_id)]
    stamp = _results_fingerprint(out, done)
    record = out / COMBINED_FILE
    if _combined_up_to_date(out, record, stamp):
        log.info("tables and plots up to date (no job result changed): not rebuilt")
        return
    tables = [read_table(out / "jobs" / j.job_id / "metrics.parquet") for j in done]
    if not tables:
        return
    df = pd.concat(tables, ignore_index=True)
    save_table(df, out / "metrics")
    per_frame = df[df["frame"] >= 0]
    summary = summary_table(per_frame)
    write_text(out / "summary.csv", summary.to_csv(index=False))
    plot_metrics(per_frame, out / "plots")
    write_text(record, json.dumps({"fingerprint": stamp, "jobs": len(done)}, indent=1) + "\n")


#: Fingerprint of the job results the run folder's tables and plots were built from.
COMBINED_FILE = "combined.json"


def _results_fingerprint(out: Path, done: list[Any]) -> str:
    """A hash of which jobs are done and of their metrics files (name, size, modification
    time): it changes whenever a job result is added, redone or removed."""
    import hashlib

    h = hashlib.sha256()
    for j in done:
        st = (out / "jobs" / j.job_id / "metrics.parquet").stat()
        h.update(f"{j.job_id}\0{st.st_size}\0{st.st_mtime_ns}\n".encode())
    return h.hexdigest()


def _combined_up_to_date(out: Path, record: Path, stamp: str) -> bool:
    """Whether the tables and plots exist and were built from these job results."""
    needed = [out / "metrics.parquet", out / "summary.csv", out / "plots"]
    if not (record.is_file() and all(p.exists() for p in needed)):
        return False
    try:
        return bool(json.loads(record.read_text()).get("fingerprint") == stamp)
    except (OSError, ValueError, AttributeError):
        return False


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
