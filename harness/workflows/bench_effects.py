"""``smear bench --effects``: what multiples and motion lines add to a bake and to a render.

* **bake**: on the built-in two-bone cylinder (about 31k vertices, 100 frames; 3k and 20
  with ``quick``), the identity style's ``beta``; multiples (K = 4 copies, from the
  elongated surface and, ``mult_alone``, without elongation) and motion lines (200 seeds)
  computed from it (:func:`smear.effects.apply_effects`), and their files
  written (``multiples.npz``, ``lines.npz``, uncompressed like ``smear.npz``, by
  :func:`harness.io.npzwrite.save_npz` as the bake writes them) into a
  temporary folder. Reported per frame: compute, write and their sum, min and median of
  ``repeat`` runs.
* **whole bake**: what each effect adds to :func:`harness.workflows.bake.bake` of the same
  cylinder, PLY frames written (the way ``smear bake`` runs it, the effects' files on the
  writer thread while the PLYs are written), each into a new folder (a first bake, no
  earlier files to replace): the bake with the effect's style minus the
  bake with the identity style, per frame; the styles' runs interleaved, the minimum of
  ``repeat`` bakes minus the plain bake's minimum, and the same with medians.
* **render**: one smeared frame (the Knight's ``2H_Melee_Attack_Spin`` frame 30 from the
  shared assets, else the middle frame of ``builtin:capsule_bend``), default studio scene
  and ``default`` preset at 512x512: the frame alone, with its multiples, and with its
  lines; warm seconds (min and median of ``repeat`` frames after two that compile the
  kernels) and the
  ratio to the plain frame. The camera frames the effects in every case, so the plain
  frame is rendered with the same camera.
"""

from __future__ import annotations

import gc
import shutil
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from harness.io.assets import knight_path
from harness.io.effects_npz import lines_arrays, multiples_arrays
from harness.io.load import load_animation
from harness.io.npzwrite import save_npz
from harness.procedural import two_bone_cylinder
from harness.styles import build_effects, parse_style
from smear import smear_animation
from smear.effects import apply_effects

#: Targets of issue 10 (2 cores): ms per frame each effect adds to a bake, and the largest
#: ratio of a frame rendered with multiples to the plain frame.
TARGETS = {"bake_ms_per_frame": 5.0, "render_ratio": 2.0}
#: The effects measured, as style tables: the whole-bake measurement bakes them, the others
#: use their :class:`smear.Effects` (:data:`EFFECTS`).
BAKE_STYLES = {
    # ghosts from the elongated surface: offsets up to 2 beta, many past the five-frame window
    "multiples": {"ops": [{"op": "multiples", "copies": 4}]},
    # ghosts alone (the study's multiples condition): offsets within beta
    "mult_alone": {"elongate": False, "ops": [{"op": "multiples", "copies": 4}]},
    "lines": {"ops": [{"op": "lines", "count": 200}]},
}
EFFECTS = {k: build_effects(parse_style(v, source=f"bench:{k}")) for k, v in BAKE_STYLES.items()}


def _stats(xs: list[float]) -> dict[str, float]:
    return {"min": min(xs), "median": statistics.median(xs)}


def bench_bake(*, quick: bool, repeat: int) -> dict[str, Any]:
    """Per-frame compute and write times of each effect on the cylinder."""
    n, T = (3_000, 20) if quick else (31_000, 100)
    anim = two_bone_cylinder(n_vertices=n, n_frames=T)
    res = smear_animation(anim)
    out: dict[str, Any] = {"case": "cylinder", "frames": T, "vertices": anim.n_vertices}
    with tempfile.TemporaryDirectory() as tmp:
        for name, eff in EFFECTS.items():
            compute, write = [], []
            for _ in range(repeat):
                gc.collect()
                t0 = time.perf_counter()
                mult, lines = apply_effects(anim.X, anim.F, res.beta, res.frames, eff)
                t1 = time.perf_counter()
                arrays = multiples_arrays(mult, anim.F) if mult is not None else None
                if arrays is None:
                    assert lines is not None
                    arrays = lines_arrays(lines)
                save_npz(Path(tmp) / f"{name}.npz", arrays)
                t2 = time.perf_counter()
                compute.append(1e3 * (t1 - t0) / T)
                write.append(1e3 * (t2 - t1) / T)
                del mult, lines, arrays
            total = [c + w for c, w in zip(compute, write, strict=True)]
            out[name] = {
                "compute_ms_per_frame": _stats(compute),
                "write_ms_per_frame": _stats(write),
                "total_ms_per_frame": _stats(total),
                "file_mb": (Path(tmp) / f"{name}.npz").stat().st_size / 2**20,
            }
    return out


def bench_whole_bake(*, quick: bool, repeat: int) -> dict[str, Any]:
    """Milliseconds per frame each effect adds to a whole bake (PLYs written)."""
    from harness.workflows.bake import bake

    n, T = (3_000, 20) if quick else (31_000, 100)
    anim = two_bone_cylinder(n_vertices=n, n_frames=T)
    specs = {"plain": None} | {
        k: parse_style(v, source=f"bench:{k}") for k, v in BAKE_STYLES.items()
    }
    seconds: dict[str, list[float]] = {k: [] for k in specs}
    with tempfile.TemporaryDirectory() as tmp:
        for i in range(repeat + 1):  # the first round warms caches and is dropped
            for k, spec in specs.items():
                folder = Path(tmp) / f"{k}_{i}"  # a first bake: nothing to replace
                gc.collect()
                t0 = time.perf_counter()
                bake(anim, folder, style=spec)
                if i:
                    seconds[k].append(time.perf_counter() - t0)
                shutil.rmtree(folder)
    plain = _stats(seconds["plain"])
    out: dict[str, Any] = {"plain_s": plain}
    for k in BAKE_STYLES:  # min against min, median against median (noise cancels less)
        st = _stats(seconds[k])
        added = {q: 1e3 * (st[q] - plain[q]) / T for q in ("min", "median")}
        out[k] = {"added_ms_per_frame": added, "bake_s": st}
    return out


def bench_render(*, quick: bool, repeat: int, variant: str | None) -> dict[str, Any]:
    """Warm seconds of a frame alone and with each effect (same camera)."""
    from harness.render.effects import attach_effects, effect_frames, extent_with_effects
    from harness.render.mitsuba_backend import MitsubaRenderer, single_part
    from harness.render.quality import apply_quality
    from harness.render.scene import SceneSpec, camera_path

    path = knight_path()
    if path.is_file():
        anim = load_animation(path, clip="2H_Melee_Attack_Spin")
        f, case = 30, "knight_spin frame 30"
    else:
        anim = load_animation("builtin:capsule_bend")
        f, case = anim.n_frames // 2, "capsule_bend (shared assets not found)"
    size = 128 if quick else 512
    spec = apply_quality(SceneSpec(), "default").replace(render={"width": size, "height": size})
    fx_all = {}
    for name, eff in EFFECTS.items():
        res = smear_animation(anim, effects=eff)
        fx_all[name] = effect_frames(res.multiples, res.lines, [f])
    V = res.positions[f]
    everything = [fx[0] for fx in fx_all.values() if fx]
    E = extent_with_effects(V[None], [everything[0]])[0]
    for fx in everything[1:]:
        E = np.concatenate([E, extent_with_effects(V[None], [fx])[0]])
    cam = camera_path(E[None], spec.camera)[0]
    out: dict[str, Any] = {"case": case, "resolution": [size, size], "preset": "default"}
    for name in ("plain", *EFFECTS):
        r = MitsubaRenderer(
            spec=spec,
            parts=[single_part(anim.F, anim.n_vertices, color=spec.material.color)],
            extent=E,
            variant=variant,
        )
        fx = None if name == "plain" else (fx_all[name] or [None])[0]
        attach_effects(r, spec, [fx] if fx is not None else None, painted=False)
        r.set_positions(V)
        r.set_camera(cam)
        for _ in range(2):  # kernels compile over the first two frames (effect passes too)
            r.render(effects=fx)
        times, stage = [], []
        for _ in range(repeat):
            t0 = time.perf_counter()
            r.render(effects=fx)
            times.append(time.perf_counter() - t0)
            stage.append(r.timings[-1].effects)
        out[name] = {"seconds": _stats(times), "effects_stage_s": _stats(stage)}
        if r.last is not None and r.last.effects:
            out[name]["coverage"] = {
                k: v for k, v in r.last.effects.items() if k.endswith("coverage")
            }
        del r
        gc.collect()
    base = out["plain"]["seconds"]["median"]
    for name in EFFECTS:
        out[name]["ratio_median"] = out[name]["seconds"]["median"] / base
    return out


def run_effects_bench(
    *, quick: bool = False, repeat: int = 5, variant: str | None = None
) -> dict[str, Any]:
    """Both measurements, with the targets."""
    return {
        "bake": bench_bake(quick=quick, repeat=repeat),
        "whole_bake": bench_whole_bake(quick=quick, repeat=repeat),
        "render": bench_render(quick=quick, repeat=repeat, variant=variant),
        "targets": TARGETS,
    }


def format_effects_report(d: dict[str, Any]) -> str:
    """Plain-text tables of :func:`run_effects_bench`."""
    b = d["bake"]
    lines = [
        f"effects added to a bake: {b['case']}, {b['vertices']} vertices, {b['frames']} frames "
        f"(ms per frame, min / median; target <= {TARGETS['bake_ms_per_frame']:g})",
        f"{'effect':<10} {'compute':>15} {'write':>15} {'total':>15} {'file MB':>8}",
    ]
    for name in EFFECTS:
        r = b[name]
        cells = [
            f"{r[k]['min']:6.2f} / {r[k]['median']:6.2f}"
            for k in ("compute_ms_per_frame", "write_ms_per_frame", "total_ms_per_frame")
        ]
        lines.append(f"{name:<10} {cells[0]:>15} {cells[1]:>15} {cells[2]:>15} {r['file_mb']:8.1f}")
    w = d["whole_bake"]
    lines += [
        "",
        f"effects added to a whole bake (PLYs written; plain bake {w['plain_s']['min']:.3f} / "
        f"{w['plain_s']['median']:.3f} s): ms per frame, min / median",
    ]
    for name in BAKE_STYLES:
        a = w[name]["added_ms_per_frame"]
        lines.append(f"{name:<10} {a['min']:6.2f} / {a['median']:6.2f}")
    r = d["render"]
    lines += [
        "",
        f"render with effects: {r['case']}, {r['resolution'][0]}x{r['resolution'][1]}, "
        f"{r['preset']} preset (s, min / median; ratio target <= {TARGETS['render_ratio']:g})",
        f"{'frame':<10} {'seconds':>17} {'effects stage':>17} {'ratio':>6}",
    ]
    for name in ("plain", *EFFECTS):
        x = r[name]
        s, e = x["seconds"], x["effects_stage_s"]
        ratio = f"{x['ratio_median']:6.2f}" if "ratio_median" in x else f"{1.0:6.2f}"
        lines.append(
            f"{name:<10} {s['min']:7.3f} / {s['median']:7.3f} "
            f"{e['min']:7.3f} / {e['median']:7.3f} {ratio}"
        )
    return "\n".join(lines)
