"""harness.io.ply: PLY writing/reading with extra vertex properties."""

from __future__ import annotations

import re
from pathlib import Path

import igl
import numpy as np
import pytest
import trimesh
from plyfile import PlyData, PlyElement

from harness.errors import InputError
from harness.io.ply import fan_triangulate, read_ply, write_ply


def grid_mesh(k: int) -> tuple[np.ndarray, np.ndarray]:
    """A k x k vertex height-field grid: k*k vertices, 2*(k-1)^2 triangles."""
    u, v = np.meshgrid(np.linspace(0, 1, k), np.linspace(0, 1, k), indexing="ij")
    V = np.stack([u.ravel(), v.ravel(), 0.1 * np.sin(7 * u.ravel()) * v.ravel()], axis=1)
    idx = np.arange(k * k).reshape(k, k)
    a, b = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    c, d = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    F = np.concatenate([np.stack([a, b, c], 1), np.stack([a, c, d], 1)]).astype(np.int64)
    return V, F


@pytest.fixture
def mesh() -> tuple[np.ndarray, np.ndarray, dict[str, np.ndarray]]:
    rng = np.random.default_rng(0)
    V, F = grid_mesh(9)
    V = V + rng.normal(scale=1e-3, size=V.shape)  # full-precision doubles
    props = {"delta": rng.random(len(V)), "beta": rng.normal(size=len(V))}
    return V, F, props


@pytest.mark.parametrize("binary", [True, False])
def test_round_trip(tmp_path: Path, mesh, binary: bool) -> None:
    V, F, props = mesh
    path = tmp_path / "frame.ply"
    write_ply(path, V, F, vertex_properties=props, binary=binary)
    head = path.read_bytes()[:60]
    assert (b"binary_little_endian" in head) == binary
    assert (b"format ascii" in head) != binary
    got = read_ply(path)
    np.testing.assert_array_equal(got.V, V)
    np.testing.assert_array_equal(got.F, F)
    assert got.V.dtype == np.float64 and got.F.dtype == np.int64
    assert list(got.properties) == ["delta", "beta"]
    for k, a in props.items():
        assert got.properties[k].dtype == np.float32
        np.testing.assert_array_equal(got.properties[k], a.astype(np.float32))


def test_header_layout(tmp_path: Path, mesh) -> None:
    V, F, props = mesh
    write_ply(tmp_path / "a.ply", V, F, vertex_properties=props)
    header = (tmp_path / "a.ply").read_bytes().split(b"end_header\n")[0].decode()
    assert header.splitlines() == [
        "ply",
        "format binary_little_endian 1.0",
        f"element vertex {len(V)}",
        "property double x",
        "property double y",
        "property double z",
        "property float delta",
        "property float beta",
        f"element face {len(F)}",
        "property list uchar int vertex_indices",
    ]


def test_binary_bytes_match_plyfile(tmp_path: Path, mesh) -> None:
    """The hand-built binary body is exactly what plyfile itself would serialise."""
    V, F, props = mesh
    write_ply(tmp_path / "ours.ply", V, F, vertex_properties=props)
    vert = np.empty(
        len(V), [("x", "<f8"), ("y", "<f8"), ("z", "<f8"), ("delta", "<f4"), ("beta", "<f4")]
    )
    vert["x"], vert["y"], vert["z"] = V.T
    vert["delta"], vert["beta"] = props["delta"], props["beta"]
    face = np.empty(len(F), [("vertex_indices", "<i4", (3,))])
    face["vertex_indices"] = F
    PlyData(
        [
            PlyElement.describe(vert, "vertex"),
            PlyElement.describe(
                face, "face", len_types={"vertex_indices": "u1"}, val_types={"vertex_indices": "i4"}
            ),
        ],
        byte_order="<",
    ).write(str(tmp_path / "ref.ply"))
    assert (tmp_path / "ours.ply").read_bytes() == (tmp_path / "ref.ply").read_bytes()


def test_no_properties(tmp_path: Path, mesh) -> None:
    V, F, _ = mesh
    write_ply(tmp_path / "a.ply", V, F)
    got = read_ply(tmp_path / "a.ply")
    np.testing.assert_array_equal(got.V, V)
    np.testing.assert_array_equal(got.F, F)
    assert got.properties == {}


@pytest.mark.parametrize("binary", [True, False])
def test_readable_by_libigl(tmp_path: Path, mesh, binary: bool) -> None:
    V, F, props = mesh
    write_ply(tmp_path / "a.ply", V, F, vertex_properties=props, binary=binary)
    V2, F2 = igl.read_triangle_mesh(str(tmp_path / "a.ply"))
    np.testing.assert_array_equal(V2, V)
    np.testing.assert_array_equal(F2, F)


@pytest.mark.parametrize("binary", [True, False])
def test_readable_by_trimesh_in_order(tmp_path: Path, mesh, binary: bool) -> None:
    V, F, props = mesh
    write_ply(tmp_path / "a.ply", V, F, vertex_properties=props, binary=binary)
    tm = trimesh.load(tmp_path / "a.ply", process=False)
    np.testing.assert_array_equal(tm.vertices, V)
    np.testing.assert_array_equal(tm.faces, F)


def test_fan_triangulate_by_hand() -> None:
    F = fan_triangulate([0, 1, 2, 3, 1, 4, 2, 5, 6, 7, 8, 9], [4, 3, 5])
    assert F.tolist() == [[0, 1, 2], [0, 2, 3], [1, 4, 2], [5, 6, 7], [5, 7, 8], [5, 8, 9]]
    assert F.dtype == np.int64
    assert fan_triangulate([], []).shape == (0, 3)


def test_polygons_triangulated_like_libigl_obj(tmp_path: Path) -> None:
    """A PLY with a quad, a triangle and a pentagon reads as libigl triangulates the OBJ."""
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [2, 0, 0], [3, 1, 0], [2, 2, 0]])
    polys = [[0, 1, 2, 3], [1, 4, 2], [4, 5, 6, 2, 1]]
    vert = np.array([tuple(p) for p in V], dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    face = np.empty(len(polys), dtype=[("vertex_indices", "O")])
    face["vertex_indices"] = [np.array(p, dtype=np.int32) for p in polys]
    for text in (False, True):
        path = tmp_path / f"poly_{text}.ply"
        PlyData(
            [PlyElement.describe(vert, "vertex"), PlyElement.describe(face, "face")], text=text
        ).write(str(path))
        got = read_ply(path)
        obj = tmp_path / "poly.obj"
        obj.write_text(
            "".join(f"v {x} {y} {z}\n" for x, y, z in V)
            + "".join("f " + " ".join(str(i + 1) for i in p) + "\n" for p in polys)
        )
        V_igl, F_igl = igl.read_triangle_mesh(str(obj))
        np.testing.assert_array_equal(got.V, V_igl)
        np.testing.assert_array_equal(got.F, F_igl)
        assert got.F.shape == (1 * 2 + 1 + 3, 3)


def test_a_31k_vertex_frame_is_written_in_the_declared_layout(tmp_path: Path) -> None:
    # (writing speed is a `smear bench --commands` figure, not asserted here)
    V, F = grid_mesh(177)
    assert len(V) == 31329 and len(F) == 61952
    props = {"delta": V[:, 0].copy(), "beta": V[:, 1].copy()}
    write_ply(tmp_path / "big.ply", V, F, vertex_properties=props)
    data = (tmp_path / "big.ply").read_bytes()
    body = data[data.index(b"end_header\n") + len(b"end_header\n") :]
    assert len(body) == len(V) * (3 * 8 + 2 * 4) + len(F) * (1 + 3 * 4)
    back = read_ply(tmp_path / "big.ply")
    np.testing.assert_array_equal(back.V, V)
    np.testing.assert_array_equal(back.F, F)
    np.testing.assert_array_equal(back.properties["beta"], V[:, 1].astype(np.float32))


# --- bad arguments to write_ply ---------------------------------------------------------


@pytest.mark.parametrize(
    ("kwargs", "message"),
    [
        ({"V": np.zeros((4, 2))}, "V has shape"),
        ({"F": np.array([[0, 1, 4]])}, "outside [0, 4)"),
        ({"F": np.array([[0, 1, 2, 3]])}, "F has shape"),
        ({"F": np.array([[0.0, 1.0, 2.0]])}, "expected integers"),
        ({"vertex_properties": {"x": np.zeros(4)}}, "bad PLY vertex property name"),
        ({"vertex_properties": {"my prop": np.zeros(4)}}, "bad PLY vertex property name"),
        ({"vertex_properties": {"delta": np.zeros(3)}}, "'delta' has shape (3,)"),
    ],
)
def test_write_rejects_bad_arguments(tmp_path: Path, kwargs, message: str) -> None:
    args = {"V": np.zeros((4, 3)), "F": np.array([[0, 1, 2]])} | kwargs
    with pytest.raises(ValueError, match=re.escape(message)):
        write_ply(tmp_path / "a.ply", args.pop("V"), args.pop("F"), **args)
    assert not (tmp_path / "a.ply").exists()


# --- bad files for read_ply -------------------------------------------------------------


def _check(err: pytest.ExceptionInfo[InputError], path: Path, problem: str) -> None:
    assert err.value.path == str(path)
    assert str(err.value).startswith(f"{path}: ")
    assert problem in err.value.problem


def test_read_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError) as err:
        read_ply(tmp_path / "nope.ply")
    _check(err, tmp_path / "nope.ply", "no such file")


@pytest.mark.parametrize(
    "content",
    [b"", b"hello world\n", b"ply\nformat binary_little_endian 1.0\nelement vertex 3\n"],
    ids=["empty", "garbage", "header-only"],
)
def test_read_unparsable(tmp_path: Path, content: bytes) -> None:
    path = tmp_path / "bad.ply"
    path.write_bytes(content)
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "not a readable PLY file")


@pytest.mark.parametrize("binary", [True, False])
def test_read_truncated(tmp_path: Path, mesh, binary: bool) -> None:
    V, F, props = mesh
    path = tmp_path / "t.ply"
    write_ply(path, V, F, vertex_properties=props, binary=binary)
    path.write_bytes(path.read_bytes()[:-7])
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "not a readable PLY file")


def _ply_with(tmp_path: Path, vert: np.ndarray, polys: list[list[int]] | None) -> Path:
    elements = [PlyElement.describe(vert, "vertex")]
    if polys is not None:
        face = np.empty(len(polys), dtype=[("vertex_indices", "O")])
        face["vertex_indices"] = [np.array(p, dtype=np.int32) for p in polys]
        elements.append(PlyElement.describe(face, "face"))
    path = tmp_path / "m.ply"
    PlyData(elements).write(str(path))
    return path


def test_read_rejects_bad_contents(tmp_path: Path) -> None:
    xyz = np.zeros(3, dtype=[("x", "f4"), ("y", "f4"), ("z", "f4")])
    path = _ply_with(tmp_path, xyz, [[0, 1, 5]])
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "face indices outside [0, 3)")

    path = _ply_with(tmp_path, xyz, [[0, 1, 2], [0, 1]])
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "face 1 has 2 vertices")

    path = _ply_with(tmp_path, np.zeros(3, dtype=[("x", "f4"), ("y", "f4")]), [[0, 1, 2]])
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "lack x, y, z")

    path = tmp_path / "scalar.ply"
    face = np.zeros(1, dtype=[("vertex_indices", "i4")])
    PlyData([PlyElement.describe(xyz, "vertex"), PlyElement.describe(face, "face")]).write(
        str(path)
    )
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "is not a list of vertex indices")

    path = tmp_path / "other.ply"
    PlyData([PlyElement.describe(np.zeros(2, dtype=[("a", "f4")]), "camera")]).write(str(path))
    with pytest.raises(InputError) as err:
        read_ply(path)
    _check(err, path, "no 'vertex' element")


def test_read_point_cloud_has_no_faces(tmp_path: Path) -> None:
    xyz = np.ones(3, dtype=[("x", "f8"), ("y", "f8"), ("z", "f8")])
    got = read_ply(_ply_with(tmp_path, xyz, None))
    assert got.V.shape == (3, 3) and got.F.shape == (0, 3)


# --- write_ply_sequence -------------------------------------------------------------------


@pytest.mark.parametrize("with_props", [True, False])
def test_sequence_writes_the_bytes_of_write_ply(tmp_path: Path, with_props: bool) -> None:
    from harness.io.ply import write_ply_sequence

    rng = np.random.default_rng(4)
    V, F = grid_mesh(7)
    T = 4
    X = V[None] + rng.normal(scale=0.1, size=(T, *V.shape))
    props = {"delta": rng.random((T, len(V))), "beta": rng.normal(size=(T, len(V)))}
    kw = {"vertex_properties": props} if with_props else {}
    paths = [tmp_path / f"seq_{t}.ply" for t in range(T)]
    calls = []
    write_ply_sequence(paths, X, F, **kw, on_frame=lambda: calls.append(1))
    assert len(calls) == T
    for t in range(T):
        one = tmp_path / f"one_{t}.ply"
        write_ply(
            one,
            X[t],
            F,
            vertex_properties={k: a[t] for k, a in props.items()} if with_props else None,
        )
        assert paths[t].read_bytes() == one.read_bytes()


def test_sequence_refuses_a_non_finite_frame_naming_its_file(tmp_path: Path) -> None:
    from harness.io.ply import write_ply_sequence

    V, F = grid_mesh(5)
    X = np.stack([V, V, V])
    X[2, 3, 1] = np.nan
    paths = [tmp_path / f"f{t}.ply" for t in range(3)]
    with pytest.raises(InputError, match=r"f2\.ply.*vertex 3"):
        write_ply_sequence(paths, X, F)
    props = {"delta": np.zeros((3, len(V)))}
    props["delta"][1, 0] = np.inf
    with pytest.raises(InputError, match=r"f1\.ply.*'delta'.*vertex 0"):
        write_ply_sequence(paths, np.stack([V, V, V]), F, vertex_properties=props)


def test_sequence_reuses_the_faces_of_an_earlier_chunk(tmp_path: Path, monkeypatch) -> None:
    """Chunks of one bake share a ``reuse`` dict: the faces are checked and encoded by the
    first call only, and every file has write_ply's bytes, the first frame of a later
    chunk included. Another faces object, vertex count or set of properties starts over."""
    import harness.io.ply as ply

    rng = np.random.default_rng(5)
    V, F = grid_mesh(6)
    X = V[None] + rng.normal(scale=0.1, size=(6, *V.shape))
    props = {"delta": rng.random((6, len(V)))}
    encodes = []
    real = ply.write_ply
    monkeypatch.setattr(ply, "write_ply", lambda *a, **k: (encodes.append(1), real(*a, **k)))
    reuse: dict = {}
    paths = [tmp_path / f"f{t}.ply" for t in range(6)]
    calls = []
    for c in (slice(0, 2), slice(2, 4), slice(4, 6)):  # three chunks of two frames
        ply.write_ply_sequence(
            paths[c],
            X[c],
            F,
            vertex_properties={k: a[c] for k, a in props.items()},
            on_frame=lambda: calls.append(1),
            reuse=reuse,
        )
    assert len(encodes) == 1 and len(calls) == 6
    for t in range(6):
        one = tmp_path / f"one_{t}.ply"
        real(one, X[t], F, vertex_properties={"delta": props["delta"][t]})
        assert paths[t].read_bytes() == one.read_bytes()
    # a non-finite first frame of a reused chunk still names its file
    bad = X[:2].copy()
    bad[0, 2, 0] = np.inf
    with pytest.raises(InputError, match=r"f0\.ply.*vertex 2"):
        ply.write_ply_sequence(
            paths[:2], bad, F, vertex_properties={"delta": props["delta"][:2]}, reuse=reuse
        )
    encodes.clear()
    ply.write_ply_sequence(paths[:2], X[:2], F.copy(), reuse=reuse)  # another F, no props
    assert len(encodes) == 1
