"""``smear bake``: smear an animation and write per-frame meshes, an NPZ and a manifest.

Output folder layout::

    OUT/
      frames/frame_0000.ply ...   stretched mesh per frame, input connectivity, with vertex
                                  properties ``delta`` (delta_bar, Eq. 4) and ``beta`` (Eq. 5)
      smear.npz                   positions (T,n,3) stretched, faces (m,3), weights (T,n)
                                  delta_bar, beta (T,n), plus delta_hat (T,n), frames (T,)
                                  source frame of each output frame, times (T,), fps
      multiples.npz               ghost copies (styles with a ``multiples`` op): positions
                                  (T,K,n,3), opacity (T,K,n), times (T,K,n), faces
      lines.npz                   motion lines (styles with a ``lines`` op): points, width,
                                  opacity, line_offsets, frame_offsets, seeds
                                  (:mod:`harness.io.effects_npz`)
      export/NAME.usdc .glb .pc2  with ``export``: the bake as USD, glTF 2.0 binary or a PC2
                                  point cache (:mod:`harness.workflows.export`), written
                                  after the manifest (which does not list them)
      manifest.json               resolved options and style, input checksum, versions,
                                  git commit, timings

The folder is written atomically (:func:`harness.io.atomic.staged_output`): everything goes
into a hidden staging folder, published only when the bake is complete (``manifest.json``
last), so a failed re-bake leaves the previous bake untouched and no partial new one; a lock
stops a second bake into the same folder. Other entries of the folder (e.g. a ``render/``
folder of ``smear render``) are kept.
"""

from __future__ import annotations

import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from harness.errors import InputError
from harness.io.atomic import staged_output
from harness.io.effects_npz import LINES_FILE, MULTIPLES_FILE, lines_arrays, multiples_arrays
from harness.io.load import source_checksum
from harness.io.manifest import base_manifest, write_json
from harness.io.npzwrite import save_npz
from harness.io.ply import write_ply, write_ply_sequence
from harness.styles import (
    StyleSpec,
    apply_style_effects,
    build_effects,
    build_style,
    check_beta,
    default_style_spec,
    style_errors,
)
from smear import AnimatedMesh, SmearResult, compute_weights, smear_animation
from smear.camera import to_camera_space
from smear.pipeline import result_to_world


@dataclass(frozen=True)
class BakeResult:
    """What :func:`bake` wrote and how long each stage took (seconds)."""

    out_dir: Path
    result: SmearResult
    timings: dict[str, float] = field(default_factory=dict)
    files: tuple[str, ...] = ()


def bake(
    anim: AnimatedMesh,
    out_dir: str | os.PathLike[str],
    *,
    style: StyleSpec | None = None,
    write_frames: bool = True,
    binary: bool = True,
    progress: bool = False,
    load_seconds: float | None = None,
    extra: dict[str, Any] | None = None,
    scene: Any = None,
    export: tuple[str, ...] = (),
) -> BakeResult:
    """Smear ``anim`` with ``style`` and write the results into ``out_dir``.

    Parameters
    ----------
    anim : AnimatedMesh
    out_dir : path
        Created if needed. A previous bake there is replaced only when this one is complete
        (its ``frames/``, ``smear.npz`` and ``manifest.json``; other entries are kept); a
        failure leaves it as it was.
    style : StyleSpec, optional
        Weight options and stylization chain (default: paper defaults, identity style).
    write_frames : bool
        Write one PLY per frame (``frames/``).
    binary : bool
        Binary (default) or ASCII PLY.
    progress : bool
        Show a progress bar while writing frames.
    load_seconds : float, optional
        Time spent loading the input, recorded in the manifest.
    extra : dict, optional
        More fields for the manifest (e.g. the command-line options).
    scene : harness.render.scene.SceneSpec, optional
        Whose camera (``fixed``, ``follow``, or the input's glTF camera with ``gltf``) a
        style with ``camera_space`` smears in (default: the studio scene's).
    export : tuple of str
        Interchange formats (``usd``, ``gltf``, ``pc2``) also written, into ``export/``
        (:mod:`harness.workflows.export`); timed as ``export_<format>``.

    Returns
    -------
    BakeResult

    Raises
    ------
    InputError
        The folder cannot be written (a file in the way, a full disk...), is in use by
        another run, or holds the output of another command.
    """
    out = Path(out_dir)
    with staged_output(out, owned=BAKE_OUTPUTS, command="bake") as stage:
        spec = style or default_style_spec()
        camera = None
        if spec.weights.camera_space:
            from harness.render.camera_space import scene_camera

            camera, path = scene_camera(anim, scene)
            info = {"path": path}
            if path == "gltf" and scene is not None:
                from harness.render.scene import gltf_camera

                info["node"] = gltf_camera(anim, scene.camera)[0]
            extra = {**(extra or {}), "camera_space": info}
        # A writer thread overlaps what does not need the main one: the input's checksum
        # while the weights are computed, smear.npz while the PLY files are written
        # (hashing, CRCs and file writes release the GIL).
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="bake-writer") as writer:
            res, timings, files = _bake_into(
                anim,
                stage,
                writer,
                camera=camera,
                spec=spec,
                write_frames=write_frames,
                binary=binary,
                progress=progress,
                load_seconds=load_seconds,
                extra=extra,
            )
        if export:
            from harness.io.export.source import export_data
            from harness.workflows.export import default_path, export_bake

            data = export_data(
                anim,
                positions=res.positions,
                delta=res.delta_bar[res.frames],
                beta=res.beta,
                multiples=res.multiples,
                lines=res.lines,
            )
            for fmt in export:
                path = default_path(stage / "export", data.name, fmt)
                summary = export_bake(stage, fmt, path, data=data)
                timings[f"export_{fmt}"] = summary["write_seconds"]
                files.append(f"export/{path.name}")
    return BakeResult(out_dir=out, result=res, timings=timings, files=(*files, "manifest.json"))


#: The entries of a bake folder (replaced by a re-bake; anything else there is kept).
BAKE_OUTPUTS = ("frames", "smear.npz", "multiples.npz", "lines.npz", "export", "manifest.json")


def _write_smear_npz(out: Path, res: SmearResult, anim: AnimatedMesh) -> float:
    """Write ``smear.npz`` (the smeared result of ``anim``) into ``out``; the seconds."""
    identity = bool(np.array_equal(res.frames, np.arange(res.delta_bar.shape[0])))
    arrays = {
        "positions": res.positions,
        "faces": anim.F,
        "weights": res.delta_bar if identity else res.delta_bar[res.frames],
        "beta": res.beta,
        "delta_hat": res.delta_hat if identity else res.delta_hat[res.frames],
        "frames": res.frames,
        "times": anim.times,
        "fps": np.float64(anim.fps),
    }
    return _write_npz(out / "smear.npz", arrays)


def _write_npz(path: Path, arrays: dict[str, Any]) -> float:
    """Write ``arrays`` as the NPZ file ``path``; the seconds it took."""
    t0 = time.perf_counter()
    save_npz(path, arrays)
    return time.perf_counter() - t0


def _bake_into(
    anim: AnimatedMesh,
    out: Path,
    writer: ThreadPoolExecutor,
    *,
    spec: StyleSpec,
    write_frames: bool,
    binary: bool,
    progress: bool,
    load_seconds: float | None,
    extra: dict[str, Any] | None,
    camera: NDArray[np.float64] | None = None,
) -> tuple[SmearResult, dict[str, float], list[str]]:
    """The work of :func:`bake`, written into the (staging) folder ``out``; ``writer``
    takes the checksum and ``smear.npz``."""
    checksum = writer.submit(source_checksum, anim)
    timings: dict[str, float] = {}
    if load_seconds is not None:
        timings["load"] = load_seconds
    world_anim = anim
    if camera is not None:  # camera-space smears: computed in the camera's frame
        anim = to_camera_space(anim, camera)

    t0 = time.perf_counter()
    weights = compute_weights(anim, spec.weights)
    timings["weights"] = time.perf_counter() - t0
    t0 = time.perf_counter()
    effects = build_effects(spec)
    with style_errors(spec):  # errors of the style name its file
        res = smear_animation(
            anim,
            weights=spec.weights,
            style=build_style(spec, anim),
            precomputed=weights,
            effects=replace(effects, multiples=None, lines=None),
        )
    check_beta(spec, res.beta)
    if not np.isfinite(res.positions).all():
        raise InputError(
            anim.source,
            f"smearing with style {spec.name!r} ({spec.source}) gave NaN or infinite "
            "positions (an input of absurd scale, or a style's factors too large)",
        )
    timings["stylize_stretch"] = time.perf_counter() - t0
    # smear.npz is written by the writer thread while this one computes the effects (in
    # world space; in camera space it waits for the mapping back) and writes the PLYs
    npz_done = None if camera is not None else writer.submit(_write_smear_npz, out, res, anim)
    if effects.any:
        res = apply_style_effects(anim, spec, effects, res, timings)
    if camera is not None:  # back to world space, each frame with its camera
        res = result_to_world(res, camera)
        anim = world_anim
        npz_done = writer.submit(_write_smear_npz, out, res, anim)
    multiples_res, lines_res = res.multiples, res.lines

    t0 = time.perf_counter()
    identity = bool(np.array_equal(res.frames, np.arange(res.delta_bar.shape[0])))
    delta_out = res.delta_bar if identity else res.delta_bar[res.frames]
    # then the effects' files, also while this thread writes the PLY files
    effect_files = [
        (name, writer.submit(_write_npz, out / name, arrays))
        for name, arrays in (
            (MULTIPLES_FILE, multiples_arrays(multiples_res, anim.F) if multiples_res else None),
            (LINES_FILE, lines_arrays(lines_res) if lines_res else None),
        )
        if arrays is not None
    ]
    files: list[str] = []
    if write_frames:
        frame_dir = out / "frames"
        frame_dir.mkdir(exist_ok=True)
        names = [f"frame_{f:04d}.ply" for f in range(anim.n_frames)]
        props = {"delta": delta_out, "beta": res.beta}
        if binary:
            with tqdm(
                total=len(names),
                desc="writing frames",
                unit="frame",
                disable=not progress,
                leave=False,
            ) as bar:
                write_ply_sequence(
                    [frame_dir / name for name in names],
                    res.positions,
                    anim.F,
                    vertex_properties=props,
                    on_frame=bar.update,
                )
        else:
            for f, name in enumerate(tqdm(names, desc="writing frames", disable=not progress)):
                write_ply(
                    frame_dir / name,
                    res.positions[f],
                    anim.F,
                    vertex_properties={k: a[f] for k, a in props.items()},
                    binary=False,
                )
        files.extend(f"frames/{name}" for name in names)
    npz_done.result()  # the writer thread's smear.npz (its errors are raised here)
    files.append("smear.npz")
    timings["write"] = time.perf_counter() - t0
    for name, done in effect_files:  # seconds of each file on the writer thread
        timings[f"write_{name.split('.')[0]}"] = done.result()
        files.append(name)
    effect_stats: dict[str, Any] = {}
    if multiples_res is not None:
        op = multiples_res.opacity
        effect_stats["multiples"] = {
            "copies": int(op.shape[1]),
            "copies_drawn": int((op > 0).any(axis=2).sum()),
            "max_opacity": float(op.max()) if op.size else 0.0,
        }
    if lines_res is not None:
        seg = np.linalg.norm(np.diff(lines_res.points, axis=0), axis=1)
        inner = np.ones(seg.size, dtype=bool)
        inner[lines_res.line_offsets[1:-1] - 1] = False  # no segment across two lines
        effect_stats["lines"] = {
            "seeds": int(lines_res.seed_faces.size),
            "lines": int(lines_res.line_offsets.size - 1),
            "points": int(lines_res.points.shape[0]),
            "total_length": float(seg[inner].sum()) if seg.size else 0.0,
        }

    manifest = base_manifest("bake")
    manifest.update(
        {
            "input": {
                "source": anim.source,
                "sha256": checksum.result(),
                "clip": anim.clip,
                "fps": anim.fps,
                "frames": anim.n_frames,
                "vertices": anim.n_vertices,
                "faces": anim.n_faces,
                "bones": anim.n_bones,
                "first_time": float(anim.times[0]),
            },
            "style": spec.to_dict(),
            "effects": {"elongate": spec.elongate, **effect_stats},
            "outputs": files,
            "timings_s": timings,
            "stats": {
                "delta_bar_range": [float(res.delta_bar.min()), float(res.delta_bar.max())],
                "beta_range": [float(res.beta.min()), float(res.beta.max())],
                "max_displacement": _max_displacement(res.positions, anim.X, res.frames),
            },
        }
    )
    if extra:
        manifest["options"] = extra
    write_json(out / "manifest.json", manifest)
    return res, timings, files


def _max_displacement(P: NDArray[np.float64], X: NDArray[np.float64], frames: Any) -> float:
    """Largest distance between a smeared vertex and its input position (chunks of frames,
    no full-size temporary)."""
    best = 0.0
    T = P.shape[0]
    step = max(1, (1 << 22) // max(1, 24 * P.shape[1]))
    for t0 in range(0, T, step):
        d = P[t0 : t0 + step] - X[np.asarray(frames)[t0 : t0 + step]]
        best = max(best, float(np.einsum("tnc,tnc->tn", d, d).max(initial=0.0)))
    return float(np.sqrt(best))
