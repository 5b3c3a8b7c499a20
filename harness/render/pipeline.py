"""Render sequences, turntables and comparison grids of animated meshes.

Everything renderer-specific is in :mod:`harness.render.mitsuba_backend`; this module
decides what to draw (parts, materials, colors, cameras) and writes the outputs:

* ``frames/frame_0000.exr`` (linear float RGBA) and ``.png`` (sRGB) per frame,
* ``sequence.mp4`` (H.264, yuv420p) and ``sequence.gif`` for sequences of several frames,
* ``turntable/view_0000.*`` and ``turntable.mp4`` for turntables,
* ``manifest.json``: scene description, variant and why, timings of set-up and frames.

Every image is written under a temporary name and renamed when complete
(:func:`harness.io.atomic.atomic_path`), so no half-written frame is ever visible under its
final name; :func:`harness.render.job.run_render` also publishes its whole folder at once.
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from harness.budget import check_allocation
from harness.io.atomic import atomic_path
from harness.render.colors import weight_colors
from harness.render.effects import attach_effects, extent_with_effects
from harness.render.mitsuba_backend import (
    FrameBuffers,
    MitsubaRenderer,
    RenderPart,
    single_part,
    split_by_groups,
)
from harness.render.scene import SceneSpec, camera_path, turntable_cameras
from smear import AnimatedMesh

log = logging.getLogger(__name__)
FloatArray = NDArray[np.float64]


def build_parts(
    F: NDArray[np.int64],
    n_vertices: int,
    spec: SceneSpec,
    *,
    anim: AnimatedMesh | None = None,
) -> list[RenderPart]:
    """Shapes to render for a mesh: one clay (or vertex-colored) shape, or, in ``gltf``
    mode, one shape per glTF material with its base color factor and texture."""
    mode = spec.material.mode
    if mode != "gltf":
        return [single_part(F, n_vertices, color=spec.material.color)]
    if anim is None or not anim.source.lower().endswith((".gltf", ".glb")):
        log.warning("material mode 'gltf' needs a glTF input; using clay")
        return [single_part(F, n_vertices, color=spec.material.color)]
    from harness.render.materials import read_gltf_materials

    materials = read_gltf_materials(anim.source)
    assert anim.part_ids is not None
    # parts sharing one Material object become one shape
    ids: dict[int, int] = {}
    material_of_part = np.array(
        [ids.setdefault(id(m), len(ids)) for m in materials], dtype=np.int64
    )
    unique = {ids[id(m)]: m for m in materials}
    groups = material_of_part[anim.part_ids]
    uv_all = anim.attributes.get("TEXCOORD_0")
    parts = []
    for name, verts, faces in split_by_groups(F, groups):
        g = int(name.removeprefix("group"))
        m = unique[g]
        tex = m.texture if uv_all is not None else None
        parts.append(
            RenderPart(
                name=m.name,
                vertices=verts,
                faces=faces,
                uv=None if tex is None else np.asarray(uv_all)[verts, :2],
                base_color=tuple(float(c) for c in m.base_color[:3]),  # type: ignore[arg-type]
                texture=tex,
                wrap=_wrap(m.wrap_s),
                filter=m.filter,
            )
        )
    return parts


def _wrap(mode: str) -> str:
    return {"repeat": "repeat", "mirror": "mirror", "clamp": "clamp"}.get(mode, "repeat")


#: Peak bytes per pixel of one frame while rendering (Mitsuba's film and wavefront, the
#: auxiliary pass, the denoiser, the tone-mapped copy): measured at about 860 B at
#: 2048x2048, 1 spp, denoised, llvm variant.
RENDER_BYTES_PER_PIXEL = 1024
#: Bytes per pixel of each image kept until the videos are written (float32 RGBA).
IMAGE_BYTES_PER_PIXEL = 16


@dataclass
class RenderResult:
    """Images rendered (``(H,W,4)`` float32 linear) and where they were written."""

    images: list[NDArray[np.float32]] = field(default_factory=list)
    files: list[str] = field(default_factory=list)
    timings: dict[str, Any] = field(default_factory=dict)
    variant: str = ""
    variant_reason: str = ""
    denoised: bool = False
    denoise_note: str = ""
    integrator: str = ""
    spp: int = 0
    adaptive_spp: list[int] = field(default_factory=list)
    adaptive_shares: list[float] = field(default_factory=list)
    adaptive_fraction: float = 0.0

    def render_info(self) -> dict[str, Any]:
        """What a manifest records about how the images were made."""
        return {
            "variant": self.variant,
            "variant_reason": self.variant_reason,
            "spp_used": self.spp,
            "adaptive_spp_used": list(self.adaptive_spp),
            "adaptive_shares": list(self.adaptive_shares),
            "adaptive_fraction": self.adaptive_fraction,
            "denoised": self.denoised,
            "denoiser": self.denoise_note,
            "integrator": self.integrator,
        }


def samples_text(info: dict[str, Any]) -> str:
    """``4 spp + 30 in the noisiest 5% of pixels and 12 in the next 15%`` (or ``16 spp``)
    from the sampling fields of a manifest (:meth:`RenderResult.render_info`)."""
    text = f"{info['spp_used']} spp"
    counts, shares = info.get("adaptive_spp_used") or [], info.get("adaptive_shares") or []
    tiers = zip(counts, shares, strict=True)
    for t, (k, share) in enumerate(tiers):
        where = "the noisiest" if t == 0 else "the next"
        text += (" + " if t == 0 else " and ") + f"{k} in {where} {share:.0%}"
        text += " of pixels" if t == 0 else ""
    return text


def render_frames(
    positions: FloatArray,
    F: NDArray[np.int64],
    *,
    spec: SceneSpec,
    anim: AnimatedMesh | None = None,
    weights: FloatArray | None = None,
    variant: str | None = None,
    progress: bool = False,
    turntable: int | None = None,
    on_frame: Callable[[int, FrameBuffers], None] | None = None,
    effects: Sequence[Any] | None = None,
    camera_frames: Sequence[int] | NDArray[np.int64] | None = None,
) -> RenderResult:
    """Render every frame of ``positions`` ``(S,n,3)`` (or a turntable of its first frame).

    Parameters
    ----------
    positions : (S,n,3) float array
    F : (m,3) int array
    spec : SceneSpec
    anim : AnimatedMesh, optional
        The input, for glTF materials and UVs.
    weights : (S,n) float array, optional
        Values painted as vertex colors in ``weights``/``beta`` material modes.
    variant : str, optional
    progress : bool
    turntable : int, optional
        Render this many views orbiting ``positions[0]`` instead of a sequence.
    on_frame : callable, optional
        Called as ``on_frame(k, buffers)`` after each image (e.g. to write an EXR with the
        raw beauty and the denoiser's guides as layers, without keeping them all).
    effects : list of harness.render.effects.EffectsFrame, optional
        Multiples and motion lines of each frame (one per frame of ``positions``), drawn
        over it (:mod:`harness.render.effects`); the camera frames them too.
    camera_frames : (S,) int array, optional
        The frame of ``anim`` each frame of ``positions`` shows (default ``0..S-1``): with
        ``[camera] path = "gltf"``, frame ``k`` is seen through the glTF camera of
        ``anim`` at frame ``camera_frames[k]``.
    """
    from harness.render.checks import check_render_geometry

    label = anim.source if anim is not None else "render input"
    check_render_geometry(label, positions, F)
    P = np.asarray(positions, dtype=np.float64)
    S, n, _ = P.shape
    W, H = spec.render.width, spec.render.height
    n_images = turntable or S
    check_allocation(  # before the renderer allocates its film
        label,
        f"rendering {n_images} image(s) of {W}x{H} pixels",
        float(W) * H * (RENDER_BYTES_PER_PIXEL + IMAGE_BYTES_PER_PIXEL * n_images),
        detail=f"{W * H} pixels x ({RENDER_BYTES_PER_PIXEL} bytes while rendering + "
        f"{IMAGE_BYTES_PER_PIXEL} bytes per image kept)",
    )
    mode = spec.material.mode
    colored = mode in ("weights", "beta")
    if colored and weights is None:
        raise ValueError(f"material mode {mode!r} needs per-vertex weights")
    parts = build_parts(F, n, spec, anim=anim)
    aspect = spec.render.width / spec.render.height
    fx_list = list(effects) if effects else None
    if fx_list is not None and len(fx_list) != S:
        raise ValueError(f"{len(fx_list)} effect frames for {S} frames")
    E = extent_with_effects(P, fx_list)
    if turntable:
        extent = E[0]
        cams = turntable_cameras(E[0], spec.camera, turntable, aspect=aspect)
        frames = [0] * turntable
    else:
        extent = E
        cams = camera_path(E, spec.camera, aspect=aspect, anim=anim, frame_index=camera_frames)
        frames = list(range(S))
    t0 = time.perf_counter()
    r = MitsubaRenderer(
        spec=spec, parts=parts, extent=extent, variant=variant, vertex_colors=colored
    )
    attach_effects(r, spec, fx_list, painted=colored)
    sampling = r.sampling_info()
    result = RenderResult(
        variant=r.choice.variant,
        variant_reason=r.choice.reason,
        denoised=r.denoised,
        denoise_note=r.denoise_note,
        integrator=r.integrator_note,
        spp=sampling["spp_used"],
        adaptive_spp=sampling["adaptive_spp_used"],
        adaptive_shares=sampling["adaptive_shares"],
        adaptive_fraction=sampling["adaptive_fraction"],
    )
    per_frame = []
    last = None
    for k, (f, cam) in enumerate(
        tqdm(
            list(zip(frames, cams, strict=True)),
            desc="rendering",
            unit="frame",
            disable=not progress,
            leave=False,
        )
    ):
        t = time.perf_counter()
        if f != last:
            r.set_positions(P[f])
            if colored:
                assert weights is not None
                r.set_colors(weight_colors(np.asarray(weights)[f], colormap=spec.material.colormap))
            last = f
        r.set_camera(cam)
        result.images.append(r.render(frame=k, effects=fx_list[f] if fx_list else None))
        if on_frame is not None:
            assert r.last is not None
            on_frame(k, r.last)
        per_frame.append(time.perf_counter() - t)
        log.debug("frame %d rendered in %.3f s", k, per_frame[-1])
    result.timings = {
        "setup": r.setup_seconds,
        "frames": per_frame,
        "render_only": [tm.render for tm in r.timings],
        "aux": [tm.aux for tm in r.timings],
        "denoise": [tm.denoise for tm in r.timings],
        **({"effects": [tm.effects for tm in r.timings]} if r.effects_pass is not None else {}),
        "total": time.perf_counter() - t0,
    }
    return result


def _number(numbers: Sequence[int] | None, k: int) -> int:
    return k if numbers is None else int(numbers[k])


class ExrWriter:
    """An ``on_frame`` callback of :func:`render_frames` writing ``stem_0000.exr`` as each
    frame is rendered: the shown image as the main RGBA, the raw beauty as layer ``raw`` and
    the denoiser's albedo and normal as layers ``albedo`` and ``normal``. The ``k``-th image
    is numbered ``numbers[k]`` (e.g. the source frames of ``--frames 30:32``: ``frame_0030``,
    ``frame_0031``), else ``k``. ``files`` lists what it wrote."""

    def __init__(
        self, out_dir: Path, *, stem: str = "frame", numbers: Sequence[int] | None = None
    ) -> None:
        self.out_dir, self.stem, self.numbers = out_dir, stem, numbers
        self.files: list[str] = []
        out_dir.mkdir(parents=True, exist_ok=True)

    def __call__(self, k: int, buffers: FrameBuffers) -> None:
        from harness.render.images import write_exr

        path = self.out_dir / f"{self.stem}_{_number(self.numbers, k):04d}.exr"
        with atomic_path(path) as tmp:
            write_exr(tmp, buffers.shown, layers=buffers.layers())
        self.files.append(str(path))


def write_images(
    result: RenderResult,
    out_dir: Path,
    *,
    stem: str = "frame",
    exr: bool = True,
    png: bool = True,
    numbers: Sequence[int] | None = None,
) -> list[str]:
    """Write each image as ``stem_0000.exr`` / ``.png`` into ``out_dir`` (each file under a
    temporary name, renamed when complete), the ``i``-th numbered ``numbers[i]`` (else
    ``i``)."""
    from harness.render.images import write_exr, write_png

    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    for i, img in enumerate(result.images):
        base = out_dir / f"{stem}_{_number(numbers, i):04d}"
        if exr:
            with atomic_path(base.with_suffix(".exr")) as tmp:
                write_exr(tmp, img)
            files.append(str(base.with_suffix(".exr")))
        if png:
            with atomic_path(base.with_suffix(".png")) as tmp:
                write_png(tmp, img, background=None)
            files.append(str(base.with_suffix(".png")))
    return files


def write_videos(
    images: Sequence[NDArray[np.float32]], stem: Path, *, fps: float, gif: bool = True
) -> list[str]:
    """``stem.mp4`` (and ``stem.gif``) of a sequence of images."""
    from harness.render.video import write_gif, write_mp4

    files = [str(stem.with_suffix(".mp4"))]
    write_mp4(stem.with_suffix(".mp4"), images, fps=fps)
    if gif:
        write_gif(stem.with_suffix(".gif"), images, fps=min(fps, 24.0))
        files.append(str(stem.with_suffix(".gif")))
    return files
