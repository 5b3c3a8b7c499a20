"""One clip baked by several processes: ``smear bake --workers N`` or ``--scheduler ADDR``.

Every stage of a frame-local style is local in time (:mod:`smear.chunks`), so the clip's
frames are cut into as many contiguous ranges as there are workers and each range is baked
on its own, a chunk of frames at a time, by :func:`bake_range`: its weights read ``k + 1``
frames past each end of the range (the halo), its Catmull-Rom stretch (Eq. 6) two more, so
the numbers are the serial bake's, bit for bit. The clip's global values (mesh size, peak
speed) come from one first pass in this process and are handed to every range. With
stepped timing a range starts from the kept frame its first output frame shows
(:func:`smear.chunks.output_chunks`).

What goes where:

* the input: the workers memory-map an uncompressed NPZ cache of it
  (:func:`harness.io.npzcache.load_npz`), the input file itself when it is one (the
  positions are not copied), else a cache written into the staging folder first
  (``.input.npz``, removed with the rest of the staging files);
* the output: ``smear.npz`` is laid out first, in the serial bake's entry order, with
  its ``(T,n)`` arrays and ``positions`` as holes (:class:`harness.io.npzwrite.
  PreallocatedNpz`); each range writes its rows of them in place and its own PLY frames
  into ``frames/``, and returns the CRC-32 of what it wrote, which this process combines
  into the archive's headers: the file holds the serial bake's bytes, and nothing is
  copied.

Local workers are processes started with ``spawn`` (never a fork of a process with
threads); with ``--scheduler``, a Dask distributed cluster runs the ranges, which needs the
input and output folders on a file system that its workers share (as on a cluster with a
network file system). Styles that need the whole clip (custom functions),
effects and camera-space smears are refused.
"""

from __future__ import annotations

import itertools
import multiprocessing
import os
import time
from collections.abc import Callable
from concurrent.futures import FIRST_EXCEPTION, ProcessPoolExecutor, wait
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from harness.budget import peak_rss
from harness.io.mapped import is_mapped, release_pages
from harness.styles import StyleSpec

#: The worker input written when the input is not an uncompressed NPZ cache.
INPUT_FILE = ".input.npz"


@dataclass(frozen=True)
class RangeJob:
    """What one worker needs to bake the frames ``[start, stop)`` (picklable)."""

    input_path: str
    source: str
    fps: float
    times: NDArray[np.float64]
    out_dir: str
    npz_path: str
    specs: dict[str, tuple[int, int, int]]
    start: int
    stop: int
    chunk: int
    spec: StyleSpec
    scale: float
    peak_speed: float | None
    write_frames: bool
    binary: bool


def split_frames(n_frames: int, n_ranges: int) -> list[tuple[int, int]]:
    """``n_ranges`` (at most ``n_frames``) contiguous ranges covering ``[0, n_frames)``,
    their lengths within one frame of each other."""
    r = max(1, min(int(n_ranges), int(n_frames)))
    cuts = [round(i * n_frames / r) for i in range(r + 1)]
    return list(itertools.pairwise(cuts))


def bake_range(job: RangeJob) -> dict[str, Any]:
    """Bake frames ``[job.start, job.stop)`` (runs in a worker): their PLY frames and their
    rows of ``smear.npz``'s arrays (written in place), a chunk at a time; returns the
    CRC-32 of the rows written per entry, the ranges of the weights and ``beta``, the
    largest displacement, seconds per stage and the worker process's peak resident
    memory."""
    from harness.io.npzcache import load_npz
    from harness.io.npzwrite import RowWriter
    from harness.styles import build_style, check_beta, style_errors
    from harness.workflows.bake import _chunk_frames_out, _chunk_plys, _chunk_rows
    from smear.chunks import ClipStats, iter_chunks, output_chunks, output_frames

    t_start = time.perf_counter()
    # the bake checked this file (or wrote it): not read again just to check it
    anim = load_npz(job.input_path, mmap=True, check_positions=False)
    anim = replace(anim, source=job.source, fps=job.fps, times=job.times)
    spec = job.spec
    with style_errors(spec):
        style = build_style(spec, anim)
    stats = ClipStats(scale=job.scale, first_frame=np.array(anim.X[0]), peak_speed=job.peak_speed)
    n = anim.n_vertices
    rows = RowWriter(job.npz_path, job.specs, first=job.start)
    lo = {"weights": np.inf, "beta": np.inf}
    hi = {"weights": -np.inf, "beta": -np.inf}
    seconds = {"weights": 0.0, "stylize_stretch": 0.0, "write": 0.0}
    max_disp = 0.0
    no_bar = tqdm(disable=True)  # no progress bar in a worker
    buf = np.empty((min(job.chunk, job.stop - job.start), n, 3))
    ply_reuse: dict[str, Any] = {}  # the PLY faces and header, encoded once per range

    # from the source frame the range's first output frame shows (stepped timing holds
    # frames from before it); output_chunks serves the range's output frames
    source0 = int(output_frames(style, anim.n_frames)[job.start])
    chunks = output_chunks(
        iter_chunks(
            anim,
            job.chunk,
            options=spec.weights,
            style=style,
            stats=stats,
            start=source0,
            stop=job.stop,
        ),
        style,
        anim.n_frames,
        first=job.start,
    )

    while True:
        t0 = time.perf_counter()
        with style_errors(spec):
            ch = next(chunks, None)
        seconds["weights"] += time.perf_counter() - t0
        if ch is None:
            break
        check_beta(spec, ch.beta)
        P = buf[: ch.stop - ch.start]
        dt, disp = _chunk_frames_out(anim, spec, ch, P, lo, hi)
        seconds["stylize_stretch"] += dt
        max_disp = max(max_disp, disp)
        t0 = time.perf_counter()
        rows.put(_chunk_rows(ch, P))  # in frame order: each CRC continues the last
        if job.write_frames:
            _chunk_plys(
                Path(job.out_dir), anim, ch, P, binary=job.binary, bar=no_bar, reuse=ply_reuse
            )
        seconds["write"] += time.perf_counter() - t0
        release_pages(anim.X)  # a mapped clip: the frames read leave this process
    return {
        "start": job.start,
        "stop": job.stop,
        "crc": {name: rows.piece(name) for name in job.specs},
        "lo": lo,
        "hi": hi,
        "max_displacement": max_disp,
        "seconds": seconds,
        "wall_s": time.perf_counter() - t_start,
        "peak_rss_bytes": peak_rss(),
        "pid": os.getpid(),
    }


def _worker_input(anim: Any, out: Path) -> str:
    """An uncompressed NPZ cache of ``anim`` that workers can map: the input file when it
    is one (mapped, with the same frames), else one written into the staging folder."""
    src = Path(anim.source)
    if src.suffix.lower() == ".npz" and src.is_file() and is_mapped(anim.X):
        from harness.io.npzwrite import map_npz_array

        try:
            whole = map_npz_array(src, "positions")
        except (KeyError, ValueError, OSError):
            whole = None
        if whole is not None and whole.shape == anim.X.shape:
            return str(src.resolve())
    from harness.io.npzcache import save_npz

    path = out / INPUT_FILE
    save_npz(anim, path)
    return str(path.resolve())


def run_ranges(
    make_jobs: Callable[[int], list[RangeJob]],
    *,
    workers: int,
    scheduler: Any,
    scheduler_timeout: float,
) -> tuple[list[RangeJob], list[dict[str, Any]], int]:
    """Run :func:`bake_range` on the jobs ``make_jobs(number of workers)`` gives: on
    ``workers`` local processes, or on the Dask cluster of ``scheduler`` (as many ranges
    as it has workers). Returns the jobs, their results in the jobs' order and the number
    of workers. The first error is raised (the jobs not started are cancelled)."""
    if scheduler is not None:
        from harness.workflows.batch import _connect_dask

        client, own = _connect_dask(scheduler, scheduler_timeout)
        try:
            count = max(1, len(client.scheduler_info().get("workers", {})))
            jobs = make_jobs(count)
            futures = client.map(bake_range, jobs, pure=False)
            try:
                return jobs, list(client.gather(futures)), count
            except BaseException:
                client.cancel(futures)  # the others would write into a folder discarded
                raise
        finally:
            if own:
                client.close()
    from harness.workflows.batch import _single_threaded_children

    jobs = make_jobs(workers)
    ctx = multiprocessing.get_context("spawn")
    # one BLAS thread per worker process (started now, inheriting the environment): the
    # workers are the parallelism (else each process starts a BLAS pool of every core)
    with (
        _single_threaded_children(),
        ProcessPoolExecutor(max_workers=min(workers, len(jobs)), mp_context=ctx) as pool,
    ):
        futures = [pool.submit(bake_range, job) for job in jobs]
        wait(futures, return_when=FIRST_EXCEPTION)
        for f in futures:
            err = f.exception() if f.done() else None
            if err is not None:
                for g in futures:
                    g.cancel()
                raise err
        return jobs, [f.result() for f in futures], workers
