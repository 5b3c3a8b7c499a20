"""``smear demo``: the main job on the built-in procedural animations.

Bakes the three scenes of the paper that ship with the code (Fig. 3a, Fig. 4a, Fig. 6a)
with the paper's method and with the ablation or baseline each figure compares against,
then renders, for each scene, a labelled comparison still (original | ours | the other; the
second row paints the displacement weights, white +1, black -1), a turntable of the thrown
object and a short MP4 of the bending capsule.

The output folder is published when everything is written (one folder per scene, see
:func:`harness.io.atomic.staged_output`): a failed demo leaves an earlier one as it was.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from tqdm import tqdm

from harness.io.load import load_animation
from harness.styles import StyleSpec, default_style_spec
from harness.workflows.bake import bake
from smear import AnimatedMesh, SmearResult, WeightOptions

#: Frame shown in each comparison, as a fraction of the clip: bent and moving for the
#: bending capsule (Fig. 3), mid-translation (Fig. 4), fast on the way up (Fig. 6).
SHOWCASE = {"capsule_bend": 0.35, "capsule_translate": 0.5, "thrown": 0.25}

#: (built-in, variant name, weight options) baked by the demo.
DEMO_JOBS: tuple[tuple[str, str, WeightOptions], ...] = (
    ("capsule_bend", "ours", WeightOptions()),
    ("capsule_bend", "no_bone_axis", WeightOptions(bone_axis=False)),
    ("capsule_translate", "ours", WeightOptions()),
    ("capsule_translate", "no_collinearity", WeightOptions(collinearity=False)),
    ("thrown", "ours", WeightOptions()),
    ("thrown", "naive", WeightOptions(method="naive")),
)


def run_demo(
    out: Path,
    *,
    quick: bool = False,
    progress: bool = False,
    render: bool = True,
    quality: str = "default",
    denoise: bool = True,
) -> str:
    """Bake (and render) every demo job under ``out``; return a one-line summary.

    The scene folders under ``out`` are replaced only when the whole demo is complete.
    """
    from harness.io.atomic import staged_output

    final = Path(out)
    with staged_output(final, owned=tuple(SHOWCASE), last=()) as stage:
        summary = _run_demo_into(
            stage,
            quick=quick,
            progress=progress,
            render=render,
            quality=quality,
            denoise=denoise,
        )
    return summary.replace("@OUT@", str(final))


def _run_demo_into(
    out: Path,
    *,
    quick: bool,
    progress: bool,
    render: bool,
    quality: str,
    denoise: bool,
) -> str:
    """The work of :func:`run_demo`, written into the (staging) folder ``out``; the
    summary names the folder ``@OUT@``."""
    t0 = time.perf_counter()
    frames = (0, 12) if quick else None
    anims: dict[str, AnimatedMesh] = {}
    results: dict[tuple[str, str], SmearResult] = {}
    total_frames = 0
    for name, variant, weights in tqdm(DEMO_JOBS, desc="bake", unit="job", disable=not progress):
        if name not in anims:
            anims[name] = load_animation(f"builtin:{name}", frames=frames)
        anim = anims[name]
        spec: StyleSpec = dataclasses.replace(default_style_spec(weights), name=variant)
        results[(name, variant)] = bake(anim, out / name / variant, style=spec).result
        total_frames += anim.n_frames
    summary = f"demo: {len(DEMO_JOBS)} bakes, {total_frames} frames of 3 built-ins"
    if render:
        n_images = _render_demo(
            out, anims, results, quick=quick, progress=progress, quality=quality, denoise=denoise
        )
        summary += f", {n_images} renders"
    return f"{summary} written to @OUT@ in {time.perf_counter() - t0:.1f} s"


def _render_demo(
    out: Path,
    anims: dict[str, AnimatedMesh],
    results: dict[tuple[str, str], SmearResult],
    *,
    quick: bool,
    progress: bool,
    quality: str,
    denoise: bool,
) -> int:
    from harness.render.compare import Panel, comparison_grid
    from harness.render.images import write_png
    from harness.render.pipeline import render_frames, write_images, write_videos
    from harness.render.quality import apply_quality
    from harness.render.scene import SceneSpec

    size = 64 if quick else 320
    spec = SceneSpec().replace(render={"width": size, "height": size}, camera={"azimuth": 20.0})
    spec = apply_quality(spec, "draft" if quick else quality, figure=not quick)
    spec = spec.replace(render={"denoise": denoise})
    count = 0
    for name, anim in tqdm(anims.items(), desc="render", unit="scene", disable=not progress):
        others = [v for (n, v) in results if n == name and v != "ours"]
        ours = results[(name, "ours")]
        f = round(SHOWCASE[name] * (anim.n_frames - 1))
        panels = [Panel("original", anim.X[f], anim.F), Panel("ours", ours.positions[f], anim.F)]
        panels += [
            Panel(v.replace("_", " "), results[(name, v)].positions[f], anim.F) for v in others
        ]
        panels += [Panel("weights (ours)", anim.X[f], anim.F, weights=ours.delta_bar[f])]
        panels += [Panel("ours, weights", ours.positions[f], anim.F, weights=ours.delta_bar[f])]
        panels += [
            Panel(
                f"{v.replace('_', ' ')}, weights",
                results[(name, v)].positions[f],
                anim.F,
                weights=results[(name, v)].delta_bar[f],
            )
            for v in others
        ]
        img = comparison_grid(panels, spec=spec, columns=2 + len(others))
        write_png(out / name / "comparison.png", img)
        count += len(panels)
    thrown = results[("thrown", "ours")]
    f = round(SHOWCASE["thrown"] * (anims["thrown"].n_frames - 1))
    tt = render_frames(
        thrown.positions[f : f + 1], anims["thrown"].F, spec=spec, turntable=4 if quick else 12
    )
    write_images(tt, out / "thrown" / "turntable", stem="view", exr=False)
    write_videos(tt.images, out / "thrown" / "turntable", fps=12.0, gif=False)
    count += len(tt.images)
    bend = results[("capsule_bend", "ours")]
    seq_spec = spec.replace(
        render={"width": min(spec.render.width, 256), "height": min(spec.render.height, 256)}
    )
    seq = render_frames(bend.positions, anims["capsule_bend"].F, spec=seq_spec)
    write_videos(
        seq.images,
        out / "capsule_bend" / "ours" / "sequence",
        fps=anims["capsule_bend"].fps,
        gif=False,
    )
    write_png(out / "capsule_bend" / "ours" / "still.png", seq.images[len(seq.images) // 2])
    count += len(seq.images)
    return count
