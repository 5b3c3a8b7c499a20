"""``smear figures``: the paper's figures from configs in ``experiments/figures/``.

A figure config (TOML) states what the paper's figure shows, its input, the frame, the
scene, and its panels; each panel shows one thing:

=================  ==========================================================================
``show``           what the panel renders
=================  ==========================================================================
``original``       the input mesh at the frame
``smear``          the smeared mesh (the panel's style), with its multiples and motion lines
``weights``        delta_bar painted on the input mesh (white +1, black -1)
``smear_weights``  delta_bar painted on the smeared mesh
``planes``         the input mesh with the secant plane of every body part (blue, Fig. 3a)
``swept``          the swept-volume baseline (libigl) of the frame with its neighbours
``painted``        the painted weights (``paint``) shown black (0) to white (1)
=================  ==========================================================================

Styles are inline tables in the style-file format (``[panels.style]`` with ``weights``,
``ops`` and ``elongate``): a style with ``multiples`` or ``lines`` ops draws those effects
in its ``smear`` / ``smear_weights`` panel (and ``elongate = false`` shows them on the
input pose), in the still and in the video, framed by the shared camera.
``paint = { axis = "y", low = 0.0, high = 1.0 }`` creates painted weights (a ramp
over the mesh's extent along an axis) available to styles as the vertex attribute
``_PAINT``. With ``video = true`` every panel is also rendered over the frame range and the
grid is written as an MP4; ``video = { scale = 0.5, swept_grid = 48 }`` renders the video's
panels at that fraction of the still's size and its swept volumes on a coarser grid, and a
panel with ``video = false`` is left to the still (a swept volume costs a new surface and
a new renderer per frame). ``[scene.camera] path = "follow"`` gives the video one camera
per frame (still shared by the panels) that tracks a subject crossing the scene.
Panels that draw the same subject (the original, and multiples or lines on the input pose)
share one render of it. ``swept`` panels use the narrow-band ``"sdf"`` method
(``swept_path = "auto"``, the default, or ``"deforming"``); ``swept_path = "rigid"`` uses
libigl's ``igl.swept_volume``, the reference, for rigid inputs only (minutes instead of
seconds; see :mod:`harness.baselines.swept`), on ``swept_grid`` cells (default 96) along
the longest side, contoured ``swept_iso`` cells outside the swept solid (default 0; about a
cell keeps parts thinner than a cell, such as a blade swept edge-on, whole).
``[quick] frames = N`` keeps N frames around the shown one with ``--quick`` (default 12).

``input`` is ``builtin:NAME``, a path relative to the config, or ``assets:REL/PATH`` in the
shared assets (:func:`harness.io.assets.shared_assets_dir`, ``$SMEAR_ASSETS``); a figure
whose shared asset is missing is skipped with a message instead of failing the run.
``group`` names a set of figures that ``--only`` selects together (e.g. ``effects``: the
Knight and the thrown object).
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
from harness.io.assets import shared_assets_dir
from harness.io.load import load_animation, parse_frame_range
from harness.render.scene import SceneSpec, parse_scene
from harness.styles import StyleSpec, build_effects, build_style, parse_style
from smear import AnimatedMesh, SmearResult, compute_weights, smear_animation

FIGURE_DIR = Path(__file__).resolve().parents[2] / "experiments" / "figures"
#: Prefix of figure inputs in the shared assets (skipped when absent).
ASSETS_PREFIX = "assets:"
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
    "swept_iso",
    "group",
    "swept_path",
}
_PANEL = {"label", "show", "style", "video"}


@dataclass(frozen=True)
class PanelSpec:
    label: str
    show: str
    style: dict[str, Any] = field(default_factory=dict)
    #: Also in the figure's MP4 (``video = false`` leaves a costly panel to the still).
    video: bool = True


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
    group: str | None = None
    #: Frames kept around the shown one with ``--quick`` (``[quick] frames``).
    quick_frames: int = 12
    #: Which swept-volume method the ``swept`` panels use: ``auto`` and ``deforming``: the
    #: narrow-band ``"sdf"`` method; ``rigid``: libigl's ``swept_volume`` (rigid inputs only).
    swept_path: str = "auto"
    #: Size of the video's panels relative to the still's (``video = { scale = ... }``).
    video_scale: float = 1.0
    #: Grid of the video's swept volumes (``video = { swept_grid = ... }``; default: the still's).
    video_swept_grid: int | None = None
    #: The swept volumes' surface offset, in grid cells (``swept_iso``; 0: the solid itself).
    swept_iso: float = 0.0
    #: The input as written in the config (``assets:...`` kept).
    input_ref: str = ""

    def missing_asset(self) -> Path | None:
        """The shared asset this figure needs when it is not there (else None)."""
        if not self.input_ref.startswith(ASSETS_PREFIX):
            return None
        p = Path(self.input)
        return None if p.is_file() else p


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
        in_video = t.get("video", True)
        if not isinstance(in_video, bool):
            raise InputError(p, f"panels[{i}]: video must be true or false, got {in_video!r}")
        panels.append(
            PanelSpec(label=str(t.get("label", show)), show=show, style=style, video=in_video)
        )
    scene = parse_scene(data.get("scene", {}), source=str(p))
    quick = data.get("quick", {})
    for key in quick:
        if key not in ("render", "frames"):
            raise InputError(p, f"unknown key {key!r} in [quick] (allowed: frames, render)")
    quick_frames = quick.get("frames", 12)
    if isinstance(quick_frames, bool) or not isinstance(quick_frames, int) or quick_frames < 3:
        raise InputError(p, f"quick.frames must be an integer >= 3, got {quick_frames!r}")
    quick_scene = scene.replace(
        render={"width": 96, "height": 96, "spp": 4} | quick.get("render", {})
    )
    ref = src = str(data["input"])
    if src.startswith(ASSETS_PREFIX):
        rel = src.removeprefix(ASSETS_PREFIX)
        if not rel or Path(rel).is_absolute() or ".." in Path(rel).parts:
            raise InputError(p, f"input {src!r}: assets: takes a path inside the shared assets")
        src = str(shared_assets_dir() / rel)
    elif not src.startswith("builtin:"):
        src = str((p.parent / src).resolve()) if not Path(src).is_absolute() else src
    swept_path = data.get("swept_path", "auto")
    if swept_path not in ("auto", "rigid", "deforming"):
        raise InputError(
            p, f"swept_path must be 'auto', 'rigid' or 'deforming', got {swept_path!r}"
        )
    video = data.get("video", False)
    video_opts: dict[str, Any] = {}
    if isinstance(video, dict):
        for key in video:
            if key not in ("scale", "swept_grid"):
                raise InputError(p, f"unknown key {key!r} in video (allowed: scale, swept_grid)")
        scale = video.get("scale", 1.0)
        if isinstance(scale, bool) or not isinstance(scale, int | float) or not 0.1 <= scale <= 1:
            raise InputError(p, f"video.scale must be a number in [0.1, 1], got {scale!r}")
        grid = video.get("swept_grid")
        if grid is not None and (isinstance(grid, bool) or not isinstance(grid, int) or grid < 8):
            raise InputError(p, f"video.swept_grid must be an integer >= 8, got {grid!r}")
        video_opts = {"video_scale": float(scale), "video_swept_grid": grid}
        video = True
    elif not isinstance(video, bool):
        raise InputError(p, f"video must be true, false or a table, got {video!r}")
    group = data.get("group")
    if group is not None and not isinstance(group, str):
        raise InputError(p, f"group must be a string, got {group!r}")
    swept_iso = 0.0
    if "swept_iso" in data:
        from harness.baselines.swept import check_iso  # libigl: only when asked for

        try:
            swept_iso = check_iso(data["swept_iso"])
        except ValueError as exc:
            raise InputError(p, f"swept_iso: {exc}") from None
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
        video=video,
        paint=data.get("paint"),
        swept_grid=int(data.get("swept_grid", 96)),
        source=str(p),
        group=group,
        swept_path=swept_path,
        swept_iso=swept_iso,
        quick_frames=quick_frames,
        **video_opts,
        input_ref=ref,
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
    image: Path | None
    video: Path | None
    seconds: float
    panels: int
    #: Why the figure was not made (a missing shared asset); empty when it was.
    skipped: str = ""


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
        f = self._frame_index(anim.n_frames)
        keep = spec.quick_frames
        if quick and anim.n_frames > keep + 4:  # fewer frames around the shown one
            lo = max(0, min(f - keep // 2, anim.n_frames - keep))
            anim = _slice(anim, lo, lo + keep)
            f -= lo
        if spec.paint:
            values = painted_ramp(anim, **spec.paint)
            anim = dataclasses.replace(anim, attributes={**dict(anim.attributes), "_PAINT": values})
        self.anim = anim
        self.f = f
        self._cache: dict[str, SmearResult] = {}
        self._swept: dict[tuple[int, int], dict[str, Any]] = {}
        self._parts_cache: dict[bytes, list[Any]] = {}

    def _frame_index(self, n: int) -> int:
        fr = self.spec.frame
        return int(fr) if fr >= 1 else round(fr * (n - 1))

    def smear(self, style: dict[str, Any]) -> SmearResult:
        key = json.dumps(style, sort_keys=True)
        if key not in self._cache:
            spec: StyleSpec = parse_style(style, source=self.spec.source)
            w = compute_weights(self.anim, spec.weights)
            self._cache[key] = smear_animation(
                self.anim,
                weights=spec.weights,
                style=build_style(spec, self.anim),
                precomputed=w,
                effects=build_effects(spec),
            )
        return self._cache[key]

    def panel_geometry(
        self, p: PanelSpec, f: int, *, swept_grid: int | None = None
    ) -> dict[str, Any]:
        """Vertices, faces, weights to paint, overlays and effects (an
        :class:`~harness.render.effects.EffectsFrame`) of a panel at frame ``f``
        (``swept_grid``: the grid of a swept volume, default the figure's)."""
        from harness.render.effects import effect_frames

        anim = self.anim
        if p.show == "original":
            return {"V": anim.X[f], "F": anim.F}
        if p.show == "painted":
            w = np.asarray(anim.attributes["_PAINT"]) * 2.0 - 1.0
            return {"V": anim.X[f], "F": anim.F, "weights": w}
        if p.show == "swept":
            from harness.baselines.swept import swept_baseline

            grid = 48 if self.quick else (swept_grid or self.spec.swept_grid)
            if (f, grid) not in self._swept:  # the still's frame may also be a video frame
                rigid = {"auto": None, "rigid": True, "deforming": False}[self.spec.swept_path]
                sv = swept_baseline(anim, f, grid_res=grid, rigid=rigid, iso=self.spec.swept_iso)
                self._swept[(f, grid)] = {"V": sv.V, "F": sv.F}
            return self._swept[(f, grid)]
        res = self.smear(p.style)
        fx = effect_frames(res.multiples, res.lines, [f])
        extra = {"effects": fx[0]} if fx else {}
        if p.show == "smear":
            return {"V": res.positions[f], "F": anim.F, **extra}
        if p.show == "weights":
            return {
                "V": anim.X[res.frames[f]],
                "F": anim.F,
                "weights": res.delta_bar[res.frames[f]],
            }
        if p.show == "smear_weights":
            return {
                "V": res.positions[f],
                "F": anim.F,
                "weights": res.delta_bar[res.frames[f]],
                **extra,
            }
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
            key = F.tobytes()  # the glTF materials and textures are decoded once per figure
            if key not in self._parts_cache:
                self._parts_cache[key] = build_parts(F, V.shape[0], self.scene, anim=self.anim)
            parts = list(self._parts_cache[key])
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

    def render(self, frames: list[int], *, video: bool = False) -> list[list[NDArray[np.float32]]]:
        """Images ``[frame][panel]`` with one camera framing every panel over ``frames``
        (``video``: the panels of the video, at its scale and swept grid, the latter two
        except with ``--quick``)."""
        from harness.render.colors import weight_colors
        from harness.render.effects import attach_effects, effect_points
        from harness.render.mitsuba_backend import MitsubaRenderer
        from harness.render.scene import camera_path

        scene, grid = self.scene, None
        if video and not self.quick:
            k = self.spec.video_scale
            w, h = scene.render.width, scene.render.height
            scene = scene.replace(
                render={"width": max(16, round(w * k)), "height": max(16, round(h * k))}
            )
            grid = self.spec.video_swept_grid
        ids = [i for i, p in enumerate(self.spec.panels) if p.video or not video]
        geo = {
            (i, f): self.panel_geometry(self.spec.panels[i], f, swept_grid=grid)
            for i in ids
            for f in frames
        }
        # what each frame shows: every panel's mesh and the points its effects draw
        shown_pts = [
            np.concatenate(
                [np.asarray(geo[(i, f)]["V"]) for i in ids]
                + [effect_points(geo[(i, f)]["effects"]) for i in ids if "effects" in geo[(i, f)]]
            )
            for f in frames
        ]
        pts = np.concatenate(shown_pts)
        aspect = scene.render.width / scene.render.height
        follow = scene.camera.path == "follow"
        if follow:  # one camera per frame, shared by the panels; padded with the centroid
            m = max(q.shape[0] for q in shown_pts)
            P = np.stack(
                [
                    np.concatenate([q, np.repeat(q.mean(0)[None], m - q.shape[0], 0)])
                    for q in shown_pts
                ]
            )
            cams = camera_path(P, scene.camera, aspect=aspect)
        else:
            cams = camera_path(pts[None], scene.camera, aspect=aspect) * len(frames)
        images: list[list[NDArray[np.float32]]] = [[] for _ in frames]
        # renders of the subject alone, by frame and what is drawn: panels that show the same
        # subject (the original, and multiples or lines drawn on the input pose) share one
        # render and differ only by the effects composited over it
        bases: dict[tuple[int, bytes], NDArray[np.float32]] = {}
        for i in ids:
            first = geo[(i, frames[0])]
            colored = "weights" in first
            topo = first["F"].shape
            same_topology = all(geo[(i, f)]["F"].shape == topo for f in frames)
            fx_all = [geo[(i, f)]["effects"] for f in frames if "effects" in geo[(i, f)]]
            renderer = None
            last_key: tuple[bytes, ...] | None = None
            reuse = scene.render.seed_policy == "fixed"
            for k, f in enumerate(frames):
                g = geo[(i, f)]
                V = np.asarray(g["V"])
                # a held frame (stepped timing, still panels) renders to the same image
                key = (
                    V.tobytes(),
                    np.asarray(g.get("weights", ())).tobytes(),
                    *_effects_key(g.get("effects")),
                    repr(cams[k]).encode() if follow else b"",
                )
                if reuse and key == last_key and images[k - 1]:
                    images[k].append(images[k - 1][-1])
                    continue
                last_key = key
                base_key = (k, _subject_key(g, colored))
                fx = g.get("effects")
                allV = V
                if "overlay" in g and g["overlay"][0].size:
                    allV = np.concatenate([V, g["overlay"][0]])
                if renderer is None or not same_topology or "overlay" in g:
                    if renderer is not None:
                        renderer.effects_pass = None  # see below
                    parts = self._parts(g, colored)
                    spec = scene.replace(material={"mode": "weights"}) if colored else scene
                    if "overlay" in g:
                        spec = spec.replace(render={"max_depth": max(spec.render.max_depth, 4)})
                    renderer = MitsubaRenderer(
                        spec=spec, parts=parts, extent=pts, vertex_colors=colored
                    )
                    # sized for every frame's effects, before the camera (it moves theirs)
                    attach_effects(renderer, spec, fx_all or None, painted=colored)
                    renderer.set_camera(cams[k])
                elif follow:
                    renderer.set_camera(cams[k])
                renderer.set_positions(allV)
                if base_key in bases:  # drawn by an earlier panel: only the effects to add
                    if fx is not None:
                        renderer.update()  # its scene gives the depth the effects hide behind
                else:
                    if colored:
                        C = weight_colors(g["weights"], colormap=scene.material.colormap)
                        if allV.shape[0] > V.shape[0]:
                            C = np.concatenate([C, np.zeros((allV.shape[0] - V.shape[0], 3))])
                        renderer.set_colors(C)
                    bases[base_key] = renderer.render(frame=k)
                shown = bases[base_key]
                if fx is not None and renderer.effects_pass is not None:
                    r = scene.render  # the seed renderer.render(frame=k) used
                    seed = int(r.seed) + (k if r.seed_policy == "frame" else 0)
                    shown = renderer.effects_pass.apply(shown, fx, seed=seed, spp=int(r.aux_spp))
                images[k].append(shown)
            if renderer is not None:
                # an effects pass and its renderer refer to each other: free their Mitsuba
                # scenes now, not at the next garbage collection (live scenes slow down the
                # renders that follow, here about 2x for the next figure)
                renderer.effects_pass = None
        return images


def _subject_key(g: dict[str, Any], colored: bool) -> bytes:
    """A digest of what a panel's render of the subject depends on besides the scene and the
    camera (shared by all panels): positions, faces, painted weights, overlay."""
    import hashlib

    h = hashlib.blake2b(digest_size=16)
    h.update(b"colored" if colored else b"clay")
    for a in (g["V"], g["F"], g.get("weights", ()), *g.get("overlay", ())):
        arr = np.ascontiguousarray(a)
        h.update(str((arr.dtype, arr.shape)).encode())
        h.update(arr.tobytes())
    return h.digest()


def _effects_key(fx: Any) -> tuple[bytes, ...]:
    """What a frame's effects draw, as bytes (held frames with equal effects are reused)."""
    if fx is None:
        return ()
    fields = ("ghost_positions", "ghost_opacity", "line_points", "line_width", "line_opacity")
    return tuple(
        b"" if getattr(fx, k) is None else np.asarray(getattr(fx, k)).tobytes() for k in fields
    )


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

    A figure whose shared asset (``input = "assets:..."``) is missing writes nothing and
    comes back with :attr:`FigureResult.skipped` saying which file it needs.
    """
    from harness.io.atomic import staged_output

    missing = spec.missing_asset()
    if missing is not None:
        why = (
            f"skipped: shared asset {missing} not found (the shared assets go in"
            f" ../shared/assets beside the repository, or set ${_assets_env()})"
        )
        return FigureResult(spec.name, None, None, 0.0, len(spec.panels), skipped=why)
    final = Path(out_dir)
    owned = (f"{spec.name}.png", f"{spec.name}.mp4", f"{spec.name}.json")
    with staged_output(final, owned=owned, last=(f"{spec.name}.json",)) as stage:
        r = _make_figure_into(spec, stage, quick=quick, quality=quality, denoise=denoise)
    video = final / r.video.name if r.video is not None else None
    assert r.image is not None
    return dataclasses.replace(r, image=final / r.image.name, video=video)


def _assets_env() -> str:
    from harness.io.assets import ASSETS_ENV

    return ASSETS_ENV


def _make_figure_into(
    spec: FigureSpec, out: Path, *, quick: bool, quality: str, denoise: bool
) -> FigureResult:
    """The work of :func:`make_figure`, written into the (staging) folder ``out``."""
    from harness.render.denoise import denoiser_status
    from harness.render.images import grid, label_band, with_weight_colorbar, write_png
    from harness.render.video import write_mp4

    t0 = time.perf_counter()
    fig = _Figure(spec, quick=quick, quality=quality, denoise=denoise)
    labels = [p.label for p in spec.panels]
    still = fig.render([fig.f])[0]
    image = np.asarray(
        grid(still, labels=labels, columns=spec.columns, mathtext=True), dtype=np.float32
    )
    painted = any(p.show in ("weights", "smear_weights", "painted") for p in spec.panels)
    if painted:
        band = label_band(max(im.shape[0] for im in still))  # the panels' labels' size
        image = with_weight_colorbar(image, colormap=fig.scene.material.colormap, text_height=band)
    png = out / f"{spec.name}.png"
    write_png(png, image)
    video = None
    if spec.video:
        frames = list(range(fig.anim.n_frames))
        seq = fig.render(frames, video=True)
        video = out / f"{spec.name}.mp4"
        in_video = [p.label for p in spec.panels if p.video]
        columns = min(spec.columns, len(in_video)) if spec.columns else None
        write_mp4(
            video,
            (grid(imgs, labels=in_video, columns=columns, mathtext=True) for imgs in seq),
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
    """Every figure of ``folder`` (or those named in ``only``: a figure's name or its
    ``group``) and a contact sheet of those made (figures missing a shared asset are
    skipped, see :func:`make_figure`).

    Holds the lock of ``out_dir`` (a second run on it is refused) and removes the leftovers
    of killed runs first; each figure is published when complete (:func:`make_figure`).
    """
    from tqdm import tqdm

    from harness.io.atomic import atomic_path, check_output_dir, cleanup_leftovers, output_lock
    from harness.render.images import read_image, rows_sheet, write_png

    specs = [load_figure(p) for p in figure_configs(folder)]
    if only:
        names = {s.name for s in specs} | {s.group for s in specs if s.group}
        unknown = set(only) - names
        if unknown:
            raise InputError(folder, f"unknown figure(s) {sorted(unknown)} (have: {sorted(names)})")
        specs = [s for s in specs if s.name in only or s.group in only]
    out = check_output_dir(out_dir)
    with output_lock(out, command="figures"):
        cleanup_leftovers(out)
        results = [
            make_figure(s, out, quick=quick, quality=quality, denoise=denoise)
            for s in tqdm(specs, desc="figures", disable=not progress)
        ]
        made = [r for r in results if r.image is not None]
        if made:
            images = [read_image(r.image) for r in made if r.image is not None]
            sheet = rows_sheet(images, labels=[f"{r.name}" for r in made])
            with atomic_path(out / "contact_sheet.png") as tmp:
                write_png(tmp, sheet)
    return results


def run_figure_script(name: str | list[str], argv: list[str] | None = None) -> None:
    """Entry point of the thin scripts ``experiments/<name>.py``: ``[--quick] [--out DIR]``
    (several names: the figures one after the other)."""
    import argparse

    parser = argparse.ArgumentParser(description=f"Render figure {name} of the paper.")
    parser.add_argument("--quick", action="store_true", help="low resolution, few samples")
    parser.add_argument("--out", default="renders/figures", help="output folder")
    parser.add_argument("--quality", default="default", choices=["draft", "default", "final"])
    parser.add_argument("--no-denoise", action="store_true", help="keep the raw renders")
    args = parser.parse_args(argv)
    for one in [name] if isinstance(name, str) else name:
        result = make_figure(
            load_figure(FIGURE_DIR / f"{one}.toml"),
            args.out,
            quick=args.quick,
            quality=args.quality,
            denoise=not args.no_denoise,
        )
        if result.skipped:
            print(f"{one}: {result.skipped}")
            continue
        print(f"{one}: {result.image}" + (f", {result.video}" if result.video else ""))
