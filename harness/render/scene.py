"""A small renderer-independent scene description, read from TOML.

Example (every key optional; these are the studio defaults)::

    [camera]
    path = "fixed"          # "fixed" (frames the whole animation), "follow" (tracks the
                            # centroid), or "orbit" (turntables)
    azimuth = 35.0          # degrees around the up axis, 0 = looking along -Z
    elevation = 18.0        # degrees above the horizon
    fov = 30.0              # vertical field of view, degrees
    margin = 1.15           # distance factor around the bounding sphere
    up = "y"                # "y" or "z"

    [light]
    key_intensity = 1.6     # irradiance of the key light at the subject
    key_azimuth = -40.0     # degrees, relative to the camera azimuth
    key_elevation = 50.0
    key_size = 0.5          # radius of the spherical key light / its distance (soft)
    env_intensity = 0.3     # uniform environment radiance (fill)

    [ground]
    enabled = true
    color = [0.8, 0.8, 0.8] # linear reflectance

    [material]
    mode = "clay"           # "clay" (figures), "gltf" (base color factor + texture),
                            # "weights" (delta_bar painted), "beta"
    color = [0.8, 0.8, 0.8] # clay reflectance (linear)
    colormap = "gray"       # weight views: "gray" (white +1, black -1) or "diverging"
    unlit_weights = true    # weight views lit by a uniform white sky only, so the colors
                            # read as painted (soft contact shadows, no key light)

    [render]
    width = 512
    height = 512
    spp = 64
    seed = 0
    filter = "box"          # box is bit-stable; "gaussian" is Mitsuba's default
    max_depth = 2           # 2 = direct light only (key + environment)
    background = "environment"   # or "transparent"

Unknown sections or keys are errors naming the key and the file.
"""

from __future__ import annotations

import dataclasses
import math
import os
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError, read_toml

FloatArray = NDArray[np.float64]


@dataclass(frozen=True)
class CameraSpec:
    path: Literal["fixed", "follow", "orbit"] = "fixed"
    azimuth: float = 35.0
    elevation: float = 18.0
    fov: float = 30.0
    margin: float = 1.15
    up: Literal["y", "z"] = "y"


@dataclass(frozen=True)
class LightSpec:
    key_intensity: float = 1.6
    key_azimuth: float = -40.0
    key_elevation: float = 50.0
    key_size: float = 0.5
    env_intensity: float = 0.3


@dataclass(frozen=True)
class GroundSpec:
    enabled: bool = True
    color: tuple[float, float, float] = (0.8, 0.8, 0.8)


@dataclass(frozen=True)
class MaterialSpec:
    mode: Literal["clay", "gltf", "weights", "beta"] = "clay"
    color: tuple[float, float, float] = (0.8, 0.8, 0.8)
    colormap: Literal["gray", "diverging"] = "gray"
    unlit_weights: bool = True


@dataclass(frozen=True)
class RenderSettings:
    width: int = 512
    height: int = 512
    spp: int = 64
    seed: int = 0
    filter: Literal["box", "gaussian", "tent"] = "box"
    max_depth: int = 2
    background: Literal["environment", "transparent"] = "environment"


@dataclass(frozen=True)
class SceneSpec:
    """Everything a renderer needs besides the meshes."""

    camera: CameraSpec = field(default_factory=CameraSpec)
    light: LightSpec = field(default_factory=LightSpec)
    ground: GroundSpec = field(default_factory=GroundSpec)
    material: MaterialSpec = field(default_factory=MaterialSpec)
    render: RenderSettings = field(default_factory=RenderSettings)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self)

    def replace(self, **sections: dict[str, Any]) -> SceneSpec:
        """A copy with some keys of some sections changed, e.g.
        ``spec.replace(render={"spp": 16})``."""
        changes = {}
        for name, values in sections.items():
            changes[name] = dataclasses.replace(getattr(self, name), **values)
        out = dataclasses.replace(self, **changes)
        _validate(out, "<arguments>")
        return out


_SECTIONS = {
    "camera": CameraSpec,
    "light": LightSpec,
    "ground": GroundSpec,
    "material": MaterialSpec,
    "render": RenderSettings,
}
_CHOICES = {
    ("camera", "path"): ("fixed", "follow", "orbit"),
    ("camera", "up"): ("y", "z"),
    ("material", "mode"): ("clay", "gltf", "weights", "beta"),
    ("material", "colormap"): ("gray", "diverging"),
    ("render", "filter"): ("box", "gaussian", "tent"),
    ("render", "background"): ("environment", "transparent"),
}


def parse_scene(data: dict[str, Any], *, source: str = "<scene>") -> SceneSpec:
    """Validate a scene table (from TOML) into a :class:`SceneSpec`.

    Raises
    ------
    InputError
        Naming ``source`` and the unknown section, key or bad value.
    """
    sections: dict[str, Any] = {}
    for name, table in data.items():
        if name not in _SECTIONS:
            raise InputError(source, f"unknown section [{name}] (known: {', '.join(_SECTIONS)})")
        if not isinstance(table, dict):
            raise InputError(source, f"[{name}] must be a table")
        cls = _SECTIONS[name]
        keys = {f.name for f in dataclasses.fields(cls)}
        for key in table:
            if key not in keys:
                raise InputError(
                    source, f"unknown key {key!r} in [{name}] (allowed: {', '.join(sorted(keys))})"
                )
        values = {k: (tuple(v) if isinstance(v, list) else v) for k, v in table.items()}
        sections[name] = cls(**values)
    spec = SceneSpec(**sections)
    _validate(spec, source)
    return spec


def _validate(spec: SceneSpec, source: str) -> None:
    for (section, key), allowed in _CHOICES.items():
        value = getattr(getattr(spec, section), key)
        if value not in allowed:
            raise InputError(source, f"[{section}] {key} must be one of {allowed}, got {value!r}")
    r = spec.render
    for key in ("width", "height", "spp", "max_depth"):
        v = getattr(r, key)
        if isinstance(v, bool) or not isinstance(v, int) or v < 1:
            raise InputError(source, f"[render] {key} must be a positive integer, got {v!r}")
    if isinstance(r.seed, bool) or not isinstance(r.seed, int) or r.seed < 0:
        raise InputError(source, f"[render] seed must be a non-negative integer, got {r.seed!r}")
    c = spec.camera
    if not (0.0 < c.fov < 180.0):
        raise InputError(source, f"[camera] fov must be in (0, 180) degrees, got {c.fov}")
    if not c.margin > 0:
        raise InputError(source, f"[camera] margin must be positive, got {c.margin}")
    for section, key in (("ground", "color"), ("material", "color")):
        col = getattr(getattr(spec, section), key)
        if len(col) != 3 or not all(isinstance(x, int | float) and 0 <= x <= 1 for x in col):
            raise InputError(source, f"[{section}] {key} must be 3 numbers in [0, 1], got {col!r}")
    lt = spec.light
    for key in ("key_intensity", "env_intensity", "key_size"):
        if not getattr(lt, key) >= 0:
            raise InputError(source, f"[light] {key} must be >= 0, got {getattr(lt, key)}")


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


def frame_camera(
    center: FloatArray,
    radius: float,
    spec: CameraSpec,
    *,
    aspect: float = 1.0,
    azimuth: float | None = None,
) -> CameraPose:
    """A camera at ``spec``'s angles that sees the whole sphere ``(center, radius)``."""
    half = math.radians(spec.fov) / 2.0
    half_h = math.atan(math.tan(half) * min(aspect, 1.0))  # the narrower field of view
    distance = spec.margin * radius / math.sin(min(half, half_h))
    d = view_direction(spec.azimuth if azimuth is None else azimuth, spec.elevation, spec.up)
    origin = np.asarray(center) + distance * d
    return CameraPose(
        origin=tuple(float(x) for x in origin),  # type: ignore[arg-type]
        target=tuple(float(x) for x in center),  # type: ignore[arg-type]
        up=tuple(float(x) for x in up_vector(spec.up)),  # type: ignore[arg-type]
        fov=spec.fov,
    )


def camera_path(frames: FloatArray, spec: CameraSpec, *, aspect: float = 1.0) -> list[CameraPose]:
    """One camera per frame of ``frames`` ``(T,n,3)``.

    ``fixed`` frames the bounding box of the whole animation; ``follow`` keeps the same
    distance and angles but aims at each frame's vertex centroid (the radius is the largest
    distance of a vertex from its frame's centroid, so the subject never leaves the picture).
    """
    X = np.asarray(frames, dtype=np.float64)
    if spec.path == "follow":
        centroids = X.mean(axis=1)
        radius = max(float(np.linalg.norm(X - centroids[:, None], axis=2).max()), 1e-9)
        return [frame_camera(c, radius, spec, aspect=aspect) for c in centroids]
    center, radius = bounding_sphere(X)
    pose = frame_camera(center, radius, spec, aspect=aspect)
    return [pose] * X.shape[0]


def turntable_cameras(
    V: FloatArray, spec: CameraSpec, n_views: int, *, aspect: float = 1.0
) -> list[CameraPose]:
    """``n_views`` cameras orbiting the mesh ``V`` (one frame) at equal azimuth steps."""
    if n_views < 1:
        raise ValueError(f"a turntable needs at least 1 view, got {n_views}")
    center, radius = bounding_sphere(V)
    return [
        frame_camera(
            center, radius, spec, aspect=aspect, azimuth=spec.azimuth + 360.0 * k / n_views
        )
        for k in range(n_views)
    ]


def ground_height(frames: FloatArray, up: str) -> float:
    """Lowest point of the animation along the up axis (the ground plane sits there)."""
    axis = 2 if up == "z" else 1
    return float(np.asarray(frames)[..., axis].min())
