"""``smear bench``: timings of the pre-process and of stylize + stretch, and peak memory.

Cases: a synthetic two-bone cylinder of about 31k vertices over 100 frames (built in), and
the KayKit Knight's ``2H_Melee_Attack_Spin`` clip from ``../shared/assets`` (skipped, with
a note, when the assets are absent).

* ``weights`` is the whole pre-process of Sec. 2.1: Eqs. (1)-(3), skinning blend and the
  temporal smoothing of Eq. (4), per frame; ``ribbon`` the same with the 2024 ribbon
  weights (:mod:`smear.ribbon`), reported for the whole clip next to the plane weights and
  as their ratio.
* ``stylize+stretch`` is Eq. (5) with the named style followed by Eq. (6), per frame.
* ``peak`` is the largest amount of memory numpy allocated during weights + stylize +
  stretch (``tracemalloc``), divided by the size of the positions array; the outputs
  (stretched positions, delta_hat, delta_bar, beta) are part of it.

Times are the best of ``repeat`` runs (the least disturbed by other processes); the
whole-clip weights also report the median of those runs. The plane and ribbon runs
alternate, so that both meet the same changes of the machine's speed, and their ratio is
given best against best and as the median of the runs' ratios, one plane and one ribbon
run back to back (``ribbon_over_plane_paired``).
"""

from __future__ import annotations

import gc
import time
import tracemalloc
from pathlib import Path
from typing import Any

import numpy as np

from harness.io.assets import knight_path
from harness.io.load import load_animation
from harness.procedural import two_bone_cylinder
from smear import (
    AnimatedMesh,
    Clamp,
    Noise,
    Speed,
    Style,
    StyleContext,
    WeightOptions,
    compute_weights,
    stretch_frames,
    stylize,
)

#: Styles timed for stylize + stretch: the paper's Fig. 5b and Fig. 5c/5d chains.
BENCH_STYLES: dict[str, Style] = {
    "identity": Style((), name="identity"),
    "speed+noise+past": Style(
        (Speed(alpha=0.5, normalize=True), Noise(scale=0.1, weight=1.5, seed=0), Clamp("past")),
        name="speed+noise+past",
    ),
}


def _times(fn: Any, repeat: int) -> list[float]:
    """Seconds of ``repeat`` runs of ``fn`` (a garbage collection before each)."""
    out = []
    for _ in range(repeat):
        gc.collect()
        t0 = time.perf_counter()
        fn()
        out.append(time.perf_counter() - t0)
    return out


def _interleaved(fns: dict[str, Any], repeat: int) -> dict[str, list[float]]:
    """Seconds of ``repeat`` rounds of every function of ``fns``, interleaved: a round runs
    each once (a garbage collection before each), in an order reversed every other round,
    so that a change in the machine's speed during the runs reaches them all alike."""
    out: dict[str, list[float]] = {name: [] for name in fns}
    names = list(fns)
    for r in range(repeat):
        for name in names if r % 2 == 0 else names[::-1]:
            gc.collect()
            t0 = time.perf_counter()
            fns[name]()
            out[name].append(time.perf_counter() - t0)
    return out


def _best(fn: Any, repeat: int) -> float:
    return min(_times(fn, repeat))


def _stylize_stretch(anim: AnimatedMesh, delta_bar: Any, style: Style) -> Any:
    ctx = StyleContext(delta_bar=delta_bar, X=anim.X, fps=anim.fps)
    styled = stylize(style, ctx)
    return stretch_frames(anim.X, styled.beta, styled.frames)


def bench_case(
    name: str, anim: AnimatedMesh, *, repeat: int, load_s: float
) -> list[dict[str, Any]]:
    """Benchmark rows (one per style) for one animation."""
    opt = WeightOptions()
    T = anim.n_frames
    ribbon = WeightOptions(method="ribbon")
    times = _interleaved(
        {
            "plane": lambda: compute_weights(anim, opt),
            "ribbon": lambda: compute_weights(anim, ribbon),
        },
        repeat,
    )
    plane_times, ribbon_times = times["plane"], times["ribbon"]
    t_weights, t_ribbon = min(plane_times), min(ribbon_times)
    # each round's ribbon run over its plane run (the two ran back to back)
    paired = float(np.median(np.divide(ribbon_times, plane_times)))
    w = compute_weights(anim, opt)
    rows = []
    for style_name, style in BENCH_STYLES.items():
        t_style = _best(lambda style=style: _stylize_stretch(anim, w.delta_bar, style), repeat)
        gc.collect()
        tracemalloc.start()
        tracemalloc.reset_peak()
        w2 = compute_weights(anim, opt)
        out = _stylize_stretch(anim, w2.delta_bar, style)
        _, peak = tracemalloc.get_traced_memory()
        tracemalloc.stop()
        del w2, out
        rows.append(
            {
                "case": name,
                "style": style_name,
                "frames": T,
                "vertices": anim.n_vertices,
                "bones": anim.n_bones,
                "load_s": load_s,
                "weights_ms_per_frame": 1e3 * t_weights / T,
                "weights_ms": 1e3 * t_weights,
                "ribbon_weights_ms": 1e3 * t_ribbon,
                "weights_ms_median": 1e3 * float(np.median(plane_times)),
                "ribbon_weights_ms_median": 1e3 * float(np.median(ribbon_times)),
                "ribbon_over_plane": t_ribbon / t_weights,
                "ribbon_over_plane_paired": paired,
                "stylize_stretch_ms_per_frame": 1e3 * t_style / T,
                "peak_mb": peak / 2**20,
                "positions_mb": anim.X.nbytes / 2**20,
                "peak_over_positions": peak / anim.X.nbytes,
            }
        )
    return rows


def run_bench(
    *, quick: bool = False, repeat: int = 5, assets: str | None = None
) -> list[dict[str, Any]]:
    """Run every case; a missing asset gives a row with a ``note`` instead of numbers."""
    rows: list[dict[str, Any]] = []
    t0 = time.perf_counter()
    cyl = two_bone_cylinder(n_vertices=3_000 if quick else 31_000, n_frames=20 if quick else 100)
    rows += bench_case("cylinder", cyl, repeat=repeat, load_s=time.perf_counter() - t0)
    path = knight_path() if assets is None else Path(assets) / "KayKit_Knight" / "Knight.glb"
    if path.is_file():
        t0 = time.perf_counter()
        knight = load_animation(path, clip="2H_Melee_Attack_Spin")
        rows += bench_case("knight_spin", knight, repeat=repeat, load_s=time.perf_counter() - t0)
    else:
        rows.append({"case": "knight_spin", "note": f"skipped: {path} not found"})
    return rows


def format_report(rows: list[dict[str, Any]]) -> str:
    """A plain-text table of benchmark rows."""
    head = (
        f"{'case':<12} {'style':<17} {'frames':>6} {'verts':>6} {'bones':>5} "
        f"{'weights ms/f':>12} {'styl+str ms/f':>13} {'peak MB':>8} {'peak/X':>7}"
    )
    lines = [head, "-" * len(head)]
    for r in rows:
        if "note" in r:
            lines.append(f"{r['case']:<12} {r['note']}")
            continue
        lines.append(
            f"{r['case']:<12} {r['style']:<17} {r['frames']:>6} {r['vertices']:>6} {r['bones']:>5} "
            f"{r['weights_ms_per_frame']:>12.3f} {r['stylize_stretch_ms_per_frame']:>13.3f} "
            f"{r['peak_mb']:>8.1f} {r['peak_over_positions']:>7.2f}"
        )
    lines.append(
        "targets (2 cores, 31k vertices): weights <= 1 ms/frame, stylize+stretch <= 1 ms/frame, "
        "peak <= 3x positions"
    )
    lines.append("")
    lines.append(
        f"{'case':<12} {'plane ms':>9} {'median':>7} {'ribbon ms':>10} {'median':>7} "
        f"{'ribbon/plane':>13} {'paired':>7}"
    )
    seen = set()
    for r in rows:
        if "note" in r or r["case"] in seen:
            continue
        seen.add(r["case"])
        lines.append(
            f"{r['case']:<12} {r['weights_ms']:>9.1f} {r['weights_ms_median']:>7.1f} "
            f"{r['ribbon_weights_ms']:>10.1f} {r['ribbon_weights_ms_median']:>7.1f} "
            f"{r['ribbon_over_plane']:>13.2f} {r['ribbon_over_plane_paired']:>7.2f}"
        )
    lines.append(
        "times: best and median of --repeat runs, plane and ribbon alternated; ribbon/plane: "
        "best against best, and the median of each run's ratio (paired)"
    )
    lines.append(
        "targets: Knight weights <= 20 ms with either method; ribbon <= 2x plane (cylinder)"
    )
    return "\n".join(lines)


def run_batch_bench(
    *, workers: tuple[int, ...] = (1, 2), config: Path | None = None
) -> dict[str, Any]:
    """Jobs-phase seconds of the 16-job throughput config for each worker count.

    Each run starts from an empty folder; the jobs phase (from the first job submitted to
    the last one finished, worker start-up included) is timed by the runner itself, the
    tables and plots written afterwards are reported apart.
    """
    import json
    import tempfile

    from harness.workflows.batch import run_batch
    from harness.workflows.runconfig import load_run_config

    cfg_path = (
        config or Path(__file__).resolve().parents[2] / "experiments" / "batch_throughput.toml"
    )
    cfg = load_run_config(cfg_path)
    result: dict[str, Any] = {"config": str(cfg_path), "jobs": len(cfg.jobs), "runs": []}
    for w in workers:
        with tempfile.TemporaryDirectory() as tmp:
            outcomes = run_batch(cfg, tmp, workers=w)
            t = json.loads((Path(tmp) / "timing.json").read_text())
            failed = sum(o.status == "failed" for o in outcomes)
            result["runs"].append(
                {
                    "workers": w,
                    "jobs_phase_s": t["jobs_phase_s"],
                    "combine_s": t["combine_s"],
                    "failed": failed,
                }
            )
    base = result["runs"][0]["jobs_phase_s"]
    for r in result["runs"]:
        r["speedup"] = base / r["jobs_phase_s"]
    return result


def format_batch_report(r: dict[str, Any]) -> str:
    lines = [f"batch throughput: {r['jobs']} jobs of {r['config']}"]
    for run in r["runs"]:
        lines.append(
            f"  {run['workers']} worker(s): jobs phase {run['jobs_phase_s']:.1f} s "
            f"({r['jobs'] / run['jobs_phase_s']:.2f} jobs/s, {run['speedup']:.2f}x), "
            f"tables and plots {run['combine_s']:.1f} s, {run['failed']} failed"
        )
    lines.append("target: 2 workers >= 1.8x one worker")
    return "\n".join(lines)


#: Swept-volume cases of :func:`run_baseline_bench`: (name, source, frame); "knight" is the
#: Knight's ``2H_Melee_Attack_Spin`` clip.
SWEPT_CASES = (
    ("thrown frame 6", "builtin:thrown", 6),
    ("Knight frame 30", "knight", 30),
)
#: Target seconds of one swept volume at 128^3 on 2 cores (issue 13).
SWEPT_TARGET_S = 2.0


def run_baseline_bench(*, quick: bool = False, repeat: int = 3) -> list[dict[str, Any]]:
    """Seconds of the self-intersection count (100k-triangle mesh, a Knight frame), and of
    the swept-volume baseline (:func:`~harness.baselines.swept.swept_baseline`, its default
    method) of the thrown object's frame 6 and the Knight's ``2H_Melee_Attack_Spin`` frame
    30 at 128^3 (48^3 and one run with ``quick``).

    Self-intersections: the best of ``repeat`` runs. Swept volumes: the least and the median
    of ``repeat`` runs (``seconds`` and ``median_s``), with the method that ran, its steps
    per frame and the surface's triangles (``count``).
    """
    import statistics

    from harness.baselines.swept import swept_baseline
    from harness.metrics import self_intersections

    rows: list[dict[str, Any]] = []
    big = two_bone_cylinder(n_vertices=5_000 if quick else 50_000, n_frames=3)
    V, F = big.X[1], big.F
    t = _best(lambda: self_intersections(V, F), repeat)
    rows.append(
        {
            "measure": "self_intersections",
            "mesh": f"cylinder {F.shape[0]} triangles",
            "seconds": t,
            "count": self_intersections(V, F),
            "target_s": 2.0,
        }
    )
    path = knight_path()
    knight = load_animation(path, clip="2H_Melee_Attack_Spin") if path.is_file() else None
    if knight is not None:
        KV, KF = knight.X[30], knight.F
        t = _best(lambda: self_intersections(KV, KF), repeat)
        rows.append(
            {
                "measure": "self_intersections",
                "mesh": f"Knight frame 30, {KF.shape[0]} triangles",
                "seconds": t,
                "count": self_intersections(KV, KF),
                "target_s": 0.2,
            }
        )
    grid = 48 if quick else 128
    runs = 1 if quick else repeat
    for name, source, frame in SWEPT_CASES:
        anim = knight if source == "knight" else load_animation(source)
        if anim is None:
            rows.append(
                {
                    "measure": f"swept volume {grid}^3",
                    "mesh": f"{name}: skipped, {path} not found",
                    "seconds": float("nan"),
                    "count": 0,
                    "target_s": SWEPT_TARGET_S,
                }
            )
            continue
        times = []
        res = None
        for _ in range(runs):
            gc.collect()
            res = swept_baseline(anim, frame, grid_res=grid)
            times.append(res.seconds)
        assert res is not None
        rows.append(
            {
                "measure": f"swept volume {grid}^3 ({res.method}, {res.steps} steps)",
                "mesh": name,
                "seconds": min(times),
                "median_s": statistics.median(times),
                "runs": runs,
                "method": res.method,
                "count": res.F.shape[0],
                "target_s": SWEPT_TARGET_S,
            }
        )
    return rows


def format_baseline_report(rows: list[dict[str, Any]]) -> str:
    lines = ["baselines and metrics:"]
    for r in rows:
        spread = (
            f" (median {r['median_s']:.3f} s of {r['runs']})"
            if r.get("runs", 1) > 1 and "median_s" in r
            else ""
        )
        lines.append(
            f"  {r['measure']:<42} {r['mesh']:<34} {r['seconds']:7.3f} s{spread} "
            f"(target <= {r['target_s']} s; count/faces {r['count']})"
        )
    return "\n".join(lines)
