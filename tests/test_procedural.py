"""Tests of the built-in procedural animations (``harness.procedural``)."""

from __future__ import annotations

import functools

import numpy as np
import pytest

from harness.procedural import (
    BUILTINS,
    TWO_BONE_LENGTH,
    TWO_BONE_RADIUS,
    load_builtin,
    thrown_object,
    two_bone_cylinder,
    two_bone_rest_world,
)
from smear.animation import AnimatedMesh

SKINNED = ("capsule_bend", "capsule_translate", "cylinder")


@functools.cache
def _load(name: str) -> AnimatedMesh:
    """Each default builtin is built once per session (the cylinder takes ~0.5 s)."""
    return load_builtin(name)


@pytest.fixture(scope="module", params=sorted(BUILTINS))
def builtin(request: pytest.FixtureRequest) -> tuple[str, AnimatedMesh]:
    return request.param, _load(request.param)


@pytest.fixture(scope="module", params=SKINNED)
def skinned(request: pytest.FixtureRequest) -> tuple[str, AnimatedMesh]:
    return request.param, _load(request.param)


@pytest.fixture(scope="module")
def thrown() -> AnimatedMesh:
    return _load("thrown")


def _signed_volumes(X: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(T,n,3), (m,3) -> (T,) signed volumes (divergence theorem), one frame at a time."""
    return np.array(
        [np.einsum("fi,fi->", V[F[:, 0]], np.cross(V[F[:, 1]], V[F[:, 2]])) / 6.0 for V in X]
    )


def _triangle_areas(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    """(n,3), (m,3) -> (m,) triangle areas."""
    e1 = V[F[:, 1]] - V[F[:, 0]]
    e2 = V[F[:, 2]] - V[F[:, 0]]
    return 0.5 * np.linalg.norm(np.cross(e1, e2), axis=-1)


# --------------------------------------------------------------------------- all builtins


def test_shapes_dtypes_and_metadata(builtin: tuple[str, AnimatedMesh]) -> None:
    name, anim = builtin
    T, n = anim.n_frames, anim.n_vertices
    assert anim.X.shape == (T, n, 3) and anim.X.dtype == np.float64
    assert anim.F.ndim == 2 and anim.F.shape[1] == 3 and anim.F.dtype == np.int64
    assert anim.rest.shape == (n, 3) and anim.rest.dtype == np.float64
    assert anim.source == f"builtin:{name}"
    assert anim.clip == name and anim.clips == (name,)
    assert anim.fps == 24.0
    np.testing.assert_array_equal(anim.times, np.arange(T) / 24.0)
    assert np.isfinite(anim.X).all() and np.isfinite(anim.rest).all()
    if name in SKINNED:
        assert anim.skeleton is not None and anim.skin is not None
        assert anim.skeleton.world is not None
        assert anim.skeleton.world.shape == (T, 2, 4, 4)
        assert anim.skin.weights.dtype == np.float64 and anim.skin.indices.dtype == np.int64
    else:
        assert anim.skeleton is None and anim.skin is None


def test_closed_consistently_oriented_manifold(builtin: tuple[str, AnimatedMesh]) -> None:
    _, anim = builtin
    F = anim.F
    directed = F[:, [0, 1, 1, 2, 2, 0]].reshape(-1, 2)
    # consistent orientation: every directed half-edge occurs once ...
    assert np.unique(directed, axis=0).shape[0] == directed.shape[0]
    # ... and every undirected edge is shared by exactly two faces (closed, edge-manifold)
    undirected, counts = np.unique(np.sort(directed, axis=1), axis=0, return_counts=True)
    assert (counts == 2).all()
    n_vertices_used = np.unique(F).size
    assert n_vertices_used == anim.n_vertices
    assert anim.n_vertices - undirected.shape[0] + F.shape[0] == 2  # Euler: sphere
    igl = pytest.importorskip("igl")
    assert igl.is_edge_manifold(F)[0]
    assert igl.is_vertex_manifold(F)[0]


def test_no_duplicate_vertices_nor_degenerate_faces(builtin: tuple[str, AnimatedMesh]) -> None:
    _, anim = builtin
    assert np.unique(anim.rest, axis=0).shape[0] == anim.n_vertices
    assert (np.unique(np.sort(anim.F, axis=1), axis=0).shape[0]) == anim.n_faces
    rest_areas = _triangle_areas(anim.rest, anim.F)
    assert rest_areas.min() > 1e-3 * np.median(rest_areas)
    assert min(_triangle_areas(V, anim.F).min() for V in anim.X) > 1e-8


def test_positive_volume_every_frame(builtin: tuple[str, AnimatedMesh]) -> None:
    _, anim = builtin
    rest_volume = _signed_volumes(anim.rest[None], anim.F)[0]
    assert rest_volume > 0
    volumes = _signed_volumes(anim.X, anim.F)
    assert (volumes > 0.5 * rest_volume).all()


# --------------------------------------------------------------------------- skinned


def test_two_bone_rest_world_is_translation_to_rest_heads() -> None:
    expected = np.tile(np.eye(4), (2, 1, 1))
    expected[1, 1, 3] = TWO_BONE_LENGTH / 2
    np.testing.assert_array_equal(two_bone_rest_world(), expected)
    assert TWO_BONE_LENGTH == pytest.approx(2.0) and TWO_BONE_RADIUS == pytest.approx(0.25)


def test_rest_pose_is_the_straight_shape(skinned: tuple[str, AnimatedMesh]) -> None:
    _, anim = skinned
    lo, hi = anim.rest.min(axis=0), anim.rest.max(axis=0)
    np.testing.assert_allclose(lo, [-TWO_BONE_RADIUS, 0.0, -TWO_BONE_RADIUS], atol=1e-12)
    np.testing.assert_allclose(hi, [TWO_BONE_RADIUS, TWO_BONE_LENGTH, TWO_BONE_RADIUS], atol=1e-12)
    radial = np.hypot(anim.rest[:, 0], anim.rest[:, 2])
    assert radial.max() == pytest.approx(TWO_BONE_RADIUS)


def test_skin_weights(skinned: tuple[str, AnimatedMesh]) -> None:
    _, anim = skinned
    skin = anim.skin
    assert skin is not None
    np.testing.assert_allclose(skin.row_sums(), 1.0, atol=1e-12)
    assert (skin.weights >= 0).all() and (skin.weights <= 1).all()
    # dense weight of bone 1 per vertex
    w1 = (skin.weights * (skin.indices == 1)).sum(axis=1)
    y = anim.rest[:, 1]
    mid, band = TWO_BONE_LENGTH / 2, TWO_BONE_RADIUS
    assert (w1[y <= mid - band] == 0).all()
    assert (w1[y >= mid + band] == 1).all()
    inside = np.abs(y - mid) < band
    assert ((w1[inside] > 0) & (w1[inside] < 1)).any()
    order = np.argsort(y)
    assert (np.diff(w1[order]) >= 0).all()  # monotone in height: a smooth blend


def test_positions_are_lbs_of_the_stored_world_matrices(
    skinned: tuple[str, AnimatedMesh],
) -> None:
    _, anim = skinned
    skel, skin = anim.skeleton, anim.skin
    assert skel is not None and skin is not None and skel.world is not None
    skinning = skel.world @ np.linalg.inv(two_bone_rest_world())  # (T,B,4,4)
    rest_h = np.concatenate([anim.rest, np.ones((anim.n_vertices, 1))], axis=1)
    for f in range(anim.n_frames):
        M = skinning[f][skin.indices]  # (n,k,4,4)
        posed = np.einsum("nkij,nj->nki", M[..., :3, :], rest_h)
        X = (skin.weights[..., None] * posed).sum(axis=1)
        np.testing.assert_allclose(anim.X[f], X, rtol=0, atol=1e-12)


def test_heads_and_tails(skinned: tuple[str, AnimatedMesh]) -> None:
    _, anim = skinned
    skel = anim.skeleton
    assert skel is not None and skel.world is not None
    assert skel.joint_names == ("lower", "upper")
    np.testing.assert_array_equal(skel.parents, [-1, 0])
    np.testing.assert_allclose(skel.heads, skel.world[:, :, :3, 3], atol=1e-12)
    np.testing.assert_allclose(skel.tails[:, 0], skel.heads[:, 1], atol=1e-12)
    lengths = np.linalg.norm(skel.tails - skel.heads, axis=2)
    np.testing.assert_allclose(lengths, TWO_BONE_LENGTH / 2, atol=1e-12)
    # the bones follow the skinned surface: base pole = head 0, top pole = tail 1
    base = np.argmin(np.linalg.norm(anim.rest, axis=1))
    top = np.argmin(np.linalg.norm(anim.rest - [0.0, TWO_BONE_LENGTH, 0.0], axis=1))
    np.testing.assert_allclose(anim.X[:, base], skel.heads[:, 0], atol=1e-12)
    np.testing.assert_allclose(anim.X[:, top], skel.tails[:, 1], atol=1e-12)
    # the root only translates along +X, left to right
    root_x = skel.heads[:, 0, 0]
    assert (np.diff(root_x) >= 0).all() and root_x[-1] - root_x[0] > 1.0
    np.testing.assert_allclose(skel.heads[:, 0, 1:], 0.0, atol=1e-12)


def test_capsule_translate_translates_along_x() -> None:
    anim = _load("capsule_translate")
    centroid = anim.X.mean(axis=1)
    assert (np.diff(centroid[:, 0]) >= 0).all()
    assert centroid[-1, 0] - centroid[0, 0] > 1.0
    np.testing.assert_allclose(
        centroid[:, 1:], np.broadcast_to(centroid[0, 1:], (anim.n_frames, 2)), atol=1e-12
    )
    # pure translation: every frame is the first one shifted along x
    shifted = anim.X - anim.X[:, :1] + anim.X[:1, :1]
    np.testing.assert_allclose(shifted, np.broadcast_to(anim.X[0], anim.X.shape), atol=1e-12)
    # bone 1 held at 30 degrees from the motion direction
    skel = anim.skeleton
    assert skel is not None
    b = skel.tails[:, 1] - skel.heads[:, 1]
    b /= np.linalg.norm(b, axis=1, keepdims=True)
    np.testing.assert_allclose(np.degrees(np.arccos(b[:, 0])), 30.0, atol=1e-9)


def test_capsule_bend_swings_about_z() -> None:
    anim = _load("capsule_bend")
    skel = anim.skeleton
    assert skel is not None
    b0 = skel.tails[:, 0] - skel.heads[:, 0]
    b1 = skel.tails[:, 1] - skel.heads[:, 1]
    np.testing.assert_allclose(b1[:, 2], 0.0, atol=1e-12)  # in the XY plane
    cross_z = b0[:, 0] * b1[:, 1] - b0[:, 1] * b1[:, 0]
    angle = np.degrees(np.arctan2(cross_z, (b0 * b1).sum(axis=1)))
    assert angle.max() == pytest.approx(60.0, abs=1.0)
    assert angle.min() == pytest.approx(-60.0, abs=1.0)
    assert angle[0] == pytest.approx(0.0, abs=1e-9)
    # ease-in / ease-out of the translation: slow at the ends, fast in the middle
    speed = np.diff(skel.heads[:, 0, 0])
    assert speed[0] < 0.2 * speed.max() and speed[-1] < 0.2 * speed.max()


def test_cylinder_vertex_count() -> None:
    anim = _load("cylinder")
    assert anim.n_frames == 100
    assert abs(anim.n_vertices - 31_000) <= 0.02 * 31_000
    small = two_bone_cylinder(n_vertices=5_000, n_frames=3)
    assert abs(small.n_vertices - 5_000) <= 0.02 * 5_000
    # flat caps: a disc of vertices at each end
    assert np.count_nonzero(small.rest[:, 1] == 0.0) > 10
    assert np.count_nonzero(small.rest[:, 1] == TWO_BONE_LENGTH) > 10


# --------------------------------------------------------------------------- thrown


def test_thrown_is_rigid(thrown: AnimatedMesh) -> None:
    rng = np.random.default_rng(0)
    sample = rng.choice(thrown.n_vertices, size=300, replace=False)
    P = thrown.X[:, sample]  # (T,s,3)
    D = np.linalg.norm(P[:, :, None] - P[:, None, :], axis=-1)
    R = thrown.rest[sample]
    D_rest = np.linalg.norm(R[:, None] - R[None, :], axis=-1)
    np.testing.assert_allclose(D, np.broadcast_to(D_rest, D.shape), rtol=0, atol=1e-9)
    # it spins: not a pure translation
    offset = thrown.X - thrown.X.mean(axis=1, keepdims=True)
    assert np.abs(offset[10] - offset[0]).max() > 0.1


def test_thrown_follows_a_parabola(thrown: AnimatedMesh) -> None:
    t = thrown.times
    centroid = thrown.X.mean(axis=1)
    coef_y = np.polyfit(t, centroid[:, 1], 2)
    assert coef_y[0] < 0  # gravity pulls down
    np.testing.assert_allclose(np.polyval(coef_y, t), centroid[:, 1], rtol=0, atol=1e-9)
    coef_x = np.polyfit(t, centroid[:, 0], 1)
    assert coef_x[0] > 0  # thrown left to right
    np.testing.assert_allclose(np.polyval(coef_x, t), centroid[:, 0], rtol=0, atol=1e-9)
    np.testing.assert_allclose(centroid[:, 2], 0.0, atol=1e-9)
    assert centroid[:, 1].max() > 1.0  # a real arc


def test_thrown_has_concavities_and_detail(thrown: AnimatedMesh) -> None:
    assert 2_000 <= thrown.n_vertices <= 20_000
    volume = _signed_volumes(thrown.rest[None], thrown.F)[0]
    try:
        from scipy.spatial import ConvexHull

        hull_volume = ConvexHull(thrown.rest).volume
    except ImportError:
        trimesh = pytest.importorskip("trimesh")
        hull_volume = trimesh.Trimesh(thrown.rest, thrown.F, process=False).convex_hull.volume
    assert volume < 0.9 * hull_volume
    # high-frequency detail: the radius varies on scales far below the object size
    radius = np.linalg.norm(thrown.rest - thrown.rest.mean(axis=0), axis=1)
    edges = thrown.F[:, [0, 1]]
    assert np.abs(np.diff(radius[edges], axis=1)).max() > 0.01


def test_thrown_resolution_option() -> None:
    anim = thrown_object(resolution=32, n_frames=2)
    assert anim.n_vertices == 2 + 15 * 32


# --------------------------------------------------------------------------- loader


def test_load_builtin_options() -> None:
    anim = load_builtin("capsule_bend", fps=30.0, n_frames=5)
    assert anim.n_frames == 5 and anim.fps == 30.0
    np.testing.assert_allclose(anim.times, np.arange(5) / 30.0)
    assert set(BUILTINS) == {"capsule_bend", "capsule_translate", "thrown", "cylinder"}


def test_load_builtin_unknown_name_lists_valid_ones() -> None:
    with pytest.raises(ValueError, match="unknown builtin") as err:
        load_builtin("teapot")
    for name in BUILTINS:
        assert name in str(err.value)


@pytest.mark.parametrize("n_frames", [0, 1])
def test_too_few_frames_is_an_error(n_frames: int) -> None:
    with pytest.raises(ValueError, match="n_frames"):
        load_builtin("thrown", n_frames=n_frames)


def test_large_mesh_is_built_a_block_of_frames_at_a_time() -> None:
    """Past about 4M numbers per frame block the skinning runs on blocks of frames (so a
    long clip of a large mesh needs little more memory than its positions); the frames
    of every block are the same linear blend skinning."""
    from harness.procedural import two_bone_cylinder

    anim = two_bone_cylinder(n_vertices=120_000, n_frames=30)  # blocks of 11 frames
    assert (1 << 22) // (3 * anim.n_vertices) < anim.n_frames
    skel, skin = anim.skeleton, anim.skin
    assert skel is not None and skin is not None and skel.world is not None
    skinning = skel.world @ np.linalg.inv(two_bone_rest_world())
    rest_h = np.concatenate([anim.rest, np.ones((anim.n_vertices, 1))], axis=1)
    for f in (0, 10, 11, 21, 22, 29):  # both sides of each block boundary
        M = skinning[f][skin.indices]
        posed = np.einsum("nkij,nj->nki", M[..., :3, :], rest_h)
        X = (skin.weights[..., None] * posed).sum(axis=1)
        np.testing.assert_allclose(anim.X[f], X, rtol=0, atol=1e-12)


def test_skinning_of_scattered_groups_into_a_given_array() -> None:
    """The skinning's two paths (a vertex one bone moves alone, posed straight into the
    output; the others blended) on groups that are not runs of indices, with vertices in
    no group, into a new array and into a given one full of garbage: the same bits, and
    the linear blend skinning of each vertex."""
    from harness.procedural import _linear_blend_skinning
    from smear.animation import SkinWeights

    rng = np.random.default_rng(7)
    n, T, B = 500, 7, 3
    rest = rng.normal(size=(n, 3))
    idx = rng.integers(0, B, size=(n, 2))
    w = rng.random((n, 2))
    w /= w.sum(axis=1, keepdims=True)
    alone = rng.random(n) < 0.5  # one bone, weight 1 (the second slot 0)
    w[alone] = [1.0, 0.0]
    w[rng.random(n) < 0.05] = 0.0  # in no group
    skinning = np.tile(np.eye(4), (T, B, 1, 1))
    skinning[..., :3, :] += 0.3 * rng.normal(size=(T, B, 3, 4))
    skin = SkinWeights(indices=idx, weights=w)
    X = _linear_blend_skinning(rest, skinning, skin)
    given = np.full((T, n, 3), np.nan)
    blocks = []
    Y = _linear_blend_skinning(
        rest, skinning, skin, out=given, on_block=lambda a, b: blocks.append((a, b))
    )
    assert Y is given and blocks == [(0, T)]
    np.testing.assert_array_equal(X, Y)
    rest_h = np.concatenate([rest, np.ones((n, 1))], axis=1)
    for f in range(T):
        posed = np.einsum("nkij,nj->nki", skinning[f][idx][..., :3, :], rest_h)
        np.testing.assert_allclose(X[f], (w[..., None] * posed).sum(axis=1), rtol=0, atol=1e-12)
    assert (X[:, (w == 0).all(axis=1)] == 0).all()
