"""harness.metrics: geometric metrics of smeared frames, and their long-form tables."""

from __future__ import annotations

import math
from pathlib import Path

import igl
import igl.copyleft.cgal
import numpy as np
import pandas as pd
import pytest
import trimesh

from harness import metrics as M
from harness.io.assets import knight_path

KNIGHT = knight_path()


# --------------------------------------------------------------------------------------
# Procedural meshes
# --------------------------------------------------------------------------------------


def icosphere(subdivisions: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    """Subdivided icosahedron with its vertices on the sphere, outward triangles."""
    m = trimesh.creation.icosphere(subdivisions=subdivisions, radius=radius)
    return np.array(m.vertices, dtype=np.float64), np.array(m.faces, dtype=np.int64)


def torus(nu: int, nv: int, R: float = 1.0, r: float = 0.35) -> tuple[np.ndarray, np.ndarray]:
    """Closed torus of ``2 nu nv`` triangles about +Z."""
    u = np.arange(nu) * (2 * np.pi / nu)
    v = np.arange(nv) * (2 * np.pi / nv)
    U, W = np.meshgrid(u, v, indexing="ij")
    ring = R + r * np.cos(W)
    V = np.stack([ring * np.cos(U), ring * np.sin(U), r * np.sin(W)], axis=-1).reshape(-1, 3)
    i, j = np.meshgrid(np.arange(nu), np.arange(nv), indexing="ij")
    a, b = i * nv + j, (i + 1) % nu * nv + j
    c, d = (i + 1) % nu * nv + (j + 1) % nv, i * nv + (j + 1) % nv
    F = np.concatenate([np.stack([a, b, c], -1), np.stack([a, c, d], -1)]).reshape(-1, 3)
    return V, F.astype(np.int64)


def box(lo: tuple[float, float, float], hi: tuple[float, float, float]):
    """Axis-aligned box: 8 vertices, 12 outward triangles (two per side)."""
    corners = np.array([[(i >> k) & 1 for k in range(3)] for i in range(8)], dtype=np.float64)
    V = np.asarray(lo) + corners * (np.asarray(hi) - np.asarray(lo))
    quads = [[0, 2, 3, 1], [4, 5, 7, 6], [0, 1, 5, 4], [2, 6, 7, 3], [0, 4, 6, 2], [1, 3, 7, 5]]
    F = np.array([[q[0], q[1], q[2]] for q in quads] + [[q[0], q[2], q[3]] for q in quads])
    return V, F.astype(np.int64)


def merge(*meshes: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """One mesh from several, vertex indices offset."""
    offsets = np.cumsum([0] + [len(V) for V, _ in meshes[:-1]])
    V = np.concatenate([V for V, _ in meshes])
    F = np.concatenate([F + o for (_, F), o in zip(meshes, offsets, strict=True)])
    return V, F


def soup(V: np.ndarray, F: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Every triangle with its own three vertices (positions repeated, as at glTF seams)."""
    return V[F].reshape(-1, 3).copy(), np.arange(3 * len(F), dtype=np.int64).reshape(-1, 3)


def inradius(V: np.ndarray, F: np.ndarray) -> float:
    """Smallest distance from the origin to the plane of a triangle."""
    T = V[F]
    n = np.cross(T[:, 1] - T[:, 0], T[:, 2] - T[:, 0])
    n /= np.linalg.norm(n, axis=1, keepdims=True)
    return float(np.abs(np.einsum("fd,fd->f", n, T[:, 0])).min())


def both_counts(V: np.ndarray, F: np.ndarray) -> tuple[int, int]:
    return M.self_intersections(V, F), M.self_intersections_bruteforce(V, F)


def raw_cgal_pairs(V: np.ndarray, F: np.ndarray) -> np.ndarray:
    return igl.copyleft.cgal.remesh_self_intersections(V, F, detect_only=True)[2]


# --------------------------------------------------------------------------------------
# Self-intersections
# --------------------------------------------------------------------------------------


def test_clean_closed_meshes_have_no_self_intersections() -> None:
    assert both_counts(*icosphere(3)) == (0, 0)
    assert both_counts(*torus(40, 16)) == (0, 0)
    assert both_counts(*box((0, 0, 0), (1, 1, 1))) == (0, 0)


def test_two_overlapping_cubes() -> None:
    # B pokes through the x = 1 side of the unit cube A, inside the region y + z < 1,
    # z > y, which lies inside one triangle of that side whichever diagonal splits it.
    # Each of B's four sides crossing x = 1 is split by a diagonal that crosses x = 1
    # too, so both of its triangles cut that one triangle of A: 4 x 2 = 8 pairs.
    A = box((0, 0, 0), (1, 1, 1))
    B = box((0.8, 0.1, 0.4), (1.2, 0.2, 0.7))
    V, F = merge(A, B)
    pairs = M.self_intersecting_pairs(V, F)
    assert len(pairs) == 8
    np.testing.assert_array_equal(pairs, M.self_intersecting_pairs_bruteforce(V, F))
    assert len(np.unique(pairs[:, 0])) == 1 and (pairs[:, 0] < 12).all()  # one triangle of A
    assert len(np.unique(pairs[:, 1])) == 8 and (pairs[:, 1] >= 12).all()
    # Split into a triangle soup (seam vertices duplicated): same answer.
    assert both_counts(*soup(V, F)) == (8, 8)
    # Moved apart: none.
    V2 = V.copy()
    V2[8:] += [1.0, 0.0, 0.0]
    assert both_counts(V2, F) == (0, 0)


def test_pairs_that_share_a_vertex_or_an_edge_are_excluded() -> None:
    # Folded flat onto its neighbour: the two triangles share an edge and overlap.
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.3, 0.3, 0.0]])
    F = np.array([[0, 1, 2], [1, 3, 2]])
    assert len(raw_cgal_pairs(V, F)) == 1  # CGAL reports it ...
    assert both_counts(V, F) == (0, 0)  # ... and it is left out.
    # Sharing one vertex and passing through each other.
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0], [0.5, 0.1, -1], [0.5, 0.1, 1]])
    F = np.array([[0, 1, 2], [0, 3, 4]])
    assert len(raw_cgal_pairs(V, F)) == 1
    assert both_counts(V, F) == (0, 0)
    # The same two triangles with the shared vertex split (equal positions): left out too.
    Vs, Fs = soup(V, F)
    assert both_counts(Vs, Fs) == (0, 0)
    # Moved off the shared vertex, the crossing counts.
    Vs[3:] += [0.05, 0.0, 0.0]
    assert both_counts(Vs, Fs) == (1, 1)
    # A zig-zag strip with sharp folds and a fan: neighbours touch only along their
    # shared edges and vertices.
    x = np.arange(12, dtype=np.float64) * 0.1
    strip = np.stack([x, np.where(np.arange(12) % 2, 1.0, 0.0), np.zeros(12)], axis=1)
    strip = np.concatenate([strip, strip + np.array([0.0, 0.0, 0.05])])
    Fs = np.array(
        [[i, i + 1, i + 12] for i in range(11)] + [[i + 1, i + 13, i + 12] for i in range(11)]
    )
    assert both_counts(strip, Fs) == (0, 0)
    assert both_counts(*icosphere(0)) == (0, 0)


def test_degenerate_triangles_are_ignored() -> None:
    plate = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    needle = np.array([[0.2, 0.2, -1], [0.2, 0.2, 1], [0.2, 0.2, 0.5]])  # collinear
    V = np.concatenate([plate, needle])
    F = np.array([[0, 1, 2], [3, 4, 5]])
    assert both_counts(V, F) == (0, 0)
    assert both_counts(V, np.array([[0, 1, 2], [3, 4, 4]])) == (0, 0)  # repeated index
    V[5] = [0.3, 0.2, 0.5]  # now a proper triangle through the plate
    assert both_counts(V, F) == (1, 1)


@pytest.mark.parametrize("seed", [0, 1, 2, 3])
def test_cgal_matches_bruteforce_on_random_meshes(seed: int) -> None:
    rng = np.random.default_rng(seed)
    # Triangle soup: 200 small random triangles in the unit cube.
    T = rng.random((200, 1, 3)) + 0.3 * (rng.random((200, 3, 3)) - 0.5)
    V, F = T.reshape(-1, 3), np.arange(600, dtype=np.int64).reshape(-1, 3)
    pairs = M.self_intersecting_pairs(V, F)
    assert len(pairs) > 20
    np.testing.assert_array_equal(pairs, M.self_intersecting_pairs_bruteforce(V, F))
    # 200 triangles over a pool of 120 vertices: many pairs share vertices.
    V = rng.random((120, 3))
    F = rng.random((200, 120)).argsort(axis=1)[:, :3].astype(np.int64)
    pairs = M.self_intersecting_pairs(V, F)
    assert len(pairs) > 1000
    np.testing.assert_array_equal(pairs, M.self_intersecting_pairs_bruteforce(V, F))
    # Small integer coordinates: touching, coplanar, collinear and degenerate cases abound,
    # which float64 alone cannot decide.
    V = rng.integers(0, 5, size=(600, 3)).astype(np.float64)
    F = np.arange(600, dtype=np.int64).reshape(-1, 3)
    pairs = M.self_intersecting_pairs(V, F)
    assert len(pairs) > 1000
    np.testing.assert_array_equal(pairs, M.self_intersecting_pairs_bruteforce(V, F))


def test_noisy_sphere_matches_bruteforce() -> None:
    V, F = icosphere(3)
    V = V + np.random.default_rng(7).normal(scale=0.08, size=V.shape)
    pairs = M.self_intersecting_pairs(V, F)
    assert len(pairs) > 100
    np.testing.assert_array_equal(pairs, M.self_intersecting_pairs_bruteforce(V, F))


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
@pytest.mark.assets
@pytest.mark.skipif(not KNIGHT.is_file(), reason=f"{KNIGHT} not found")
def test_knight_frame_matches_bruteforce() -> None:
    from harness.io.load import load_animation

    anim = load_animation(KNIGHT, clip="2H_Melee_Attack_Spin")
    # The Knight's parts interpenetrate and touch along T-junctions: thousands of pairs,
    # hundreds of them undecidable in float64 alone.
    pairs = M.self_intersecting_pairs(anim.X[30], anim.F)
    assert len(pairs) > 1000
    np.testing.assert_array_equal(pairs, M.self_intersecting_pairs_bruteforce(anim.X[30], anim.F))


def test_self_intersections_edge_cases() -> None:
    V, F = box((0, 0, 0), (1, 1, 1))
    assert both_counts(V, F[:1]) == (0, 0)
    assert both_counts(V, F[:0]) == (0, 0)
    with pytest.raises(ValueError, match="indexes outside"):
        M.self_intersections(V, F + 8)
    with pytest.raises(ValueError, match=r"\(n,3\)"):
        M.self_intersections(V[:, :2], F)
    with pytest.raises(ValueError, match="non-finite"):
        M.self_intersections(np.full_like(V, np.nan), F)


@pytest.mark.slow
def test_self_intersections_of_a_jittered_100k_torus() -> None:
    # (its time is a `smear bench --baselines` figure, not asserted here)
    V, F = torus(250, 200)
    assert M.self_intersections(V, F) == 0  # the clean torus
    V = V + np.random.default_rng(0).normal(scale=0.005, size=V.shape)
    assert len(F) == 100_000
    n = M.self_intersections(V, F)
    assert n > 1000
    # the count is the same whichever way the faces are ordered
    perm = np.random.default_rng(1).permutation(len(F))
    assert M.self_intersections(V, F[perm]) == n


# --------------------------------------------------------------------------------------
# Shape measures
# --------------------------------------------------------------------------------------


def test_volume_and_area_of_a_cube() -> None:
    V, F = box((0, 0, 0), (1, 1, 1))
    assert M.volume(V, F) == 1.0
    assert M.area(V, F) == 6.0
    assert M.volume(V + np.array([10.25, -3.5, 7.0]), F) == 1.0
    assert M.volume(V, F[:, ::-1]) == -1.0
    V2, F2 = box((-1, -2, -3), (2, 2, 2))
    assert M.volume(V2, F2) == 60.0
    assert M.area(V2, F2) == 2 * (12 + 15 + 20)


def test_volume_and_area_of_a_sphere() -> None:
    # The icosphere is convex, inscribed in the unit ball, and contains the ball of radius
    # r (its inradius): both measures lie between those of the two balls.
    V, F = icosphere(4)
    r = inradius(V, F)
    vol, a = M.volume(V, F), M.area(V, F)
    assert 4 * np.pi / 3 * r**3 <= vol <= 4 * np.pi / 3 * (1 + 1e-12)
    assert 4 * np.pi * r**2 <= a <= 4 * np.pi * (1 + 1e-12)
    assert abs(vol / (4 * np.pi / 3) - 1) < 3 * (1 - r)
    assert math.isclose(M.volume(2.0 * V, F), 8.0 * vol, rel_tol=1e-12)


def test_euler_characteristic() -> None:
    assert M.euler_characteristic(*icosphere(2)) == 2
    assert M.euler_characteristic(*torus(30, 12)) == 0
    assert M.euler_characteristic(*merge(icosphere(1), torus(10, 6), icosphere(0))) == 4
    V, F = icosphere(1)
    assert M.euler_characteristic(np.concatenate([V, V]), F) == 2  # unused vertices
    assert M.euler_characteristic(V, F[:1]) == 1  # one triangle
    assert M.euler_characteristic(V, F[:0]) == 0


def test_edge_stretch() -> None:
    V, F = icosphere(2)
    for s in (0.5, 1.0, 1.7):
        st = M.edge_stretch(V, s * V + [1.0, 2.0, 3.0], F)
        assert set(st) == {"edge_stretch_max", "edge_stretch_mean", "edge_stretch_p95"}
        for value in st.values():
            assert math.isclose(value, s, rel_tol=1e-12)
    # One triangle stretched 2x along x: edge ratios 2, sqrt(5/2), 1.
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float64)
    F = np.array([[0, 1, 2]])
    st = M.edge_stretch(V, V * [2.0, 1.0, 1.0], F)
    ratios = np.array([2.0, math.sqrt(2.5), 1.0])
    assert st["edge_stretch_max"] == 2.0
    assert math.isclose(st["edge_stretch_mean"], ratios.mean(), rel_tol=1e-15)
    assert math.isclose(st["edge_stretch_p95"], np.percentile(ratios, 95), rel_tol=1e-15)
    # An edge of zero reference length is ignored.
    V_ref = np.array([[0, 0, 0], [1, 0, 0], [1, 0, 0]], dtype=np.float64)
    V_out = V_ref + np.array([[0, 0, 0], [0, 0, 0], [0, 1, 0]])
    st = M.edge_stretch(V_ref, V_out, F)
    assert st["edge_stretch_max"] == pytest.approx(math.sqrt(2.0))
    assert all(np.isnan(v) for v in M.edge_stretch(V_ref, V_out, F[:0]).values())


def test_displacement() -> None:
    V, _ = icosphere(1)
    d = M.displacement(V, V + np.array([3.0, 0.0, -4.0]))
    assert d == pytest.approx({"displacement_max": 5.0, "displacement_mean": 5.0}, rel=1e-14)
    W = V.copy()
    W[0] += [0.0, 2.0, 0.0]
    assert M.displacement(V, W) == {"displacement_max": 2.0, "displacement_mean": 2.0 / len(V)}
    with pytest.raises(ValueError, match="differ in shape"):
        M.displacement(V, V[:-1])


def test_temporal_jitter() -> None:
    beta = np.array([[0.0, 0.0], [1.0, 3.0], [1.0, 1.0], [1.0, 1.0]])
    np.testing.assert_array_equal(M.temporal_jitter(beta), [0.0, 2.0, 1.0, 0.0])
    assert M.temporal_jitter(beta).dtype == np.float64
    np.testing.assert_array_equal(M.temporal_jitter(beta[:1]), [0.0])
    np.testing.assert_array_equal(M.temporal_jitter(np.zeros((3, 0))), [0.0, 0.0, 0.0])
    with pytest.raises(ValueError, match=r"\(T,n\)"):
        M.temporal_jitter(np.zeros(3))


def test_hausdorff_of_concentric_spheres() -> None:
    # A: vertices on the unit sphere; B = 2 A. Every vertex 2a of B is at distance 1 from
    # A's vertex a and no point of A is farther than 1 from the origin: exactly 1. A
    # vertex of A is within 1 of B's vertex 2a and at least 2 r - 1 from B (r: inradius).
    VA, F = icosphere(3)
    VB = 2.0 * VA
    r = inradius(VA, F)
    assert M.hausdorff_one_sided(VB, F, VA, F) == pytest.approx(1.0, abs=1e-12)
    assert 2 * r - 1 - 1e-12 <= M.hausdorff_one_sided(VA, F, VB, F) <= 1.0 + 1e-12
    assert M.hausdorff(VA, F, VB, F) == pytest.approx(1.0, abs=1e-12)
    assert M.hausdorff(VA, F, VB, F) == pytest.approx(igl.hausdorff(VA, F, VB, F), abs=1e-12)
    assert M.hausdorff(VA, F, VA, F) == 0.0
    # Only vertices referenced by FA count.
    far = np.concatenate([VA, [[100.0, 0.0, 0.0]]])
    assert M.hausdorff_one_sided(far, F, VA, F) == 0.0


# --------------------------------------------------------------------------------------
# Per-frame bundles
# --------------------------------------------------------------------------------------

FRAME_KEYS = {
    "self_intersections_input",
    "self_intersections_output",
    "self_intersections_added",
    "volume_input",
    "volume_output",
    "volume_ratio",
    "input_closed",
    "area_input",
    "area_output",
    "area_ratio",
    "edge_stretch_max",
    "edge_stretch_mean",
    "edge_stretch_p95",
    "displacement_max",
    "displacement_mean",
    "euler_input",
    "euler_output",
    "euler_preserved",
    "jitter",
}


def test_frame_metrics_identity_and_scale() -> None:
    V, F = icosphere(2)
    m = M.frame_metrics(V, V, F)
    assert set(m) == FRAME_KEYS
    assert all(isinstance(v, float) for v in m.values())
    assert m["self_intersections_added"] == 0.0
    assert m["volume_ratio"] == m["area_ratio"] == 1.0
    assert m["edge_stretch_max"] == m["edge_stretch_mean"] == 1.0
    assert m["displacement_max"] == 0.0
    assert m["euler_input"] == m["euler_output"] == 2.0 and m["euler_preserved"] == 1.0
    assert m["jitter"] == 0.0
    m = M.frame_metrics(V, 1.5 * V, F, beta=np.full(len(V), 0.5), beta_prev=np.zeros(len(V)))
    assert m["volume_ratio"] == pytest.approx(1.5**3, rel=1e-12)
    assert m["area_ratio"] == pytest.approx(1.5**2, rel=1e-12)
    assert m["edge_stretch_p95"] == pytest.approx(1.5, rel=1e-12)
    assert m["displacement_mean"] == pytest.approx(0.5, rel=1e-12)
    assert m["jitter"] == 0.5
    assert M.frame_metrics(V, V, F, beta=np.ones(len(V)))["jitter"] == 0.0
    m = M.frame_metrics(V, V, F, intersections=False)
    assert set(m) == FRAME_KEYS
    assert np.isnan(m["self_intersections_input"]) and np.isnan(m["self_intersections_added"])


def test_frame_metrics_counts_added_intersections() -> None:
    V, F = merge(box((0, 0, 0), (1, 1, 1)), box((1.8, 0.1, 0.4), (2.2, 0.2, 0.7)))
    V_out = V.copy()
    V_out[8:] -= [1.0, 0.0, 0.0]  # pushed into the first box (the planted 8 pairs)
    m = M.frame_metrics(V, V_out, F)
    assert (m["self_intersections_input"], m["self_intersections_output"]) == (0.0, 8.0)
    assert m["self_intersections_added"] == 8.0
    assert m["displacement_max"] == 1.0
    assert m["volume_ratio"] == pytest.approx(1.0, rel=1e-12)


def test_baseline_metrics() -> None:
    V, F = icosphere(3)
    SV, SF = icosphere(2, radius=2.0)
    b = M.baseline_metrics(SV, SF, V, F)
    assert set(b) == {"faces", "volume", "hausdorff_to_smear", "hausdorff_from_smear"}
    assert b["faces"] == len(SF)
    assert b["volume"] == pytest.approx(M.volume(SV, SF))
    assert b["hausdorff_to_smear"] == pytest.approx(1.0, abs=1e-12)
    assert 0.9 < b["hausdorff_from_smear"] <= 1.0


# --------------------------------------------------------------------------------------
# Tables
# --------------------------------------------------------------------------------------


def synthetic_records() -> list[dict]:
    records = []
    for style in ("identity", "stretch"):
        for frame in range(3):
            records.append(
                {
                    "input": "builtin:capsule",
                    "clip": None,
                    "style": style,
                    "params_hash": "0012",
                    "frame": frame,
                    "variant": "scalar_rgb",
                    "metrics": {
                        "volume_ratio": 1.0 + frame * (style == "stretch"),
                        "jitter": float(frame) if frame < 2 else float("nan"),
                    },
                }
            )
    return records


def test_long_table() -> None:
    df = M.long_table(synthetic_records())
    assert list(df.columns) == [
        "input",
        "clip",
        "style",
        "params_hash",
        "frame",
        "variant",
        "metric",
        "value",
    ]
    assert df.shape == (12, 8)
    assert df["frame"].dtype == np.int64 and df["value"].dtype == np.float64
    for col in ("input", "clip", "style", "params_hash", "metric"):
        assert df[col].dtype == "str", col
    assert (df["clip"] == "").all() and (df["params_hash"] == "0012").all()
    row = df[(df["style"] == "stretch") & (df["frame"] == 2) & (df["metric"] == "volume_ratio")]
    assert row["value"].tolist() == [3.0]
    assert df["metric"].tolist()[:2] == ["volume_ratio", "jitter"]
    empty = M.long_table([])
    assert list(empty.columns) == [*M.IDENTITY_COLUMNS, "metric", "value"] and empty.empty
    with pytest.raises(ValueError, match="lacks style"):
        M.long_table([{"input": "a", "clip": "", "params_hash": "", "frame": 0, "metrics": {}}])
    with pytest.raises(ValueError, match="keys value"):
        M.long_table([{**synthetic_records()[0], "value": 1.0}])
    with pytest.raises(ValueError, match="integer"):
        M.long_table([{**synthetic_records()[0], "frame": 1.5}])


def test_summary_table() -> None:
    df = M.long_table(synthetic_records())
    s = M.summary_table(df)
    assert s.shape == (4, 10)
    assert list(s.columns[:5]) == ["input", "clip", "style", "params_hash", "metric"]
    row = s[(s["style"] == "stretch") & (s["metric"] == "volume_ratio")].iloc[0]
    values = np.array([1.0, 2.0, 3.0])
    assert (row["mean"], row["min"], row["max"]) == (2.0, 1.0, 3.0)
    assert row["std"] == pytest.approx(values.std(ddof=0))
    assert row["count"] == 3
    row = s[(s["style"] == "identity") & (s["metric"] == "jitter")].iloc[0]
    assert (row["mean"], row["std"], row["count"]) == (0.5, 0.5, 2)  # NaN skipped


def test_save_and_read_table_round_trip(tmp_path: Path) -> None:
    df = M.long_table(synthetic_records())
    paths = M.save_table(df, tmp_path / "out" / "metrics.v1")
    assert paths == [tmp_path / "out" / "metrics.v1.parquet", tmp_path / "out" / "metrics.v1.csv"]
    assert sorted(p.name for p in (tmp_path / "out").iterdir()) == [p.name for p in paths[::-1]]
    for path in paths:
        pd.testing.assert_frame_equal(M.read_table(path), df)
    summary = M.summary_table(df)
    for path in M.save_table(summary, tmp_path / "summary"):
        pd.testing.assert_frame_equal(M.read_table(path), summary)
    with pytest.raises(ValueError, match=r"\.parquet or \.csv"):
        M.read_table(tmp_path / "metrics.txt")


@pytest.mark.plots
def test_plot_metrics(tmp_path: Path) -> None:
    df = M.long_table(synthetic_records())
    files = M.plot_metrics(df, tmp_path / "plots")
    assert files == [tmp_path / "plots" / "volume_ratio.png", tmp_path / "plots" / "jitter.png"]
    for f in files:
        assert f.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert M.plot_metrics(df, tmp_path / "one", metrics=["jitter"]) == [
        tmp_path / "one" / "jitter.png"
    ]
    with pytest.raises(ValueError, match="not in the table"):
        M.plot_metrics(df, tmp_path / "none", metrics=["nope"])
