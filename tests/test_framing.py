"""Exact perspective framing (harness.render.framing), checked against an independent
look-at pinhole projection."""

from __future__ import annotations

import itertools
import math

import numpy as np
import pytest

from harness.render.framing import (
    fit_camera,
    fit_camera_spec,
    follow_cameras,
    orbit_cameras,
    projected_fill,
)
from harness.render.scene import CameraPose, CameraSpec, up_vector, view_direction

TOL = 1e-9


def project(points: np.ndarray, pose: CameraPose, aspect: float) -> np.ndarray:
    """gluLookAt-style pinhole: ``(N, 3)`` columns x, y in units of the half-frame
    (-1..1 is the film) and depth in front of the camera."""
    o, t, up = (np.asarray(v, dtype=np.float64) for v in (pose.origin, pose.target, pose.up))
    back = (o - t) / np.linalg.norm(o - t)
    side = np.cross(up, back)
    side /= np.linalg.norm(side)
    vert = np.cross(back, side)
    rel = np.asarray(points, dtype=np.float64).reshape(-1, 3) - o
    depth = -(rel @ back)
    tan_y = math.tan(math.radians(pose.fov) / 2.0)
    x = (rel @ side) / depth / (tan_y * aspect)
    y = (rel @ vert) / depth / tan_y
    return np.stack([x, y, depth], axis=1)


def box(size: tuple[float, float, float], center=(0.0, 0.0, 0.0)) -> np.ndarray:
    corners = np.array(list(itertools.product((-0.5, 0.5), repeat=3)))
    return corners * np.asarray(size) + np.asarray(center)


def check_framed(points: np.ndarray, pose: CameraPose, aspect: float, fill: float) -> int:
    """Every point inside ``fill``, binding axis at exactly ``fill`` and centered; returns
    the binding axis (0 = width, 1 = height)."""
    q = project(points, pose, aspect)
    assert (q[:, 2] > 0).all()
    ext = np.abs(q[:, :2]).max(axis=0)
    assert (ext <= fill + TOL).all()
    axis = int(np.argmax(ext))
    assert ext[axis] == pytest.approx(fill, abs=TOL)
    lo, hi = q[:, axis].min(), q[:, axis].max()
    assert hi == pytest.approx(fill, abs=TOL)
    assert lo + hi == pytest.approx(0.0, abs=TOL)
    # the fill the module reports agrees with the independent projection
    assert np.allclose(projected_fill(points, pose, aspect=aspect), ext, atol=TOL, rtol=0)
    assert_centered(q, fill)
    return axis


def assert_centered(q: np.ndarray, fill: float) -> None:
    """The planes of slope ``fill`` (in half-frame units) touching the projected points
    ``q`` (from :func:`project`) leave equal room left and right, and top and bottom."""
    z = q[:, 2]
    for axis in (0, 1):
        a = (z * (q[:, axis] - fill)).max()
        b = (z * (-q[:, axis] - fill)).max()
        assert a == pytest.approx(b, abs=TOL * z.max())


# ----------------------------------------------------------------------------- fit_camera


@pytest.mark.parametrize(
    ("azimuth", "elevation"), [(35.0, 18.0), (0.0, 0.0), (45.0, 0.0), (10.0, 60.0), (-120, -30)]
)
def test_unit_cube_hand_case(azimuth: float, elevation: float) -> None:
    cube = box((1.0, 1.0, 1.0), center=(0.5, 0.5, 0.5))
    d = view_direction(azimuth, elevation, "y")
    pose = fit_camera(cube, direction=d, up=up_vector("y"), fov=30.0, aspect=1.0, fill=0.8)
    check_framed(cube, pose, 1.0, 0.8)
    # the camera looks along -d, the up vector is orthonormal to it, the fov is kept
    view = np.subtract(pose.target, pose.origin)
    assert np.allclose(view / np.linalg.norm(view), -d, atol=1e-12)
    assert abs(np.dot(pose.up, d)) < 1e-12
    assert pose.fov == 30.0
    # the target sits at the depth of the points' mean
    q = project(cube, pose, 1.0)
    assert np.linalg.norm(view) == pytest.approx(q[:, 2].mean(), rel=1e-12)


def test_unit_cube_frontal_both_axes_bind() -> None:
    # seen straight on, a cube's front face spans the same angle both ways (aspect 1)
    cube = box((1.0, 1.0, 1.0))
    pose = fit_camera(
        cube, direction=(0.0, 0.0, 1.0), up=(0.0, 1.0, 0.0), fov=30.0, aspect=1.0, fill=0.8
    )
    q = project(cube, pose, 1.0)
    assert np.abs(q[:, :2]).max(axis=0) == pytest.approx([0.8, 0.8], abs=TOL)
    assert np.allclose(pose.origin[:2], 0.0, atol=1e-12)
    # front face at z = 0.5 fills 0.8 of tan(15°): distance = 0.5 / (0.8 tan 15°) + 0.5
    expected = 0.5 / (0.8 * math.tan(math.radians(15.0))) + 0.5
    assert pose.origin[2] == pytest.approx(expected, abs=1e-12)


def test_aspect_picks_binding_axis() -> None:
    aspect = 16 / 9
    d, up = view_direction(20.0, 10.0, "y"), up_vector("y")
    tall = box((0.2, 2.0, 0.2), center=(1.0, -3.0, 2.0))
    pose = fit_camera(tall, direction=d, up=up, fov=40.0, aspect=aspect, fill=0.9)
    assert check_framed(tall, pose, aspect, 0.9) == 1
    wide = box((4.0, 0.2, 0.2), center=(1.0, -3.0, 2.0))
    pose = fit_camera(wide, direction=d, up=up, fov=40.0, aspect=aspect, fill=0.9)
    assert check_framed(wide, pose, aspect, 0.9) == 0
    # a unit cube on a 16:9 film: the height binds
    pose = fit_camera(box((1, 1, 1)), direction=d, up=up, fov=40.0, aspect=aspect, fill=0.9)
    assert check_framed(box((1, 1, 1)), pose, aspect, 0.9) == 1


@pytest.mark.parametrize("up", ["y", "z"])
def test_random_clouds(up: str) -> None:
    rng = np.random.default_rng(0)
    binding = set()
    for _ in range(6):
        scale = rng.uniform(0.1, 5.0, size=3)
        P = rng.normal(size=(2000, 3)) * scale + rng.uniform(-10, 10, size=3)
        az, el = rng.uniform(-180, 180), rng.uniform(-80, 80)
        fov, aspect, fill = rng.uniform(10, 90), rng.uniform(0.5, 2.5), rng.uniform(0.3, 1.0)
        pose = fit_camera(
            P,
            direction=view_direction(az, el, up),
            up=up_vector(up),
            fov=fov,
            aspect=aspect,
            fill=fill,
        )
        binding.add(check_framed(P, pose, aspect, fill))
    assert binding == {0, 1}  # both cases exercised


def test_frames_shape_is_flattened() -> None:
    rng = np.random.default_rng(0)
    X = rng.normal(size=(4, 50, 3))
    kw = {"direction": (1.0, 0.5, 2.0), "up": (0.0, 1.0, 0.0), "fov": 30.0, "aspect": 1.3}
    assert fit_camera(X, fill=0.7, **kw) == fit_camera(X.reshape(-1, 3), fill=0.7, **kw)


def test_non_unit_direction_and_tilted_up() -> None:
    P = box((1.0, 2.0, 3.0))
    a = fit_camera(P, direction=(2, 1, 3), up=(0.1, 1, 0), fov=30, aspect=1.5, fill=0.8)
    b = fit_camera(
        P, direction=np.array([2, 1, 3]) / 10, up=(0.2, 2, 0), fov=30, aspect=1.5, fill=0.8
    )
    assert np.allclose(a.origin, b.origin, atol=1e-12)
    check_framed(P, a, 1.5, 0.8)


def test_fit_camera_spec() -> None:
    P = box((1.0, 0.5, 2.0), center=(0.0, 1.0, 0.0))
    spec = CameraSpec(azimuth=30.0, elevation=20.0, fov=35.0, margin=1.25, up="z")
    pose = fit_camera_spec(P, spec, aspect=1.5)
    assert pose == fit_camera(
        P,
        direction=view_direction(30.0, 20.0, "z"),
        up=(0, 0, 1),
        fov=35.0,
        aspect=1.5,
        fill=0.8,
    )
    check_framed(P, pose, 1.5, 0.8)
    turned = fit_camera_spec(P, spec, aspect=1.5, azimuth=120.0)
    view = np.subtract(turned.target, turned.origin)
    assert np.allclose(view / np.linalg.norm(view), -view_direction(120.0, 20.0, "z"))


def test_projected_fill_outside_and_behind() -> None:
    pose = CameraPose(origin=(0, 0, 5), target=(0, 0, 0), up=(0, 1, 0), fov=90.0)
    # tan(45°) = 1: a point at (1, 0.5, 0) is at depth 5 -> x/z = 0.2, over aspect 2 -> 0.1
    fx, fy = projected_fill([[1.0, 0.5, 0.0]], pose, aspect=2.0)
    assert (fx, fy) == pytest.approx((0.1, 0.1))
    assert projected_fill([[10.0, 0.0, 0.0]], pose, aspect=1.0)[0] == pytest.approx(2.0)
    assert projected_fill([[0.0, 0.0, 6.0]], pose, aspect=1.0) == (math.inf, math.inf)


# ----------------------------------------------------------------------------- follow


def test_follow_translating_box_keeps_size() -> None:
    B = box((1.0, 0.6, 0.4))
    frames = np.stack([B + np.array([0.7 * t, 0.0, 0.0]) for t in range(10)])
    spec = CameraSpec(path="follow", azimuth=25.0, elevation=15.0, fov=30.0, margin=1.25)
    aspect = 1.5
    cams = follow_cameras(frames, spec, aspect=aspect)
    assert len(cams) == 10
    q0 = project(frames[0], cams[0], aspect)
    for t, cam in enumerate(cams):
        check_framed(frames[t], cam, aspect, 0.8)
        q = project(frames[t], cam, aspect)
        assert np.allclose(q, q0, atol=TOL, rtol=0)  # same picture every frame
        assert np.allclose(
            np.subtract(cam.target, cam.origin),
            np.subtract(cams[0].target, cams[0].origin),
            atol=1e-12,
        )


def test_follow_growing_subject_fits_and_largest_fills() -> None:
    B = box((1.0, 1.0, 1.0))
    scales = np.array([1.0, 1.5, 2.0, 1.2, 0.5])
    frames = np.stack([B * s + [3.0 * i, 1.0, -2.0 * i] for i, s in enumerate(scales)])
    spec = CameraSpec(azimuth=-40.0, elevation=25.0, fov=45.0, margin=1.1, up="z")
    aspect = 0.75
    cams = follow_cameras(frames, spec, aspect=aspect)
    fills, depths = [], []
    for X, cam in zip(frames, cams, strict=True):
        q = project(X, cam, aspect)
        assert (q[:, 2] > 0).all()
        fills.append(np.abs(q[:, :2]).max())
        depths.append(project(X.mean(axis=0, keepdims=True), cam, aspect)[0, 2])
        assert_centered(q, 1 / 1.1)
    assert all(f <= 1 / 1.1 + TOL for f in fills)
    assert int(np.argmax(fills)) == 2
    check_framed(frames[2], cams[2], aspect, 1 / 1.1)  # the largest frame fills exactly
    assert np.allclose(depths, depths[0], rtol=1e-12)  # one distance for all frames


def test_follow_rejects_bad_shapes() -> None:
    with pytest.raises(ValueError, match=r"\(T, n, 3\)"):
        follow_cameras(np.zeros((5, 3)), CameraSpec(), aspect=1.0)


# ----------------------------------------------------------------------------- orbit


def test_orbit_common_distance() -> None:
    rng = np.random.default_rng(0)
    V = rng.normal(size=(500, 3)) * [2.0, 0.5, 1.0] + [1.0, 2.0, 3.0]
    spec = CameraSpec(path="orbit", azimuth=10.0, elevation=20.0, fov=30.0, margin=1.2)
    aspect = 1.6
    cams = orbit_cameras(V, spec, 12, aspect=aspect)
    assert len(cams) == 12
    center = (V.min(axis=0) + V.max(axis=0)) / 2.0
    depths, fills = [], []
    for k, cam in enumerate(cams):
        view = np.subtract(cam.target, cam.origin)
        d = view_direction(10.0 + 30.0 * k, 20.0, "y")
        assert np.allclose(view / np.linalg.norm(view), -d, atol=1e-12)
        q = project(V, cam, aspect)
        assert (q[:, 2] > 0).all()
        ext = np.abs(q[:, :2]).max(axis=0)
        assert (ext <= 1 / 1.2 + TOL).all()
        fills.append(ext.max())
        depths.append(project(center[None], cam, aspect)[0, 2])
        assert np.linalg.norm(view) == pytest.approx(depths[-1], rel=1e-12)
        assert_centered(q, 1 / 1.2)
    assert np.allclose(depths, depths[0], rtol=1e-12)
    check_framed(V, cams[int(np.argmax(fills))], aspect, 1 / 1.2)  # one view fills exactly
    assert min(fills) < max(fills) - 1e-3  # the others have room to spare


def test_orbit_single_view_is_fit_camera() -> None:
    V = box((1.0, 2.0, 0.5), center=(0.3, 0.0, 0.0))
    spec = CameraSpec(azimuth=50.0, margin=1.3)
    (cam,) = orbit_cameras(V, spec, 1, aspect=1.0)
    check_framed(V, cam, 1.0, 1 / 1.3)


# ----------------------------------------------------------------------------- errors


@pytest.mark.parametrize("bad", [np.nan, np.inf, -np.inf])
def test_non_finite_points(bad: float) -> None:
    P = box((1.0, 1.0, 1.0))
    P[3, 1] = bad
    kw = {"direction": (0, 0, 1), "up": (0, 1, 0), "fov": 30.0, "aspect": 1.0, "fill": 0.8}
    with pytest.raises(ValueError, match="non-finite"):
        fit_camera(P, **kw)
    with pytest.raises(ValueError, match="non-finite"):
        fit_camera_spec(P, CameraSpec(), aspect=1.0)
    with pytest.raises(ValueError, match="non-finite"):
        follow_cameras(P[None], CameraSpec(), aspect=1.0)
    with pytest.raises(ValueError, match="non-finite"):
        orbit_cameras(P, CameraSpec(), 4, aspect=1.0)


@pytest.mark.parametrize("n_views", [0, -1])
def test_orbit_needs_a_view(n_views: int) -> None:
    with pytest.raises(ValueError, match="at least 1 view"):
        orbit_cameras(box((1, 1, 1)), CameraSpec(), n_views, aspect=1.0)


def test_bad_options() -> None:
    P = box((1.0, 1.0, 1.0))
    kw = {"direction": (0, 0, 1), "up": (0, 1, 0), "fov": 30.0, "aspect": 1.0}
    for fill in (0.0, 10.5, -0.1):
        with pytest.raises(ValueError, match="fill"):
            fit_camera(P, fill=fill, **kw)
    with pytest.raises(ValueError, match="parallel"):
        fit_camera(P, **{**kw, "up": (0, 0, 2)}, fill=0.8)
    with pytest.raises(ValueError, match="aspect"):
        fit_camera(P, **{**kw, "aspect": 0.0}, fill=0.8)
    with pytest.raises(ValueError, match="empty"):
        fit_camera(np.zeros((0, 3)), fill=0.8, **kw)
    with pytest.raises(ValueError, match=r"\(\.\.\., 3\)"):
        fit_camera(np.zeros((4, 2)), fill=0.8, **kw)
    with pytest.raises(ValueError, match="margin"):
        fit_camera_spec(P, CameraSpec(margin=0.05), aspect=1.0)


# ----------------------------------------------------------------------------- degenerate


@pytest.mark.parametrize("point", [(0.0, 0.0, 0.0), (3.0, -2.0, 7.0), (1e6, 0.0, 0.0)])
def test_single_point(point: tuple[float, float, float]) -> None:
    for P in (np.array([point]), np.tile(point, (5, 1))):
        pose = fit_camera_spec(P, CameraSpec(), aspect=1.5)
        o, t = np.asarray(pose.origin), np.asarray(pose.target)
        assert np.isfinite(o).all() and np.isfinite(t).all() and np.isfinite(pose.up).all()
        assert np.linalg.norm(t - o) > 0
        q = project(P, pose, 1.5)
        assert (q[:, 2] > 0).all()
        assert np.allclose(q[:, :2], 0.0, atol=1e-6)
        assert projected_fill(P, pose, aspect=1.5) == pytest.approx((0.0, 0.0), abs=1e-6)
    (cam,) = orbit_cameras(np.array([point]), CameraSpec(), 1, aspect=1.0)
    assert np.linalg.norm(np.subtract(cam.target, cam.origin)) > 0
    (cam,) = follow_cameras(np.array([[point]]), CameraSpec(), aspect=1.0)
    assert np.linalg.norm(np.subtract(cam.target, cam.origin)) > 0


def test_segment_seen_end_on_keeps_camera_off_the_points() -> None:
    # all points inside the view cone of the nearest one: the camera must not sit on it
    P = np.array([[0.0, 0.0, 0.0], [0.0, 0.0, -1.0], [0.0, 0.0, -2.0]])
    pose = fit_camera(P, direction=(0, 0, 1), up=(0, 1, 0), fov=30.0, aspect=1.0, fill=0.8)
    q = project(P, pose, 1.0)
    assert (q[:, 2] > 0).all()
    assert np.isfinite(q).all()
