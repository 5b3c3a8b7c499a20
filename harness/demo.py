"""``smear demo``: the main job on the built-in procedural animations.

Bakes the three scenes of the paper that ship with the code (Fig. 3a, Fig. 4a, Fig. 6a)
with the paper's method and with the ablation or baseline each figure compares against.
"""

from __future__ import annotations

import dataclasses
import time
from pathlib import Path

from tqdm import tqdm

from harness.bake import bake
from harness.load import load_animation
from harness.styles import StyleSpec, default_style_spec
from smear import WeightOptions

#: (built-in, variant name, weight options) baked by the demo.
DEMO_JOBS: tuple[tuple[str, str, WeightOptions], ...] = (
    ("capsule_bend", "ours", WeightOptions()),
    ("capsule_bend", "no_bone_axis", WeightOptions(bone_axis=False)),
    ("capsule_translate", "ours", WeightOptions()),
    ("capsule_translate", "no_collinearity", WeightOptions(collinearity=False)),
    ("thrown", "ours", WeightOptions()),
    ("thrown", "naive", WeightOptions(method="naive")),
)


def run_demo(out: Path, *, quick: bool = False, progress: bool = False) -> str:
    """Bake every demo job into ``out/<builtin>/<variant>/``; return a one-line summary."""
    t0 = time.perf_counter()
    frames = (0, 12) if quick else None
    cache: dict[str, object] = {}
    total_frames = 0
    for name, variant, weights in tqdm(DEMO_JOBS, desc="demo", unit="job", disable=not progress):
        if name not in cache:
            cache[name] = load_animation(f"builtin:{name}", frames=frames)
        anim = cache[name]
        spec: StyleSpec = dataclasses.replace(default_style_spec(weights), name=variant)
        bake(anim, out / name / variant, style=spec)  # type: ignore[arg-type]
        total_frames += anim.n_frames  # type: ignore[attr-defined]
    dt = time.perf_counter() - t0
    return (
        f"demo: {len(DEMO_JOBS)} bakes, {total_frames} frames of 3 built-ins written to {out} "
        f"in {dt:.1f} s"
    )
