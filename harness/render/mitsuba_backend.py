"""Mitsuba 3 backend of the scene description in :mod:`harness.render.scene`.

The scene is built once; each frame only changes vertex positions (and vertex colors or the
camera) through ``mi.traverse`` / ``params.update()``, so Dr.Jit reuses the compiled
rendering kernel and frames after the first do not pay the set-up again. Vertex normals are
computed with numpy for every new pose (deterministic, unlike a parallel scatter-add).
"""

from __future__ import annotations

import logging
import math
import time
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.render.adaptive import (
    keyed_sample_count,
    render_adaptive,
    tier_plan,
    uniform_equivalent,
)
from harness.render.denoise import denoise, denoiser_status
from harness.render.images import linear_to_srgb
from harness.render.integrator import FALLBACK, SweepOcclusion, studio_integrator_reason
from harness.render.integrator import NAME as STUDIO
from harness.render.integrator import register as register_studio
from harness.render.scene import (
    CameraPose,
    SceneSpec,
    bounding_sphere,
    up_vector,
    view_direction,
)
from harness.render.studio import (
    Rig,
    light_position,
    profile_half_planes,
    rig_frame,
    sky_image,
    sweep_mesh,
    sweep_profile,
)
from harness.render.variant import init_mitsuba
from smear import vertex_normals

log = logging.getLogger(__name__)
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
    aux: float = 0.0
    denoise: float = 0.0
    adaptive: float = 0.0  # of ``render``: adaptive sampling's second pass
    flat: float = 0.0
    effects: float = 0.0


@dataclass
class FrameBuffers:
    """The buffers of the last rendered frame (``(H,W,C)`` float32, linear).

    ``shown`` is what the PNG and video show (denoised, exposed, tone-mapped, painted
    values composited); ``raw`` is the renderer's unbiased beauty before all that;
    ``albedo`` and ``normal`` are the denoiser's guides (None without denoising).
    """

    shown: NDArray[np.float32]
    raw: NDArray[np.float32]
    albedo: NDArray[np.float32] | None = None
    normal: NDArray[np.float32] | None = None
    effects: dict[str, float] = field(default_factory=dict)

    def layers(self) -> dict[str, NDArray[np.float32]]:
        """Extra EXR layers: the raw beauty and the denoiser's guides."""
        out = {"raw": self.raw}
        if self.albedo is not None and self.normal is not None:
            out |= {"albedo": self.albedo, "normal": self.normal}
        return out


def tone_map(rgb: NDArray[np.float32], *, exposure: float, tone: str) -> NDArray[np.float32]:
    """Exposure (stops) and tone curve, linear in, display-referred linear out (so the
    sRGB encoding of the result is the picture).

    ``filmic`` is Narkowicz's fit of the ACES reference rendering transform,
    ``f(x) = x (2.51 x + 0.03) / (x (2.43 x + 0.59) + 0.14)`` applied to ``0.6 x`` (its
    intended input scale): a toe that deepens shadows and a shoulder that rolls highlights
    off instead of clipping them. ``standard`` is the identity (values above 1 clip in
    the PNG).
    """
    x = np.asarray(rgb, dtype=np.float32) * np.float32(2.0**exposure)
    if tone == "standard":
        return x
    x = np.maximum(x, 0.0) * np.float32(0.6)
    y = (x * (2.51 * x + 0.03)) / (x * (2.43 * x + 0.59) + 0.14)
    return np.clip(y, 0.0, 1.0).astype(np.float32)


_warned: set[str] = set()
_warned_spp: set[int] = set()  # sample counts already warned about (not powers of two)

#: Distance of each light from the subject's center, in bounding radii: close enough for
#: a gentle falloff across the floor (a darker foreground and edges); the rim sits
#: between the subject and the sweep's wall.
_LIGHT_DISTANCE = {"key": 4.0, "fill": 4.0, "rim": 2.2}


@dataclass
class MitsubaRenderer:
    """A Mitsuba scene built once and re-rendered with new positions, colors or cameras.

    Parameters
    ----------
    spec : SceneSpec
    parts : list of RenderPart
    extent : (T,n,3) or (n,3) float array
        Points the lights and backdrop are placed for (every frame to be rendered).
    variant : str, optional
        Force a Mitsuba variant (see :func:`harness.render.variant.init_mitsuba`).
    vertex_colors : bool
        Create a per-vertex color attribute used as reflectance (weight views); with
        ``material.unlit_weights`` the painted values are shown exactly, unshaded.
    integrator : {"auto", "volpath"}
        ``auto``: :mod:`harness.render.integrator`'s ``studio_direct`` where it applies,
        else Mitsuba's ``volpath``; ``volpath`` always (references, comparisons). Either
        way the lights' spheres cast no shadow and hide nothing (``studio_direct`` does
        not trace them; ``volpath``'s rays pass through their ``null`` BSDF).

    Attributes
    ----------
    denoised : bool
        Whether frames are denoised (``render.denoise`` and OIDN available).
    denoise_note : str
        Which denoiser, or why frames are not denoised.
    integrator_note : str
        Which integrator renders the beauty, and why.
    spp : int
        Samples per pixel the sampler really takes (``render.spp`` rounded as it needs).
    last : FrameBuffers or None
        Buffers of the last frame rendered.
    """

    spec: SceneSpec
    parts: list[RenderPart]
    extent: FloatArray
    variant: str | None = None
    vertex_colors: bool = False
    integrator: str = "auto"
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
        self._pts = pts
        up = up_vector(spec.camera.up)
        self._up = up
        self._floor = float(np.min(pts @ up))
        r = spec.render
        self._flat = self.vertex_colors and spec.material.unlit_weights
        scene: dict[str, Any] = {"type": "scene"}
        backdrop = spec.ground.enabled and r.background != "transparent"
        # lights are never seen directly; with a backdrop the sky is not either
        hide = bool(r.background == "transparent" or backdrop)
        if self.integrator not in ("auto", FALLBACK):
            raise ValueError(f"integrator must be 'auto' or {FALLBACK!r}, got {self.integrator!r}")
        if self.integrator == FALLBACK:
            studio, self.integrator_note = False, f"{FALLBACK} (requested)"
        else:
            studio, self.integrator_note = studio_integrator_reason(
                variant=str(mi.variant()),
                max_depth=int(r.max_depth),
                opaque=all(p.opacity >= 1.0 for p in self.parts),
            )
        if studio:
            register_studio(mi)
            scene["integrator"] = self._studio_props(hide_emitters=hide)
        else:
            scene["integrator"] = {
                "type": FALLBACK,
                "max_depth": int(r.max_depth),
                "hide_emitters": hide,
            }
        filt = {"box": "box", "gaussian": "gaussian", "tent": "tent"}[r.filter]
        # Adaptive sampling (harness.render.adaptive) builds its own wavefronts of
        # studio_direct (a JIT variant). Mitsuba's volpath, which picks one light per
        # sample, is far noisier at a few samples (a translucent overlay's frame at 4 + 16
        # in 20% showed dark specks after denoising): it takes twice the power of two at or
        # above the adaptive mean in every pixel (16 and 64 for the presets).
        wants_adaptive = int(r.adaptive_spp) > 0 and float(r.adaptive_fraction) > 0.0
        self.adaptive = wants_adaptive and studio
        # twice the power of two at or above the adaptive mean (also the painted pass's)
        plan = tier_plan(r.adaptive_spp, r.adaptive_fraction)
        uniform = 2 * uniform_equivalent(r.spp, plan)
        base_spp = int(r.spp)
        if wants_adaptive and not self.adaptive:
            base_spp = uniform
            log.info(
                "adaptive sampling needs %s: %s takes %d spp in every pixel instead",
                STUDIO,
                self.integrator_note,
                base_spp,
            )
        scene["sensor"] = self._sensor_dict(filt, base_spp)
        self._add_environment(scene)
        self._rig = rig_frame(center, self._floor, self._rig_direction(), up)
        # studio_direct samples the lights from a scene of their own, which it never traces
        lights: dict[str, Any] = {"type": "scene"} if studio else scene
        self._add_lights(lights)
        self._backdrop = backdrop
        if backdrop:
            scene["backdrop"] = self._backdrop_shape()
        self._keys: list[str] = []
        for i, part in enumerate(self.parts):
            key = f"part{i}"
            scene[key] = self._make_mesh(key, part)
            self._keys.append(key)
        self.scene = mi.load_dict(scene)
        self.params = mi.traverse(self.scene)
        self._light_scene: Any = None
        self._light_params = self.params
        # studio_direct traces the shadow rays from inside the sweep in a scene of the
        # subject alone (the backdrop's part is analytic: see the integrator's notes)
        self._occluders: Any = None
        self._occluder_params: Any = None
        self._sweep: SweepOcclusion | None = None
        if studio:
            self._light_scene = mi.load_dict(lights)
            self._light_params = mi.traverse(self._light_scene)
            if backdrop:
                self._sweep = SweepOcclusion(mi)
                self._set_sweep_occlusion()
            if backdrop and r.split_shadows:
                occ: dict[str, Any] = {"type": "scene"}
                for key, part in zip(self._keys, self.parts, strict=True):
                    occ[key] = self._occluder_mesh(key, part)
                self._occluders = mi.load_dict(occ)
                self._occluder_params = mi.traverse(self._occluders)
                self.integrator_note += "; split shadow rays (render.split_shadows)"
            self._wire_studio(self.scene.integrator())
        self.spp = int(self.scene.sensors()[0].sampler().sample_count())
        if self.spp != base_spp:
            log.info("%s sampler: %d spp rounded to %d", r.sampler, base_spp, self.spp)
        #: The second pass's tiers, ``(share of the frame, samples per pixel)``, noisiest
        #: first (none without adaptive sampling; the samples as the second pass's
        #: pixel-keyed sampler rounds them), and how many pixels they sampled in the last
        #: frame.
        self.extra_tiers: list[tuple[float, int]] = []
        self.extra_tier_pixels: list[int] = []
        self.extra_pixels = 0
        #: Samples of the painted (unlit) parts' pass: twice the mean samples of the beauty
        #: (its edges are the subject's silhouette, which the beauty's pixels only share).
        self.flat_spp = uniform if wants_adaptive else self.spp
        if self.adaptive:
            for share, k in plan:  # two tiers
                used = keyed_sample_count(k)
                if used != k:
                    log.info("adaptive sampling: %d spp rounded to %d (a grid)", k, used)
                self.extra_tiers.append((share, used))
        # (the adaptive passes sum each pixel's samples in one order: any count is stable)
        if not self.adaptive and self.spp & (self.spp - 1) and self.spp not in _warned_spp:
            # measured: 49 spp differ by 1-2 ulps from one render to the next, 64 do not
            _warned_spp.add(self.spp)
            log.warning(
                "%d spp is not a power of two: Mitsuba then adds the samples into the film "
                "in no fixed order, so repeated renders may differ in their last bits "
                "(4, 16, 64 ... give bit-identical images)",
                self.spp,
            )
        self._flat_scene = self._build_flat_scene(filt) if self._flat else None
        self.denoised = False
        self.denoise_note = "off (render.denoise = false)"
        if r.denoise:
            ok, why = denoiser_status()
            self.denoised = ok
            self.denoise_note = why if ok else f"not denoised: {why}"
            if not ok and why not in _warned:
                _warned.add(why)
                log.warning("rendering without denoising: %s", why)
        # with adaptive sampling, studio_direct gives the denoiser's guides from the first
        # pass's own samples; otherwise a pass of Mitsuba's aov integrator does
        self._fused_guides = self.denoised and self.adaptive
        if self.denoised and not self._fused_guides:
            self._aux_integrator = mi.load_dict(
                {"type": "aov", "aovs": "albedo:albedo,normal:sh_normal"}
            )
        self.last: FrameBuffers | None = None
        self._camera_params: list[Any] = []
        self.effects_pass: Any = None
        self.setup_seconds = time.perf_counter() - t0

    # ------------------------------------------------------------------ building

    def _add_environment(self, scene: dict[str, Any]) -> None:
        """The sky (zenith to horizon, black below: no sample is spent under the floor) or
        a uniform environment."""
        mi, lt = self.mi, self.spec.light
        if not _lit(lt.env_intensity):
            return
        if lt.environment == "uniform":
            scene["environment"] = {
                "type": "constant",
                "radiance": {"type": "rgb", "value": float(lt.env_intensity)},
            }
            return
        T = mi.ScalarTransform4f
        scene["environment"] = {
            "type": "envmap",
            "bitmap": mi.Bitmap(sky_image(lt.env_intensity, 0.55 * lt.env_intensity)),
            # irradiance of the sky on an upward surface, like the lights' weights
            # (measured: 2.7 dB better than equal weights at 16 spp, denoised; 0.6 dB
            # better than square-root weights)
            "sampling_weight": math.pi * 0.78 * lt.env_intensity,
            "to_world": T().rotate([1, 0, 0], 90) if self.spec.camera.up == "z" else T(),
        }

    def _add_lights(self, scene: dict[str, Any]) -> None:
        """Key, fill and rim: spheres of the rig whose irradiance at the subject's center is
        their ``*_intensity``."""
        T, lt = self.mi.ScalarTransform4f, self.spec.light
        self._lights: list[tuple[str, float, float, float, float]] = []
        self._light_centers: dict[int, FloatArray] = {}
        for name in ("key", "fill", "rim"):
            intensity = float(getattr(lt, f"{name}_intensity"))
            if not _lit(intensity):
                continue
            az = float(getattr(lt, f"{name}_azimuth"))
            el = float(getattr(lt, f"{name}_elevation"))
            size = max(float(getattr(lt, f"{name}_size")), 1e-3)
            dist = _LIGHT_DISTANCE[name] * self.radius
            rho = size * dist
            sin_a = min(rho / dist, 0.99)
            radiance = intensity / (math.pi * sin_a**2)
            c = self._light_center(self._rig, az, el, dist, rho)
            self._light_centers[len(self._lights)] = c
            scene[f"{name}_light"] = {
                "type": "sphere",
                "to_world": T().translate([float(x) for x in c]).scale(float(rho)),
                # a null BSDF: the sphere emits but is never seen or reflected
                "bsdf": {"type": "null"},
                "emitter": {
                    "type": "area",
                    "radiance": {"type": "rgb", "value": radiance},
                    # emitters are sampled in proportion to what they give the subject
                    "sampling_weight": intensity,
                },
            }
            self._lights.append((name, az, el, dist, rho))

    def _backdrop_shape(self) -> Any:
        """The backdrop as a Mitsuba mesh (vertex normals from numpy)."""
        mi = self.mi
        Vb, Fb = self._backdrop_mesh()
        mesh = mi.Mesh(
            "backdrop", vertex_count=Vb.shape[0], face_count=Fb.shape[0], has_vertex_normals=True
        )
        bp = mi.traverse(mesh)
        bp["vertex_positions"] = _buffer(bp["vertex_positions"], Vb.astype(np.float32))
        bp["faces"] = _buffer(bp["faces"], Fb.astype(np.uint32))
        bp["vertex_normals"] = _buffer(
            bp["vertex_normals"], vertex_normals(Vb, Fb).astype(np.float32)
        )
        bp.update()
        color = {"type": "rgb", "value": [float(c) for c in self.spec.ground.color]}
        mesh.set_bsdf(
            mi.load_dict({"type": "twosided", "bsdf": {"type": "diffuse", "reflectance": color}})
        )
        return mesh

    def _build_flat_scene(self, filt: str) -> Any:
        """The painted parts alone, read through their albedo with coverage as alpha: the
        exact painted values of unlit weight views."""
        mi = self.mi
        flat: dict[str, Any] = {"type": "scene", "sensor": self._sensor_dict(filt)}
        for key, part in zip(self._keys, self.parts, strict=True):
            if not part.own_color:
                flat[key] = self._make_mesh(key, part)
        scene = mi.load_dict(flat)
        self._flat_params = mi.traverse(scene)
        self._flat_integrator = mi.load_dict(
            {"type": "aov", "aovs": "albedo:albedo", "integrator": {"type": "path", "max_depth": 1}}
        )
        return scene

    def _sensor_dict(self, filt: str, spp: int | None = None) -> dict[str, Any]:
        mi, spec, r = self.mi, self.spec, self.spec.render
        c, up = self.center, up_vector(spec.camera.up)
        return {
            "type": "perspective",
            "fov": float(spec.camera.fov),
            "fov_axis": "y",
            "to_world": mi.ScalarTransform4f().look_at(
                origin=[float(x) for x in c + view_direction(0.0, 0.0, spec.camera.up)],
                target=[float(x) for x in c],
                up=[float(x) for x in up],
            ),
            "film": {
                "type": "hdrfilm",
                "width": int(r.width),
                "height": int(r.height),
                "rfilter": {"type": filt},
                "pixel_format": "rgba",
            },
            "sampler": {"type": r.sampler, "sample_count": int(r.spp if spp is None else spp)},
        }

    def _rig_direction(self) -> FloatArray:
        c = self.spec.camera
        return view_direction(c.azimuth, c.elevation, c.up)

    def _backdrop_size(self) -> dict[str, float]:
        """The sweep's (or the plain floor's) dimensions for the current rig, from the
        extent: the keywords of :func:`sweep_mesh`."""
        R = self.radius
        big = 12.0 * R
        if self.spec.ground.backdrop == "plane":
            return {"back": big, "curve": 0.0, "front": big, "half_width": big, "height": big}
        s = (self._pts - self._rig.origin) @ self._rig.h
        gap = 2.0 * R
        back = max(float(-s.min()), 0.0) + gap
        return {"back": back, "curve": gap, "front": big, "half_width": big, "height": big}

    def _backdrop_mesh(self, size: dict[str, float] | None = None) -> tuple[FloatArray, IntArray]:
        """The sweep (or a plain floor) for the current rig, sized from the extent (or as
        ``size`` gives, :meth:`_backdrop_size`)."""
        return sweep_mesh(self._rig, **(size or self._backdrop_size()))

    def _set_sweep_occlusion(self, size: dict[str, float] | None = None) -> None:
        """Give the studio integrators the current rig's sweep
        (:class:`harness.render.integrator.SweepOcclusion`; ``size`` as for
        :meth:`_backdrop_mesh`), then which lights lie in it."""
        if self._sweep is None:
            return
        rig, size = self._rig, size or self._backdrop_size()
        self._sweep_planes = profile_half_planes(
            *sweep_profile(**{k: v for k, v in size.items() if k != "half_width"})
        )
        self._sweep.set(
            origin=rig.origin,
            axes=(rig.h, rig.side, rig.up),
            half_planes=self._sweep_planes,
            half_width=size["half_width"],
            height=size["height"],
            front=size["front"],
            tol=1e-4 * self.radius,
        )
        self._set_lights_inside()

    def _set_lights_inside(self) -> None:
        """Which lights' spheres lie wholly inside the sweep (after a light moved)."""
        if self._sweep is None:
            return
        rig, planes = self._rig, self._sweep_planes
        inside = []
        for i, (_name, _az, _el, _dist, rho) in enumerate(self._lights):
            c = self._light_centers[i] - rig.origin
            q = np.array([c @ rig.h, c @ rig.up])
            # the whole sphere, with a margin: its samples are on its surface
            inside.append(bool(np.all(planes[:, :2] @ q + 1.001 * rho <= planes[:, 2])))
        self._sweep.light_inside = inside

    def _light_center(
        self,
        rig: Rig,
        az: float,
        el: float,
        dist: float,
        rho: float,
        pose: CameraPose | None = None,
    ) -> FloatArray:
        """A light's center: raised so the whole sphere stays above the floor, and, for a
        camera ``pose``, raised in elevation until the sphere is out of the picture (a
        light seen by the camera would hide what is behind it)."""
        for lift_el in range(0, 90, 5):
            e = min(el + lift_el, 85.0)
            c = light_position(rig, self.center, azimuth=az, elevation=e, distance=dist)
            height = float(np.dot(c, self._up)) - self._floor
            c = c + max(1.05 * rho + 0.05 * self.radius - height, 0.0) * self._up
            if pose is None or not self._sphere_in_view(c, rho, pose):
                return c
        return c

    def _sphere_in_view(self, c: FloatArray, rho: float, pose: CameraPose) -> bool:
        """Whether the sphere ``(c, rho)`` may intersect the camera's view frustum."""
        from harness.render.framing import camera_basis

        o = np.asarray(pose.origin, dtype=np.float64)
        x, y, z = (float(v) for v in camera_basis(o - np.asarray(pose.target), pose.up) @ (c - o))
        ty = math.tan(math.radians(pose.fov) / 2.0)
        tx = ty * self.spec.render.width / self.spec.render.height
        pad = 1.1 * rho
        if z + pad <= 0.0:  # behind the camera
            return False
        # distance of the center outside each side plane, planes of slope tx / ty
        out_x = (abs(x) - tx * z) / math.sqrt(1.0 + tx * tx)
        out_y = (abs(y) - ty * z) / math.sqrt(1.0 + ty * ty)
        return out_x < pad and out_y < pad

    def _set_rig(self, pose: CameraPose) -> None:
        """Turn the lights and the backdrop to face the camera ``pose``; keep every light
        out of its picture."""
        direction = np.asarray(pose.origin) - np.asarray(pose.target)
        rig = rig_frame(self.center, self._floor, direction, self._up)
        turned = not np.allclose(rig.h, self._rig.h, atol=1e-9)
        self._rig = rig
        T = self.mi.ScalarTransform4f
        moved = False
        for i, (name, az, el, dist, rho) in enumerate(self._lights):
            c = self._light_center(rig, az, el, dist, rho, pose)
            if self._light_centers.get(i) is None or not np.allclose(self._light_centers[i], c):
                moved = True
                self._light_centers[i] = c
                self._light_params[f"{name}_light.to_world"] = (
                    T().translate([float(x) for x in c]).scale(float(rho))
                )
        if turned and self._backdrop:
            # the sweep's depth follows the subject's extent along the new view, so its
            # rows and columns (hence its vertex and face counts) may change: the faces
            # are replaced with the vertices (old faces on a new layout left holes in the
            # floor: a quarter of a 12-view turntable of the thrown object)
            size = self._backdrop_size()  # a pass over the extent: once per turn
            Vb, Fb = self._backdrop_mesh(size)
            key = "backdrop.vertex_positions"
            self.params[key] = _buffer(self.params[key], Vb.astype(np.float32))
            key = "backdrop.vertex_normals"
            self.params[key] = _buffer(self.params[key], vertex_normals(Vb, Fb).astype(np.float32))
            key = "backdrop.faces"
            self.params[key] = _buffer(self.params[key], Fb.astype(np.uint32))
            self._set_sweep_occlusion(size)
        elif moved:
            self._set_lights_inside()

    def _occluder_mesh(self, key: str, part: RenderPart) -> Any:
        """A part as the shadow rays' scene holds it: positions (set with the others' by
        :meth:`set_positions`) and faces, no normals, texture or material of its own."""
        mesh = self.mi.Mesh(
            key,
            vertex_count=part.vertices.size,
            face_count=part.faces.shape[0],
            has_vertex_normals=False,
        )
        p = self.mi.traverse(mesh)
        p["faces"] = _buffer(p["faces"], part.faces.astype(np.uint32))
        p.update()
        return mesh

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

    def add_camera_params(self, params: list[Any]) -> None:
        """Parameters of other scenes (effect layers) whose camera follows this one's."""
        self._camera_params.extend(params)

    def key_direction(self) -> FloatArray:
        """Unit vector from the subject's center toward the key light (or the first light,
        or straight up without lights)."""
        names = [lt[0] for lt in self._lights]
        if names:
            i = names.index("key") if "key" in names else 0
            d = np.asarray(self._light_centers[i], dtype=np.float64) - self.center
            n = float(np.linalg.norm(d))
            if n > 0:
                return np.asarray(d / n, dtype=np.float64)
        return np.asarray(self._up, dtype=np.float64)

    def _param_sets(self) -> list[Any]:
        return [self.params] + ([self._flat_params] if self._flat_scene is not None else [])

    def _geometry_param_sets(self) -> list[Any]:
        """The parameters of every scene holding the subject's meshes."""
        extra = [self._occluder_params] if self._occluder_params is not None else []
        return self._param_sets() + extra

    def studio_integrator(self, **props: Any) -> Any:
        """A new ``studio_direct`` integrator that samples this renderer's lights (``props``:
        its properties, e.g. ``skip_dark``); for a renderer that uses ``studio_direct``."""
        if self._light_scene is None:
            raise ValueError(f"this renderer does not use {STUDIO}: {self.integrator_note}")
        integrator = self.mi.load_dict(self._studio_props(hide_emitters=True) | props)
        self._wire_studio(integrator)
        return integrator

    def _studio_props(self, *, hide_emitters: bool) -> dict[str, Any]:
        """The ``studio_direct`` dictionary this scene's settings give."""
        return {
            "type": STUDIO,
            "hide_emitters": hide_emitters,
            "terminator_offset": self.spec.render.shadow_terminator == "offset",
        }

    def _wire_studio(self, integrator: Any) -> None:
        """Give a ``studio_direct`` integrator this renderer's lights (from their own scene)
        and the shapes its shadow terminator offset would not move: the backdrop (a floor
        and a sweep that curves up towards the camera: concave)."""
        order = {f"{name}_light": i for i, (name, *_rest) in enumerate(self._lights)}
        integrator.lights = sorted(
            self._light_scene.emitters(), key=lambda em: order[em.get_shape().id()]
        )
        integrator.unlifted = [s for s in self.scene.shapes() if s.id() == "backdrop"]
        integrator.occluders = self._occluders
        integrator.backdrop = self._sweep

    def update(self) -> None:
        """Apply the pending position, color and camera changes to the scene (:meth:`render`
        does it first; call it to use the scene otherwise, e.g. for an effects pass over an
        image rendered by another renderer with the same subject)."""
        for params in self._geometry_param_sets():
            params.update()
        if self._light_scene is not None:
            self._light_params.update()

    def set_positions(self, V: FloatArray) -> None:
        """Move every part to the global vertex positions ``V`` ``(n,3)``."""
        V = np.asarray(V, dtype=np.float64)
        for key, part in zip(self._keys, self.parts, strict=True):
            Vp = V[part.vertices]
            # Normals from numpy, not Mitsuba's parallel scatter-add (whose summation order
            # varies from run to run and would change the image in the last bits).
            N = vertex_normals(Vp, part.faces)
            N[~N.any(axis=1)] = (0.0, 0.0, 1.0)  # isolated vertices: any unit vector
            for params in self._geometry_param_sets():
                name = f"{key}.vertex_positions"
                if name not in params:
                    continue
                params[name] = _buffer(params[name], Vp.astype(np.float32))
                name = f"{key}.vertex_normals"
                if name in params:  # not in the shadow rays' scene
                    params[name] = _buffer(params[name], N.astype(np.float32))

    def set_colors(self, C: FloatArray) -> None:
        """Per-vertex linear reflectance ``C`` ``(n,3)`` (needs ``vertex_colors=True``)."""
        if not self.vertex_colors:
            raise ValueError("this renderer was built without vertex colors")
        C32 = np.asarray(C, dtype=np.float32)
        for key, part in zip(self._keys, self.parts, strict=True):
            if part.own_color:
                continue
            for params in self._param_sets():
                name = f"{key}.vertex_color"
                params[name] = _buffer(params[name], C32[part.vertices])

    def sampling_info(self) -> dict[str, Any]:
        """What a manifest records about the samples: ``spp_used`` (every pixel's), and
        ``adaptive_spp_used`` and ``adaptive_shares``: the samples each tier of the second
        pass gives its pixels and the tiers' shares of the pixels, noisiest first, and
        ``adaptive_fraction``: their sum (empty, empty and 0 without adaptive sampling)."""
        return {
            "spp_used": self.spp,
            "adaptive_spp_used": [k for _, k in self.extra_tiers],
            "adaptive_shares": [share for share, _ in self.extra_tiers],
            "adaptive_fraction": (
                float(self.spec.render.adaptive_fraction) if self.adaptive else 0.0
            ),
        }

    def _display_luminance(self, y: NDArray[np.float64]) -> NDArray[np.float32]:
        """The displayed value of linear luminance ``y``: exposure, tone curve and sRGB
        encoding (what the second pass's choice of pixels weighs noise by)."""
        r = self.spec.render
        return linear_to_srgb(tone_map(np.asarray(y), exposure=r.exposure, tone=r.tone))

    @property
    def extra_spp(self) -> float:
        """The second pass's mean samples per chosen pixel (0 without adaptive sampling)."""
        share = sum(s for s, _ in self.extra_tiers)
        return sum(s * k for s, k in self.extra_tiers) / share if share > 0 else 0.0

    def set_camera(self, pose: CameraPose) -> None:
        """Aim the camera; the light rig and the backdrop turn with its azimuth."""
        mi = self.mi
        to_world = mi.ScalarTransform4f().look_at(
            origin=list(pose.origin), target=list(pose.target), up=list(pose.up)
        )
        x_fov = _x_fov(pose.fov, self.spec.render.width, self.spec.render.height)
        for params in self._param_sets() + self._camera_params:
            params["sensor.to_world"] = to_world
            params["sensor.x_fov"] = x_fov
        self._set_rig(pose)

    def render(self, *, frame: int = 0, effects: Any = None) -> NDArray[np.float32]:
        """Render with the current state: ``(H,W,4)`` float32 linear RGBA, as shown.

        ``frame`` changes the seed when ``render.seed_policy`` is ``"frame"``. The buffers
        (raw beauty, denoiser guides) are kept in :attr:`last`. ``effects`` (an
        :class:`harness.render.effects.EffectsFrame`) is drawn over the frame by
        :attr:`effects_pass` (multiples and motion lines).
        """
        mi = self.mi
        r = self.spec.render
        timing = FrameTiming()
        fx_stats: dict[str, float] = {}
        t0 = time.perf_counter()
        self.update()
        t1 = time.perf_counter()
        seed = int(r.seed) + (int(frame) if r.seed_policy == "frame" else 0)
        guides = None
        if self.adaptive:
            integrator = self.scene.integrator()
            if self._fused_guides:  # studio_direct's own attribute
                integrator.guides = True
            try:
                frame_buf = render_adaptive(
                    mi,
                    self.scene,
                    spp=self.spp,
                    tiers=self.extra_tiers,
                    seed=seed,
                    aovs=6 if self._fused_guides else 0,
                    display=self._display_luminance,
                )
            finally:
                if self._fused_guides:
                    integrator.guides = False
            raw, guides = frame_buf.rgba, frame_buf.aovs
            self.extra_tier_pixels = [int(px.size) for px, _ in frame_buf.tiers]
            self.extra_pixels = sum(self.extra_tier_pixels)
            timing.adaptive = frame_buf.second_seconds
        else:
            # spp every time: mi.render(spp=N) changes the sampler's count for later calls
            raw = np.array(mi.render(self.scene, seed=seed, spp=self.spp), dtype=np.float32)
        t2 = time.perf_counter()
        timing.update, timing.render = t1 - t0, t2 - t1
        shown = raw.copy()
        albedo = normal = None
        rgb = raw[..., :3]
        if self.denoised:
            if guides is None:
                aux = np.array(
                    mi.render(
                        self.scene, integrator=self._aux_integrator, spp=int(r.aux_spp), seed=seed
                    ),
                    dtype=np.float32,
                )
                # mi.render(spp=N) leaves the sampler at N: give it back its own count
                self.scene.sensors()[0].sampler().set_sample_count(self.spp)
            else:
                aux = guides
            t3 = time.perf_counter()
            albedo, normal = aux[..., 0:3], aux[..., 3:6]
            rgb = denoise(
                raw,
                albedo=albedo,
                normal=normal,
                prefilter=r.aux_prefilter,
                clean_aux=r.aux_clean,
                quality=r.denoise_quality,
            )
            timing.aux, timing.denoise = t3 - t2, time.perf_counter() - t3
        shown[..., :3] = tone_map(rgb, exposure=r.exposure, tone=r.tone)
        if self._flat_scene is not None:
            t4 = time.perf_counter()
            flat = np.array(
                mi.render(
                    self._flat_scene, integrator=self._flat_integrator, seed=seed, spp=self.flat_spp
                ),
                dtype=np.float32,
            )
            cover, painted = flat[..., 3:4], flat[..., 4:7]
            shown[..., :3] = shown[..., :3] * (1.0 - cover) + painted
            # a thin dark outline just outside the silhouette, so values near the
            # backdrop's gray still read as the subject
            ring = np.clip(
                _dilate(cover[..., 0], _outline_width(cover.shape[0])) - cover[..., 0], 0, 1
            )
            shown[..., :3] *= 1.0 - 0.85 * ring[..., None]
            shown[..., 3:4] = np.maximum(shown[..., 3:4], cover)
            timing.flat = time.perf_counter() - t4
        if effects is not None and self.effects_pass is not None:
            t5 = time.perf_counter()
            shown = self.effects_pass.apply(shown, effects, seed=seed, spp=int(r.aux_spp))
            timing.effects = time.perf_counter() - t5
            fx_stats = dict(self.effects_pass.stats)
        self.last = FrameBuffers(
            shown=shown, raw=raw, albedo=albedo, normal=normal, effects=fx_stats
        )
        self.timings.append(timing)
        return shown


def _lit(intensity: float) -> bool:
    """Whether a light of this intensity (or irradiance weight) gives anything: Mitsuba
    holds it as float32, where 1e-320 is 0 (and a scene whose emitters all weigh 0 fails
    to load: "no probability mass")."""
    return bool(np.float32(intensity) > 0)


def _outline_width(height: int) -> int:
    """Outline width in pixels of painted views: 1 px up to 384 rows, then 1 per 384."""
    return max(1, round(height / 384))


def _dilate(mask: NDArray[np.float32], radius: int) -> NDArray[np.float32]:
    """Grey dilation of ``mask`` ``(H,W)`` by a ``(2r+1)^2`` square (vectorized shifts)."""
    out = mask.copy()
    H, W = mask.shape
    for dy in range(-radius, radius + 1):
        for dx in range(-radius, radius + 1):
            if dy == 0 and dx == 0:
                continue
            src = mask[max(0, -dy) : H - max(0, dy), max(0, -dx) : W - max(0, dx)]
            dst = out[max(0, dy) : H - max(0, -dy), max(0, dx) : W - max(0, -dx)]
            np.maximum(dst, src, out=dst)
    return out


def _x_fov(fov_y: float, width: int, height: int) -> float:
    """Horizontal fov (degrees) of a vertical fov on a ``width x height`` film."""
    half = math.radians(fov_y) / 2.0
    return math.degrees(2.0 * math.atan(math.tan(half) * width / height))


def _buffer(like: Any, values: NDArray[Any]) -> Any:
    """A Dr.Jit array of the type of ``like`` (it differs between variants) from numpy."""
    return type(like)(np.ascontiguousarray(values).ravel())
