"""Mitsuba 3 backend of the scene description in :mod:`harness.render.scene`.

The scene is built once; each frame only changes vertex positions (and vertex colors or the
camera) through ``mi.traverse`` / ``params.update()``, so Dr.Jit reuses the compiled
rendering kernel and frames after the first do not pay the set-up again. Vertex normals are
computed with numpy for every new pose (deterministic, unlike a parallel scatter-add).
"""

from __future__ import annotations

import dataclasses
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.render.scene import (
    CameraPose,
    SceneSpec,
    bounding_sphere,
    up_vector,
    view_direction,
)
from harness.render.variant import init_mitsuba
from smear import vertex_normals

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True, eq=False)
class RenderPart:
    """One shape of the render: a subset of the animated mesh's vertices and faces.

    Attributes
    ----------
    name : str
    vertices : (k,) int64 array
        Global vertex ids (into the animation's ``(T,n,3)`` positions).
    faces : (m,3) int64 array
        Triangles in local indices (into ``vertices``).
    uv : (k,2) float array or None
        Texture coordinates (glTF convention, (0,0) at the image's top-left).
    base_color : (3,) float
        Linear reflectance (multiplies the texture when there is one).
    texture : (H,W,3|4) float32 linear array or None
    opacity : float
        1 for opaque surfaces; less for see-through overlays (e.g. secant planes).
    own_color : bool
        Keep ``base_color`` even when the renderer paints vertex colors (overlays).
    """

    name: str
    vertices: IntArray
    faces: IntArray
    uv: FloatArray | None = None
    base_color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    texture: NDArray[np.float32] | None = None
    wrap: str = "repeat"
    filter: str = "bilinear"
    opacity: float = 1.0
    own_color: bool = False


def single_part(F: IntArray, n_vertices: int, *, color: tuple[float, float, float]) -> RenderPart:
    """The whole mesh as one part."""
    return RenderPart(
        name="mesh",
        vertices=np.arange(n_vertices, dtype=np.int64),
        faces=np.asarray(F, dtype=np.int64),
        base_color=color,
    )


def split_by_groups(
    F: IntArray, groups: IntArray, *, names: list[str] | None = None
) -> list[tuple[str, IntArray, IntArray]]:
    """Split a mesh by a per-vertex group id into ``(name, vertices, local faces)``.

    A face belongs to the group of its first vertex (glTF primitives never share
    vertices, so all three agree there).
    """
    groups = np.asarray(groups, dtype=np.int64)
    F = np.asarray(F, dtype=np.int64)
    face_group = groups[F[:, 0]]
    out = []
    for g in np.unique(groups):
        verts = np.flatnonzero(groups == g)
        local = np.full(groups.shape[0], -1, dtype=np.int64)
        local[verts] = np.arange(verts.size)
        faces = local[F[face_group == g]]
        if (faces < 0).any():
            raise ValueError(f"group {g}: faces reference vertices of other groups")
        out.append(((names[g] if names else f"group{g}"), verts, faces))
    return out


@dataclass
class FrameTiming:
    """Seconds spent per stage of one rendered frame."""

    update: float = 0.0
    render: float = 0.0
    readback: float = 0.0


@dataclass
class MitsubaRenderer:
    """A Mitsuba scene built once and re-rendered with new positions, colors or cameras.

    Parameters
    ----------
    spec : SceneSpec
    parts : list of RenderPart
    extent : (T,n,3) or (n,3) float array
        Points the lights and ground are placed for (usually every frame to be rendered).
    variant : str, optional
        Force a Mitsuba variant (see :func:`harness.render.variant.init_mitsuba`).
    vertex_colors : bool
        Create a per-vertex color attribute used as reflectance (weight views).
    """

    spec: SceneSpec
    parts: list[RenderPart]
    extent: FloatArray
    variant: str | None = None
    vertex_colors: bool = False
    setup_seconds: float = field(default=0.0, init=False)
    timings: list[FrameTiming] = field(default_factory=list, init=False)

    def __post_init__(self) -> None:
        t0 = time.perf_counter()
        self.mi, self.choice = init_mitsuba(self.variant)
        mi = self.mi
        spec = self.spec
        pts = np.asarray(self.extent, dtype=np.float64).reshape(-1, 3)
        center, radius = bounding_sphere(pts)
        self.center, self.radius = center, radius
        up = up_vector(spec.camera.up)
        axis = 2 if spec.camera.up == "z" else 1
        floor = float(pts[:, axis].min())
        scene: dict[str, Any] = {"type": "scene"}
        r = spec.render
        scene["integrator"] = {
            "type": "path",
            "max_depth": int(r.max_depth),
            "hide_emitters": r.background == "transparent",
        }
        filt = {"box": "box", "gaussian": "gaussian", "tent": "tent"}[r.filter]
        T = mi.ScalarTransform4f
        scene["sensor"] = {
            "type": "perspective",
            "fov": float(spec.camera.fov),
            "fov_axis": "y",
            "to_world": T().look_at(
                origin=[float(x) for x in center + 3 * radius * np.array([0, 0, 1.0])],
                target=[float(x) for x in center],
                up=[float(x) for x in up],
            ),
            "film": {
                "type": "hdrfilm",
                "width": int(r.width),
                "height": int(r.height),
                "rfilter": {"type": filt},
                "pixel_format": "rgba",
            },
            "sampler": {"type": "independent", "sample_count": int(r.spp)},
        }
        lt = spec.light
        if self.vertex_colors and spec.material.unlit_weights:
            lt = dataclasses.replace(lt, key_intensity=0.0, env_intensity=1.0)
        scene["environment"] = {
            "type": "constant",
            "radiance": {"type": "rgb", "value": float(lt.env_intensity)},
        }
        if lt.key_intensity > 0:
            d = view_direction(
                spec.camera.azimuth + lt.key_azimuth, lt.key_elevation, spec.camera.up
            )
            dist = 6.0 * radius
            rho = max(lt.key_size, 1e-3) * dist
            sin_a = min(rho / dist, 0.99)
            radiance = lt.key_intensity / (math.pi * sin_a**2)
            scene["key_light"] = {
                "type": "sphere",
                "center": [float(x) for x in center + dist * d],
                "radius": float(rho),
                "emitter": {"type": "area", "radiance": {"type": "rgb", "value": radiance}},
            }
        if spec.ground.enabled:
            size = 40.0 * radius
            if spec.camera.up == "z":
                to_world = (
                    T()
                    .translate([float(center[0]), float(center[1]), floor])
                    .scale([size, size, 1.0])
                )
            else:
                to_world = (
                    T()
                    .translate([float(center[0]), floor, float(center[2])])
                    .rotate([1, 0, 0], -90)
                    .scale([size, size, 1.0])
                )
            scene["ground"] = {
                "type": "rectangle",
                "to_world": to_world,
                "bsdf": {
                    "type": "diffuse",
                    "reflectance": {"type": "rgb", "value": [float(c) for c in spec.ground.color]},
                },
            }
        self._keys: list[str] = []
        for i, part in enumerate(self.parts):
            key = f"part{i}"
            scene[key] = self._make_mesh(key, part)
            self._keys.append(key)
        self.scene = mi.load_dict(scene)
        self.params = mi.traverse(self.scene)
        self.setup_seconds = time.perf_counter() - t0

    # ------------------------------------------------------------------ building

    def _make_mesh(self, key: str, part: RenderPart) -> Any:
        mi = self.mi
        k = part.vertices.size
        has_uv = part.uv is not None and part.texture is not None
        mesh = mi.Mesh(
            key,
            vertex_count=k,
            face_count=part.faces.shape[0],
            has_vertex_normals=True,
            has_vertex_texcoords=has_uv,
        )
        p = mi.traverse(mesh)
        p["faces"] = _buffer(p["faces"], part.faces.astype(np.uint32))
        if has_uv:
            assert part.uv is not None
            p["vertex_texcoords"] = _buffer(p["vertex_texcoords"], np.asarray(part.uv, np.float32))
        p.update()
        painted = self.vertex_colors and not part.own_color
        if painted:
            mesh.add_attribute(
                "vertex_color", 3, _buffer(p["vertex_positions"], np.full(3 * k, 0.5, np.float32))
            )
            reflectance: dict[str, Any] = {"type": "mesh_attribute", "name": "vertex_color"}
        elif has_uv:
            assert part.texture is not None
            tex = np.asarray(part.texture, dtype=np.float32)[..., :3]
            tex = np.ascontiguousarray(tex * np.asarray(part.base_color, dtype=np.float32))
            reflectance = {
                "type": "bitmap",
                "bitmap": mi.Bitmap(tex),
                "raw": True,  # already linear
                "filter_type": "nearest" if part.filter == "nearest" else "bilinear",
                "wrap_mode": part.wrap,
            }
        else:
            reflectance = {"type": "rgb", "value": [float(c) for c in part.base_color]}
        bsdf: dict[str, Any] = {
            "type": "twosided",
            "bsdf": {"type": "diffuse", "reflectance": reflectance},
        }
        if part.opacity < 1.0:
            bsdf = {
                "type": "mask",
                "opacity": {"type": "rgb", "value": float(part.opacity)},
                "bsdf": bsdf,
            }
        mesh.set_bsdf(mi.load_dict(bsdf))
        return mesh

    # ------------------------------------------------------------------ per frame

    def set_positions(self, V: FloatArray) -> None:
        """Move every part to the global vertex positions ``V`` ``(n,3)``."""
        V = np.asarray(V, dtype=np.float64)
        for key, part in zip(self._keys, self.parts, strict=True):
            Vp = V[part.vertices]
            name = f"{key}.vertex_positions"
            self.params[name] = _buffer(self.params[name], Vp.astype(np.float32))
            # Normals from numpy, not Mitsuba's parallel scatter-add (whose summation order
            # varies from run to run and would change the image in the last bits).
            N = vertex_normals(Vp, part.faces)
            N[~N.any(axis=1)] = (0.0, 0.0, 1.0)  # isolated vertices: any unit vector
            name = f"{key}.vertex_normals"
            self.params[name] = _buffer(self.params[name], N.astype(np.float32))

    def set_colors(self, C: FloatArray) -> None:
        """Per-vertex linear reflectance ``C`` ``(n,3)`` (needs ``vertex_colors=True``)."""
        if not self.vertex_colors:
            raise ValueError("this renderer was built without vertex colors")
        C32 = np.asarray(C, dtype=np.float32)
        for key, part in zip(self._keys, self.parts, strict=True):
            if part.own_color:
                continue
            name = f"{key}.vertex_color"
            self.params[name] = _buffer(self.params[name], C32[part.vertices])

    def set_camera(self, pose: CameraPose) -> None:
        mi = self.mi
        self.params["sensor.to_world"] = mi.ScalarTransform4f().look_at(
            origin=list(pose.origin), target=list(pose.target), up=list(pose.up)
        )
        self.params["sensor.x_fov"] = _x_fov(
            pose.fov, self.spec.render.width, self.spec.render.height
        )

    def render(self) -> NDArray[np.float32]:
        """Render with the current state: ``(H,W,4)`` float32 linear RGBA."""
        mi = self.mi
        timing = FrameTiming()
        t0 = time.perf_counter()
        self.params.update()
        t1 = time.perf_counter()
        img = mi.render(self.scene, seed=int(self.spec.render.seed))
        out = np.array(img, dtype=np.float32)
        t2 = time.perf_counter()
        timing.update, timing.render = t1 - t0, t2 - t1
        self.timings.append(timing)
        return out


def _x_fov(fov_y: float, width: int, height: int) -> float:
    """Horizontal fov (degrees) of a vertical fov on a ``width x height`` film."""
    half = math.radians(fov_y) / 2.0
    return math.degrees(2.0 * math.atan(math.tan(half) * width / height))


def _buffer(like: Any, values: NDArray[Any]) -> Any:
    """A Dr.Jit array of the type of ``like`` (it differs between variants) from numpy."""
    return type(like)(np.ascontiguousarray(values).ravel())
