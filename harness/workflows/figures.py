"""``smear figures``: the paper's figures from configs in ``experiments/figures/``.

A figure config (TOML) states what the paper's figure shows, its input, the frame, the
scene, and its panels; each panel shows one thing:

=================  ==========================================================================
``show``           what the panel renders
=================  ==========================================================================
``original``       the input mesh at the frame
``smear``          the smeared mesh (the panel's style)
``weights``        delta_bar painted on the input mesh (white +1, black -1)
``smear_weights``  delta_bar painted on the smeared mesh
``planes``         the input mesh with the secant plane of every body part (blue, Fig. 3a)
``swept``          the swept-volume baseline (libigl) of the frame with its neighbours
``painted``        the painted weights (``paint``) shown black (0) to white (1)
=================  ==========================================================================

Styles are inline tables in the style-file format (``[panels.style]`` with ``weights`` and
``ops``). ``paint = { axis = "y", low = 0.0, high = 1.0 }`` creates painted weights (a ramp
over the mesh's extent along an axis) available to styles as the vertex attribute
``_PAINT``. With ``video = true`` every panel is also rendered over the frame range and the
grid is written as an MP4.
"""

from __future__ import annotations

import dataclasses
import json
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError, read_toml
from harness.io.load import load_animation, parse_frame_range
from harness.render.scene import SceneSpec, parse_scene
from harness.styles import StyleSpec, build_style, parse_style
from smear import AnimatedMesh, SmearResult, compute_weights, smear_animation

FIGURE_DIR = Path(__file__).resolve().parents[2] / "experiments" / "figures"
_SHOWS = ("original", "smear", "weights", "smear_weights", "planes", "swept", "painted")
_TOP = {
    "name",
    "title",
    "paper",
    "input",
    "clip",
    "frames",
    "frame",
    "columns",
    "scene",
    "panels",
    "video",
    "paint",
    "quick",
    "swept_grid",
}
_PANEL = {"label", "show", "style"}


@dataclass(frozen=True)
class PanelSpec:
    label: str
    show: str
    style: dict[str, Any] = field(default_factory=dict)


@dataclass(frozen=True)
class FigureSpec:
    name: str
    title: str
    paper: str
    input: str
    clip: str | None
    frames: tuple[int | None, int | None] | None
    frame: float
    columns: int | None
    scene: SceneSpec
    quick_scene: SceneSpec
    panels: tuple[PanelSpec, ...]
    video: bool
    paint: dict[str, Any] | None
    swept_grid: int
    source: str


def load_figure(path: str | Path) -> FigureSpec:
    """Read a figure config; errors name the file and the key."""
    p = Path(path)
    data = read_toml(p, what="figure config")
    for key in data:
        if key not in _TOP:
            raise InputError(p, f"unknown key {key!r} (allowed: {', '.join(sorted(_TOP))})")
    for key in ("name", "title", "paper", "input", "panels"):
        if key not in data:
            raise InputError(p, f"missing key {key!r}")
    panels = []
    for i, t in enumerate(data["panels"]):
        for key in t:
            if key not in _PANEL:
                raise InputError(p, f"unknown key {key!r} in panels[{i}]")
        show = t.get("show", "smear")
        if show not in _SHOWS:
            raise InputError(p, f"panels[{i}]: show must be one of {_SHOWS}, got {show!r}")
        style = dict(t.get("style", {}))
        parse_style({k: v for k, v in style.items()}, source=f"{p} (panels[{i}].style)")
        panels.append(PanelSpec(label=str(t.get("label", show)), show=show, style=style))
    scene = parse_scene(data.get("scene", {}), source=str(p))
    quick = data.get("quick", {})
    quick_scene = scene.replace(
        render={"width": 96, "height": 96, "spp": 4} | quick.get("render", {})
    )
    src = str(data["input"])
    if not src.startswith("builtin:"):
        src = str((p.parent / src).resolve()) if not Path(src).is_absolute() else src
    return FigureSpec(
        name=str(data["name"]),
        title=str(data["title"]),
        paper=str(data["paper"]),
        input=src,
        clip=data.get("clip"),
        frames=parse_frame_range(data["frames"]) if data.get("frames") else None,
        frame=float(data.get("frame", 0.5)),
        columns=data.get("columns"),
        scene=scene,
        quick_scene=quick_scene,
        panels=tuple(panels),
        video=bool(data.get("video", False)),
        paint=data.get("paint"),
        swept_grid=int(data.get("swept_grid", 96)),
        source=str(p),
    )


def painted_ramp(
    anim: AnimatedMesh, *, axis: str = "y", low: float = 0.0, high: float = 1.0
) -> NDArray[np.float64]:
    """Per-vertex weights ramping from ``low`` to ``high`` along an axis of the rest pose."""
    a = {"x": 0, "y": 1, "z": 2}[axis]
    c = anim.rest[:, a]
    t = (c - c.min()) / max(float(np.ptp(c)), 1e-12)
    return np.asarray(low + (high - low) * t, dtype=np.float64)


def secant_plane_quads(
    anim: AnimatedMesh, frame: int, *, bone_axis: bool = True
) -> tuple[NDArray[np.float64], NDArray[np.int64]]:
    """Quads showing the secant plane of every body part at ``frame`` (paper Fig. 3a).

    Each quad lies in the plane of Eq. (1)-(2), is centred on the body part's centroid
    projected on the plane, spans the bone axis (or any in-plane direction) and the body
    part's extent. Body parts whose plane is undefined (still, collinear) get none.
    """
    from smear.weights import EPS, dense_groups, secant_planes

    X = anim.X
    if anim.skin is None or anim.skeleton is None:
        groups = dense_groups(None, None, n_vertices=anim.n_vertices, n_groups=1)
        heads = tails = None
    else:
        groups = dense_groups(
            anim.skin.indices, anim.skin.weights, n_vertices=anim.n_vertices, n_groups=anim.n_bones
        )
        heads, tails = anim.skeleton.heads, anim.skeleton.tails
    used = np.flatnonzero(groups.mask.any(axis=0))
    C = np.matmul(groups.centroid_weights[used], X)
    planes = secant_planes(
        C,
        heads=None if heads is None else heads[:, used],
        tails=None if tails is None else tails[:, used],
        bone_axis=bone_axis,
    )
    verts, faces = [], []
    for k, g in enumerate(used):
        n = planes.normals[frame, k]
        if np.linalg.norm(n) < 0.5:
            continue
        c = C[frame, k] - (C[frame, k] @ n - planes.offsets[frame, k]) * n
        if heads is not None and bone_axis:
            b = tails[frame, g] - heads[frame, g]
            u = b - (b @ n) * n
        else:
            u = np.cross(n, [0.0, 1.0, 0.0])
            if np.linalg.norm(u) < EPS:
                u = np.cross(n, [1.0, 0.0, 0.0])
        u = u / np.linalg.norm(u)
        w = np.cross(n, u)
        P = X[frame, groups.mask[:, g]] - c
        su = max(float(np.abs(P @ u).max()) * 1.15, 1e-3)
        sw = max(float(np.abs(P @ w).max()) * 1.6, 1e-3)
        base = len(verts) * 4
        verts.append(
            [c - su * u - sw * w, c + su * u - sw * w, c + su * u + sw * w, c - su * u + sw * w]
        )
        faces += [[base, base + 1, base + 2], [base, base + 2, base + 3]]
    if not verts:
        return np.zeros((0, 3)), np.zeros((0, 3), dtype=np.int64)
    return np.asarray(verts, dtype=np.float64).reshape(-1, 3), np.asarray(faces, dtype=np.int64)


@dataclass
class FigureResult:
    name: str
    image: Path
    video: Path | None
    seconds: float
    panels: int


class _Figure:
    """Computes and renders one figure."""

    def __init__(
        self, spec: FigureSpec, *, quick: bool, quality: str = "default", denoise: bool = True
    ) -> None:
        from harness.render.quality import apply_quality

        self.spec = spec
        self.quick = quick
        scene = spec.quick_scene if quick else apply_quality(spec.scene, quality, figure=True)
        self.scene = scene if denoise else scene.replace(render={"denoise": False})
        frames = spec.frames
        anim = load_animation(spec.input, clip=spec.clip, frames=frames)
        if quick and anim.n_frames > 16:  # fewer frames around the shown one
            f = self._frame_index(anim.n_frames)
            lo = max(0, min(f - 6, anim.n_frames - 12))
            anim = _slice(anim, lo, lo + 12)
        if spec.paint:
            values = painted_ramp(anim, **spec.paint)
            anim = dataclasses.replace(anim, attributes={**dict(anim.attributes), "_PAINT": values})
        self.anim = anim
        self.f = self._frame_index(anim.n_frames)
        self._cache: dict[str, SmearResult] = {}

    def _frame_index(self, n: int) -> int:
        fr = self.spec.frame
        return int(fr) if fr >= 1 else round(fr * (n - 1))

    def smear(self, style: dict[str, Any]) -> SmearResult:
        key = json.dumps(style, sort_keys=True)
        if key not in self._cache:
            spec: StyleSpec = parse_style(style, source=self.spec.source)
            w = compute_weights(self.anim, spec.weights)
            self._cache[key] = smear_animation(
                self.anim, weights=spec.weights, style=build_style(spec, self.anim), precomputed=w
            )
        return self._cache[key]

    def panel_geometry(self, p: PanelSpec, f: int) -> dict[str, Any]:
        """Vertices, faces, weights to paint and overlays of a panel at frame ``f``."""
        anim = self.anim
        if p.show == "original":
            return {"V": anim.X[f], "F": anim.F}
        if p.show == "painted":
            w = np.asarray(anim.attributes["_PAINT"]) * 2.0 - 1.0
            return {"V": anim.X[f], "F": anim.F, "weights": w}
        if p.show == "swept":
            from harness.baselines.swept import swept_baseline

            grid = 48 if self.quick else self.spec.swept_grid
            sv = swept_baseline(anim, f, grid_res=grid)
            return {"V": sv.V, "F": sv.F}
        res = self.smear(p.style)
        if p.show == "smear":
            return {"V": res.positions[f], "F": anim.F}
        if p.show == "weights":
            return {
                "V": anim.X[res.frames[f]],
                "F": anim.F,
                "weights": res.delta_bar[res.frames[f]],
            }
        if p.show == "smear_weights":
            return {"V": res.positions[f], "F": anim.F, "weights": res.delta_bar[res.frames[f]]}
        # planes
        spec = parse_style(p.style, source=self.spec.source)
        QV, QF = secant_plane_quads(anim, f, bone_axis=spec.weights.bone_axis)
        return {"V": anim.X[f], "F": anim.F, "overlay": (QV, QF)}

    def _parts(self, g: dict[str, Any], colored: bool) -> list[Any]:
        """The render parts of a panel's geometry ``g``: the input's own materials when the
        scene asks for them and the topology is the input's, else one clay part; plus the
        see-through secant planes of an overlay."""
        from harness.render.mitsuba_backend import RenderPart, single_part
        from harness.render.pipeline import build_parts

        V, F = np.asarray(g["V"]), np.asarray(g["F"])
        if not colored and F.shape == self.anim.F.shape and V.shape == self.anim.X[0].shape:
            parts = build_parts(F, V.shape[0], self.scene, anim=self.anim)
        else:
            parts = [single_part(F, V.shape[0], color=self.scene.material.color)]
        if "overlay" in g and g["overlay"][0].size:
            QV, QF = g["overlay"]
            parts.append(
                RenderPart(
                    "planes",
                    np.arange(V.shape[0], V.shape[0] + QV.shape[0]),
                    QF,
                    base_color=(0.15, 0.35, 0.95),
                    opacity=0.45,
                    own_color=True,
                )
            )
        return parts

    def render(self, frames: list[int]) -> list[list[NDArray[np.float32]]]:
        """Images ``[frame][panel]`` with one camera framing every panel over ``frames``."""
        from harness.render.colors import weight_colors
        from harness.render.mitsuba_backend import MitsubaRenderer
        from harness.render.scene import camera_path

        geo = {
            (i, f): self.panel_geometry(p, f)
            for i, p in enumerate(self.spec.panels)
            for f in frames
        }
        pts = np.concatenate([np.asarray(g["V"]) for g in geo.values()])
        cam = camera_path(
            pts[None], self.scene.camera, aspect=self.scene.render.width / self.scene.render.height
        )[0]
        images: list[list[NDArray[np.float32]]] = [[] for _ in frames]
        for i, _ in enumerate(self.spec.panels):
            first = geo[(i, frames[0])]
            colored = "weights" in first
            topo = first["F"].shape
            same_topology = all(geo[(i, f)]["F"].shape == topo for f in frames)
            renderer = None
            last_key: tuple[bytes, bytes] | None = None
            reuse = self.scene.render.seed_policy == "fixed"
            for k, f in enumerate(frames):
                g = geo[(i, f)]
                V = np.asarray(g["V"])
                # a held frame (stepped timing, still panels) renders to the same image
                key = (V.tobytes(), np.asarray(g.get("weights", ())).tobytes())
                if reuse and key == last_key and images[k - 1]:
                    images[k].append(images[k - 1][-1])
                    continue
                last_key = key
                allV = V
                if "overlay" in g and g["overlay"][0].size:
                    allV = np.concatenate([V, g["overlay"][0]])
                if renderer is None or not same_topology or "overlay" in g:
                    parts = self._parts(g, colored)
                    spec = (
                        self.scene.replace(material={"mode": "weights"}) if colored else self.scene
                    )
                    if "overlay" in g:
                        spec = spec.replace(render={"max_depth": max(spec.render.max_depth, 4)})
                    renderer = MitsubaRenderer(
                        spec=spec, parts=parts, extent=pts, vertex_colors=colored
                    )
                    renderer.set_camera(cam)
                renderer.set_positions(allV)
                if colored:
                    C = weight_colors(g["weights"], colormap=self.scene.material.colormap)
                    if allV.shape[0] > V.shape[0]:
                        C = np.concatenate([C, np.zeros((allV.shape[0] - V.shape[0], 3))])
                    renderer.set_colors(C)
                images[k].append(renderer.render(frame=k))
        return images


def _slice(anim: AnimatedMesh, lo: int, hi: int) -> AnimatedMesh:
    from harness.io.load import select_frames

    return select_frames(anim, lo, hi)


def make_figure(
    spec: FigureSpec,
    out_dir: str | Path,
    *,
    quick: bool = False,
    quality: str = "default",
    denoise: bool = True,
) -> FigureResult:
    """Render one figure: ``<name>.png`` (labelled grid, with a colorbar under figures that
    paint weights), ``<name>.mp4`` with ``video``, and ``<name>.json`` (what the paper's
    figure shows, the resolved config, timings).

    The three files are published together when all are written (``<name>.json`` last; see
    :func:`harness.io.atomic.staged_output`): a failed figure leaves its earlier files as
    they were, and the other figures of the folder are kept.
    """
    from harness.io.atomic import staged_output

    final = Path(out_dir)
    owned = (f"{spec.name}.png", f"{spec.name}.mp4", f"{spec.name}.json")
    with staged_output(final, owned=owned, last=(f"{spec.name}.json",)) as stage:
        r = _make_figure_into(spec, stage, quick=quick, quality=quality, denoise=denoise)
    video = final / r.video.name if r.video is not None else None
    return dataclasses.replace(r, image=final / r.image.name, video=video)


def _make_figure_into(
    spec: FigureSpec, out: Path, *, quick: bool, quality: str, denoise: bool
) -> FigureResult:
    """The work of :func:`make_figure`, written into the (staging) folder ``out``."""
    from harness.render.denoise import denoiser_status
    from harness.render.images import grid, stack_below, weight_colorbar, write_png
    from harness.render.video import write_mp4

    t0 = time.perf_counter()
    fig = _Figure(spec, quick=quick, quality=quality, denoise=denoise)
    labels = [p.label for p in spec.panels]
    still = fig.render([fig.f])[0]
    image = np.asarray(grid(still, labels=labels, columns=spec.columns), dtype=np.float32)
    painted = any(p.show in ("weights", "smear_weights", "painted") for p in spec.panels)
    if painted and image.shape[1] >= 64:
        bar = weight_colorbar(image.shape[1], colormap=fig.scene.material.colormap)
        image = stack_below(image, bar)
    png = out / f"{spec.name}.png"
    write_png(png, image)
    video = None
    if spec.video:
        frames = list(range(fig.anim.n_frames))
        seq = fig.render(frames)
        video = out / f"{spec.name}.mp4"
        write_mp4(
            video,
            (grid(imgs, labels=labels, columns=spec.columns) for imgs in seq),
            fps=fig.anim.fps,
        )
    seconds = time.perf_counter() - t0
    from harness.io.manifest import base_manifest, write_json

    info = base_manifest("figure")
    info.update(
        {
            "figure": spec.name,
            "title": spec.title,
            "paper": spec.paper,
            "quick": quick,
            "input": fig.anim.source,
            "frame": fig.f,
            "config": spec.source,
            "quality": "quick" if quick else quality,
            "denoised": bool(fig.scene.render.denoise and denoiser_status()[0]),
            "denoiser": denoiser_status()[1] if fig.scene.render.denoise else "off",
            "scene": fig.scene.to_dict(),
            "panels": [dataclasses.asdict(p) for p in spec.panels],
            "seconds": seconds,
        }
    )
    write_json(out / f"{spec.name}.json", info)
    return FigureResult(spec.name, png, video, seconds, len(spec.panels))


def figure_configs(folder: Path = FIGURE_DIR) -> list[Path]:
    return sorted(folder.glob("*.toml"))


def make_figures(
    out_dir: str | Path,
    *,
    quick: bool = False,
    only: list[str] | None = None,
    folder: Path = FIGURE_DIR,
    progress: bool = False,
    quality: str = "default",
    denoise: bool = True,
) -> list[FigureResult]:
    """Every figure of ``folder`` (or those named in ``only``) and a contact sheet.

    Holds the lock of ``out_dir`` (a second run on it is refused) and removes the leftovers
    of killed runs first; each figure is published when complete (:func:`make_figure`).
    """
    from tqdm import tqdm

    from harness.io.atomic import atomic_path, check_output_dir, cleanup_leftovers, output_lock
    from harness.render.images import grid, read_image, write_png

    specs = [load_figure(p) for p in figure_configs(folder)]
    if only:
        unknown = set(only) - {s.name for s in specs}
        if unknown:
            raise InputError(
                folder, f"unknown figure(s) {sorted(unknown)} (have: {[s.name for s in specs]})"
            )
        specs = [s for s in specs if s.name in only]
    out = check_output_dir(out_dir)
    with output_lock(out, command="figures"):
        cleanup_leftovers(out)
        results = [
            make_figure(s, out, quick=quick, quality=quality, denoise=denoise)
            for s in tqdm(specs, desc="figures", disable=not progress)
        ]
        if results:
            images = [read_image(r.image) for r in results]
            sheet = grid(images, labels=[f"{r.name}" for r in results], columns=min(3, len(images)))
            with atomic_path(out / "contact_sheet.png") as tmp:
                write_png(tmp, sheet)
    return results


def run_figure_script(name: str, argv: list[str] | None = None) -> None:
    """Entry point of the thin scripts ``experiments/<name>.py``: ``[--quick] [--out DIR]``."""
    import argparse

    parser = argparse.ArgumentParser(description=f"Render figure {name} of the paper.")
    parser.add_argument("--quick", action="store_true", help="low resolution, few samples")
    parser.add_argument("--out", default="renders/figures", help="output folder")
    parser.add_argument("--quality", default="default", choices=["draft", "default", "final"])
    parser.add_argument("--no-denoise", action="store_true", help="keep the raw renders")
    args = parser.parse_args(argv)
    result = make_figure(
        load_figure(FIGURE_DIR / f"{name}.toml"),
        args.out,
        quick=args.quick,
        quality=args.quality,
        denoise=not args.no_denoise,
    )
    print(f"{name}: {result.image}" + (f", {result.video}" if result.video else ""))
