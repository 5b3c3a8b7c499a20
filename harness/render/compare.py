"""Comparison grids: several renders side by side with text labels, as one image.

Every panel is rendered with the same camera (framing all panels together) and the same
lights, so differences come from the geometry and colors alone.
"""

from __future__ import annotations

import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from harness.io.atomic import (
    atomic_path,
    check_output_file,
    cleanup_file_leftovers,
    output_error,
)
from harness.render.colors import weight_colors
from harness.render.effects import EffectsFrame, attach_effects, effect_points
from harness.render.images import grid, label_band, with_weight_colorbar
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
    effects: EffectsFrame | None = None


def render_panels(
    panels: Sequence[Panel], *, spec: SceneSpec, variant: str | None = None
) -> list[NDArray[np.float32]]:
    """Render each panel with one shared camera; panels with weights are painted with them,
    panels with effects (multiples, motion lines) get them drawn, and framed."""
    if not panels:
        raise ValueError("a comparison needs at least one panel")
    from harness.render.checks import check_render_geometry

    for p in panels:
        check_render_geometry(p.label, p.V, p.F)
    everything = np.concatenate(
        [np.asarray(p.V, dtype=np.float64) for p in panels]
        + [effect_points(p.effects) for p in panels if p.effects is not None]
    )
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
        attach_effects(r, s, [p.effects] if p.effects is not None else None, painted=colored)
        r.set_positions(p.V)
        if colored:
            assert p.weights is not None
            r.set_colors(weight_colors(p.weights, colormap=s.material.colormap))
        r.set_camera(cam)
        images.append(r.render(effects=p.effects))
    if not images:  # pragma: no cover
        raise ValueError("nothing rendered")
    return images


def comparison_grid(
    panels: Sequence[Panel],
    *,
    spec: SceneSpec,
    columns: int | None = None,
    variant: str | None = None,
    colorbar: bool = True,
) -> NDArray[np.float32]:
    """Render ``panels`` and lay them out in a labelled grid (one row by default); when a
    panel shows weights (and the grid is at least 64 pixels wide), the weight views'
    colorbar (:func:`~harness.render.images.weight_colorbar`, the scene's colormap) under
    it, as the figures have, unless ``colorbar`` is false."""
    images = render_panels(panels, spec=spec, variant=variant)
    image = np.asarray(
        grid(images, labels=[p.label for p in panels], columns=columns), dtype=np.float32
    )
    if colorbar and any(p.weights is not None for p in panels):
        band = label_band(max(im.shape[0] for im in images))  # the panels' labels' size
        image = with_weight_colorbar(image, colormap=spec.material.colormap, text_height=band)
    return image


#: Image formats a comparison grid can be written as.
GRID_SUFFIXES = (".png", ".exr")


def check_grid_path(path: str | os.PathLike[str]) -> Path:
    """Refuse, before rendering, a grid file that cannot be written: an extension other than
    ``.png`` / ``.exr``, a folder, a parent that is a file, ``/proc``... (an
    :class:`~harness.errors.InputError` naming the file)."""
    return check_output_file(path, suffixes=GRID_SUFFIXES)


def write_grid(path: str | os.PathLike[str], image: NDArray[np.float32]) -> Path:
    """Write a comparison grid as PNG (sRGB) or EXR (linear), by extension, atomically.

    Raises
    ------
    InputError
        A bad path (see :func:`check_grid_path`) or a failed write (a full disk...), naming
        the file; a file already there is left as it was then.
    """
    from harness.render.images import write_exr, write_png

    p = check_grid_path(path)
    try:
        p.parent.mkdir(parents=True, exist_ok=True)
        cleanup_file_leftovers(p)  # of killed runs
        with atomic_path(p) as tmp:
            if p.suffix.lower() == ".exr":
                write_exr(tmp, image)
            else:
                write_png(tmp, image)
    except OSError as err:
        raise output_error(p, err) from None
    return p
