"""Comparison grids: several renders side by side with text labels, as one image.

Every panel is rendered with the same camera (framing all panels together) and the same
lights, so differences come from the geometry and colors alone.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from harness.render.colors import weight_colors
from harness.render.images import grid
from harness.render.mitsuba_backend import MitsubaRenderer
from harness.render.pipeline import build_parts
from harness.render.scene import SceneSpec, camera_path
from smear import AnimatedMesh


@dataclass(frozen=True, eq=False)
class Panel:
    """One cell of a comparison: a posed mesh, a label, optional weights to paint."""

    label: str
    V: NDArray[np.float64]
    F: NDArray[np.int64]
    weights: NDArray[np.float64] | None = None
    anim: AnimatedMesh | None = None


def render_panels(
    panels: Sequence[Panel], *, spec: SceneSpec, variant: str | None = None
) -> list[NDArray[np.float32]]:
    """Render each panel with one shared camera; panels with weights are painted with them."""
    if not panels:
        raise ValueError("a comparison needs at least one panel")
    everything = np.concatenate([np.asarray(p.V, dtype=np.float64) for p in panels])
    cam = camera_path(everything[None], spec.camera, aspect=spec.render.width / spec.render.height)[
        0
    ]
    images = []
    for p in panels:
        colored = p.weights is not None
        s = spec.replace(material={"mode": "weights"}) if colored else spec
        parts = build_parts(p.F, p.V.shape[0], s, anim=p.anim)
        r = MitsubaRenderer(
            spec=s, parts=parts, extent=everything, variant=variant, vertex_colors=colored
        )
        r.set_positions(p.V)
        if colored:
            assert p.weights is not None
            r.set_colors(weight_colors(p.weights, colormap=s.material.colormap))
        r.set_camera(cam)
        images.append(r.render())
    if not images:  # pragma: no cover
        raise ValueError("nothing rendered")
    return images


def comparison_grid(
    panels: Sequence[Panel],
    *,
    spec: SceneSpec,
    columns: int | None = None,
    variant: str | None = None,
) -> NDArray[np.float32]:
    """Render ``panels`` and lay them out in a labelled grid (one row by default)."""
    images = render_panels(panels, spec=spec, variant=variant)
    return np.asarray(
        grid(images, labels=[p.label for p in panels], columns=columns), dtype=np.float32
    )
