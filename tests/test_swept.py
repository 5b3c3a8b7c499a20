"""Swept-volume baseline (paper Sec. 3, Fig. 6c): analytic boxes, rigidity, closed surfaces.

Tolerances are in grid cells ``h``. Marching cubes puts each vertex on a grid edge that
crosses the surface, so a vertex is within one cell of the swept surface; on a planar face
the clamped distance is linear along grid edges and the vertex is exact, so only the edges
of a box lose volume, a chamfer of at most ``h^2 / 2`` per unit length (a cell on both
faces); the tolerance below doubles that.
"""

from __future__ import annotations

from pathlib import Path

import igl
import numpy as np
import pytest

import harness.baselines.swept as swept_module
from harness.baselines.swept import (
    METHODS,
    MIN_RUN,
    SweptResult,
    default_steps,
    grid_cell,
    resolve_method,
    rigid_transform,
    rigidity_residual,
    subframe_poses,
    subframe_rigid_transforms,
    swept_baseline,
    swept_volume_deforming,
    swept_volume_rigid,
)
from harness.procedural import capsule_bend_translate, thrown_object
from smear.animation import AnimatedMesh

ASSETS = Path(__file__).resolve().parents[2] / "shared" / "assets"
KNIGHT = ASSETS / "KayKit_Knight" / "Knight.glb"

_FWN = igl.SignedDistanceType.SIGNED_DISTANCE_TYPE_FAST_WINDING_NUMBER


# --------------------------------------------------------------------------- helpers


def _box(lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed, outward-oriented box: corner ``4x + 2y + z`` for ``x, y, z`` in {0, 1}."""
    corners = np.stack(np.meshgrid(*zip(lo, hi, strict=True), indexing="ij"), axis=-1)
    F = np.array(
        [
            [0, 1, 3], [0, 3, 2], [4, 6, 7], [4, 7, 5], [0, 4, 5], [0, 5, 1],
            [2, 3, 7], [2, 7, 6], [0, 2, 6], [0, 6, 4], [1, 5, 7], [1, 7, 3],
        ],
        dtype=np.int64,
    )  # fmt: skip
    return corners.reshape(8, 3).astype(np.float64), F


def _anim(X: np.ndarray, F: np.ndarray, part_ids: np.ndarray | None = None) -> AnimatedMesh:
    T = X.shape[0]
    return AnimatedMesh(X=X, F=F, fps=24.0, times=np.arange(T) / 24.0, rest=X[0], part_ids=part_ids)


def _volume(V: np.ndarray, F: np.ndarray) -> float:
    return float(np.einsum("ij,ij->i", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])).sum() / 6)


def _is_closed(F: np.ndarray) -> bool:
    """Every directed edge once and its reverse once: closed, manifold-edged, oriented."""
    E = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    n = int(F.max()) + 1
    key = E[:, 0] * n + E[:, 1]
    return bool(np.unique(key).size == key.size and np.isin(E[:, 1] * n + E[:, 0], key).all())


def _box_sdf(P: np.ndarray, lo: np.ndarray, hi: np.ndarray) -> np.ndarray:
    q = np.abs(P - (lo + hi) / 2) - (hi - lo) / 2
    return np.linalg.norm(np.maximum(q, 0.0), axis=1) + np.minimum(q.max(axis=1), 0.0)


def _rotation_z(theta: float) -> np.ndarray:
    c, s = np.cos(theta), np.sin(theta)
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def _max_step(P: np.ndarray) -> float:
    return float(np.linalg.norm(np.diff(P, axis=0), axis=2).max())


D = 0.3  # translation of the cube per frame
FRAME = 2


@pytest.fixture(scope="module")
def cube() -> AnimatedMesh:
    """Unit cube centred at the origin at frame 2, moving +x by ``D`` per frame."""
    V, F = _box(np.full(3, -0.5), np.full(3, 0.5))
    X = np.stack([V + np.array([(t - FRAME) * D, 0.0, 0.0]) for t in range(5)])
    return _anim(X, F)


@pytest.fixture(scope="module")
def spinning_bar() -> AnimatedMesh:
    """A 1.2 x 0.4 x 0.3 bar spinning about +z by 0.35 rad per frame (rigid)."""
    V, F = _box(np.array([-0.6, -0.2, -0.15]), np.array([0.6, 0.2, 0.15]))
    X = np.stack([V @ _rotation_z(0.35 * t).T for t in range(5)])
    return _anim(X, F)


# --------------------------------------------------------------------------- rigid fits


def test_rigid_transform_recovers_rotation_and_excludes_reflections():
    rng = np.random.default_rng(0)
    A = rng.normal(size=(30, 3))
    R = _rotation_z(0.7) @ np.array([[1.0, 0, 0], [0, np.cos(0.4), -np.sin(0.4)],
                                     [0, np.sin(0.4), np.cos(0.4)]])  # fmt: skip
    M = rigid_transform(A, A @ R.T + [1.0, -2.0, 0.5])
    np.testing.assert_allclose(M[:3, :3], R, atol=1e-12)
    np.testing.assert_allclose(M[:3, 3], [1.0, -2.0, 0.5], atol=1e-12)
    np.testing.assert_array_equal(M[3], [0, 0, 0, 1])
    mirrored = rigid_transform(A, A * [-1.0, 1.0, 1.0])
    assert np.linalg.det(mirrored[:3, :3]) == pytest.approx(1.0)


def test_rigidity_residual_zero_for_rigid_positive_for_deforming(spinning_bar):
    assert rigidity_residual(spinning_bar.X) < 1e-12
    thrown = thrown_object(n_frames=8, resolution=16)
    assert rigidity_residual(thrown.X) < 1e-6
    capsule = capsule_bend_translate(n_frames=12, resolution=12)
    assert rigidity_residual(capsule.X[4:7]) > 1e-3
    scale = np.ones((5, 1, 3))
    scale[:, 0, 2] += 0.1 * np.arange(5)  # growing along z
    stretched = spinning_bar.X * scale
    assert rigidity_residual(stretched) > 1e-3


# --------------------------------------------------------------------------- sub-frame poses


def test_subframe_poses_sample_the_window_uniformly_through_the_keys(cube):
    times, P = subframe_poses(cube.X, FRAME, steps=3)
    np.testing.assert_allclose(times, FRAME + np.arange(-3, 4) / 3)
    np.testing.assert_array_equal(P[3], cube.X[FRAME])
    np.testing.assert_allclose(P[[0, 6]], cube.X[[FRAME - 1, FRAME + 1]], atol=1e-12)
    # linear motion stays linear on the Catmull-Rom trajectory
    shift = np.broadcast_to(D * (times - FRAME)[:, None], P.shape[:2])
    np.testing.assert_allclose(P[:, :, 0] - cube.X[FRAME, :, 0], shift, atol=1e-12)
    # the window is clamped to the animation: frame 0 sweeps [0, 1] only
    times0, _ = subframe_poses(cube.X, 0, steps=2)
    np.testing.assert_allclose(times0, [0.0, 0.5, 1.0])
    times_last, _ = subframe_poses(cube.X, 4, steps=2)
    np.testing.assert_allclose(times_last, [3.0, 3.5, 4.0])


@pytest.mark.parametrize("name", ["cube", "spinning_bar", "capsule"])
def test_default_steps_move_at_most_one_cell_per_step(name, request):
    anim = (
        capsule_bend_translate(n_frames=12) if name == "capsule" else request.getfixturevalue(name)
    )
    f = 5 if name == "capsule" else FRAME
    cell = grid_cell(anim.X, f, grid_res=40)
    s = default_steps(anim.X, f, cell=cell)
    assert _max_step(subframe_poses(anim.X, f, steps=s)[1]) <= cell * (1 + 1e-9)
    assert s == 1 or _max_step(subframe_poses(anim.X, f, steps=s - 1)[1]) > cell  # no more
    # for rigid keys, the rigid fits follow the same poses (the spline blend of a rotation
    # is not quite rigid: a small fraction of a cell)
    if name != "capsule":
        M = np.stack(subframe_rigid_transforms(anim.X, f, steps=s))
        moved = np.einsum("kij,nj->kni", M[:, :3, :3], anim.X[f]) + M[:, None, :3, 3]
        P = subframe_poses(anim.X, f, steps=s)[1]
        np.testing.assert_allclose(moved, P, atol=0.05 * cell)
        assert _max_step(moved) <= 1.05 * cell


# --------------------------------------------------------------------------- analytic box


@pytest.mark.parametrize(
    ("method", "grid_res"),
    [("rigid", 32), ("deforming", 32), ("deforming", 48), ("deforming-exact", 32)],
)
def test_translating_cube_sweeps_the_analytic_box(cube, method, grid_res):
    lo, hi = np.array([-0.5 - D, -0.5, -0.5]), np.array([0.5 + D, 0.5, 0.5])
    if method == "rigid":
        V, F = swept_volume_rigid(cube.X, cube.F, FRAME, grid_res=grid_res)
    else:
        tol = 0.0 if method == "deforming-exact" else 0.25
        V, F = swept_volume_deforming(cube.X, cube.F, FRAME, grid_res=grid_res, affine_tol=tol)
    h = grid_cell(cube.X, FRAME, grid_res=grid_res)
    assert h == pytest.approx((1 + 2 * D) / grid_res)
    assert _is_closed(F)
    edge_length = 4 * (hi - lo).sum()
    assert abs(_volume(V, F) - np.prod(hi - lo)) <= h**2 * edge_length
    assert np.abs(_box_sdf(V, lo, hi)).max() <= h  # one-sided Hausdorff to the box surface
    np.testing.assert_allclose(V.min(axis=0), lo, atol=h)
    np.testing.assert_allclose(V.max(axis=0), hi, atol=h)


# --------------------------------------------------------------------------- rigid vs deforming


def test_spinning_bar_is_rigid_and_both_methods_agree(spinning_bar):
    f = FRAME
    res = swept_baseline(spinning_bar, f, grid_res=32, method="igl")
    assert isinstance(res, SweptResult)
    assert res.method == "igl" and res.grid_res == 32 and res.seconds > 0
    h = grid_cell(spinning_bar.X, f, grid_res=32)
    assert res.steps == default_steps(spinning_bar.X, f, cell=h)
    sdf = swept_baseline(spinning_bar, f, grid_res=32)  # the default
    assert sdf.method == "sdf" and sdf.steps == res.steps
    V2, F2 = swept_volume_deforming(spinning_bar.X, spinning_bar.F, f, grid_res=32)
    np.testing.assert_array_equal(sdf.V, V2)
    # the former switch still works
    assert swept_baseline(spinning_bar, f, grid_res=16, rigid=True).method == "igl"
    assert swept_baseline(spinning_bar, f, grid_res=16, rigid=False).method == "sdf"
    assert _is_closed(res.F) and _is_closed(F2)
    # both contain every keyframe of the window, to within a cell
    for k in (f - 1, f, f + 1):
        for V, F in ((res.V, res.F), (V2, F2)):
            S = igl.signed_distance(spinning_bar.X[k], V, F, sign_type=_FWN)[0]
            assert S.max() <= h
    # same volume to within the chamfer of both: 2 cells deep along the bar's 8 long edges
    length = 8 * 1.2 + 8 * 0.4
    assert abs(_volume(res.V, res.F) - _volume(V2, F2)) <= 2 * h**2 * length
    # and the same surface: each one's vertices within a cell of the other
    for Va, (Vb, Fb) in ((res.V, (V2, F2)), (V2, (res.V, res.F))):
        assert np.sqrt(igl.point_mesh_squared_distance(Va, Vb, Fb)[0]).max() <= 1.5 * h


@pytest.mark.parametrize("affine_tol", [0.0, 0.25])
def test_sweep_contains_every_subframe_pose(spinning_bar, affine_tol):
    """Both deforming variants (pose by pose, and one grid through affine maps)."""
    X, F = spinning_bar.X, spinning_bar.F
    V, SF = swept_volume_deforming(X, F, FRAME, grid_res=32, affine_tol=affine_tol)
    h = grid_cell(X, FRAME, grid_res=32)
    _, P = subframe_poses(X, FRAME, steps=default_steps(X, FRAME, cell=h))
    centroids = P[:, F].mean(axis=2)  # (K,m,3)
    points = np.concatenate([P.reshape(-1, 3), centroids.reshape(-1, 3)])
    assert igl.signed_distance(points, V, SF, sign_type=_FWN)[0].max() <= h


def test_skinned_capsule_is_deforming_closed_and_contains_the_frame():
    anim = capsule_bend_translate(n_frames=12, resolution=12)
    f = 5
    res = swept_baseline(anim, f, grid_res=40)
    assert res.method == "sdf"
    assert _is_closed(res.F)
    assert _volume(res.V, res.F) > 0
    h = grid_cell(anim.X, f, grid_res=40)
    for k in (f - 1, f, f + 1):
        S = igl.signed_distance(anim.X[k], res.V, res.F, sign_type=_FWN)[0]
        assert S.max() <= h
    # the sweep is longer than the frame along the motion (+x)
    assert np.ptp(res.V[:, 0]) > np.ptp(anim.X[f, :, 0]) + 2 * h
    assert res.steps == default_steps(anim.X, f, cell=h)


def test_open_overlapping_components_in_parts():
    """An open box (no top), a closed box through it and a bar spinning next to them."""
    Vo, Fo = _box(np.array([-0.5, -0.5, -0.5]), np.array([0.5, 0.5, 0.5]))
    top = np.isin(Fo, [1, 3, 5, 7]).all(axis=1)  # z = +0.5 face
    Fo = Fo[~top]
    Vc, Fc = _box(np.array([-0.2, -0.2, -0.8]), np.array([0.2, 0.2, 0.8]))
    Vb, Fb = _box(np.array([0.8, -0.1, -0.1]), np.array([1.6, 0.1, 0.1]))
    F = np.concatenate([Fo, Fc + 8, Fb + 16])
    parts = np.repeat(np.arange(3), 8)
    X = []
    for t in range(5):
        shift = np.array([0.2 * t, 0.0, 0.0])
        X.append(np.concatenate([Vo + shift, Vc + shift, Vb @ _rotation_z(0.2 * t).T]))
    anim = _anim(np.stack(X), F, parts)
    res = swept_baseline(anim, FRAME, grid_res=40)
    assert res.method == "sdf"
    assert _is_closed(res.F)
    h = grid_cell(anim.X, FRAME, grid_res=40)
    S = igl.signed_distance(anim.X[FRAME], res.V, res.F, sign_type=_FWN)[0]
    assert S.max() <= h
    # the open box is swept as the solid it almost encloses (winding number > 1/2 inside)
    centre = np.array([[0.2 * FRAME, 0.35, 0.0]])
    assert igl.fast_winding_number(res.V, res.F, centre)[0] > 0.5


def test_cavities_are_filled_unless_asked_not_to(cube):
    Vo, Fo = _box(np.full(3, -0.5), np.full(3, 0.5))
    Vi, Fi = _box(np.full(3, -0.3), np.full(3, 0.3))
    F = np.concatenate([Fo, Fi[:, ::-1] + 8])  # a hollow box: inner wall facing inwards
    V = np.concatenate([Vo, Vi])
    X = np.stack([V + np.array([(t - FRAME) * 0.1, 0.0, 0.0]) for t in range(5)])
    kept = swept_volume_deforming(X, F, FRAME, grid_res=40, fill_cavities=False)
    filled = swept_volume_deforming(X, F, FRAME, grid_res=40)
    h = grid_cell(X, FRAME, grid_res=40)
    outer = 1.2 * 1.0 * 1.0
    cavity = 0.4 * 0.6 * 0.6  # the part of the cavity inside every pose
    edges = 4 * (1.2 + 2.0) + 4 * (0.4 + 1.2)
    assert abs(_volume(*filled) - outer) <= h**2 * edges
    assert abs(_volume(*kept) - (outer - cavity)) <= h**2 * edges
    assert _is_closed(filled[1]) and _is_closed(kept[1])


# --------------------------------------------------------------------------- sdf vs igl
#
# On rigid motion "igl" sweeps the rigid (Kabsch) fits of the Catmull-Rom poses and "sdf"
# the poses themselves (affine images of the frame's pose); both are marching-cubes surfaces
# on grids of about the same cell but different origins. So their symmetric Hausdorff
# distance is bounded by a cell (two surfaces each within about half a cell of the sweep;
# measured 0.50-0.72 cells) plus how far the fits leave the poses.


def _fit_deviation(X: np.ndarray, frame: int, cell: float) -> float:
    """Largest distance between the sub-frame poses and their rigid fits (scene units)."""
    s = default_steps(X, frame, cell=cell)
    _, P = subframe_poses(X, frame, steps=s)
    M = np.stack(subframe_rigid_transforms(X, frame, steps=s))
    fitted = np.einsum("kij,nj->kni", M[:, :3, :3], X[frame]) + M[:, None, :3, 3]
    return float(np.linalg.norm(fitted - P, axis=2).max())


def _tumbling_bar() -> AnimatedMesh:
    """A 1.2 x 0.4 x 0.3 bar turning about a tilted axis while it moves along x (rigid)."""
    V, F = _box(np.array([-0.6, -0.2, -0.15]), np.array([0.6, 0.2, 0.15]))
    axis = np.array([0.2, 0.3, 1.0]) / np.linalg.norm([0.2, 0.3, 1.0])
    K = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    X = []
    for t in range(5):
        R = np.eye(3) + np.sin(0.35 * t) * K + (1 - np.cos(0.35 * t)) * K @ K
        X.append(V @ R.T + np.array([0.1 * t, 0.0, 0.0]))
    return _anim(np.stack(X), F)


def _assert_sdf_near_igl(anim: AnimatedMesh, frame: int, grid_res: int) -> float:
    sdf = swept_baseline(anim, frame, grid_res=grid_res)
    ref = swept_baseline(anim, frame, grid_res=grid_res, method="igl")
    assert (sdf.method, ref.method) == ("sdf", "igl") and sdf.steps == ref.steps
    assert _is_closed(sdf.F) and _is_closed(ref.F)
    h = grid_cell(anim.X, frame, grid_res=grid_res)
    d = igl.hausdorff(sdf.V, sdf.F, ref.V, ref.F)
    fit = _fit_deviation(anim.X, frame, h)
    print(f"Hausdorff sdf-igl {d / h:.3f} cells (rigid fits within {fit / h:.3f} cells)")
    assert d <= h + fit
    return d / h


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
@pytest.mark.parametrize("case", ["tumbling bar", "thrown, coarse"])
def test_sdf_within_a_cell_of_igl_on_rigid_motion(case):
    if case == "tumbling bar":
        _assert_sdf_near_igl(_tumbling_bar(), FRAME, 48)
    else:
        _assert_sdf_near_igl(thrown_object(n_frames=12, resolution=24), 6, 40)


@pytest.mark.slow
@pytest.mark.parametrize("frame", [6, 12])
def test_sdf_within_a_cell_of_igl_on_the_thrown_object(frame):
    from harness.io.load import load_animation

    anim = load_animation("builtin:thrown")
    assert rigidity_residual(anim.X) < 1e-6
    assert _assert_sdf_near_igl(anim, frame, 48) <= 1.0  # (the fits: 0.013 cells here)


# --------------------------------------------------------------------------- the sdf path


def test_sdf_field_does_not_depend_on_threads_or_batching(monkeypatch):
    """The lookups skip only what cannot lower the field, so neither the order of the
    poses, nor how many are looked up together, nor threads change a single value."""
    capsule = capsule_bend_translate(n_frames=12, resolution=12)
    Vb, Fb = _box(np.array([0.8, -0.1, -0.1]), np.array([1.6, 0.1, 0.1]))
    X = np.concatenate(
        [capsule.X, np.stack([Vb @ _rotation_z(0.3 * t).T for t in range(12)])], axis=1
    )
    F = np.concatenate([capsule.F, Fb + capsule.X.shape[1]])
    parts = np.repeat([0, 1], [capsule.X.shape[1], 8])
    default = swept_volume_deforming(X, F, 5, grid_res=40, parts=parts)
    monkeypatch.setattr(swept_module, "_workers", lambda: 1)
    monkeypatch.setattr(swept_module, "_GROUP", 1)
    serial = swept_volume_deforming(X, F, 5, grid_res=40, parts=parts)
    np.testing.assert_array_equal(default[0], serial[0])
    np.testing.assert_array_equal(default[1], serial[1])


def test_affine_runs_split_a_bending_capsule_and_keep_a_rigid_bar_whole(spinning_bar):
    h = grid_cell(spinning_bar.X, FRAME, grid_res=32)
    s = default_steps(spinning_bar.X, FRAME, cell=h)
    times, P = subframe_poses(spinning_bar.X, FRAME, steps=s)
    kf = int(np.flatnonzero(times == FRAME)[0])
    (run,) = swept_module._affine_runs(P, kf, bound=1.5 * h, tol=0.25 * h)
    assert run.key == kf and run.poses.tolist() == list(range(P.shape[0]))
    capsule = capsule_bend_translate(n_frames=12, resolution=12)
    h = grid_cell(capsule.X, 5, grid_res=64)
    s = default_steps(capsule.X, 5, cell=h)
    times, P = subframe_poses(capsule.X, 5, steps=s)
    kf = int(np.flatnonzero(times == 5)[0])
    runs = swept_module._affine_runs(P, kf, bound=1.5 * h, tol=0.25 * h)
    assert len(runs) >= 2  # (here the run keyed at the frame is too short: evaluated)
    covered = np.concatenate([r.poses for r in runs])
    assert np.unique(covered).size == covered.size  # disjoint
    for r in runs:
        assert r.poses.size >= MIN_RUN and r.key in r.poses
        assert np.array_equal(r.poses, np.arange(r.poses[0], r.poses[-1] + 1))
        fitted = np.einsum("kij,nj->kni", r.M, P[r.key]) + r.c[:, None, :]
        assert np.linalg.norm(fitted - P[r.poses], axis=2).max() <= 0.25 * h


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_runs_stay_near_evaluating_every_pose():
    """A bending capsule: runs of poses through one pose's grid against every pose
    evaluated (``affine_tol=0``): within the tolerance plus the interpolation error."""
    capsule = capsule_bend_translate(n_frames=12, resolution=24)
    runs = swept_volume_deforming(capsule.X, capsule.F, 5, grid_res=40)
    every = swept_volume_deforming(capsule.X, capsule.F, 5, grid_res=40, affine_tol=0.0)
    h = grid_cell(capsule.X, 5, grid_res=40)
    assert _is_closed(runs[1]) and _is_closed(every[1])
    assert igl.hausdorff(*runs, *every) <= 0.75 * h


def test_methods_and_their_former_switch():
    assert METHODS == ("sdf", "igl")
    assert resolve_method() == "sdf"
    assert resolve_method(rigid=True) == "igl" and resolve_method(rigid=False) == "sdf"
    assert resolve_method("igl", rigid=True) == "igl"
    with pytest.raises(ValueError, match="contradicts"):
        resolve_method("igl", rigid=False)


def test_bench_report_shows_the_median_and_the_method():
    from harness.workflows.bench import format_baseline_report

    row = {
        "measure": "swept volume 128^3 (sdf, 36 steps)",
        "mesh": "thrown frame 6",
        "seconds": 1.234,
        "median_s": 1.301,
        "runs": 3,
        "method": "sdf",
        "count": 111592,
        "target_s": 2.0,
    }
    text = format_baseline_report([row])
    assert "1.234 s (median 1.301 s of 3)" in text and "(sdf, 36 steps)" in text


# --------------------------------------------------------------------------- the Knight


@pytest.mark.slow
@pytest.mark.assets
@pytest.mark.skipif(not KNIGHT.exists(), reason="needs ../shared/assets/KayKit_Knight")
def test_knight_frame_at_128_is_a_closed_surface_around_the_frame():
    # (its time is a `smear bench --baselines` figure, not asserted here)
    from harness.io.load import load_animation

    anim = load_animation(KNIGHT, clip="2H_Melee_Attack_Spin")
    res = swept_baseline(anim, 30, grid_res=128)
    assert res.method == "sdf"
    assert _is_closed(res.F)
    h = grid_cell(anim.X, 30, grid_res=128)
    S = igl.signed_distance(anim.X[30], res.V, res.F, sign_type=_FWN)[0]
    assert np.mean(S <= h) > 0.99  # thin blade edges, spike tips and the cape are lost


@pytest.mark.parametrize("iso", [0.5, 1.0, 2.0])
@pytest.mark.parametrize("method", ["sdf", "igl"])
def test_iso_contours_the_surface_that_many_cells_out(cube, method, iso):
    lo, hi = np.array([-0.5 - D, -0.5, -0.5]), np.array([0.5 + D, 0.5, 0.5])
    res = swept_baseline(cube, FRAME, grid_res=32, method=method, iso=iso)
    assert res.iso == iso and _is_closed(res.F)
    h = grid_cell(cube.X, FRAME, grid_res=32)
    # every vertex at distance iso cells from the swept box: exactly on the flat faces
    # (the field is linear along the grid's edges there), a little inside around the
    # rounded edges and corners, where marching cubes interpolates a curved field
    # linearly (libigl's swept_volume, whose field is its own, up to an eighth of a cell)
    err = _box_sdf(res.V, lo, hi) / h - iso
    assert err.max() <= 1e-3
    assert err.min() >= (-0.05 if method == "sdf" else -0.2)
    np.testing.assert_allclose(res.V.min(axis=0), lo - iso * h, atol=0.05 * h)
    np.testing.assert_allclose(res.V.max(axis=0), hi + iso * h, atol=0.05 * h)


@pytest.mark.parametrize("iso", [0.5, 1.0])
def test_iso_keeps_a_plate_thinner_than_a_cell_whole(iso):
    """A plate a third of a cell thick, swept along its own plane (a blade swept edge-on),
    between two planes of the grid: at iso 0 no grid point is inside it and the surface
    is empty; half a cell out it is one closed surface around the swept plate."""
    g = 40
    V, F = _box(np.array([-0.5, -0.25, 0.0]), np.array([0.5, 0.25, 0.0]))
    X0 = np.stack([V + np.array([(k - FRAME) * 0.2, 0.0, 0.0]) for k in range(5)])
    h = grid_cell(X0, FRAME, grid_res=g)
    z0, z1 = 0.2 * h, 0.53 * h
    V, F = _box(np.array([-0.5, -0.25, z0]), np.array([0.5, 0.25, z1]))
    X = np.stack([V + np.array([(k - FRAME) * 0.2, 0.0, 0.0]) for k in range(5)])
    plate = _anim(X, F)
    assert grid_cell(X, FRAME, grid_res=g) == h
    assert swept_baseline(plate, FRAME, grid_res=g).F.size == 0  # iso 0: nothing
    res = swept_baseline(plate, FRAME, grid_res=g, iso=iso)
    assert _is_closed(res.F)
    n = res.V.shape[0]
    E = res.F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    adj = swept_module.coo_matrix((np.ones(len(E)), (E[:, 0], E[:, 1])), shape=(n, n))
    assert swept_module.connected_components(adj, directed=False)[0] == 1
    lo, hi = np.array([-0.5 - 0.2, -0.25, z0]), np.array([0.5 + 0.2, 0.25, z1])
    err = _box_sdf(res.V, lo, hi) / h - iso
    # on the flat faces exactly; around the rim, whose radius is iso cells, marching cubes
    # interpolates a curved field linearly along grid edges about as long, and puts vertices
    # inside (0.39 cells at 0.5, measured), never in the plate itself
    assert np.median(err) >= -1e-3 and err.max() <= 1e-3
    assert (_box_sdf(res.V, lo, hi) > 0.05 * h).all()
    # the swept plate is inside it, but for its corners, which the chords cut at 0.5 cells:
    # points over its mid-plane up to a cell from its rim
    px, py = np.meshgrid(
        np.linspace(lo[0] + h, hi[0] - h, 30), np.linspace(lo[1] + h, hi[1] - h, 9)
    )
    P = np.stack([px.ravel(), py.ravel(), np.full(px.size, (z0 + z1) / 2)], axis=1)
    assert (igl.winding_number(res.V, res.F, P) > 0.5).all()


def test_bad_inputs_are_rejected(cube):
    message = r"iso must be a finite number of grid cells in \[0, 2\]"
    for iso in (-0.1, 2.5, float("nan"), True, "1"):
        with pytest.raises(ValueError, match=message):
            swept_baseline(cube, FRAME, grid_res=16, iso=iso)
    with pytest.raises(ValueError, match="iso must be"):
        swept_volume_deforming(cube.X, cube.F, FRAME, grid_res=16, iso=-1.0)
    with pytest.raises(ValueError, match="iso must be"):
        swept_volume_rigid(cube.X, cube.F, FRAME, grid_res=16, iso=3.0)
    with pytest.raises(ValueError, match="frame 5 outside"):
        swept_baseline(cube, 5, grid_res=16)
    with pytest.raises(ValueError, match="method must be one of"):
        swept_baseline(cube, FRAME, grid_res=16, method="fast")
    with pytest.raises(ValueError, match="contradicts"):
        swept_baseline(cube, FRAME, grid_res=16, method="sdf", rigid=True)
    capsule = capsule_bend_translate(n_frames=12, resolution=12)
    with pytest.raises(ValueError, match="method='igl' sweeps rigid motion only"):
        swept_baseline(capsule, 5, grid_res=16, method="igl")
    with pytest.raises(ValueError, match="parts must have shape"):
        swept_volume_deforming(cube.X, cube.F, FRAME, grid_res=16, parts=np.zeros(3))
    with pytest.raises(ValueError, match="steps must be"):
        subframe_poses(cube.X, FRAME, steps=0)
    with pytest.raises(ValueError, match="point sets"):
        rigid_transform(np.zeros((4, 3)), np.zeros((5, 3)))
