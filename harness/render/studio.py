"""Studio geometry, pure numpy: a cyclorama sweep, the light rig and the sky.

The subject stands on a *sweep*: a floor that curves up into a wall behind the subject
(as seen from the camera), far wider and taller than any view, so no floor edge or horizon
is ever in the picture. The key, fill and rim lights and the sweep are placed in a *rig
frame* attached to the camera's horizontal direction: for a turntable the whole rig turns
with the camera, which is the same as the subject turning in front of a fixed studio.

Rig frame: ``h`` the horizontal unit vector from the subject toward the camera, ``up``
the scene's up axis and ``side = up x h``. Rig coordinates of a point are ``(s, l, y)``:
depth toward the camera, lateral offset, and height above the floor.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class Rig(NamedTuple):
    """The rig frame: origin on the floor under the subject's center, unit axes."""

    origin: FloatArray  # (3,) point on the floor plane under the extent's center
    h: FloatArray  # (3,) toward the camera, horizontal
    side: FloatArray  # (3,) lateral
    up: FloatArray  # (3,)


def rig_frame(center: FloatArray, floor: float, direction: FloatArray, up: FloatArray) -> Rig:
    """The rig for a camera seen from ``direction`` (subject to camera, any elevation).

    ``floor`` is the height of the floor along ``up``. A camera looking straight down the
    up axis has no horizontal direction; the rig then uses the axis least aligned with up.
    """
    u = np.asarray(up, dtype=np.float64)
    u = u / np.linalg.norm(u)
    d = np.asarray(direction, dtype=np.float64)
    h = d - np.dot(d, u) * u
    if np.linalg.norm(h) < 1e-6:
        h = np.eye(3)[int(np.argmin(np.abs(u)))]
        h = h - np.dot(h, u) * u
    h = h / np.linalg.norm(h)
    side = np.cross(u, h)
    c = np.asarray(center, dtype=np.float64)
    origin = c - np.dot(c, u) * u + floor * u
    return Rig(origin, h, side, u)


def to_world(rig: Rig, s: FloatArray, lateral: FloatArray, height: FloatArray) -> FloatArray:
    """World points ``(..., 3)`` of rig coordinates (broadcast)."""
    s, lateral, height = np.broadcast_arrays(
        np.asarray(s, float), np.asarray(lateral, float), np.asarray(height, float)
    )
    return (
        rig.origin
        + s[..., None] * rig.h
        + lateral[..., None] * rig.side
        + height[..., None] * rig.up
    )


def sweep_mesh(
    rig: Rig,
    *,
    back: float,
    curve: float,
    front: float,
    half_width: float,
    height: float,
    segments: int = 24,
) -> tuple[FloatArray, IntArray]:
    """A cyclorama: floor from depth ``front`` back to ``-back``, a quarter circle of radius
    ``curve`` up into a vertical wall at depth ``-back`` rising to ``height``; extruded over
    ``[-half_width, half_width]`` laterally.

    Returns
    -------
    V : (k(c+1),3) float64
        ``k`` profile points per column, ``c + 1`` columns across the width.
    F : (2c(k-1),3) int64
        Normals facing the subject (toward +s and +up).
    """
    if not (back > 0 and front > -back + curve and half_width > 0 and height > curve >= 0):
        raise ValueError(f"bad sweep: back={back}, curve={curve}, front={front}, height={height}")
    # Quads no more than ~6:1 (long slivers are missed by ray-triangle tests along their
    # shared diagonal, leaving holes in the backdrop): the flat floor and wall are cut in
    # steps of about 6 arc segments, and the width in columns of that step.
    step = _sweep_step(back=back, curve=curve, front=front, height=height, segments=segments)
    s, y = sweep_profile(back=back, curve=curve, front=front, height=height, segments=segments)
    k = s.size
    columns = int(min(max(math.ceil(2.0 * half_width / step), 1), 200))
    lat = np.linspace(-half_width, half_width, columns + 1)
    V = to_world(rig, s[None, :], lat[:, None], y[None, :]).reshape(-1, 3)
    c, i = np.meshgrid(np.arange(columns), np.arange(k - 1), indexing="ij")
    a = (c * k + i).ravel()  # vertex (column c, profile point i); a + k: the next column
    b = a + k
    F = np.concatenate(
        [np.stack([a, a + 1, b], axis=1), np.stack([a + 1, b + 1, b], axis=1)]
    ).astype(np.int64)
    # orient toward the subject: the first floor triangle's normal must point up
    n = np.cross(V[F[0, 1]] - V[F[0, 0]], V[F[0, 2]] - V[F[0, 0]])
    if np.dot(n, rig.up) < 0:
        F = F[:, [0, 2, 1]]
    return V, F


def _sweep_step(*, back: float, curve: float, front: float, height: float, segments: int) -> float:
    return max(curve * math.pi / 2.0 / segments * 6.0, (front + back + height) / 100.0)


def sweep_profile(
    *, back: float, curve: float, front: float, height: float, segments: int = 24
) -> tuple[FloatArray, FloatArray]:
    """The profile ``(s, y)`` of :func:`sweep_mesh` (same keywords): rig depth and height
    of its rows from the floor's front edge back along the floor, up the quarter circle
    and the wall."""
    step = _sweep_step(back=back, curve=curve, front=front, height=height, segments=segments)
    phi = np.linspace(0.0, math.pi / 2.0, segments + 1)
    s_arc = -back + curve - curve * np.sin(phi)
    y_arc = curve - curve * np.cos(phi)
    n_floor = max(1, math.ceil((front - s_arc[0]) / step))
    n_wall = max(1, math.ceil((height - y_arc[-1]) / step))
    s_floor = np.linspace(front, s_arc[0], n_floor + 1)[:-1]
    y_wall = np.linspace(y_arc[-1], height, n_wall + 1)[1:]
    s = np.concatenate([s_floor, s_arc, np.full(n_wall, -back)])
    y = np.concatenate([np.zeros(n_floor), y_arc, y_wall])
    return s, y


def profile_half_planes(s: FloatArray, y: FloatArray) -> FloatArray:
    """The lines of a convex profile's edges as half-planes ``(m, 3)`` rows ``(n_s, n_y,
    c)``: the side of the subject is ``n . (s, y) <= c``, ``n`` the unit normal pointing
    away from it (behind the floor and the wall). Collinear edges give one row and
    zero-length ones none, so a sweep has a row for its floor, one per arc segment and one
    for its wall, whatever its size.

    With the floor and the wall extended without end, the profile bounds a convex region
    (the sweep's inside), the intersection of these half-planes: a segment between two of
    its points never crosses the sweep, and a ray from one of them leaves it through the
    edge of the smallest exit distance.
    """
    es, ey = np.diff(s), np.diff(y)
    length = np.hypot(es, ey)
    keep = length > 1e-9 * max(float(np.max(np.abs(s))), float(np.max(np.abs(y))), 1.0)
    n = np.stack([-ey[keep], es[keep]], axis=1) / length[keep, None]
    c = n[:, 0] * s[:-1][keep] + n[:, 1] * y[:-1][keep]
    rows = np.concatenate([n, c[:, None]], axis=1)
    out = [rows[0]]
    for row in rows[1:]:  # a few dozen edges, once per rig
        if not np.allclose(row, out[-1], rtol=0.0, atol=1e-9 * (1.0 + abs(row[2]))):
            out.append(row)
    return np.asarray(out)


def light_position(
    rig: Rig, center: FloatArray, *, azimuth: float, elevation: float, distance: float
) -> FloatArray:
    """A light ``distance`` from ``center``, at ``azimuth`` degrees around up from the camera
    direction (positive toward the camera's right) and ``elevation`` above horizontal."""
    az, el = math.radians(azimuth), math.radians(elevation)
    d = math.cos(el) * (math.cos(az) * rig.h + math.sin(az) * rig.side) + math.sin(el) * rig.up
    return np.asarray(center, dtype=np.float64) + distance * d


def sky_image(
    zenith: float, horizon: float, *, width: int = 64, height: int = 32
) -> NDArray[np.float32]:
    """A latitude-longitude sky (rows from the zenith down): radiance ``zenith`` overhead
    falling smoothly to ``horizon`` at the horizon, black below it, so no environment
    sample is spent under the floor. (H,W,3) float32, +Y (row 0) is up."""
    theta = (np.arange(height) + 0.5) / height * math.pi  # polar angle of each row
    cos_t = np.cos(theta)
    value = np.where(cos_t > 0, horizon + (zenith - horizon) * np.clip(cos_t, 0, 1), 0.0)
    img = np.repeat(value[:, None], width, axis=1)
    return np.ascontiguousarray(np.repeat(img[..., None], 3, axis=2), dtype=np.float32)
