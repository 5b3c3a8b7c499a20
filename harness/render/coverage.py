"""How much of the image each smear effect covers, without path tracing the frame.

:func:`effect_coverage` renders only the effect layers of :mod:`harness.render.effects`
(one AOV pass per ghost copy and one for the frame's lines, ``aux_spp`` samples) at a
small resolution with the camera a sequence render would use (the scene's camera framing
every frame, effects included). The subject itself is never rendered, so the coverage is
measured before occlusion, like ``FrameBuffers.effects`` of a full render: the mean over
the image's pixels of the effect's combined alpha ``1 - prod_k (1 - alpha_k)`` over its
layers (a layer's alpha is the mean over the pixel's samples of the opacity hit, 0 for a
miss), i.e. the fraction of the image the effect covers, partly transparent marks
counting in proportion to their opacity.
"""

from __future__ import annotations

import time
from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

#: Side in pixels of the square coverage image by default.
COVERAGE_SIZE = 128


@dataclass
class CoverageResult:
    """Coverage of the effects at the frames asked for.

    Attributes
    ----------
    frames : list of int
    per_frame : list of dict
        One per frame: ``multiples_coverage`` and/or ``lines_coverage`` (fractions of the
        image in [0, 1], only for the effects present in ``effects``), ``copies_drawn``,
        ``multiples_s`` and ``lines_s`` (seconds drawing each effect).
    setup_s : float
        Seconds building the scenes.
    seconds : dict
        Per-effect seconds summed over the frames: ``multiples``, ``lines``.
    """

    frames: list[int] = field(default_factory=list)
    per_frame: list[dict[str, float]] = field(default_factory=list)
    setup_s: float = 0.0
    seconds: dict[str, float] = field(default_factory=dict)


def coverage_spec(size: int = COVERAGE_SIZE, *, seed: int = 0, base: Any = None) -> Any:
    """The scene of a coverage pass: ``base`` (default :class:`SceneSpec()`) at
    ``size`` x ``size`` pixels, 1 sample, no denoising."""
    from harness.render.scene import SceneSpec

    spec = base if base is not None else SceneSpec()
    return spec.replace(
        render={
            "width": int(size),
            "height": int(size),
            "spp": 1,
            "adaptive_spp": 0,  # one sample: no second pass
            "aux_spp": 1,
            "denoise": False,
            "seed": int(seed),
        }
    )


def effect_coverage(
    positions: NDArray[np.float64],
    F: NDArray[np.int64],
    multiples: Any,
    lines: Any,
    *,
    frames: Sequence[int] | None = None,
    size: int = COVERAGE_SIZE,
    seed: int = 0,
    spec: Any = None,
    anim: Any = None,
    variant: str | None = None,
) -> CoverageResult:
    """Image coverage of the multiples and motion lines of every frame of ``frames``.

    Parameters
    ----------
    positions : (T,n,3) float array
        The shown surface of each output frame (it places the camera, with the effects).
    F : (m,3) int array
    multiples, lines : MultiplesResult or LinesResult or None
        The effects (:mod:`smear.effects`, or read from ``multiples.npz`` / ``lines.npz``);
        an effect that is None gets no coverage key.
    frames : sequence of int, optional
        Output frames to measure (default: all).
    size : int
        Side of the square image in pixels.
    seed : int
    spec : SceneSpec, optional
        Scene whose camera (and parts) are used; its render settings are replaced by
        :func:`coverage_spec`.
    anim : AnimatedMesh, optional
        The input, for glTF parts.
    variant : str, optional
        Mitsuba variant (default: the renderer's choice).

    Returns
    -------
    CoverageResult
        A frame whose effects draw nothing (a still input: transparent ghosts, no line)
        has coverage 0 without any pass being rendered.
    """
    from harness.render.effects import attach_effects, effect_frames, extent_with_effects
    from harness.render.mitsuba_backend import MitsubaRenderer
    from harness.render.pipeline import build_parts
    from harness.render.scene import camera_path

    P = np.asarray(positions, dtype=np.float64)
    T, n, _ = P.shape
    todo = list(range(T)) if frames is None else [int(f) for f in frames]
    out = CoverageResult(frames=todo, seconds={})
    keys = [k for k, e in (("multiples", multiples), ("lines", lines)) if e is not None]
    for k in keys:
        out.seconds[k] = 0.0
    zero = {f"{k}_coverage": 0.0 for k in keys}
    fx = effect_frames(multiples, lines, np.arange(T))
    if fx is None:
        out.per_frame = [{} for _ in todo]
        return out
    t0 = time.perf_counter()
    rspec = coverage_spec(size, seed=seed, base=spec)
    E = extent_with_effects(P, fx)
    cams = camera_path(E, rspec.camera, aspect=1.0)
    r = MitsubaRenderer(
        spec=rspec, parts=build_parts(F, n, rspec, anim=anim), extent=E, variant=variant
    )
    attach_effects(r, rspec, fx, painted=False)
    out.setup_s = time.perf_counter() - t0
    fx_pass = r.effects_pass
    for f in todo:
        stats = dict(zero)
        if fx_pass is not None:
            r.set_camera(cams[f])
            fx_pass.layers(fx[f], seed=int(seed), spp=1)
            stats |= fx_pass.stats
        for k in keys:
            out.seconds[k] += float(stats.get(f"{k}_s", 0.0))
        out.per_frame.append(stats)
    return out
