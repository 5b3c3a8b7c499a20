"""Tests of the glTF 2.0 animation loader (``harness.io.gltf``).

Three kinds of checks: tiny synthetic glTF files written into ``tmp_path`` with answers
computed by hand (samplers, tail rule, skinning, accessor decoding, errors), real assets
from ``../shared/assets`` (counts from the asset README, identities such as rigid
weapons following their bone), and a comparison of the rest pose with trimesh's scene
graph.
"""

from __future__ import annotations

import base64
import copy
import json
import logging
import math
import struct
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.errors import InputError
from harness.io.gltf import ClipInfo, list_clips, load_gltf

ASSETS = Path(__file__).resolve().parents[2] / "shared" / "assets"

FLOAT, BYTE, UBYTE, SHORT, USHORT, UINT = 5126, 5120, 5121, 5122, 5123, 5125
_DTYPES = {FLOAT: "<f4", BYTE: "<i1", UBYTE: "<u1", SHORT: "<i2", USHORT: "<u2", UINT: "<u4"}
_TYPE_OF_WIDTH = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}

TRIANGLE = [[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]]
S = math.sqrt(0.5)
QUAT_Z90 = [0.0, 0.0, S, S]  # 90 degrees about +z, xyzw
QUAT_ID = [0.0, 0.0, 0.0, 1.0]


# --------------------------------------------------------------------------------------
# helpers
# --------------------------------------------------------------------------------------


@pytest.fixture
def assets() -> Path:
    if not ASSETS.is_dir():
        pytest.skip(f"test assets not found at {ASSETS} (expected ../shared/assets)")
    return ASSETS


def rot_z(deg: float) -> np.ndarray:
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])


def quat_z(deg: float) -> list[float]:
    h = math.radians(deg) / 2
    return [0.0, 0.0, math.sin(h), math.cos(h)]


class GltfBuilder:
    """Writes small glTF 2.0 files (one buffer) for tests."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.doc: dict[str, Any] = {
            "asset": {"version": "2.0"},
            "scene": 0,
            "scenes": [{"nodes": []}],
            "nodes": [],
            "meshes": [],
            "accessors": [],
            "bufferViews": [],
            "buffers": [],
        }

    def view(self, data: bytes, *, stride: int | None = None) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        bv: dict[str, Any] = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        if stride is not None:
            bv["byteStride"] = stride
        self.blob += data
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def add_accessor(self, acc: dict[str, Any]) -> int:
        self.doc["accessors"].append(acc)
        return len(self.doc["accessors"]) - 1

    def accessor(
        self, values: Any, ctype: int = FLOAT, atype: str | None = None, **extra: Any
    ) -> int:
        a = np.asarray(values)
        a2 = a.reshape(len(a), -1)
        if atype is None:
            atype = _TYPE_OF_WIDTH[a2.shape[1]]
        bv = self.view(a2.astype(_DTYPES[ctype]).tobytes())
        return self.add_accessor(
            {"bufferView": bv, "componentType": ctype, "count": len(a2), "type": atype, **extra}
        )

    def node(self, *, root: bool = False, **fields: Any) -> int:
        self.doc["nodes"].append(fields)
        i = len(self.doc["nodes"]) - 1
        if root:
            self.doc["scenes"][0]["nodes"].append(i)
        return i

    def mesh(self, positions: Any = TRIANGLE, *, indices: Any = None, **prim: Any) -> int:
        attrs = prim.pop("attributes", {})
        attrs = {"POSITION": self.accessor(positions), **attrs}
        p: dict[str, Any] = {"attributes": attrs, **prim}
        if indices is not None:
            p["indices"] = self.accessor(np.asarray(indices).ravel(), USHORT, "SCALAR")
        self.doc["meshes"].append({"primitives": [p]})
        return len(self.doc["meshes"]) - 1

    def animation(
        self, channels: list[tuple[int, str, Any, Any, str]], name: str | None = None
    ) -> None:
        anim: dict[str, Any] = {"channels": [], "samplers": []}
        if name is not None:
            anim["name"] = name
        for node, path, times, values, interp in channels:
            t = np.asarray(times, dtype=np.float64)
            v = np.asarray(values, dtype=np.float64)
            atype = "SCALAR" if path == "weights" else None
            inp = self.accessor(t, FLOAT, "SCALAR", min=[t.min()], max=[t.max()])
            out = self.accessor(v.reshape(len(v), -1), FLOAT, atype)
            anim["samplers"].append({"input": inp, "output": out, "interpolation": interp})
            anim["channels"].append(
                {"sampler": len(anim["samplers"]) - 1, "target": {"node": node, "path": path}}
            )
        self.doc.setdefault("animations", []).append(anim)

    def write(
        self, path: Path, *, glb: bool = False, bin_name: str | None = None, uri: str | None = None
    ) -> Path:
        doc = copy.deepcopy(self.doc)
        blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        if glb:
            doc["buffers"] = [{"byteLength": len(blob)}]
            js = json.dumps(doc).encode()
            js += b" " * (-len(js) % 4)
            total = 12 + 8 + len(js) + 8 + len(blob)
            data = struct.pack("<4sII", b"glTF", 2, total)
            data += struct.pack("<II", len(js), 0x4E4F534A) + js
            data += struct.pack("<II", len(blob), 0x004E4942) + blob
            path.write_bytes(data)
            return path
        if bin_name is not None:
            (path.parent / bin_name).write_bytes(blob)
            doc["buffers"] = [{"uri": uri or bin_name, "byteLength": len(blob)}]
        else:
            uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
            doc["buffers"] = [{"uri": uri, "byteLength": len(blob)}]
        path.write_text(json.dumps(doc))
        return path


def animated_triangle(
    path_kind: str = "translation",
    times: Any = (0.0, 1.0),
    values: Any = ((0.0, 0.0, 0.0), (1.0, 0.0, 0.0)),
    interp: str = "LINEAR",
) -> GltfBuilder:
    """A triangle on one node whose ``path_kind`` is animated."""
    b = GltfBuilder()
    b.node(root=True, name="tri", mesh=b.mesh(indices=[0, 1, 2]))
    b.animation([(0, path_kind, times, values, interp)], name="move")
    return b


def expect_error(path: Path, *fragments: str, **kwargs: Any) -> InputError:
    with pytest.raises(InputError) as info:
        load_gltf(path, **kwargs)
    message = str(info.value)
    assert str(path) in message
    for fragment in fragments:
        assert fragment.lower() in message.lower(), message
    return info.value


# --------------------------------------------------------------------------------------
# real assets
# --------------------------------------------------------------------------------------

# file, vertices, triangles, bones (from ../shared/assets/README.md)
ASSET_TABLE = [
    ("KayKit_Knight/Knight.glb", 7024, 6952, 41),
    ("RobotExpressive/RobotExpressive.glb", 7214, 3237, 43),
    ("RiggedFigure/RiggedFigure.glb", 370, 256, 19),
    ("SimpleSkin/SimpleSkin.gltf", 10, 8, 2),
    ("BoxAnimated/BoxAnimated.gltf", 320, 254, 0),
    ("AnimatedTriangle/AnimatedTriangle.gltf", 3, 1, 0),
    ("BevyAnimations/animations.gltf", 96, 48, 0),
    ("AnimatedMorphCube/AnimatedMorphCube.gltf", 24, 12, 0),
]
UNSKINNED = [
    "BoxAnimated/BoxAnimated.gltf",
    "AnimatedTriangle/AnimatedTriangle.gltf",
    "BevyAnimations/animations.gltf",
    "AnimatedMorphCube/AnimatedMorphCube.gltf",
]


def check_plausible(mesh: Any) -> None:
    assert np.isfinite(mesh.X).all() and np.isfinite(mesh.rest).all()
    assert np.abs(mesh.X).max() < 100.0  # scene units of these assets are ~1 to 10
    rest_diag = np.linalg.norm(np.ptp(mesh.rest, axis=0))
    frame_diag = np.linalg.norm(np.ptp(mesh.X, axis=1), axis=1)
    assert (frame_diag < 5 * rest_diag + 1e-9).all()


@pytest.mark.assets
@pytest.mark.parametrize(("name", "n", "m", "bones"), ASSET_TABLE)
def test_asset_loads(assets: Path, name: str, n: int, m: int, bones: int) -> None:
    mesh = load_gltf(assets / name)
    T = mesh.n_frames
    assert T >= 2
    assert mesh.X.shape == (T, n, 3) and mesh.X.dtype == np.float64
    assert mesh.F.shape == (m, 3) and mesh.F.dtype == np.int64
    assert mesh.n_bones == bones
    assert (mesh.skin is None) == (bones == 0)
    assert mesh.source == str(assets / name)
    assert mesh.clip == mesh.clips[0]
    np.testing.assert_allclose(mesh.times, mesh.times[0] + np.arange(T) / 24.0)
    assert len(mesh.part_names) == mesh.part_ids.max() + 1
    check_plausible(mesh)
    if mesh.skeleton is not None:
        assert mesh.skeleton.world is not None
        np.testing.assert_allclose(mesh.skeleton.world[:, :, :3, 3], mesh.skeleton.heads)
        assert mesh.skin is not None
        sums = mesh.skin.row_sums()
        assert np.all((np.abs(sums - 1) < 1e-9) | (sums == 0))


@pytest.mark.assets
@pytest.mark.parametrize(
    "clip", ["2H_Melee_Attack_Spin", "Running_A", "1H_Melee_Attack_Chop", "Jump_Full_Long"]
)
def test_knight_clips(assets: Path, clip: str) -> None:
    path = assets / "KayKit_Knight" / "Knight.glb"
    info = {c.name: c for c in list_clips(path)}[clip]
    mesh = load_gltf(path, clip=clip)
    T = math.floor(info.duration * 24 + 1e-9) + 1
    assert mesh.clip == clip and mesh.n_frames == T
    assert mesh.X.shape == (T, 7024, 3)
    assert mesh.times[0] == info.start and mesh.times[-1] <= info.end + 1e-12
    assert info.end - mesh.times[-1] < 1 / 24
    check_plausible(mesh)
    assert np.abs(mesh.X - mesh.rest).max() > 0.05  # the clip moves the knight
    assert len(mesh.clips) == 76
    assert "TEXCOORD_0" in mesh.attributes and mesh.attributes["TEXCOORD_0"].shape == (7024, 2)


@pytest.mark.assets
def test_knight_spin_frame_count(assets: Path) -> None:
    mesh = load_gltf(assets / "KayKit_Knight" / "Knight.glb", clip="2H_Melee_Attack_Spin")
    assert mesh.n_frames == 58  # 2.4 s at 24 fps: floor(57.6) + 1


@pytest.mark.assets
def test_list_clips_knight(assets: Path) -> None:
    clips = list_clips(assets / "KayKit_Knight" / "Knight.glb")
    assert len(clips) == 76 and all(isinstance(c, ClipInfo) for c in clips)
    assert [c.index for c in clips] == list(range(76))
    assert sum(c.n_channels for c in clips) == 8712
    spin = {c.name: c for c in clips}["2H_Melee_Attack_Spin"]
    assert spin.start == 0.0 and spin.end == pytest.approx(2.4, abs=1e-6)


@pytest.mark.assets
def test_unnamed_clip_gets_index_name(assets: Path) -> None:
    path = assets / "RiggedFigure" / "RiggedFigure.glb"
    assert [c.name for c in list_clips(path)] == ["animation0"]
    assert load_gltf(path, clip=0).clip == load_gltf(path, clip="animation0").clip == "animation0"


def trimesh_rest(path: Path) -> dict[str, np.ndarray]:
    """World-space vertices of each geometry node, read by trimesh's scene graph."""
    trimesh = pytest.importorskip("trimesh")
    scene = trimesh.load(path, force="scene", process=False)
    out = {}
    for node in scene.graph.nodes_geometry:
        matrix, geometry = scene.graph[node]
        V = np.asarray(scene.geometry[geometry].vertices, dtype=np.float64)
        out[str(node)] = V @ matrix[:3, :3].T + matrix[:3, 3]
    return out


@pytest.mark.assets
@pytest.mark.parametrize("name", [*UNSKINNED, "RiggedFigure/RiggedFigure.glb"])
def test_rest_matches_trimesh(assets: Path, name: str) -> None:
    mesh = load_gltf(assets / name)
    reference = trimesh_rest(assets / name)
    assert len(reference) == len(mesh.part_names)
    for pid, part in enumerate(mesh.part_names):
        label = part.split("/")[0]
        key = label if label in reference else label.removeprefix("node")
        ours = mesh.rest[mesh.part_ids == pid]
        # float32 data: agreement to a few ulps of the model size
        np.testing.assert_allclose(ours, reference[key], atol=1e-5, rtol=0)


@pytest.mark.assets
def test_boxanimated_rotation_holds_first_value(assets: Path) -> None:
    mesh = load_gltf(assets / "BoxAnimated" / "BoxAnimated.gltf")
    inner = mesh.part_ids == mesh.part_names.index("node2/inner_box/0")
    X = mesh.X[:, inner]
    rel = X - X[:, :1]  # remove the parent's translation
    before = mesh.times < 1.25
    assert before.sum() == 30  # frames 0..29 at 24 fps
    # first key of the rotation channel is the identity (xyzw -0,0,0,-1): the box keeps its
    # rest orientation, although its parent is translated meanwhile
    rest_rel = mesh.rest[inner] - mesh.rest[inner][:1]
    np.testing.assert_allclose(rel[before], np.broadcast_to(rest_rel, rel[before].shape), atol=1e-6)
    assert np.ptp(X[before, 0, 1]) > 0.1  # but it moves up with its parent
    assert np.abs(rel[mesh.times > 1.5] - rest_rel).max() > 0.1  # and turns after 1.25 s


@pytest.mark.assets
def test_morph_cube_follows_weights(assets: Path) -> None:
    pygltflib = pytest.importorskip("pygltflib")
    path = assets / "AnimatedMorphCube" / "AnimatedMorphCube.gltf"
    mesh = load_gltf(path)
    # independent reading of the raw data with pygltflib + numpy
    g = pygltflib.GLTF2.load(str(path))
    blob = (path.parent / g.buffers[0].uri).read_bytes()

    def raw(i: int, width: int) -> np.ndarray:
        acc = g.accessors[i]
        bv = g.bufferViews[acc.bufferView]
        start = (bv.byteOffset or 0) + (acc.byteOffset or 0)
        a = np.frombuffer(blob, "<f4", count=acc.count * width, offset=start)
        return a.reshape(acc.count, width).astype(np.float64)

    prim = g.meshes[0].primitives[0]
    base = raw(prim.attributes.POSITION, 3)
    deltas = np.stack([raw(t["POSITION"], 3) for t in prim.targets])
    sampler = g.animations[0].samplers[0]
    key_t = raw(sampler.input, 1)[:, 0]
    key_w = raw(sampler.output, 1).reshape(len(key_t), 2)
    w = np.stack([np.interp(mesh.times, key_t, key_w[:, k]) for k in range(2)], axis=1)
    n0 = g.nodes[0]
    R = trs_matrix({"rotation": n0.rotation, "scale": n0.scale})[:3, :3]
    expected = (base[None] + np.einsum("tk,knc->tnc", w, deltas)) @ R.T
    np.testing.assert_allclose(mesh.X, expected, atol=1e-6)  # float32 data, cube size ~2
    np.testing.assert_allclose(mesh.rest, base @ R.T, atol=1e-6)
    assert np.abs(mesh.X - mesh.rest).max() > 1.0  # the weights really deform the cube


def glb_json(path: Path) -> dict[str, Any]:
    """The JSON chunk of a GLB file, read with ``struct`` (pygltflib takes ~7 s on Knight)."""
    data = path.read_bytes()
    length, kind = struct.unpack_from("<II", data, 12)
    assert data[:4] == b"glTF" and kind == 0x4E4F534A
    return json.loads(data[20 : 20 + length])


def trs_matrix(node: dict[str, Any]) -> np.ndarray:
    x, y, z, w = np.asarray(node.get("rotation", QUAT_ID), dtype=np.float64)
    M = np.eye(4)
    M[:3, :3] = np.array(
        [
            [1 - 2 * (y * y + z * z), 2 * (x * y - z * w), 2 * (x * z + y * w)],
            [2 * (x * y + z * w), 1 - 2 * (x * x + z * z), 2 * (y * z - x * w)],
            [2 * (x * z - y * w), 2 * (y * z + x * w), 1 - 2 * (x * x + y * y)],
        ]
    ) * np.asarray(node.get("scale", [1.0, 1.0, 1.0]))
    M[:3, 3] = node.get("translation", [0.0, 0.0, 0.0])
    return M


@pytest.mark.assets
def test_knight_weights_and_rigid_sword(assets: Path) -> None:
    path = assets / "KayKit_Knight" / "Knight.glb"
    mesh = load_gltf(path, clip="2H_Melee_Attack_Spin")
    assert mesh.skin is not None and mesh.skeleton is not None
    np.testing.assert_allclose(mesh.skin.row_sums(), 1.0, atol=1e-12)  # rigid parts too
    sk = mesh.skeleton
    names = list(sk.joint_names)
    b = names.index("handslot.r")
    chain = []
    j = b
    while j >= 0:
        chain.append(names[j])
        j = int(sk.parents[j])
    assert chain == [
        "handslot.r",
        "hand.r",
        "wrist.r",
        "lowerarm.r",
        "upperarm.r",
        "chest",
        "spine",
        "hips",
        "root",
    ]
    # rest world of handslot.r from the raw node TRS, independent of the loader
    nodes = glb_json(path)["nodes"]
    parent = {c: i for i, n in enumerate(nodes) for c in n.get("children", [])}
    ancestry = [next(i for i, n in enumerate(nodes) if n.get("name") == "handslot.r")]
    while ancestry[-1] in parent:
        ancestry.append(parent[ancestry[-1]])
    W_rest = np.eye(4)
    for i in reversed(ancestry):
        W_rest = W_rest @ trs_matrix(nodes[i])
    moved = 0.0
    for part in ("1H_Sword/Cube.11839/0", "2H_Sword/Cube.12993/0"):
        sel = mesh.part_ids == mesh.part_names.index(part)
        assert (mesh.skin.indices[sel, 0] == b).all() and (mesh.skin.weights[sel, 0] == 1).all()
        rest = mesh.rest[sel]
        for t in range(mesh.n_frames):
            M = sk.world[t, b] @ np.linalg.inv(W_rest)
            np.testing.assert_allclose(mesh.X[t, sel], rest @ M[:3, :3].T + M[:3, 3], atol=1e-5)
        moved = max(moved, float(np.abs(mesh.X[:, sel] - rest).max()))
    assert moved > 0.5  # the spin swings the swords around


# --------------------------------------------------------------------------------------
# samplers and node transforms (synthetic)
# --------------------------------------------------------------------------------------


def test_linear_translation_and_time_range(tmp_path: Path) -> None:
    path = animated_triangle(times=[0.5, 1.5], values=[[0, 0, 0], [2, 0, 0]]).write(
        tmp_path / "lin.gltf"
    )
    mesh = load_gltf(path, fps=4)
    np.testing.assert_allclose(mesh.times, [0.5, 0.75, 1.0, 1.25, 1.5])
    np.testing.assert_allclose(mesh.X[:, 0, 0], [0.0, 0.5, 1.0, 1.5, 2.0])
    np.testing.assert_allclose(mesh.rest, TRIANGLE)
    assert mesh.clip == "move" and mesh.clips == ("move",) and mesh.skeleton is None


def test_step_sampler(tmp_path: Path) -> None:
    path = animated_triangle(
        times=[0.0, 1.0, 2.0], values=[[0, 0, 0], [1, 0, 0], [3, 0, 0]], interp="STEP"
    ).write(tmp_path / "step.gltf")
    mesh = load_gltf(path, fps=4)
    assert mesh.n_frames == 9
    np.testing.assert_allclose(mesh.X[:, 1, 0] - 1.0, [0, 0, 0, 0, 1, 1, 1, 1, 3])


def test_cubicspline_translation(tmp_path: Path) -> None:
    # per key: in-tangent, value, out-tangent; the first in- and last out-tangent are unused
    values = [[9, 9, 9], [0, 0, 0], [1, 0, 0], [2, 0, 0], [1, 0, 0], [9, 9, 9]]
    path = animated_triangle(times=[0.0, 2.0], values=values, interp="CUBICSPLINE").write(
        tmp_path / "cubic.gltf"
    )
    mesh = load_gltf(path, fps=2)
    # p(u) = h00 v0 + h10 dt b0 + h01 v1 + h11 dt a1 with dt = 2, b0 = 1, a1 = 2, v1 = 1
    np.testing.assert_allclose(mesh.X[:, 0, 0], [0.0, 0.25, 0.25, 0.375, 1.0], atol=1e-12)
    np.testing.assert_allclose(mesh.X[:, 0, 1:], 0.0, atol=1e-12)


def test_cubicspline_rotation_is_renormalised(tmp_path: Path) -> None:
    zero = [0.0, 0.0, 0.0, 0.0]
    tangent = [0.3, -0.2, 0.5, 0.1]
    values = [zero, QUAT_ID, tangent, tangent, QUAT_Z90, zero]
    path = animated_triangle("rotation", [0.0, 1.0], values, "CUBICSPLINE").write(
        tmp_path / "cubic_rot.gltf"
    )
    mesh = load_gltf(path, fps=2)
    edges = mesh.X[:, [1, 2]] - mesh.X[:, [0, 0]]
    np.testing.assert_allclose(np.linalg.norm(edges, axis=2), 1.0, atol=1e-12)  # rigid
    np.testing.assert_allclose(mesh.X[-1], np.asarray(TRIANGLE) @ rot_z(90).T, atol=1e-7)
    # without tangents the Hermite midpoint of two unit quaternions is their nlerp midpoint
    values0 = [zero, QUAT_ID, zero, zero, QUAT_Z90, zero]
    path0 = animated_triangle("rotation", [0.0, 1.0], values0, "CUBICSPLINE").write(
        tmp_path / "cubic_rot0.gltf"
    )
    mid = load_gltf(path0, fps=2).X[1]
    np.testing.assert_allclose(mid, np.asarray(TRIANGLE) @ rot_z(45).T, atol=1e-7)


def test_linear_rotation_takes_shortest_arc(tmp_path: Path) -> None:
    negated = [-c for c in QUAT_Z90]  # the same rotation, opposite hemisphere
    path = animated_triangle("rotation", [0.0, 1.0], [QUAT_ID, negated]).write(
        tmp_path / "slerp.gltf"
    )
    mesh = load_gltf(path, fps=4)
    for t in range(5):
        R = rot_z(90 * t / 4)
        np.testing.assert_allclose(mesh.X[t], np.asarray(TRIANGLE) @ R.T, atol=1e-7)


def test_late_channel_holds_first_value_and_rest_trs(tmp_path: Path) -> None:
    b = GltfBuilder()
    b.node(root=True, name="spin", mesh=b.mesh(indices=[0, 1, 2]), translation=[0, 0, 5])
    b.node(root=True, name="mover", mesh=b.mesh(indices=[0, 1, 2]))
    b.animation(
        [
            (0, "rotation", [1.0, 2.0], [QUAT_Z90, quat_z(180)], "LINEAR"),
            (1, "translation", [0.0, 3.0], [[0, 0, 0], [3, 0, 0]], "LINEAR"),
        ]
    )
    mesh = load_gltf(b.write(tmp_path / "late.gltf"), fps=2)
    assert mesh.n_frames == 7 and mesh.clip == "animation0"
    spin = mesh.X[:, :3] - [0, 0, 5]  # rest translation kept: no translation channel
    # times 0, 0.5, ..., 3: the rotation holds its first key (90 deg) until 1 s
    for i, deg in enumerate([90, 90, 90, 135, 180, 180, 180]):
        np.testing.assert_allclose(spin[i], np.asarray(TRIANGLE) @ rot_z(deg).T, atol=1e-7)
    np.testing.assert_allclose(mesh.rest[:3], np.add(TRIANGLE, [0, 0, 5]))


def test_matrix_node(tmp_path: Path) -> None:
    M = np.eye(4)
    M[:3, :3] = rot_z(90) * 2.0
    M[:3, 3] = [1.0, 2.0, 3.0]
    b = GltfBuilder()
    parent = b.node(root=True, name="frame", matrix=M.T.ravel().tolist(), children=[1])
    b.node(name="child", mesh=b.mesh(indices=[0, 1, 2]))
    b.animation([(1, "translation", [0.0, 1.0], [[0, 0, 0], [0, 0, 1]], "LINEAR")])
    mesh = load_gltf(b.write(tmp_path / "matrix.gltf"), fps=1)
    assert parent == 0
    # (1,0,0): scaled 2 -> (2,0,0), turned 90 deg -> (0,2,0), moved -> (1,4,3)
    np.testing.assert_allclose(mesh.rest, [[1, 2, 3], [1, 4, 3], [-1, 2, 3]], atol=1e-12)
    # child moved by (0,0,1) in the parent frame: +2 in world z
    np.testing.assert_allclose(mesh.X[1], [[1, 2, 5], [1, 4, 5], [-1, 2, 5]], atol=1e-12)
    assert mesh.part_names == ("child/mesh0/0",)


def test_animated_matrix_node_is_decomposed(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    M = np.eye(4)
    M[:3, :3] = rot_z(90) * 2.0
    M[:3, 3] = [1.0, 2.0, 3.0]
    b = GltfBuilder()
    b.node(root=True, name="framed", mesh=b.mesh(indices=[0, 1, 2]), matrix=M.T.ravel().tolist())
    b.animation([(0, "translation", [0.0, 1.0], [[0, 0, 0], [0, 0, 1]], "LINEAR")])
    path = b.write(tmp_path / "matrix_anim.gltf")
    with caplog.at_level(logging.WARNING, logger="harness.io.gltf"):
        mesh = load_gltf(path, fps=1)
    assert any(
        "framed" in r.getMessage() and "decomposed" in r.getMessage() for r in caplog.records
    )
    np.testing.assert_allclose(mesh.rest, [[1, 2, 3], [1, 4, 3], [-1, 2, 3]], atol=1e-12)
    # the translation channel replaces (1,2,3); rotation and scale of the matrix are kept
    np.testing.assert_allclose(mesh.X[1], [[0, 0, 1], [0, 2, 1], [-2, 0, 1]], atol=1e-12)


def test_glb_and_external_buffer_match_embedded(tmp_path: Path) -> None:
    b = animated_triangle(times=[0.0, 1.0], values=[[0, 0, 0], [0, 1, 0]])
    a = load_gltf(b.write(tmp_path / "a.gltf"))
    g = load_gltf(b.write(tmp_path / "a.glb", glb=True))
    (tmp_path / "ext").mkdir()
    e = load_gltf(b.write(tmp_path / "ext" / "a.gltf", bin_name="a data.bin", uri="a%20data.bin"))
    np.testing.assert_array_equal(a.X, g.X)
    np.testing.assert_array_equal(a.X, e.X)


def test_morph_weights_defaults(tmp_path: Path) -> None:
    b = GltfBuilder()
    delta = b.accessor([[0, 0, 1], [0, 0, 1], [0, 0, 1]])
    mesh_i = b.mesh(indices=[0, 1, 2], targets=[{"POSITION": delta}])
    b.doc["meshes"][mesh_i]["weights"] = [0.25]
    b.node(root=True, name="mesh_default", mesh=mesh_i)
    b.node(root=True, name="node_default", mesh=mesh_i, weights=[0.5])
    b.node(root=True, name="animated", mesh=mesh_i)
    b.animation([(2, "weights", [0.0, 1.0], [0.0, 2.0], "LINEAR")])
    mesh = load_gltf(b.write(tmp_path / "morph.gltf"), fps=2)
    z = mesh.X[:, :, 2]
    np.testing.assert_allclose(z[:, :3], 0.25)
    np.testing.assert_allclose(z[:, 3:6], 0.5)
    np.testing.assert_allclose(z[:, 6:], np.repeat([[0.0], [1.0], [2.0]], 3, axis=1))
    np.testing.assert_allclose(mesh.rest[6:, 2], 0.25)  # rest: mesh default weights


# --------------------------------------------------------------------------------------
# skinning and skeleton (synthetic)
# --------------------------------------------------------------------------------------


def skeleton_file(tmp_path: Path) -> Path:
    """Joints: root(0,0,0) -> a(0,1,0) -> leaf(0,2,0); root -> b(1,0,0) turned 90 deg about
    z; root -> c coincident with root; a separate root joint ``lonely`` at (5,0,0).
    ``leaf`` turns from 0 to 90 deg about z over 1 s. A triangle is skinned to ``leaf``;
    its mesh node has a translation the skinning must ignore."""
    b = GltfBuilder()
    b.node(root=True, name="root", children=[1, 3, 4])  # 0
    b.node(name="a", translation=[0, 1, 0], children=[2])  # 1
    b.node(name="leaf", translation=[0, 1, 0])  # 2
    b.node(name="b", translation=[1, 0, 0], rotation=QUAT_Z90)  # 3
    b.node(name="c")  # 4
    b.node(root=True, name="lonely", translation=[5, 0, 0])  # 5
    heads = {0: [0, 0, 0], 1: [0, 1, 0], 2: [0, 2, 0], 3: [1, 0, 0], 4: [0, 0, 0], 5: [5, 0, 0]}
    ibm = []
    for j in range(5):
        inv = np.eye(4)
        inv[:3, 3] = -np.asarray(heads[j], dtype=np.float64)
        if j == 3:
            inv[:3, :3] = rot_z(-90)
            inv[:3, 3] = rot_z(-90) @ -np.asarray(heads[3], dtype=np.float64)
        ibm.append(inv.T.ravel())
    skin0 = {"joints": [0, 1, 2, 3, 4], "inverseBindMatrices": b.accessor(ibm, FLOAT, "MAT4")}
    skin1 = {"joints": [5]}
    b.doc["skins"] = [skin0, skin1]
    V = [[0, 2, 0], [0, 3, 0], [0.5, 2, 0]]
    attrs = {
        "JOINTS_0": b.accessor([[2, 0, 0, 0]] * 3, USHORT, "VEC4"),
        "WEIGHTS_0": b.accessor([[1.0, 0, 0, 0]] * 3, FLOAT, "VEC4"),
    }
    skinned = b.mesh(V, indices=[0, 1, 2], attributes=attrs)
    b.node(root=True, name="skinned", mesh=skinned, skin=0, translation=[100, 0, 0])  # 6
    b.animation([(2, "rotation", [0.0, 1.0], [QUAT_ID, QUAT_Z90], "LINEAR")], name="bend")
    return b.write(tmp_path / "skeleton.gltf")


def test_skeleton_parents_heads_and_skinning(tmp_path: Path) -> None:
    mesh = load_gltf(skeleton_file(tmp_path), fps=2)
    sk = mesh.skeleton
    assert sk is not None and mesh.skin is not None
    assert sk.joint_names == ("root", "a", "leaf", "b", "c", "lonely")
    np.testing.assert_array_equal(sk.parents, [-1, 0, 1, 0, 0, -1])
    np.testing.assert_allclose(
        sk.heads[0], [[0, 0, 0], [0, 1, 0], [0, 2, 0], [1, 0, 0], [0, 0, 0], [5, 0, 0]]
    )
    assert sk.world is not None and sk.world.shape == (3, 6, 4, 4)
    # skinned to the leaf joint; the mesh node's translation (100,0,0) is ignored
    np.testing.assert_allclose(mesh.rest, [[0, 2, 0], [0, 3, 0], [0.5, 2, 0]], atol=1e-12)
    np.testing.assert_allclose(mesh.X[2], [[0, 2, 0], [-1, 2, 0], [0, 2.5, 0]], atol=1e-12)
    np.testing.assert_array_equal(mesh.skin.indices[:, 0], 2)


def test_tail_rule(tmp_path: Path) -> None:
    sk = load_gltf(skeleton_file(tmp_path), fps=2).skeleton
    assert sk is not None
    expected_rest = [
        [0.5, 0.5, 0],  # root: mean of a and b; c coincides with root and is not counted
        [0, 2, 0],  # a: its only child joint, leaf
        [0, 3, 0],  # leaf: continues a -> leaf (length 1)
        [2, 0, 0],  # b: leaf turned 90 deg at rest; continues root -> b in its own frame
        [0, 0, 0],  # c: leaf coinciding with its parent -> zero length
        [5, 0, 0],  # lonely: root leaf -> tail = head
    ]
    np.testing.assert_allclose(sk.tails[0], expected_rest, atol=1e-12)
    # the leaf's tail turns with the leaf joint: 45 deg at t=0.5, 90 deg at t=1
    np.testing.assert_allclose(sk.tails[1, 2], [-S, 2 + S, 0], atol=1e-12)
    np.testing.assert_allclose(sk.tails[2, 2], [-1, 2, 0], atol=1e-12)
    np.testing.assert_allclose(
        sk.tails[:, [0, 1, 3, 4, 5]],
        np.asarray(expected_rest)[[0, 1, 3, 4, 5]][None].repeat(3, 0),
        atol=1e-12,
    )


def test_eight_influences_renormalised_and_rigid_parts(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    b = GltfBuilder()
    b.node(root=True, name="j0", children=[1])  # 0
    b.node(name="j1", translation=[0, 1, 0], children=[2])  # 1
    b.node(name="prop", mesh=b.mesh(indices=[0, 1, 2]))  # 2: rigid child of joint j1
    attrs = {
        "JOINTS_0": b.accessor([[0, 1, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]], UBYTE, "VEC4"),
        "WEIGHTS_0": b.accessor(
            [[128, 0, 0, 0], [0, 0, 0, 0], [0, 0, 0, 0]], UBYTE, "VEC4", normalized=True
        ),
        "JOINTS_1": b.accessor([[0, 0, 0, 0], [0, 1, 0, 0], [0, 0, 0, 0]], UBYTE, "VEC4"),
        "WEIGHTS_1": b.accessor(
            [[0, 0, 0, 0], [0, 255, 0, 0], [0, 0, 0, 0]], UBYTE, "VEC4", normalized=True
        ),
    }
    b.node(root=True, name="body", mesh=b.mesh(indices=[0, 1, 2], attributes=attrs), skin=0)
    b.node(root=True, name="free", mesh=b.mesh(indices=[0, 1, 2]), translation=[0, 0, 7])
    ibm = [
        np.eye(4).ravel(),
        np.array([[1, 0, 0, 0], [0, 1, 0, -1], [0, 0, 1, 0], [0, 0, 0, 1.0]]).T.ravel(),
    ]
    b.doc["skins"] = [{"joints": [0, 1], "inverseBindMatrices": b.accessor(ibm, FLOAT, "MAT4")}]
    b.animation([(1, "translation", [0.0, 1.0], [[0, 1, 0], [2, 1, 0]], "LINEAR")])
    path = b.write(tmp_path / "eight.gltf")
    with caplog.at_level(logging.INFO, logger="harness.io.gltf"):
        mesh = load_gltf(path, fps=1)
    assert mesh.part_names == ("prop/mesh0/0", "body/mesh1/0", "free/mesh2/0")
    skin = mesh.skin
    assert skin is not None and skin.n_influences == 8
    np.testing.assert_allclose(skin.row_sums(), [1, 1, 1, 1, 1, 0, 0, 0, 0])
    np.testing.assert_array_equal(skin.indices[:3, 0], 1)  # prop -> j1 (nearest joint)
    np.testing.assert_array_equal(skin.indices[3, 0], 0)  # renormalised 128/255 -> 1
    assert skin.weights[3, 0] == 1.0
    assert skin.indices[4, 5] == 1 and skin.weights[4, 5] == 1.0  # slot of JOINTS_1
    # poses: prop and vertex 1 of body follow j1 (+2 in x at t=1); the rest stays
    np.testing.assert_allclose(mesh.X[1, :3] - mesh.rest[:3], [[2, 0, 0]] * 3, atol=1e-12)
    np.testing.assert_allclose(
        mesh.X[1, 3:] - mesh.rest[3:],
        [[0, 0, 0], [2, 0, 0], [0, 0, 0]] + [[0, 0, 0]] * 3,
        atol=1e-12,
    )
    np.testing.assert_allclose(mesh.rest[:3], np.add(TRIANGLE, [0, 1, 0]))
    np.testing.assert_allclose(mesh.rest[6:], np.add(TRIANGLE, [0, 0, 7]))
    warnings = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert len(warnings) == 1 and str(path) in warnings[0].getMessage()
    assert "1 vertices" in warnings[0].getMessage()
    infos = [r.getMessage() for r in caplog.records if r.levelno == logging.INFO]
    assert any("free/mesh2/0" in m for m in infos)


# --------------------------------------------------------------------------------------
# accessors and primitives (synthetic)
# --------------------------------------------------------------------------------------


def test_accessor_decoding(tmp_path: Path) -> None:
    b = GltfBuilder()
    # interleaved POSITION (float32 x3) + TEXCOORD_0 (normalised uint16 x2), stride 16
    pos = np.asarray(TRIANGLE, dtype="<f4")
    uv = np.array([[0, 0], [65535, 0], [0, 32768]], dtype="<u2")
    inter = b"".join(pos[i].tobytes() + uv[i].tobytes() for i in range(3))
    bv = b.view(inter, stride=16)
    p_acc = b.add_accessor({"bufferView": bv, "componentType": FLOAT, "count": 3, "type": "VEC3"})
    uv_acc = b.add_accessor(
        {
            "bufferView": bv,
            "byteOffset": 12,
            "componentType": USHORT,
            "normalized": True,
            "count": 3,
            "type": "VEC2",
        }
    )
    # MAT2 of bytes: each column padded to 4 bytes
    m2 = bytes([1, 2, 0, 0, 3, 4, 0, 0]) * 3
    m2_acc = b.add_accessor(
        {"bufferView": b.view(m2), "componentType": UBYTE, "count": 3, "type": "MAT2"}
    )
    attrs = {
        "TEXCOORD_0": uv_acc,
        "COLOR_0": b.accessor([[255, 0, 0], [0, 255, 0], [0, 0, 255]], UBYTE, normalized=True),
        "_I8": b.accessor([-127, 0, 127], BYTE, "SCALAR", normalized=True),
        "_S16": b.accessor([-32767, -32768, 32767], SHORT, "SCALAR", normalized=True),
        "_U16": b.accessor([0, 1, 65535], USHORT, "SCALAR"),
        "_U32": b.accessor([0, 7, 4_000_000_000], UINT, "SCALAR"),
        "_M2": m2_acc,
    }
    ubyte_idx = b.accessor([0, 1, 2], UBYTE, "SCALAR")
    prim = {"attributes": {"POSITION": p_acc, **attrs}, "indices": ubyte_idx}
    b.doc["meshes"].append({"name": "decoded", "primitives": [prim]})
    b.node(root=True, name="a", mesh=0)
    # second part: POSITION from no bufferView + sparse values, no index accessor
    sp_idx = b.view(np.array([0, 2], dtype="<u1").tobytes())
    sp_val = b.view(np.array([[5, 0, 0], [5, 1, 0]], dtype="<f4").tobytes())
    sparse_pos = b.add_accessor(
        {
            "componentType": FLOAT,
            "count": 3,
            "type": "VEC3",
            "sparse": {
                "count": 2,
                "indices": {"bufferView": sp_idx, "componentType": UBYTE},
                "values": {"bufferView": sp_val},
            },
        }
    )
    b.doc["meshes"].append({"primitives": [{"attributes": {"POSITION": sparse_pos}}]})
    b.node(root=True, mesh=1)
    b.animation([(0, "translation", [0.0, 1.0], [[0, 0, 0], [0, 0, 0]], "LINEAR")])
    mesh = load_gltf(b.write(tmp_path / "decode.gltf"))
    assert mesh.part_names == ("a/decoded/0", "node1/mesh1/0")
    np.testing.assert_allclose(mesh.rest[:3], TRIANGLE)
    np.testing.assert_allclose(mesh.rest[3:], [[5, 0, 0], [0, 0, 0], [5, 1, 0]])
    np.testing.assert_array_equal(mesh.F, [[0, 1, 2], [3, 4, 5]])
    A = mesh.attributes
    np.testing.assert_allclose(
        A["TEXCOORD_0"], [[0, 0], [1, 0], [0, 32768 / 65535], [0, 0], [0, 0], [0, 0]]
    )
    np.testing.assert_allclose(A["COLOR_0"][:3], [[1, 0, 0, 1], [0, 1, 0, 1], [0, 0, 1, 1]])
    np.testing.assert_allclose(A["COLOR_0"][3:], 1.0)  # parts without colours: white
    np.testing.assert_allclose(A["_I8"], [-1, 0, 1, 0, 0, 0])
    np.testing.assert_allclose(A["_S16"], [-1, -1, 1, 0, 0, 0])
    np.testing.assert_allclose(A["_U16"], [0, 1, 65535, 0, 0, 0])
    np.testing.assert_allclose(A["_U32"], [0, 7, 4e9, 0, 0, 0])
    np.testing.assert_allclose(A["_M2"][:3], [[1, 2, 3, 4]] * 3)  # column-major, unpadded
    assert all(a.dtype == np.float64 for a in A.values())


def test_strip_fan_and_skipped_points(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    b = GltfBuilder()
    V5 = [[0, 0, 0], [0, 1, 0], [1, 0, 0], [1, 1, 0], [2, 0, 0]]
    prims = [
        {"attributes": {"POSITION": b.accessor(V5)}, "mode": 5},
        {"attributes": {"POSITION": b.accessor(V5[:4])}, "mode": 6},
        {"attributes": {"POSITION": b.accessor(V5[:2])}, "mode": 0},
        {"attributes": {"POSITION": b.accessor(V5[:3])}, "mode": 4},
    ]
    b.doc["meshes"].append({"name": "m", "primitives": prims})
    b.node(root=True, name="n", mesh=0)
    b.animation([(0, "scale", [0.0, 1.0], [[1, 1, 1], [2, 2, 2]], "LINEAR")])
    path = b.write(tmp_path / "modes.gltf")
    with caplog.at_level(logging.WARNING, logger="harness.io.gltf"):
        mesh = load_gltf(path)
    assert mesh.part_names == ("n/m/0", "n/m/1", "n/m/3")
    assert mesh.n_vertices == 5 + 4 + 3
    # strip p_i = (i, i+1+i%2, i+2-i%2); fan p_i = (i+1, i+2, 0); then a plain triangle
    np.testing.assert_array_equal(
        mesh.F, [[0, 1, 2], [1, 3, 2], [2, 3, 4], [6, 7, 5], [7, 8, 5], [9, 10, 11]]
    )
    assert any("n/m/2" in r.getMessage() and "points" in r.getMessage() for r in caplog.records)


# --------------------------------------------------------------------------------------
# bad input
# --------------------------------------------------------------------------------------


def test_error_missing_file(tmp_path: Path) -> None:
    expect_error(tmp_path / "nope.glb", "not found")
    with pytest.raises(InputError, match="not found"):
        list_clips(tmp_path / "nope.glb")


def test_error_not_gltf(tmp_path: Path) -> None:
    binary = tmp_path / "noise.glb"
    binary.write_bytes(bytes(range(256)) * 4)
    expect_error(binary, "not a glTF file")
    text = tmp_path / "broken.gltf"
    text.write_text('{"asset": {"version": "2.0"}, "nodes": [')
    expect_error(text, "malformed JSON")
    other = tmp_path / "other.gltf"
    other.write_text('{"hello": 1}')
    expect_error(other, "not a glTF file", "asset")
    old = tmp_path / "old.gltf"
    old.write_text('{"asset": {"version": "1.0"}}')
    expect_error(old, "version")


def test_error_malformed_structure(tmp_path: Path) -> None:
    b = animated_triangle()
    b.doc["meshes"] = 5
    expect_error(b.write(tmp_path / "meshes.gltf"), "meshes")
    b = animated_triangle()
    b.doc["nodes"][0]["mesh"] = 3
    expect_error(b.write(tmp_path / "ref.gltf"), "meshes[3]", "does not exist")
    b = animated_triangle()
    b.doc["accessors"][0]["componentType"] = 1234
    expect_error(b.write(tmp_path / "ctype.gltf"), "componentType")


def test_error_truncated_glb(tmp_path: Path) -> None:
    path = animated_triangle().write(tmp_path / "full.glb", glb=True)
    data = path.read_bytes()
    cut = tmp_path / "cut.glb"
    cut.write_bytes(data[: len(data) - 20])
    expect_error(cut, "truncated GLB")
    tiny = tmp_path / "tiny.glb"
    tiny.write_bytes(data[:8])
    expect_error(tiny, "truncated GLB")


def test_error_missing_external_buffer(tmp_path: Path) -> None:
    path = animated_triangle().write(tmp_path / "ext.gltf", bin_name="ext.bin")
    (tmp_path / "ext.bin").unlink()
    expect_error(path, "ext.bin", "not found")


def test_error_truncated_buffer(tmp_path: Path) -> None:
    path = animated_triangle().write(tmp_path / "short.gltf", bin_name="short.bin")
    data = (tmp_path / "short.bin").read_bytes()
    (tmp_path / "short.bin").write_bytes(data[:-8])
    expect_error(path, "short.bin", "truncated")
    b = animated_triangle()
    b.doc["accessors"][0]["count"] = 50  # POSITION reads past its buffer view
    expect_error(b.write(tmp_path / "past.gltf"), "POSITION", "past its buffer")


def test_error_required_extension(tmp_path: Path) -> None:
    b = animated_triangle()
    b.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
    b.doc["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    expect_error(b.write(tmp_path / "draco.gltf"), "KHR_draco_mesh_compression", "unsupported")
    b.doc["extensionsRequired"] = ["KHR_materials_unlit", "KHR_mesh_quantization"]
    assert load_gltf(b.write(tmp_path / "neutral.gltf")).n_vertices == 3


def test_error_nan_position(tmp_path: Path) -> None:
    b = GltfBuilder()
    b.node(root=True, name="bad", mesh=b.mesh([[0, 0, 0], [np.nan, 0, 0], [0, 1, 0]]))
    b.animation([(0, "translation", [0.0, 1.0], [[0, 0, 0], [1, 0, 0]], "LINEAR")])
    expect_error(b.write(tmp_path / "nan.gltf"), "POSITION", "NaN")


def test_error_no_animation(tmp_path: Path) -> None:
    b = GltfBuilder()
    b.node(root=True, mesh=b.mesh())
    path = b.write(tmp_path / "still.gltf")
    expect_error(path, "no animation", "2 frames")
    assert list_clips(path) == []


def test_error_unknown_clip(tmp_path: Path) -> None:
    b = animated_triangle()
    b.animation([(0, "translation", [0.0, 2.0], [[0, 0, 0], [1, 0, 0]], "LINEAR")], name="walk")
    path = b.write(tmp_path / "clips.gltf")
    assert load_gltf(path, clip="walk").n_frames == 49
    assert load_gltf(path, clip=1).clip == "walk"
    expect_error(path, "unknown clip 'run'", "'move'", "'walk'", clip="run")
    expect_error(path, "unknown clip index 2", "'move'", "'walk'", clip=2)


def test_error_clip_shorter_than_one_frame(tmp_path: Path) -> None:
    path = animated_triangle(times=[0.0, 0.01]).write(tmp_path / "blink.gltf")
    expect_error(path, "shorter than one frame", "24 fps", "2 frames")
    assert load_gltf(path, fps=1000).n_frames >= 2
    single = animated_triangle(times=[0.5], values=[[1, 0, 0]]).write(tmp_path / "one.gltf")
    expect_error(single, "shorter than one frame")


def test_error_bad_fps(tmp_path: Path) -> None:
    path = animated_triangle().write(tmp_path / "fps.gltf")
    expect_error(path, "fps", fps=0)
    expect_error(path, "fps", fps=float("nan"))
