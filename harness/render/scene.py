"""A small renderer-independent scene description, read from TOML.

Example (every key optional; these are the studio defaults)::

    [camera]
    path = "fixed"          # "fixed" (frames the whole animation), "follow" (tracks the
                            # subject at a constant size), "orbit" (turntables), or
                            # "gltf" (the input's animated glTF camera: its position,
                            # orientation and vertical fov at every frame; azimuth,
                            # elevation, fov and margin do not apply then)
    azimuth = 35.0          # degrees around the up axis, 0 = looking along -Z
    elevation = 18.0        # degrees above the horizon, in [-89.9, 89.9]
    fov = 30.0              # vertical field of view, degrees, in [0.01, 179]
    margin = 1.15           # the subject's projected box fills 1/margin of the frame
                            # (width or height, whichever binds)
    up = "y"                # "y" or "z"
    node = ""               # with path = "gltf": the camera node, by name (default: the
                            # first camera node of the glTF scene)

    [light]                 # a key + fill + rim rig that turns with the camera
    key_intensity = 3.5     # irradiance of the key light at the subject (<= 1e6)
    key_azimuth = -55.0     # degrees, relative to the camera azimuth (+ = camera right)
    key_elevation = 40.0
    key_size = 0.15         # radius of the spherical light / its distance, in [0, 1]
    fill_intensity = 0.5    # a dimmer light on the other side
    fill_azimuth = 70.0
    fill_elevation = 20.0
    fill_size = 0.3
    rim_intensity = 2.0     # behind the subject, for a bright silhouette edge
    rim_azimuth = 160.0
    rim_elevation = 35.0
    rim_size = 0.3
    env_intensity = 0.08    # sky radiance at the zenith (upper hemisphere only)
    environment = "sky"     # "sky" (zenith to horizon, black below) or "uniform"

    [ground]
    enabled = true
    backdrop = "sweep"      # "sweep": a cyclorama (floor curving into a wall behind the
                            # subject: no floor edge, no horizon); "plane": a large floor
    color = [0.12, 0.12, 0.12]  # linear reflectance (a mid-dark gray)

    [material]
    mode = "clay"           # "clay" (figures), "gltf" (base color factor + texture),
                            # "weights" (delta_bar painted), "beta"
    color = [0.8, 0.8, 0.8] # clay reflectance (linear)
    colormap = "gray"       # weight views: "gray" (white +1, black -1) or "diverging"
    unlit_weights = true    # painted values shown exactly (flat, not shaded): +1 is 255
                            # and -1 is 0 in the PNG; the backdrop stays lit

    [effects]               # how multiples and motion lines are drawn (smear.effects)
    ghost_color = [0.78, 0.78, 0.8]   # ghost copies (display values), lit from the key
    line_color = [0.03, 0.03, 0.035]  # ink of the motion lines
    lines_shading = "unlit" # "unlit" (flat ink) or "lit" (shaded like the ghosts)

    [render]
    width = 512
    height = 512
    spp = 4                 # samples of every pixel (rounded as the sampler needs; logged)
    adaptive_spp = 16       # more samples for the noisiest pixels, on average (0: every
                            # pixel gets spp): their noisiest quarter 2.5x the others' (30, 12)
    adaptive_fraction = 0.2 # the share of the pixels that get them (by estimated noise
                            # as displayed after the first pass; harness.render.adaptive)
    sampler = "multijitter" # or "stratified", "ldsampler", "orthogonal", "independent"
    seed = 0
    seed_policy = "fixed"   # "fixed": the same seed every frame (no flicker on still
                            # parts); "frame": seed + frame index
    filter = "box"          # box is bit-stable; "gaussian" is Mitsuba's default
    max_depth = 2           # 2 = direct light (3 adds a bounce of interreflection, at
                            # 1.6x the time per sample: measured on the Knight)
    background = "environment"   # or "transparent"
    denoise = true          # Intel Open Image Denoise on the beauty (raw kept in the EXR)
    aux_spp = 4             # samples of the albedo + normal pass the denoiser reads (with
                            # adaptive sampling and studio_direct the guides come from the
                            # first pass's samples instead, and this is not used)
    aux_prefilter = false   # denoise albedo and normal first (+0.9 dB, 2.4 s per 512x512 frame)
    aux_clean = true        # tell OIDN the guides are noise-free (its cleanAux) without
                            # prefiltering them: no fine grain with "fast" on smooth clay
                            # (final keeps false: "high" is 2.4x slower with it)
    denoise_quality = "fast"  # OIDN's filter quality: "fast" (half the time of "high",
                            # 0.4 dB less on the Knight), "balanced" or "high" (final's)
    exposure = 1.0          # stops (x 2^exposure before the tone curve)
    tone = "filmic"         # "filmic" (soft shoulder and toe) or "standard" (plain sRGB)
    shadow_terminator = "offset"  # shadow rays from the smooth surface the vertex normals
                            # describe (no jagged triangles at terminators); "none": from
                            # the flat triangles, the exact integral (studio_direct only)
    split_shadows = true    # shadow rays from inside the sweep traced against the subject
                            # alone, the sweep's part analytic (the same image, faster;
                            # studio_direct only)

Unknown sections or keys are errors naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from harness.errors import InputError, read_toml
from harness.validate import (
    Where,
    as_bool,
    as_choice,
    as_float,
    as_int,
    as_list,
    as_str,
    check_keys,
    float_item,
)
from smear.animation import Camera

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraSpec:
    path: Literal["fixed", "follow", "orbit", "gltf"] = "fixed"
    azimuth: float = 35.0
    elevation: float = 18.0
    fov: float = 30.0
    margin: float = 1.15
    up: Literal["y", "z"] = "y"
    node: str = ""


@dataclass(frozen=True)
class LightSpec:
    key_intensity: float = 3.5
    key_azimuth: float = -55.0
    key_elevation: float = 40.0
    key_size: float = 0.15
    fill_intensity: float = 0.5
    fill_azimuth: float = 70.0
    fill_elevation: float = 20.0
    fill_size: float = 0.3
    rim_intensity: float = 2.0
    rim_azimuth: float = 160.0
    rim_elevation: float = 35.0
    rim_size: float = 0.3
    env_intensity: float = 0.08
    environment: Literal["sky", "uniform"] = "sky"


@dataclass(frozen=True)
class GroundSpec:
    enabled: bool = True
    backdrop: Literal["sweep", "plane"] = "sweep"
    color: tuple[float, float, float] = (0.12, 0.12, 0.12)


@dataclass(frozen=True)
class MaterialSpec:
    mode: Literal["clay", "gltf", "weights", "beta"] = "clay"
    color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    colormap: Literal["gray", "diverging"] = "gray"
    unlit_weights: bool = True


@dataclass(frozen=True)
class EffectsLook:
    ghost_color: tuple[float, float, float] = (0.78, 0.78, 0.8)
    line_color: tuple[float, float, float] = (0.03, 0.03, 0.035)
    lines_shading: Literal["unlit", "lit"] = "unlit"


@dataclass(frozen=True)
class RenderSettings:
    width: int = 512
    height: int = 512
    spp: int = 4
    adaptive_spp: int = 16
    adaptive_fraction: float = 0.2
    seed: int = 0
    seed_policy: Literal["fixed", "frame"] = "fixed"
    filter: Literal["box", "gaussian", "tent"] = "box"
    sampler: Literal["multijitter", "stratified", "ldsampler", "orthogonal", "independent"] = (
        "multijitter"
    )
    max_depth: int = 2
    background: Literal["environment", "transparent"] = "environment"
    denoise: bool = True
    aux_spp: int = 4
    aux_prefilter: bool = False
    aux_clean: bool = True
    denoise_quality: Literal["high", "balanced", "fast"] = "fast"
    exposure: float = 1.0
    tone: Literal["filmic", "standard"] = "filmic"
    shadow_terminator: Literal["offset", "none"] = "offset"
    split_shadows: bool = True


@dataclass(frozen=True)
class SceneSpec:
    """Everything a renderer needs besides the meshes."""

    camera: CameraSpec = field(default_factory=CameraSpec)
    light: LightSpec = field(default_factory=LightSpec)
    ground: GroundSpec = field(default_factory=GroundSpec)
    material: MaterialSpec = field(default_factory=MaterialSpec)
    render: RenderSettings = field(default_factory=RenderSettings)
    effects: EffectsLook = field(default_factory=EffectsLook)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **sections: dict[str, Any]) -> SceneSpec:
        """A copy with some keys of some sections changed, e.g.
        ``spec.replace(render={"spp": 16})``."""
        changes = {}
        for name, values in sections.items():
            changes[name] = dataclasses.replace(getattr(self, name), **values)
        return _validate(dataclasses.replace(self, **changes), "<arguments>")


_SECTIONS = {
    "camera": CameraSpec,
    "light": LightSpec,
    "ground": GroundSpec,
    "material": MaterialSpec,
    "render": RenderSettings,
    "effects": EffectsLook,
}
_CHOICES = {
    ("effects", "lines_shading"): ("unlit", "lit"),
    ("camera", "path"): ("fixed", "follow", "orbit", "gltf"),
    ("camera", "up"): ("y", "z"),
    ("material", "mode"): ("clay", "gltf", "weights", "beta"),
    ("material", "colormap"): ("gray", "diverging"),
    ("render", "filter"): ("box", "gaussian", "tent"),
    ("render", "sampler"): ("multijitter", "stratified", "ldsampler", "orthogonal", "independent"),
    ("render", "background"): ("environment", "transparent"),
    ("render", "seed_policy"): ("fixed", "frame"),
    ("render", "tone"): ("filmic", "standard"),
    ("render", "denoise_quality"): ("high", "balanced", "fast"),
    ("render", "shadow_terminator"): ("offset", "none"),
    ("ground", "backdrop"): ("sweep", "plane"),
    ("light", "environment"): ("sky", "uniform"),
}


#: Ranges of the numeric keys (keyword arguments of :func:`harness.validate.as_int` /
#: :func:`~harness.validate.as_float`); numbers not listed only need to be finite.
#: The bounds keep to what the renderer takes: a fov of 1e-320 passes ``> 0`` but Mitsuba
#: refuses it, an elevation within 1e-10 degrees of the pole makes the camera's up vector
#: parallel to its view, and lights past about 1e30 give infinite pixels (1e6 is 20 stops
#: above the defaults, beyond what the exposure range can bring back).
VALUE_RANGES: dict[tuple[str, str], dict[str, Any]] = {
    ("camera", "elevation"): {"ge": -89.9, "le": 89.9},
    ("camera", "fov"): {"ge": 0.01, "le": 179.0},
    **{("light", f"{n}_intensity"): {"ge": 0.0, "le": 1e6} for n in ("key", "fill", "rim", "env")},
    # the radius of a light over its distance (the renderer caps its apparent size at 0.99)
    **{("light", f"{n}_size"): {"ge": 0.0, "le": 1.0} for n in ("key", "fill", "rim")},
    ("camera", "margin"): {"ge": 0.1, "le": 100.0},
    ("render", "width"): {"ge": 1, "le": 16384},
    ("render", "height"): {"ge": 1, "le": 16384},
    ("render", "spp"): {"ge": 1, "le": 1 << 20},
    ("render", "aux_spp"): {"ge": 1, "le": 1 << 16},
    ("render", "adaptive_spp"): {"ge": 0, "le": 1 << 16},
    ("render", "adaptive_fraction"): {"ge": 0.0, "le": 1.0},
    ("render", "max_depth"): {"ge": 1, "le": 64},
    ("render", "seed"): {"ge": 0, "le": (1 << 32) - 1},
    ("render", "exposure"): {"ge": -20.0, "le": 20.0},
}


def parse_scene(data: dict[str, Any], *, source: str = "<scene>") -> SceneSpec:
    """Validate a scene table (from TOML) into a :class:`SceneSpec`.

    Every value is read with the shared readers of :mod:`harness.validate`: choices,
    booleans (``true`` / ``false`` only), integers (no booleans, integral floats accepted),
    finite numbers in their ranges, colors of 3 numbers in [0, 1].

    Raises
    ------
    InputError
        Naming ``source`` and the unknown section, key or bad value.
    """
    if not isinstance(data, Mapping):
        raise InputError(source, "the scene must be a table")
    sections: dict[str, Any] = {}
    for name, table in data.items():
        if name not in _SECTIONS:
            raise InputError(source, f"unknown section [{name}] (known: {', '.join(_SECTIONS)})")
        if not isinstance(table, Mapping):
            raise InputError(source, f"[{name}] must be a table")
        cls = _SECTIONS[name]
        keys = {f.name for f in dataclasses.fields(cls)}
        check_keys(table, keys, source, f"[{name}]")
        sections[name] = _read_section(name, cls(), table, source)
    return SceneSpec(**sections)


def _read_section(name: str, base: Any, values: Mapping[str, Any], source: str) -> Any:
    """``base`` (a section dataclass) with ``values`` read and checked over it."""
    where = Where(source, f"[{name}] ")
    out: dict[str, Any] = {}
    for key, v in values.items():
        default = getattr(base, key)
        k = where.key(key)
        rng = VALUE_RANGES.get((name, key), {})
        if (name, key) in _CHOICES:
            out[key] = as_choice(v, _CHOICES[(name, key)], source, k)
        elif isinstance(default, bool):
            out[key] = as_bool(v, source, k)
        elif isinstance(default, int):
            out[key] = as_int(v, source, k, **rng)
        elif isinstance(default, float):
            out[key] = as_float(v, source, k, **rng)
        elif isinstance(default, str):  # names
            out[key] = as_str(v, source, k, nonempty=False)
        elif isinstance(default, tuple):  # colors
            out[key] = tuple(as_list(v, source, k, float_item(source, ge=0.0, le=1.0), length=3))
        else:  # pragma: no cover (every field has a rule)
            out[key] = v
    return dataclasses.replace(base, **out)


def _validate(spec: SceneSpec, source: str) -> SceneSpec:
    """``spec`` with every value read again by :func:`parse_scene`'s rules (normalized:
    integral floats become integers, numbers floats, colors tuples)."""
    sections = {}
    for name, cls in _SECTIONS.items():
        section = getattr(spec, name)
        values = {f.name: getattr(section, f.name) for f in dataclasses.fields(cls)}
        sections[name] = _read_section(name, cls(), values, source)
    return SceneSpec(**sections)


def load_scene(path: str | os.PathLike[str] | None) -> SceneSpec:
    """Read a scene TOML file; ``None`` gives the studio defaults."""
    if path is None:
        return SceneSpec()
    p = Path(path)
    data = read_toml(p, what="scene file")
    try:
        return parse_scene(data, source=str(p))
    except TypeError as err:  # pragma: no cover (keys are checked first)
        raise InputError(p, str(err)) from None


# ----------------------------------------------------------------------------- cameras


@dataclass(frozen=True)
class CameraPose:
    """A pinhole camera: position, look-at target, up vector, vertical fov (degrees)."""

    origin: tuple[float, float, float]
    target: tuple[float, float, float]
    up: tuple[float, float, float]
    fov: float


def up_vector(up: str) -> FloatArray:
    return np.array([0.0, 0.0, 1.0]) if up == "z" else np.array([0.0, 1.0, 0.0])


def view_direction(azimuth: float, elevation: float, up: str) -> FloatArray:
    """Unit vector from the target to the camera."""
    az, el = math.radians(azimuth), math.radians(elevation)
    # y-up: azimuth 0 puts the camera on +Z looking along -Z
    x, h, z = math.cos(el) * math.sin(az), math.sin(el), math.cos(el) * math.cos(az)
    if up == "z":
        return np.array([x, -z, h])
    return np.array([x, h, z])


def bounding_sphere(points: FloatArray) -> tuple[FloatArray, float]:
    """Centre of the axis-aligned bounding box and half its diagonal."""
    P = np.asarray(points, dtype=np.float64).reshape(-1, 3)
    lo, hi = P.min(axis=0), P.max(axis=0)
    return (lo + hi) / 2.0, max(float(np.linalg.norm(hi - lo)) / 2.0, 1e-9)


def camera_path(
    frames: FloatArray,
    spec: CameraSpec,
    *,
    aspect: float = 1.0,
    anim: Any = None,
    frame_index: ArrayLike | None = None,
) -> list[CameraPose]:
    """One camera per frame of ``frames`` ``(T,n,3)``, framed exactly
    (:mod:`harness.render.framing`): the projected points fill ``1/margin`` of the frame on
    the binding axis.

    ``fixed`` frames every frame's points at once (one camera); ``follow`` keeps the
    orientation and the distance to each frame's centroid constant, so the subject keeps
    its size on screen, and centers each frame's points; ``gltf`` is the camera node
    ``spec.node`` of ``anim`` (an :class:`~smear.animation.AnimatedMesh`; default its first
    camera) at the input frames ``frame_index`` ``(T,)`` that the rows of ``frames`` show
    (default ``0..T-1``), not framed (:func:`gltf_camera_poses`).

    Raises
    ------
    InputError
        ``gltf`` without ``anim``, or as :func:`gltf_camera_poses`.
    """
    from harness.render.framing import fit_camera_spec, follow_cameras

    X = np.asarray(frames, dtype=np.float64)
    if spec.path == "gltf":
        idx = np.arange(X.shape[0]) if frame_index is None else frame_index
        return gltf_camera_poses(anim, spec, frame_index=idx)
    if spec.path == "follow":
        return follow_cameras(X, spec, aspect=aspect)
    pose = fit_camera_spec(X, spec, aspect=aspect)
    return [pose] * X.shape[0]


def gltf_camera(anim: Any, spec: CameraSpec) -> tuple[str, Camera]:
    """``(name, camera)``: the camera node ``spec.node`` of ``anim`` (default: the first
    camera node in scene order), for ``[camera] path = "gltf"``.

    Raises
    ------
    InputError
        No ``anim`` (the command has no input animation to take a camera from), an input
        without cameras, or an unknown node name (the message lists the camera nodes).
    """
    if anim is None:
        raise InputError(
            "[camera] path",
            '"gltf" takes the camera of the input animation, and this command has none '
            '(use "fixed" or "follow")',
        )
    cameras: Mapping[str, Camera] = anim.cameras
    if not cameras:
        raise InputError(
            anim.source,
            '[camera] path = "gltf" needs a camera node in the input, and it has none '
            "(only glTF files with a camera in their default scene have one)",
        )
    if not spec.node:
        name = next(iter(cameras))
        return name, cameras[name]
    if spec.node not in cameras:
        raise InputError(
            anim.source,
            f"[camera] node = {spec.node!r} is not a camera node of the input; camera "
            f"nodes: {', '.join(repr(n) for n in cameras)}",
        )
    return spec.node, cameras[spec.node]


def gltf_camera_poses(
    anim: Any, spec: CameraSpec, *, frame_index: ArrayLike | None = None
) -> list[CameraPose]:
    """The glTF camera of ``anim`` (:func:`gltf_camera`) at the input frames
    ``frame_index`` (default every frame) as poses: with its camera-to-world matrix ``M``,
    ``origin = M[:3,3]``, ``target = origin - M[:3,2]`` (it looks along its local -z),
    ``up = M[:3,1]`` and ``fov`` its ``yfov`` in degrees (vertical, as here). The glTF
    camera's aspect ratio is not used: the render's width and height decide the
    horizontal field of view.

    Raises
    ------
    InputError
        As :func:`gltf_camera`; an orthographic camera (renders are perspective); frame
        indices outside the animation.
    """
    name, cam = gltf_camera(anim, spec)
    if cam.projection != "perspective":
        raise InputError(
            anim.source,
            f"camera node {name!r} is {cam.projection}; renders need a perspective camera "
            "(an orthographic one can still drive --camera-space smears)",
        )
    T = cam.n_frames
    idx = np.arange(T) if frame_index is None else np.asarray(frame_index).reshape(-1)
    if idx.size and (idx.dtype.kind not in "iu" or idx.min() < 0 or idx.max() >= T):
        raise InputError(
            anim.source,
            f"frames {idx.min()}..{idx.max()} asked of camera node {name!r}, which has {T}",
        )
    fov = math.degrees(cam.yfov)
    return [pose_from_matrix(cam.world[int(f)], fov=fov) for f in idx]


def pose_from_matrix(M: FloatArray, *, fov: float) -> CameraPose:
    """The pose of a camera-to-world matrix ``M`` ``(4,4)`` (columns right, up, backward,
    origin) with vertical field of view ``fov`` (degrees)."""
    M = np.asarray(M, dtype=np.float64)
    o = M[:3, 3]
    return CameraPose(
        origin=_triple(o),
        target=_triple(o - M[:3, 2]),
        up=_triple(M[:3, 1]),
        fov=float(fov),
    )


def _triple(v: FloatArray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def turntable_cameras(
    V: FloatArray, spec: CameraSpec, n_views: int, *, aspect: float = 1.0
) -> list[CameraPose]:
    """``n_views`` cameras orbiting the mesh ``V`` (one frame) at equal azimuth steps, one
    distance for all views (the subject's scale does not pump while it turns)."""
    from harness.render.framing import orbit_cameras

    if n_views < 1:
        raise ValueError(f"a turntable needs at least 1 view, got {n_views}")
    return orbit_cameras(V, spec, n_views, aspect=aspect)


def ground_height(frames: FloatArray, up: str) -> float:
    """Lowest point of the animation along the up axis (the ground plane sits there)."""
    axis = 2 if up == "z" else 1
    return float(np.asarray(frames)[..., axis].min())
