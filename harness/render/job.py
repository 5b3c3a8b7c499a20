"""``smear render``: render a bake folder, an input animation or a mesh sequence.

Output folder::

    OUT/frames/frame_0000.exr/.png   one per frame (sequence), numbered by the source frame
                                     (--frames 30:32: frame_0030, frame_0031): linear EXR
                                     (RGBA as shown, denoised; layers raw.*, albedo.*,
                                     normal.*) + sRGB PNG
    OUT/sequence.mp4, sequence.gif   when several frames are rendered
    OUT/turntable/view_0000.exr/.png  with --turntable N, and turntable.mp4/.gif
    OUT/manifest.json                scene description, variant and why, timings, source

The folder is written atomically (:func:`harness.io.atomic.staged_output`): a failed render
leaves the previous render of the folder untouched and no partial new one.
"""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError
from harness.io.atomic import staged_output
from harness.io.effects_npz import LINES_FILE, MULTIPLES_FILE, read_lines, read_multiples
from harness.io.load import load_animation
from harness.io.manifest import base_manifest, write_json
from harness.render.effects import effect_frames
from harness.render.pipeline import ExrWriter, render_frames, write_images, write_videos
from harness.render.scene import SceneSpec
from harness.validate import Where, check_clip, parse_frames, show
from smear import AnimatedMesh, LinesResult, MultiplesResult, compute_weights


@dataclass
class RenderSource:
    """What to render: positions per frame, faces, optional weights, the input mesh."""

    positions: NDArray[np.float64]
    faces: NDArray[np.int64]
    fps: float
    label: str
    delta: NDArray[np.float64] | None = None
    beta: NDArray[np.float64] | None = None
    anim: AnimatedMesh | None = None
    multiples: MultiplesResult | None = None
    lines: LinesResult | None = None

    @property
    def effects(self) -> tuple[str, ...]:
        """The effects this source holds besides elongation."""
        return tuple(name for name in ("multiples", "lines") if getattr(self, name) is not None)


def open_source(
    source: str | Path,
    *,
    original: bool = False,
    clip: str | int | None = None,
    effects: tuple[str, ...] = ("multiples", "lines"),
) -> RenderSource:
    """A bake folder (``smear.npz`` + ``manifest.json``) or any input of
    :func:`harness.io.load.load_animation`. With ``original``, a bake folder renders its input
    animation instead of the smeared one. ``effects`` says which of the bake's
    ``multiples.npz`` and ``lines.npz`` are read (checked by :mod:`harness.io.effects_npz`).
    """
    p = Path(source)
    npz = p / "smear.npz"
    if p.is_dir() and npz.is_file():
        if not (p / "manifest.json").is_file():
            raise InputError(
                p, "incomplete bake folder: smear.npz without manifest.json (bake it again)"
            )
        manifest = _read_manifest(p)
        src, clip, fps, frames = _bake_input(p / "manifest.json", manifest)
        anim = None
        if src and (src.startswith("builtin:") or Path(src).exists()):
            anim = load_animation(
                src,
                clip=clip if src.lower().endswith((".gltf", ".glb")) else None,
                fps=fps,
                frames=frames,
            )
        arrays = _read_bake(npz)
        if original:
            if anim is None:
                raise InputError(p, f"the bake's input {src!r} is not available to render")
            return RenderSource(anim.X, anim.F, anim.fps, f"{src} (original)", anim=anim)
        T, n = arrays["positions"].shape[:2]
        mult = lines = None
        if "multiples" in effects and (p / MULTIPLES_FILE).is_file():
            mult = read_multiples(p / MULTIPLES_FILE, n_frames=T, n_vertices=n)
        if "lines" in effects and (p / LINES_FILE).is_file():
            lines = read_lines(p / LINES_FILE, n_frames=T)
        return RenderSource(
            positions=arrays["positions"],
            faces=arrays["faces"],
            fps=float(arrays.get("fps", 24.0)),
            label=str(p),
            delta=arrays.get("weights"),
            beta=arrays.get("beta"),
            anim=anim,
            multiples=mult,
            lines=lines,
        )
    anim = load_animation(source, clip=clip)
    return RenderSource(anim.X, anim.F, anim.fps, anim.source, anim=anim)


def _read_bake(npz: Path) -> dict[str, NDArray[Any]]:
    """The arrays of a bake's ``smear.npz``, checked: ``positions`` (T,n,3) finite,
    ``faces`` (m,3) integers in ``[0, n)``, ``weights``/``beta`` (T,n) finite, ``fps`` one
    positive number (:func:`harness.render.checks.check_render_geometry`)."""
    from harness.io.npzcache import read_npz_arrays
    from harness.render.checks import check_render_geometry

    arrays = read_npz_arrays(npz)
    for key in ("positions", "faces"):
        if key not in arrays:
            raise InputError(npz, f"missing key {key!r}")
    P = arrays["positions"]
    if P.ndim != 3 or P.shape[2] != 3 or P.dtype.kind not in "fiu" or P.shape[0] == 0:
        raise InputError(npz, f"'positions' has shape {P.shape} ({P.dtype}), expected (T,n,3)")
    check_render_geometry(npz, P, arrays["faces"])
    for key in ("weights", "beta"):
        a = arrays.get(key)
        if a is None:
            continue
        if a.shape != P.shape[:2] or a.dtype.kind not in "fiu":
            raise InputError(npz, f"{key!r} has shape {a.shape}, expected {P.shape[:2]}")
        if not np.isfinite(a).all():
            raise InputError(npz, f"{key!r} holds NaN or infinite values")
    fps = np.asarray(arrays.get("fps", 24.0))
    if fps.size != 1 or fps.dtype.kind not in "fiu" or not (np.isfinite(fps).all() and fps > 0):
        raise InputError(npz, f"'fps' must be one positive number, got {fps.ravel()[:3]}")
    return arrays


def _read_manifest(folder: Path) -> dict[str, Any]:
    m = folder / "manifest.json"
    if not m.is_file():
        return {}
    try:
        data = json.loads(m.read_text())
    except (OSError, ValueError) as err:
        raise InputError(m, f"invalid manifest: {err}") from None
    if not isinstance(data, dict):
        raise InputError(m, f"invalid manifest: expected a JSON object, got {show(data)}")
    return data


def _bake_input(
    manifest_path: Path, manifest: dict[str, Any]
) -> tuple[str | None, str | int | None, float | None, tuple[int | None, int | None] | None]:
    """The input a bake was made from, as its ``manifest.json`` records it: ``input.source``,
    ``input.clip``, ``input.fps`` and ``options.frames``, each read with the shared
    readers of :mod:`harness.validate` (a value of the wrong type, e.g. ``options.frames =
    12``, is an :class:`InputError` naming the manifest and the key)."""
    path = str(manifest_path)
    top = Where(path)
    inp = top.get_table(manifest, "input", {})
    options = top.get_table(manifest, "options", {})
    w = Where(path, "input")
    src = w.get_str(inp, "source", None) if inp.get("source") is not None else None
    clip = check_clip(inp["clip"], path, w.key("clip")) if inp.get("clip") is not None else None
    fps = w.get_float(inp, "fps", None, gt=0.0) if inp.get("fps") is not None else None
    raw = options.get("frames")
    frames = parse_frames(raw, path, "options.frames") if raw not in (None, "") else None
    return src, clip, fps, frames


def run_render(
    src: RenderSource,
    out_dir: str | Path,
    *,
    scene: SceneSpec,
    frames: tuple[int | None, int | None] | None = None,
    turntable: int | None = None,
    turntable_frame: int | None = None,
    variant: str | None = None,
    video: bool = True,
    progress: bool = False,
) -> dict[str, Any]:
    """Render a sequence (or a turntable) of ``src`` into ``out_dir``; return the manifest.

    The folder is published only when every image, video and the manifest are written (see
    :func:`harness.io.atomic.staged_output`); its earlier render is replaced then.
    """
    S = src.positions.shape[0]
    idx = np.arange(S)[slice(*frames)] if frames else np.arange(S)
    if idx.size == 0:
        raise InputError(src.label, f"frames {frames} select nothing of {S} frames")
    mode = scene.material.mode
    values = None
    if mode in ("weights", "beta"):
        values = src.delta if mode == "weights" else src.beta
        if values is None:
            if mode == "beta" or src.anim is None:
                raise InputError(src.label, f"no {mode} to paint: render a bake folder")
            values = compute_weights(src.anim).delta_bar
    f = int(idx[len(idx) // 2] if turntable_frame is None else turntable_frame)
    if turntable and not 0 <= f < S:
        raise InputError(src.label, f"turntable frame {f} outside [0, {S})")
    with staged_output(out_dir, owned=RENDER_OUTPUTS, command="render") as out:
        return _render_into(
            src,
            out,
            scene=scene,
            idx=idx,
            values=values,
            turntable=turntable,
            turntable_frame=f,
            variant=variant,
            video=video,
            progress=progress,
        )


#: The entries of a render folder (replaced by a re-render; anything else there is kept).
RENDER_OUTPUTS = (
    "frames",
    "sequence.mp4",
    "sequence.gif",
    "turntable",
    "turntable.mp4",
    "turntable.gif",
    "manifest.json",
)


def _render_into(
    src: RenderSource,
    out: Path,
    *,
    scene: SceneSpec,
    idx: NDArray[np.int64],
    values: NDArray[np.float64] | None,
    turntable: int | None,
    turntable_frame: int,
    variant: str | None,
    video: bool,
    progress: bool,
) -> dict[str, Any]:
    """The work of :func:`run_render`, written into the (staging) folder ``out``."""
    t0 = time.perf_counter()
    files: list[str] = []
    what: dict[str, Any]
    if turntable:
        f = turntable_frame
        res = render_frames(
            src.positions[f : f + 1],
            src.faces,
            spec=scene,
            anim=src.anim,
            weights=None if values is None else values[f : f + 1],
            variant=variant,
            progress=progress,
            turntable=turntable,
            on_frame=(exrs := ExrWriter(out / "turntable", stem="view")),
            effects=effect_frames(src.multiples, src.lines, [f]),
        )
        files += exrs.files + write_images(res, out / "turntable", stem="view", exr=False)
        if video and turntable > 1:
            files += write_videos(res.images, out / "turntable", fps=min(src.fps, 24.0))
        what = {"turntable_views": turntable, "turntable_frame": f}
    else:
        res = render_frames(
            src.positions[idx],
            src.faces,
            spec=scene,
            anim=src.anim,
            weights=None if values is None else values[idx],
            variant=variant,
            progress=progress,
            # files named by their source frame (--frames 30:32: frame_0030, frame_0031)
            on_frame=(exrs := ExrWriter(out / "frames", stem="frame", numbers=idx)),
            effects=effect_frames(src.multiples, src.lines, idx),
            camera_frames=idx,
        )
        files += exrs.files + write_images(
            res, out / "frames", stem="frame", exr=False, numbers=idx
        )
        if video and idx.size > 1:
            files += write_videos(res.images, out / "sequence", fps=src.fps)
        what = {"frames": [int(i) for i in idx]}
    manifest = base_manifest("render")
    manifest.update(
        {
            "source": src.label,
            "effects": list(src.effects),
            **res.render_info(),
            "scene": scene.to_dict(),
            **what,
            "outputs": [str(Path(f).relative_to(out)) for f in files],
            "timings_s": {**res.timings, "wall": time.perf_counter() - t0},
        }
    )
    write_json(out / "manifest.json", manifest)
    return manifest
