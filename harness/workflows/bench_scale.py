"""``smear bench --scale``: memory and seconds of a bake as the clip and the mesh grow.

Bounded memory and time as clips and meshes grow (issue 16). Cases: the
built-in two-bone cylinder (:func:`harness.procedural.two_bone_cylinder`) with 31k, 250k
and 1M vertices asked for (the mesh has within ``n_seg / 2`` of that: 30,942, 249,878 and
999,975) x 100 and 500 frames (or the ``cases`` given, ``smear bench --scale --case
1Mx300``); with ``quick``, 3k x 20 and 3k x 60. Each case runs in its
own new Python process (``python -m harness.workflows.bench_scale``), so that nothing of
this process or of an earlier case is counted, which

1. imports the bake (``baseline``: its peak resident memory then, the interpreter, numpy
   and the harness);
2. builds the input, ``two_bone_cylinder(n_vertices=N, n_frames=T)``: ``build`` seconds
   (with ``mapped``, into a ``.npy`` file of the case's temporary folder, a block of
   frames at a time, the bake then reading it memory-mapped);
3. bakes it as ``smear bake builtin:cylinder --out DIR`` does, into a temporary folder:
   :func:`harness.workflows.bake.bake` with the default (identity) style and binary PLY
   frames written, ``--chunk-frames`` as given (else ``auto``) and ``--workers``;
   ``weights``, ``stylize_stretch`` and ``write`` (the PLY files and ``smear.npz``) are
   the bake's own ``timings`` (with workers: summed over them, ``write`` with theirs);
4. reports ``total`` (build + bake, wall seconds inside the process: the stages plus the
   checksum wait, the manifest and the staging folder's rename), the bytes the bake wrote,
   and its peak resident memory read at the end (the baseline included): the process's
   high-water mark ``VmHWM`` of ``/proc/self/status``, else (no ``/proc``)
   ``resource.getrusage(RUSAGE_SELF).ru_maxrss``. On Linux ``ru_maxrss`` of a new process
   starts at the peak of the process that started it (``execve`` keeps it): after the
   other ``smear bench`` parts it read 397 MB for the 31k x 100 case, whose own peak was
   322 MB. It is kept in the results as ``ru_maxrss_bytes``. With workers, their peaks
   (from the manifest) are added: ``peak_rss_total_bytes``, the table's peak, is an upper
   bound of what the processes held at once.

``positions`` is the size of the input's positions array, ``T x n x 3 x 8`` bytes;
``peak / positions`` is the peak resident memory over it.

Before each case its needs are estimated, and the case is skipped (a row with a ``note``,
e.g. ``skipped: needs about 47 GB (budget 11.5 GB)``) when one is past what there is:

* memory: ``baseline + ratio x positions``, ``ratio`` being the largest ``(peak -
  baseline) / positions`` of the cases already run whose positions array held at least
  :data:`RATIO_MIN_BYTES` (smaller ones are mostly the baseline), else :data:`PEAK_RATIO`;
  ``baseline`` is the last case's, else :data:`BASELINE_BYTES`. The budget is
  :func:`harness.budget.memory_limit` read before the case (``smear --max-memory SIZE``,
  ``SMEAR_MAX_MEMORY``, else half the memory available then). Where the temporary folder
  is in memory (``tmpfs``) the files count as memory too;
* disk: ``positions x`` the bytes written per byte of positions of the last case run
  (both grow with ``T x n``; a little over, as the faces in ``smear.npz`` and the manifest
  do not grow with the frames), else :data:`DISK_RATIO`, against
  :data:`DISK_FRACTION` of the temporary folder's free space.

A case that runs is watched: its resident memory (``/proc/PID/status``) is read every
:data:`POLL_S` seconds and the process is killed as soon as it passes the budget (a row
with a ``stopped: ...`` note), so an estimate too low cannot bring out the OOM killer.
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

from harness.budget import format_bytes, memory_limit, peak_rss, ru_maxrss

REPO = Path(__file__).resolve().parents[2]

#: (vertices asked for, frames) of the full table and of ``quick``.
CASES = tuple((n, t) for n in (31_000, 250_000, 1_000_000) for t in (100, 500))
QUICK_CASES = ((3_000, 20), (3_000, 60))
#: Peak resident memory over positions until a case of :data:`RATIO_MIN_BYTES` has run:
#: the figure noted for a bake of the cylinder at 251k vertices x 100 frames when this
#: benchmark was written. It errs on the safe side: ``smear bench --scale`` measured 3.73
#: for 250k x 100 (2026-12-23).
PEAK_RATIO = 6.5
#: Cases whose positions array is smaller than this give no ratio for the estimates.
RATIO_MIN_BYTES = 64 * 10**6
#: Resident memory of a new process that has imported the bake, before one is measured.
BASELINE_BYTES = 64 * 10**6
#: Bytes a bake writes (binary PLY frames + ``smear.npz`` + manifest) per byte of
#: positions, before one is measured: 4.4 for the cylinder (per vertex and frame, a PLY's
#: 32-byte vertex record and two 13-byte faces, ``smear.npz``'s 48 bytes; positions 24).
DISK_RATIO = 4.5
#: Share of the temporary folder's free space a case may fill.
DISK_FRACTION = 0.9
#: Seconds between two reads of a running case's resident memory.
POLL_S = 0.02


def _label(n: int, frames: int) -> str:
    size = f"{n / 1e6:g}M" if n >= 1_000_000 else f"{n / 1e3:g}k"
    return f"{size} x {frames}"


def _mesh_size(n: int) -> tuple[int, int]:
    """Vertices and faces of the cylinder asked for with ``n`` vertices (built with 2
    frames: the mesh does not depend on the clip's length)."""
    from harness.procedural import two_bone_cylinder

    anim = two_bone_cylinder(n_vertices=n, n_frames=2)
    return anim.n_vertices, anim.n_faces


def _on_tmpfs(path: Path) -> bool:
    """Whether ``path`` lies on an in-memory file system (``/proc/mounts``)."""
    try:
        mounts = Path("/proc/mounts").read_text().splitlines()
    except OSError:
        return False
    best, fstype = "", ""
    resolved = str(path.resolve())
    for line in mounts:
        parts = line.split()
        if len(parts) < 3:
            continue
        mount = parts[1]
        inside = resolved == mount or resolved.startswith(mount.rstrip("/") + "/")
        if inside and len(mount) >= len(best):
            best, fstype = mount, parts[2]
    return fstype in {"tmpfs", "ramfs"}


def _rss(pid: int) -> int | None:
    """Resident bytes of process ``pid`` now, or None when the system does not say."""
    try:
        text = Path(f"/proc/{pid}/status").read_text()
    except OSError:
        return None
    for line in text.splitlines():
        if line.startswith("VmRSS:"):
            return int(line.split()[1]) * 1024
    return None


def _tree_rss(pid: int) -> int | None:
    """Resident bytes of process ``pid`` and of its descendants (a bake's workers)."""
    total, seen, todo = None, set(), [pid]
    while todo:
        p = todo.pop()
        if p in seen:
            continue
        seen.add(p)
        rss = _rss(p)
        if rss is not None:
            total = (total or 0) + rss
        try:
            kids = Path(f"/proc/{p}/task/{p}/children").read_text().split()
        except OSError:
            kids = []
        todo.extend(int(k) for k in kids)
    return total


def _run_case(
    n: int,
    frames: int,
    folder: Path,
    budget: int,
    chunk: int | None = None,
    *,
    workers: int = 1,
    mapped: bool = False,
) -> dict[str, Any]:
    """Run one case in a new process, killed if its resident memory (its worker
    processes' included) passes ``budget``."""
    out_file, err_file = folder / "child.json", folder / "child.err"
    cmd = [
        sys.executable,
        "-m",
        "harness.workflows.bench_scale",
        str(n),
        str(frames),
        str(folder / "bake"),
        *(["--chunk", str(chunk)] if chunk else []),
        *(["--workers", str(workers)] if workers > 1 else []),
        *(["--mapped"] if mapped else []),
    ]
    seen = 0
    with out_file.open("w") as out, err_file.open("w") as err:
        proc = subprocess.Popen(cmd, stdout=out, stderr=err, cwd=REPO)
        try:
            while proc.poll() is None:
                rss = _tree_rss(proc.pid)
                if rss is not None:
                    seen = max(seen, rss)
                    if rss > budget:
                        proc.kill()
                        proc.wait()
                        return {
                            "note": f"stopped: its memory passed {format_bytes(rss)} "
                            f"(budget {format_bytes(budget)})"
                        }
                time.sleep(POLL_S)
        finally:
            if proc.poll() is None:  # interrupted: leave no case running
                proc.kill()
                proc.wait()
    if proc.returncode != 0:
        tail = err_file.read_text()[-2000:]
        raise RuntimeError(f"scale case {_label(n, frames)} failed ({proc.returncode}):\n{tail}")
    lines = [ln for ln in out_file.read_text().splitlines() if ln.startswith("{")]
    result = dict(json.loads(lines[-1]))
    result["rss_seen_bytes"] = seen
    return result


def _estimate(positions: int, done: list[dict[str, Any]]) -> dict[str, Any]:
    """Memory and disk a case with ``positions`` bytes of positions is expected to need."""
    measured = [r for r in done if "note" not in r]
    ratios = [
        (r["peak_rss_total_bytes"] - r["baseline_rss_bytes"]) / r["positions_bytes"]
        for r in measured
        if r["positions_bytes"] >= RATIO_MIN_BYTES
    ]
    ratio, ratio_from = (max(ratios), "measured") if ratios else (PEAK_RATIO, "default")
    baseline = measured[-1]["baseline_rss_bytes"] if measured else BASELINE_BYTES
    disk_ratio = (
        measured[-1]["bytes_written"] / measured[-1]["positions_bytes"] if measured else DISK_RATIO
    )
    return {
        "memory_bytes": baseline + ratio * positions,
        "ratio": ratio,
        "ratio_from": ratio_from,
        "disk_bytes": disk_ratio * positions,
        "disk_ratio": disk_ratio,
    }


def run_scale_bench(
    *,
    quick: bool = False,
    cases: tuple[tuple[int, int], ...] | None = None,
    chunk_frames: int | None = None,
    workers: int = 1,
    mapped: bool = False,
) -> dict[str, Any]:
    """Run every case that fits (see the module notes); one row per case, in the order of
    ``cases`` (default :data:`CASES`, :data:`QUICK_CASES` with ``quick``), those skipped
    with a ``note``. The cases run from the smallest positions array up, so that each
    estimate comes from smaller cases. ``chunk_frames`` bakes with ``--chunk-frames``
    (else ``auto``), ``workers`` with ``--workers``; with ``mapped`` each case's positions
    are built into a file of its temporary folder and baked memory-mapped."""
    asked = cases if cases is not None else (QUICK_CASES if quick else CASES)
    sizes = {n: _mesh_size(n) for n in sorted({n for n, _ in asked})}
    order = sorted(range(len(asked)), key=lambda i: (asked[i][1] * sizes[asked[i][0]][0], i))
    rows: list[dict[str, Any] | None] = [None] * len(asked)
    done: list[dict[str, Any]] = []
    tmp_root = Path(tempfile.gettempdir())
    in_memory = _on_tmpfs(tmp_root)
    for i in order:
        n_asked, frames = asked[i]
        n, faces = sizes[n_asked]
        positions = frames * n * 3 * 8
        row: dict[str, Any] = {
            "case": _label(n_asked, frames),
            "vertices_asked": n_asked,
            "vertices": n,
            "faces": faces,
            "frames": frames,
            "positions_bytes": positions,
        }
        est = _estimate(positions, done)
        budget = memory_limit()
        free = shutil.disk_usage(tmp_root).free
        disk_budget = int(DISK_FRACTION * free)
        if mapped:  # the input is a file: a chunked bake's memory does not grow with it
            est["memory_bytes"] = min(est["memory_bytes"], 0.9 * memory_limit())
            est["disk_bytes"] += positions
        need = est["memory_bytes"] + (est["disk_bytes"] if in_memory else 0.0)
        row.update(estimate=est, budget_bytes=budget, disk_free_bytes=free)
        if need > budget:
            row["note"] = (
                f"skipped: needs about {format_bytes(need)} (budget {format_bytes(budget)})"
            )
        elif est["disk_bytes"] > disk_budget:
            row["note"] = (
                f"skipped: writes about {format_bytes(est['disk_bytes'])} "
                f"({format_bytes(free)} free in {tmp_root})"
            )
        else:
            with tempfile.TemporaryDirectory(prefix="smear-scale-") as tmp:
                measured = _run_case(
                    n_asked, frames, Path(tmp), budget, chunk_frames, workers=workers, mapped=mapped
                )
            if "note" not in measured and (
                measured["vertices"] != n or measured["frames"] != frames
            ):
                raise RuntimeError(f"scale case {row['case']}: the child built another mesh")
            row.update(measured)
            if "note" not in row:
                row["peak_over_positions"] = row["peak_rss_total_bytes"] / positions
        rows[i] = row
        done.append(row)
    return {
        "cases": [r for r in rows if r is not None],
        "tmp_dir": str(tmp_root),
        "tmp_in_memory": in_memory,
        "chunk_frames": chunk_frames,
        "workers": workers,
        "mapped": mapped,
    }


def format_scale_report(r: dict[str, Any]) -> str:
    """The table ``smear bench --scale`` prints."""
    head = (
        f"{'case':<10}{'vertices':>10}{'frames':>7}{'chunk':>6}{'positions':>11}{'build':>7}"
        f"{'weights':>8}"
        f"{'styl+str':>9}{'write':>7}{'total':>7}{'written':>10}{'peak RSS':>10}{'peak/pos':>9}"
    )
    chunk = r.get("chunk_frames")
    how = f", --chunk-frames {chunk}" if chunk else ", --chunk-frames auto"
    if r.get("workers", 1) > 1:
        how += f", --workers {r['workers']}"
    if r.get("mapped"):
        how += ", positions memory-mapped from a file"
    lines = [
        f"scale: `smear bake` of the two-bone cylinder (identity style, PLY frames written{how}"
        "), each case in a new process; seconds per stage, peak resident memory",
        head,
        "-" * len(head),
    ]
    for row in r["cases"]:
        chunk_col = str(row.get("chunk_frames") or ("whole" if "note" not in row else ""))
        start = (
            f"{row['case']:<10}{row['vertices']:>10,}{row['frames']:>7}{chunk_col:>6}"
            f"{format_bytes(row['positions_bytes']):>11}"
        )
        if "note" in row:
            lines.append(f"{start}  {row['note']}")
            continue
        lines.append(
            f"{start}{row['build_s']:>7.2f}{row['weights_s']:>8.2f}"
            f"{row['stylize_stretch_s']:>9.2f}{row['write_s']:>7.2f}{row['total_s']:>7.2f}"
            f"{format_bytes(row['bytes_written']):>10}"
            f"{format_bytes(row['peak_rss_total_bytes']):>10}"
            f"{row['peak_over_positions']:>9.2f}"
        )
    cases = r["cases"]
    if cases:
        last = cases[-1]
        where = " (in memory: the files count as memory)" if r.get("tmp_in_memory") else ""
        lines.append(
            f"budget {format_bytes(last['budget_bytes'])} of memory (smear --max-memory), "
            f"{format_bytes(last['disk_free_bytes'])} free in {r['tmp_dir']}{where}; "
            f"positions = frames x vertices x 3 x 8 bytes"
        )
    return "\n".join(lines)


def _measure(
    n: int,
    frames: int,
    out_dir: str,
    chunk: int | None = None,
    *,
    workers: int = 1,
    mapped: bool = False,
) -> dict[str, Any]:
    """One case, in this (new) process: see the module notes."""
    from harness.procedural import two_bone_cylinder
    from harness.styles import default_style_spec
    from harness.workflows.bake import bake

    baseline = peak_rss()
    t0 = time.perf_counter()
    positions_file = Path(out_dir).parent / "positions.npy" if mapped else None
    anim = two_bone_cylinder(n_vertices=n, n_frames=frames, positions_file=positions_file)
    build_s = time.perf_counter() - t0
    res = bake(
        anim,
        out_dir,
        style=default_style_spec(),
        write_frames=True,
        load_seconds=build_s,
        chunk_frames=chunk or "auto",
        workers=workers,
    )
    total_s = time.perf_counter() - t0
    written = sum(p.stat().st_size for p in Path(out_dir).rglob("*") if p.is_file())
    t = res.timings
    manifest = json.loads((Path(out_dir) / "manifest.json").read_text())
    options = manifest.get("options", {})
    worker_peaks = [int(b) for b in manifest.get("workers", {}).get("peak_rss_bytes", []) if b]
    peak = peak_rss()
    return {
        "vertices": anim.n_vertices,
        "frames": anim.n_frames,
        "build_s": build_s,
        "weights_s": t["weights"],
        "stylize_stretch_s": t["stylize_stretch"],
        "write_s": t["write"] + t.get("write_ranges", 0.0),
        "workers_s": t.get("workers"),
        "total_s": total_s,
        "bytes_written": written,
        "ply_files": len(list((Path(out_dir) / "frames").glob("*.ply"))),
        "chunk_frames": options.get("chunk_frames"),
        "chunk_frames_from": options.get("chunk_frames_from"),
        "workers": workers,
        "mapped": mapped,
        "baseline_rss_bytes": baseline,
        "peak_rss_bytes": peak,
        "workers_peak_rss_bytes": worker_peaks,
        # the processes' peaks added up (they need not peak at once: an upper bound)
        "peak_rss_total_bytes": peak + sum(worker_peaks),
        "ru_maxrss_bytes": ru_maxrss(),
    }


def _main(argv: list[str]) -> None:  # pragma: no cover (run by run_scale_bench)
    import argparse

    ap = argparse.ArgumentParser(prog="python -m harness.workflows.bench_scale")
    ap.add_argument("vertices", type=int)
    ap.add_argument("frames", type=int)
    ap.add_argument("out_dir")
    ap.add_argument("--chunk", type=int)
    ap.add_argument("--workers", type=int, default=1)
    ap.add_argument("--mapped", action="store_true")
    a = ap.parse_args(argv)
    result = _measure(a.vertices, a.frames, a.out_dir, a.chunk, workers=a.workers, mapped=a.mapped)
    print(json.dumps(result))


if __name__ == "__main__":  # pragma: no cover (run by run_scale_bench)
    _main(sys.argv[1:])
