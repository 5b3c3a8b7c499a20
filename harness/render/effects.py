"""Drawing the multiples and motion lines of :mod:`smear.effects` over a rendered frame.

Both effects are stylized marks rather than physical objects, so they are drawn as layers
composited over the path-traced frame instead of being path traced themselves (a ``mask``
BSDF would need one more bounce per overlapping copy for every pixel of the image):

* each ghost copy, and the frame's lines (as tube meshes), are rendered in their own
  cheap AOV pass with the frame's camera: coverage, the per-vertex opacity (carried as the
  surface's albedo), the shading normal and the depth, at ``render.aux_spp`` samples;
* ghosts are shaded like a clay sketch lit from the key light's direction (Lambert plus a
  constant ambient, no shadows) in their part's color (a part's glTF base color factor
  times the mean of its texture; neutral gray in weight views, so the painted values stay
  on the subject only); lines are flat ink (``lines_shading = "unlit"``) or shaded the same
  way (``"lit"``);
* the layers and the frame are composited per pixel in depth order, far to near, with the
  standard "over" operator: a layer hides behind the subject or the backdrop where its
  depth is larger than theirs, and overlapping copies blend correctly with each other.
  Only the first surface of each copy is drawn (a ghost does not show its own back side).

Values are display-referred (after the tone curve), like the painted weight views.
"""

from __future__ import annotations

import math
import time
import weakref
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Image = NDArray[np.float32]

#: Sides of the tube drawn around each motion line.
TUBE_SIDES = 6
#: Ambient term of the ghosts' and lit lines' shading.
AMBIENT = 0.35
#: Color of ghosts in weight views (display-referred).
GHOST_GRAY = (0.7, 0.7, 0.7)


def tube_mesh(
    points: FloatArray,
    width: FloatArray,
    opacity: FloatArray,
    line_offsets: IntArray,
    *,
    sides: int = TUBE_SIDES,
) -> tuple[FloatArray, IntArray, FloatArray]:
    """Tubes around polylines, vectorized over all their points.

    Parameters
    ----------
    points : (N,3) float array
    width : (N,) float array
        Full width (diameter) at each point.
    opacity : (N,) float array
    line_offsets : (L+1,) int array
        Line ``l`` owns points ``line_offsets[l]:line_offsets[l+1]``.
    sides : int

    Returns
    -------
    V : (N*sides, 3) float64 array
        Ring ``i`` (point ``i``) is ``V[i*sides:(i+1)*sides]``.
    F : (m,3) int64 array
        Two triangles per side between consecutive rings of a line (lines of fewer than
        two points give none).
    opacity : (N*sides,) float64 array
    """
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    N = P.shape[0]
    off = np.asarray(line_offsets, dtype=np.int64)
    if N == 0:
        return np.zeros((0, 3)), np.zeros((0, 3), np.int64), np.zeros(0)
    line_of = np.repeat(np.arange(off.size - 1), np.diff(off))
    first = off[:-1][line_of]
    last = off[1:][line_of] - 1
    idx = np.arange(N)
    prev = np.maximum(idx - 1, first)
    nxt = np.minimum(idx + 1, last)
    tangent = P[nxt] - P[prev]
    norm = np.linalg.norm(tangent, axis=1, keepdims=True)
    tangent = np.where(norm > 0, tangent / np.where(norm > 0, norm, 1.0), [[1.0, 0.0, 0.0]])
    # a reference axis far from the tangent, then an orthonormal frame around it
    ref = np.zeros_like(tangent)
    ref[np.arange(N), np.argmin(np.abs(tangent), axis=1)] = 1.0
    u = np.cross(tangent, ref)
    u /= np.linalg.norm(u, axis=1, keepdims=True)
    v = np.cross(tangent, u)
    theta = 2.0 * math.pi * np.arange(sides) / sides
    r = 0.5 * np.asarray(width, dtype=np.float64).reshape(-1)[:, None, None]
    ring = np.cos(theta)[None, :, None] * u[:, None] + np.sin(theta)[None, :, None] * v[:, None]
    V = (P[:, None] + r * ring).reshape(-1, 3)
    # faces between point i and i+1 of the same line
    seg = np.flatnonzero(idx < last)
    s = np.arange(sides)
    a = seg[:, None] * sides + s[None]
    b = seg[:, None] * sides + (s[None] + 1) % sides
    c, d = a + sides, b + sides
    F = np.concatenate([np.stack([a, b, d], -1), np.stack([a, d, c], -1)], axis=1).reshape(-1, 3)
    op = np.repeat(np.asarray(opacity, dtype=np.float64).reshape(-1), sides)
    return V, F.astype(np.int64), op


@dataclass
class Layer:
    """One composited layer: premultiplied display color, coverage alpha and depth.

    Attributes
    ----------
    rgb : (H,W,3) float32, premultiplied by ``alpha``
    alpha : (H,W) float32 in [0, 1]
    depth : (H,W) float32, distance from the camera (inf where nothing is drawn)
    """

    rgb: Image
    alpha: Image
    depth: Image


def layer_from_aov(
    aov: Image, color: tuple[float, float, float], *, light_dir: FloatArray | None, lit: bool
) -> Layer:
    """A layer from an AOV pass with channels ``RGB, A, opacity(3), normal(3), depth``.

    ``alpha`` = mean opacity over the pixel's samples (misses count 0); color = ``color``
    times Lambert shading from ``light_dir`` plus :data:`AMBIENT` when ``lit``.
    """
    cover = np.clip(aov[..., 3], 0.0, 1.0)
    alpha = np.clip(aov[..., 4], 0.0, 1.0)
    safe = np.where(cover > 1e-6, cover, 1.0)
    depth = np.where(cover > 1e-6, aov[..., 10] / safe, np.inf).astype(np.float32)
    col = np.asarray(color, dtype=np.float32)[None, None, :]
    if lit and light_dir is not None:
        n = aov[..., 7:10] / safe[..., None]
        ln = np.linalg.norm(n, axis=-1, keepdims=True)
        n = n / np.where(ln > 0, ln, 1.0)
        lam = np.abs(n @ np.asarray(light_dir, dtype=np.float32))  # two-sided
        shade = AMBIENT + (1.0 - AMBIENT) * lam
        rgb = col * shade[..., None]
    else:
        rgb = np.broadcast_to(col, (*aov.shape[:2], 3))
    return Layer(
        rgb=(rgb * alpha[..., None]).astype(np.float32),
        alpha=alpha.astype(np.float32),
        depth=depth,
    )


def _coverage(layers: list[Layer]) -> float:
    """Mean over the image of the layers' combined alpha ``1 - prod(1 - alpha)``."""
    if not layers:
        return 0.0
    return float(np.mean(1.0 - np.prod([1.0 - lay.alpha for lay in layers], axis=0)))


def composite(base: Image, base_depth: Image, layers: list[Layer]) -> Image:
    """``base`` ``(H,W,3)`` with ``layers`` composited "over" in depth order (far first).

    A layer farther than ``base_depth`` at a pixel is hidden there (the frame is opaque).
    """
    out = np.array(base[..., :3], dtype=np.float32)
    if not layers:
        return out
    D = np.stack([lay.depth for lay in layers])  # (L,H,W)
    A = np.stack([lay.alpha for lay in layers])
    C = np.stack([lay.rgb for lay in layers])  # (L,H,W,3)
    visible = D < np.asarray(base_depth, dtype=np.float32)[None]
    A = np.where(visible, A, 0.0)
    order = np.argsort(-np.where(np.isfinite(D), D, -1.0), axis=0, kind="stable")  # far first
    for k in range(order.shape[0]):  # a loop over layers (copies + 1), each vectorized
        i = order[k]
        a = np.take_along_axis(A, i[None], 0)[0]
        c = np.take_along_axis(C, i[None, ..., None], 0)[0]
        w = np.where(a > 0, a, 0.0)
        out = c * (w > 0)[..., None] + out * (1.0 - w)[..., None]
    return out.astype(np.float32)


def _rgb3(c: Any) -> tuple[float, float, float]:
    r, g, b = (float(x) for x in c)
    return (r, g, b)


def mean_color(base_color: tuple[float, float, float], texture: Any) -> tuple[float, float, float]:
    """Linear base color times the mean of the texture (if any)."""
    c = np.asarray(base_color, dtype=np.float64)
    if texture is not None:
        c = c * np.asarray(texture, dtype=np.float64)[..., :3].reshape(-1, 3).mean(axis=0)
    return (float(c[0]), float(c[1]), float(c[2]))


@dataclass
class EffectsFrame:
    """The effects of one frame.

    Attributes
    ----------
    ghost_positions : (K,n,3) float array or None
    ghost_opacity : (K,n) float array or None
    line_points, line_width, line_opacity : (N,3), (N,), (N,) float arrays or None
    line_offsets : (L+1,) int array or None, local to the frame (starting at 0)
    """

    ghost_positions: FloatArray | None = None
    ghost_opacity: FloatArray | None = None
    line_points: FloatArray | None = None
    line_width: FloatArray | None = None
    line_opacity: FloatArray | None = None
    line_offsets: IntArray | None = None


class EffectsPass:
    """The AOV scenes of the ghosts (one per copy) and of the lines, built once.

    Parameters
    ----------
    renderer : harness.render.mitsuba_backend.MitsubaRenderer
        Whose camera, film and parts are used (its ``set_camera`` also moves these
        scenes' cameras).
    copies : int
        Ghost copies per frame (0: none).
    line_points : int
        Most line points of any frame (0: no lines); the lines mesh is allocated once with
        that capacity, the unused part collapses to degenerate triangles.
    ghost_color, line_color : (3,) display colors
    line_lit : bool
    """

    def __init__(
        self,
        renderer: Any,
        *,
        copies: int,
        line_points: int,
        ghost_color: tuple[float, float, float],
        line_color: tuple[float, float, float],
        line_lit: bool,
    ) -> None:
        # a weak reference: the renderer owns this pass (renderer.effects_pass), and a
        # cycle would keep both Mitsuba scenes alive until the garbage collector runs
        self._renderer = weakref.ref(renderer)
        mi = renderer.mi
        self.mi = mi
        self.copies = int(copies)
        self.line_capacity = int(line_points)
        self.ghost_color = _rgb3(ghost_color)
        self.line_color = _rgb3(line_color)
        self.line_lit = bool(line_lit)
        self.stats: dict[str, float] = {}
        self.integrator = mi.load_dict(
            {
                "type": "aov",
                "aovs": "op:albedo,nn:sh_normal,dd:depth",
                "integrator": {"type": "path", "max_depth": 1},
            }
        )
        filt = renderer.spec.render.filter
        self._parts = [(i, p) for i, p in enumerate(renderer.parts) if not p.own_color]
        self.ghost_scenes: list[Any] = []
        self.ghost_params: list[Any] = []
        for k in range(self.copies):
            d: dict[str, Any] = {"type": "scene", "sensor": renderer._sensor_dict(filt)}
            for i, part in self._parts:
                d[f"g{k}_{i}"] = self._mesh(f"g{k}_{i}", part.vertices.size, part.faces)
            scene = mi.load_dict(d)
            self.ghost_scenes.append(scene)
            self.ghost_params.append(mi.traverse(scene))
        self.line_scene: Any = None
        extra = list(self.ghost_params)
        if self.line_capacity > 0:
            self._nv = self.line_capacity * TUBE_SIDES
            self._nf = 2 * TUBE_SIDES * self.line_capacity
            d = {
                "type": "scene",
                "sensor": renderer._sensor_dict(filt),
                "lines": self._mesh("lines", self._nv, np.zeros((self._nf, 3), np.int64)),
            }
            self.line_scene = mi.load_dict(d)
            self.line_params = mi.traverse(self.line_scene)
            extra.append(self.line_params)
        renderer.add_camera_params(extra)

    @property
    def r(self) -> Any:
        """The renderer this pass draws for."""
        r = self._renderer()
        if r is None:  # pragma: no cover (the renderer owns the pass)
            raise RuntimeError("the renderer of this effects pass is gone")
        return r

    def _mesh(self, key: str, n_vertices: int, faces: IntArray) -> Any:
        from harness.render.mitsuba_backend import _buffer

        mi = self.mi
        mesh = mi.Mesh(
            key,
            vertex_count=int(n_vertices),
            face_count=int(faces.shape[0]),
            has_vertex_normals=True,
        )
        p = mi.traverse(mesh)
        p["faces"] = _buffer(p["faces"], np.asarray(faces, dtype=np.uint32))
        p.update()
        mesh.add_attribute(
            "vertex_color",
            3,
            _buffer(p["vertex_positions"], np.zeros(3 * int(n_vertices), np.float32)),
        )
        reflectance = {"type": "mesh_attribute", "name": "vertex_color"}
        mesh.set_bsdf(
            mi.load_dict(
                {"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": reflectance}}
            )
        )
        return mesh

    @staticmethod
    def _set(
        params: Any, key: str, V: FloatArray, F: IntArray, op: FloatArray, *, faces: bool
    ) -> None:
        """Upload positions, numpy normals and opacity (and faces when they change)."""
        from harness.render.mitsuba_backend import _buffer
        from smear import vertex_normals

        N = vertex_normals(V, F)
        N[~N.any(axis=1)] = (0.0, 0.0, 1.0)
        for name, values in (
            ("vertex_positions", V.astype(np.float32)),
            ("vertex_normals", N.astype(np.float32)),
            ("vertex_color", np.repeat(np.clip(op, 0.0, 1.0).astype(np.float32), 3)),
        ) + ((("faces", F.astype(np.uint32)),) if faces else ()):
            params[f"{key}.{name}"] = _buffer(params[f"{key}.{name}"], values)

    def _render(self, scene: Any, seed: int, spp: int) -> Image:
        out = self.mi.render(scene, integrator=self.integrator, seed=seed, spp=spp)
        return np.array(out, dtype=np.float32)

    def layers(self, fx: EffectsFrame, *, seed: int, spp: int) -> list[Layer]:
        """Render this frame's effects into layers (the camera is the renderer's).

        :attr:`stats` then holds, per effect, the seconds it took (``multiples_s``,
        ``lines_s``) and the fraction of the image it covers before occlusion
        (``multiples_coverage``: pixels where any copy has nonzero opacity, weighted by its
        alpha; ``lines_coverage`` likewise), and ``copies_drawn``.
        """
        out: list[Layer] = []
        light = self.r.key_direction()
        self.stats: dict[str, float] = {}
        t0 = time.perf_counter()
        if fx.ghost_positions is not None and fx.ghost_opacity is not None:
            G = np.asarray(fx.ghost_positions, dtype=np.float64)
            op_all = np.asarray(fx.ghost_opacity, dtype=np.float64)
            for k in range(min(self.copies, G.shape[0])):
                if not (op_all[k] > 0).any():
                    continue  # a transparent copy draws nothing
                params = self.ghost_params[k]
                for i, part in self._parts:
                    v = part.vertices
                    self._set(params, f"g{k}_{i}", G[k][v], part.faces, op_all[k][v], faces=False)
                params.update()
                aov = self._render(self.ghost_scenes[k], seed, spp)
                out.append(layer_from_aov(aov, self.ghost_color, light_dir=light, lit=True))
            self.stats["copies_drawn"] = float(len(out))
            self.stats["multiples_coverage"] = _coverage(out)
            self.stats["multiples_s"] = time.perf_counter() - t0
        if self.line_scene is not None and fx.line_points is not None:
            t0 = time.perf_counter()
            self.stats["lines_coverage"] = 0.0
            assert fx.line_offsets is not None
            assert fx.line_width is not None and fx.line_opacity is not None
            off = np.asarray(fx.line_offsets, np.int64)
            if off.size < 2 or off[-1] == 0:
                return out
            if off[-1] > self.line_capacity:
                raise ValueError(f"{off[-1]} line points exceed the capacity {self.line_capacity}")
            V, F, op = tube_mesh(fx.line_points, fx.line_width, fx.line_opacity, off)
            Vf = np.empty((self._nv, 3))
            Vf[: V.shape[0]] = V
            Vf[V.shape[0] :] = V[0]
            Ff = np.zeros((self._nf, 3), np.int64)  # unused faces: degenerate (0, 0, 0)
            Ff[: F.shape[0]] = F
            opf = np.zeros(self._nv)
            opf[: op.size] = op
            self._set(self.line_params, "lines", Vf, Ff, opf, faces=True)
            self.line_params.update()
            aov = self._render(self.line_scene, seed, spp)
            lay = layer_from_aov(aov, self.line_color, light_dir=light, lit=self.line_lit)
            out.append(lay)
            self.stats["lines_coverage"] = _coverage([lay])
            self.stats["lines_s"] = time.perf_counter() - t0
        return out

    def scene_depth(self, *, seed: int, spp: int) -> Image:
        """Depth of the renderer's own scene (subject and backdrop), ``inf`` where the
        camera sees nothing."""
        r, mi = self.r, self.mi
        if not hasattr(self, "_depth_integrator"):
            self._depth_integrator = mi.load_dict(
                {"type": "aov", "aovs": "dd:depth", "integrator": {"type": "path", "max_depth": 1}}
            )
        img = np.array(
            mi.render(r.scene, integrator=self._depth_integrator, seed=seed, spp=spp),
            dtype=np.float32,
        )
        r.scene.sensors()[0].sampler().set_sample_count(r.spp)  # give the beauty its count
        cover = img[..., 3]
        return np.where(cover > 1e-6, img[..., 4] / np.where(cover > 1e-6, cover, 1.0), np.inf)

    def apply(self, shown: Image, fx: EffectsFrame, *, seed: int, spp: int) -> Image:
        """``shown`` ``(H,W,3+)`` with this frame's effects composited (alpha kept)."""
        layers = self.layers(fx, seed=seed, spp=spp)
        if not layers:
            return shown
        out = np.array(shown, dtype=np.float32, copy=True)
        depth = self.scene_depth(seed=seed, spp=spp)
        out[..., :3] = composite(shown[..., :3], depth, layers)
        if out.shape[-1] > 3:
            cover = 1.0 - np.prod([1.0 - lay.alpha for lay in layers], axis=0)
            out[..., 3] = np.maximum(out[..., 3], cover)
        return out


def effect_frames(
    multiples: Any, lines: Any, idx: Any, *, which: tuple[str, ...] = ("multiples", "lines")
) -> list[EffectsFrame] | None:
    """One :class:`EffectsFrame` per output frame of ``idx`` from a bake's
    :class:`~smear.effects.MultiplesResult` and :class:`~smear.effects.LinesResult` (views,
    no copies); None when neither effect is drawn."""
    use_m = multiples is not None and "multiples" in which
    use_l = lines is not None and "lines" in which
    if not (use_m or use_l):
        return None
    out = []
    for t in np.asarray(idx, dtype=np.int64):
        fx = EffectsFrame()
        if use_m:
            fx.ghost_positions = multiples.positions[t]
            fx.ghost_opacity = multiples.opacity[t]
        if use_l:
            a, b = int(lines.frame_offsets[t]), int(lines.frame_offsets[t + 1])
            p0, p1 = int(lines.line_offsets[a]), int(lines.line_offsets[b])
            fx.line_points = lines.points[p0:p1]
            fx.line_width = lines.width[p0:p1]
            fx.line_opacity = lines.opacity[p0:p1]
            fx.line_offsets = lines.line_offsets[a : b + 1] - p0
        out.append(fx)
    return out


def effect_points(fx: EffectsFrame) -> FloatArray:
    """The points an effect draws in a frame (ghost vertices that show, line points)."""
    pts = [np.zeros((0, 3))]
    if fx.ghost_positions is not None and fx.ghost_opacity is not None:
        pts.append(np.asarray(fx.ghost_positions)[np.asarray(fx.ghost_opacity) > 0])
    if fx.line_points is not None:
        pts.append(np.asarray(fx.line_points).reshape(-1, 3))
    return np.concatenate(pts)


def extent_with_effects(P: FloatArray, effects: list[EffectsFrame] | None) -> FloatArray:
    """``P`` ``(S,n,3)`` with each frame's effect points appended, padded to one length
    with the frame's first vertex (for framing and for placing the lights)."""
    if not effects:
        return P
    extra = [effect_points(fx) for fx in effects]
    m = max(e.shape[0] for e in extra)
    if m == 0:
        return P
    S, n, _ = P.shape
    out = np.empty((S, n + m, 3))
    out[:, :n] = P
    for s, e in enumerate(extra):  # one step per frame
        out[s, n : n + e.shape[0]] = e
        out[s, n + e.shape[0] :] = P[s, 0]
    return out


def effect_capacity(effects: list[EffectsFrame] | None) -> tuple[int, int]:
    """``(copies, line points)``: what the effect scenes must hold over all frames."""
    if not effects:
        return 0, 0
    copies = max(
        (fx.ghost_positions.shape[0] for fx in effects if fx.ghost_positions is not None),
        default=0,
    )
    points = max(
        (fx.line_points.shape[0] for fx in effects if fx.line_points is not None), default=0
    )
    return int(copies), int(points)


def attach_effects(
    renderer: Any, spec: Any, effects: list[EffectsFrame] | None, *, painted: bool
) -> None:
    """Give ``renderer`` an :class:`EffectsPass` sized for ``effects`` (nothing when there
    is nothing to draw), in the colors of the scene's ``[effects]`` section (gray ghosts
    when the subject is ``painted`` with weights)."""
    copies, points = effect_capacity(effects)
    if not (copies or points):
        return
    look = spec.effects
    renderer.effects_pass = EffectsPass(
        renderer,
        copies=copies,
        line_points=points,
        ghost_color=GHOST_GRAY if painted else look.ghost_color,
        line_color=look.line_color,
        line_lit=look.lines_shading == "lit",
    )
