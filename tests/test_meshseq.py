"""harness.io.meshseq: OBJ/PLY sequences, one file per frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from plyfile import PlyData, PlyElement

from harness.errors import InputError
from harness.io.meshseq import load_mesh_sequence, read_mesh
from harness.io.ply import write_ply


def icosahedron() -> tuple[np.ndarray, np.ndarray]:
    """Unit icosahedron: 12 vertices, 20 outward-facing triangles."""
    p = (1 + 5**0.5) / 2
    V = np.array(
        [
            [-1, p, 0], [1, p, 0], [-1, -p, 0], [1, -p, 0],
            [0, -1, p], [0, 1, p], [0, -1, -p], [0, 1, -p],
            [p, 0, -1], [p, 0, 1], [-p, 0, -1], [-p, 0, 1],
        ],
        dtype=np.float64,
    )  # fmt: skip
    V /= np.linalg.norm(V, axis=1, keepdims=True)
    F = np.array(
        [
            [0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11],
            [1, 5, 9], [5, 11, 4], [11, 10, 2], [10, 7, 6], [7, 1, 8],
            [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8], [3, 8, 9],
            [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1],
        ],
        dtype=np.int64,
    )  # fmt: skip
    return V, F


def quad_cube() -> tuple[np.ndarray, list[list[int]]]:
    """A cube with one set of 4 vertices per face (24 vertices, seams kept) and 6 quads."""
    corners = np.array(
        [[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [0, 0, 1], [1, 0, 1], [1, 1, 1], [0, 1, 1]],
        dtype=np.float64,
    )
    quads = [[0, 3, 2, 1], [4, 5, 6, 7], [0, 1, 5, 4], [2, 3, 7, 6], [1, 2, 6, 5], [0, 4, 7, 3]]
    V = corners[np.array(quads).ravel()]
    return V, [[4 * q + i for i in range(4)] for q in range(6)]


def write_obj(path: Path, V: np.ndarray, faces) -> Path:
    lines = [f"v {x:.17g} {y:.17g} {z:.17g}" for x, y, z in V]
    lines += ["f " + " ".join(str(int(i) + 1) for i in f) for f in faces]
    path.write_text("\n".join(lines) + "\n")
    return path


def offsets(T: int) -> np.ndarray:
    """Per-frame translations: frame t moves by (0.25 t, -0.5 t, t / 3)."""
    return np.arange(T)[:, None] * np.array([0.25, -0.5, 1 / 3])


def write_sequence(
    folder: Path, T: int, *, fmt: str = "obj", name: str = "frame_{t}"
) -> list[Path]:
    folder.mkdir(exist_ok=True)
    V, F = icosahedron()
    paths = []
    for t, d in enumerate(offsets(T)):
        f = "ply" if fmt == "mixed" and t % 2 else ("obj" if fmt == "mixed" else fmt)
        path = folder / f"{name.format(t=t)}.{f}"
        if f == "obj":
            write_obj(path, V + d, F)
        else:
            write_ply(path, V + d, F)
        paths.append(path)
    return paths


def _check(err: pytest.ExceptionInfo[InputError], path: Path | str, problem: str) -> None:
    assert err.value.path == str(path)
    assert str(err.value).startswith(f"{path}: ")
    assert problem in err.value.problem, err.value.problem


# --- loading ----------------------------------------------------------------------------


@pytest.mark.parametrize("fmt", ["obj", "ply", "mixed"])
def test_load_directory(tmp_path: Path, fmt: str) -> None:
    folder = tmp_path / "seq"
    write_sequence(folder, 5, fmt=fmt)
    (folder / "notes.txt").write_text("not a mesh")
    anim = load_mesh_sequence(folder, fps=30.0)
    V, F = icosahedron()
    assert anim.X.shape == (5, 12, 3) and anim.X.dtype == np.float64
    np.testing.assert_array_equal(anim.X, V[None] + offsets(5)[:, None])
    np.testing.assert_array_equal(anim.F, F)
    assert anim.F.dtype == np.int64
    np.testing.assert_array_equal(anim.rest, anim.X[0])
    np.testing.assert_array_equal(anim.times, np.arange(5) / 30.0)
    assert anim.fps == 30.0
    assert anim.part_names == ("mesh",)
    np.testing.assert_array_equal(anim.part_ids, np.zeros(12))
    assert anim.skeleton is None and anim.skin is None
    assert anim.source == str(folder)


def test_natural_sort(tmp_path: Path) -> None:
    folder = tmp_path / "seq"
    write_sequence(folder, 12, name="Frame_{t}")  # Frame_0 ... Frame_11, unpadded
    anim = load_mesh_sequence(folder)
    np.testing.assert_array_equal(anim.X[:, 0] - anim.X[0, 0], offsets(12))
    np.testing.assert_array_equal(anim.times, np.arange(12) / 24.0)


def test_glob_pattern_selects_files(tmp_path: Path) -> None:
    folder = tmp_path / "seq"
    write_sequence(folder, 11, name="walk_{t}")
    write_sequence(folder, 3, name="run_{t}")
    pattern = str(folder / "walk_*.obj")
    anim = load_mesh_sequence(pattern)
    assert anim.n_frames == 11
    np.testing.assert_array_equal(anim.X[:, 0] - anim.X[0, 0], offsets(11))
    assert anim.source == pattern


def test_list_keeps_given_order(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path / "seq", 4, fmt="mixed")
    anim = load_mesh_sequence([str(p) for p in reversed(paths)])
    np.testing.assert_array_equal(anim.X[:, 0] - anim.X[-1, 0], offsets(4)[::-1])
    assert anim.source == str(tmp_path / "seq")


def test_polygons_fan_triangulated_without_merging(tmp_path: Path) -> None:
    """Quads are fan-triangulated identically from OBJ and PLY; the 24 seam vertices stay."""
    V, quads = quad_cube()
    write_obj(tmp_path / "a_0.obj", V, quads)
    vert = np.array([tuple(p) for p in V + 1.0], dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    face = np.empty(6, dtype=[("vertex_indices", "i4", (4,))])
    face["vertex_indices"] = quads
    PlyData([PlyElement.describe(vert, "vertex"), PlyElement.describe(face, "face")]).write(
        str(tmp_path / "a_1.ply")
    )
    anim = load_mesh_sequence(tmp_path)
    assert anim.n_vertices == 24 and anim.n_faces == 12
    np.testing.assert_array_equal(anim.X[0], V)
    np.testing.assert_array_equal(anim.X[1], V + 1.0)
    expected = np.array([[q[0], q[i], q[i + 1]] for q in quads for i in (1, 2)])
    np.testing.assert_array_equal(anim.F, expected)


def test_read_mesh_pathlike(tmp_path: Path) -> None:
    V, F = icosahedron()
    V2, F2 = read_mesh(write_obj(tmp_path / "x.obj", V, F))
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)


# --- bad inputs -------------------------------------------------------------------------


def test_empty_directory(tmp_path: Path) -> None:
    (tmp_path / "readme.txt").write_text("nothing here")
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, tmp_path, "no .obj or .ply files")


def test_pattern_matches_nothing(tmp_path: Path) -> None:
    pattern = str(tmp_path / "frame_*.obj")
    with pytest.raises(InputError) as err:
        load_mesh_sequence(pattern)
    _check(err, pattern, "no files match")


def test_missing_path(tmp_path: Path) -> None:
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path / "nope")
    _check(err, tmp_path / "nope", "no such file or directory")


def test_missing_file_in_list(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path, 2)
    with pytest.raises(InputError) as err:
        load_mesh_sequence([*paths, tmp_path / "gone.obj"])
    _check(err, tmp_path / "gone.obj", "no such file")


def test_empty_list() -> None:
    with pytest.raises(InputError, match="empty"):
        load_mesh_sequence([])


def test_single_file(tmp_path: Path) -> None:
    (path,) = write_sequence(tmp_path, 1)
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, tmp_path, "at least 2 frames")
    with pytest.raises(InputError) as err:
        load_mesh_sequence(path)
    _check(err, path, "at least 2 frames")


def test_unsupported_suffix(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path, 2)
    stl = tmp_path / "frame.stl"
    stl.write_text("solid x\nendsolid x\n")
    with pytest.raises(InputError) as err:
        load_mesh_sequence([*paths, stl])
    _check(err, stl, "unsupported mesh format")


@pytest.mark.parametrize("fps", [0.0, -24.0, float("nan"), float("inf")])
def test_bad_fps(tmp_path: Path, fps: float) -> None:
    write_sequence(tmp_path, 2)
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path, fps=fps)
    _check(err, tmp_path, "fps must be a positive number")


@pytest.mark.parametrize("fmt", ["obj", "ply"])
def test_first_vertex_count_mismatch_named(tmp_path: Path, fmt: str) -> None:
    paths = write_sequence(tmp_path, 5, fmt=fmt)
    V, F = icosahedron()
    for bad in paths[2:4]:  # frames 2 and 3 both have an extra vertex: 2 is reported
        extra = np.vstack([V, [[9.0, 9.0, 9.0]]])
        if fmt == "obj":
            write_obj(bad, extra, F)
        else:
            write_ply(bad, extra, F)
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, paths[2], f"has 13 vertices but frame 0 ({paths[0]}) has 12")


def test_faces_differ_named(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path, 4)
    V, F = icosahedron()
    G = F.copy()
    G[7] = G[7, [1, 2, 0]]  # same triangle, rotated: still a different face list
    write_obj(paths[3], V, G)
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, paths[3], f"faces differ from frame 0 ({paths[0]}): triangle 7")


def test_face_count_differs_named(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path, 3, fmt="ply")
    V, F = icosahedron()
    write_ply(paths[1], V, F[:-1])
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, paths[1], "19 triangles vs 20")


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        ("", "empty or holds no vertices"),
        ("this is not an obj file\n", "empty or holds no vertices"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\n", "no faces"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 7\n", "face indices outside [0, 3)"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 0\nf 1 2\n", "no faces"),
        ("v 0 0 0\nv 1 0 0\nv 0 nan 0\nf 1 2 3\n", "NaN or infinite vertex coordinate (line 3)"),
        ("v 0 0 0\nv 1 0 0\nv 0 1 -inf\nf 1 2 3\n", "NaN or infinite vertex coordinate (line 3)"),
        ("v 0 0\nv 1 0 0\nv 0 1 0\nf 1 2 3\n", "libigl could not parse it"),
    ],
    ids=["empty", "garbage", "no-faces", "bad-index", "two-vertex-face", "nan", "inf", "short"],
)
def test_bad_obj_frame_named(tmp_path: Path, content: str, problem: str) -> None:
    paths = write_sequence(tmp_path, 3)
    paths[1].write_text(content)
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, paths[1], problem)


def test_nan_in_ply_named(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path, 3, fmt="ply")
    V, F = icosahedron()
    V[4, 1] = 12345.5  # write_ply refuses non-finite values: patched into the text below
    V[9, 0] = 54321.5
    write_ply(paths[2], V, F, binary=False)
    text = paths[2].read_text().replace("12345.5", "nan").replace("54321.5", "inf")
    paths[2].write_text(text)
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, paths[2], "2 vertices have NaN or infinite coordinates (first: 4)")


def test_truncated_ply_named(tmp_path: Path) -> None:
    paths = write_sequence(tmp_path, 3, fmt="ply")
    paths[0].write_bytes(paths[0].read_bytes()[:-10])
    with pytest.raises(InputError) as err:
        load_mesh_sequence(tmp_path)
    _check(err, paths[0], "not a readable PLY file")
