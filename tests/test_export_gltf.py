"""glTF 2.0 binary export of bakes: structure (read with pygltflib), and round trips
through the project's own loader and material reader."""

from __future__ import annotations

import json
import math
import struct
from pathlib import Path

import numpy as np
import pygltflib
import pytest
from export_helpers import ASSETS, bake_cli

from harness.io.assets import shared_assets_dir
from harness.io.export.gltf import _key_times, write_gltf
from harness.io.export.source import ExportData, ExportPart, collect_export
from harness.io.gltf import _interpolate
from harness.io.load import load_animation
from harness.render.images import linear_to_srgb
from harness.render.materials import Material, read_gltf_materials


def _assert_same_positions(X: np.ndarray, P: np.ndarray) -> None:
    """float32 storage: each coordinate within a few float32 ulps of the bake's."""
    assert X.shape == P.shape
    tol = 4 * np.finfo(np.float32).eps * max(1.0, float(np.abs(P).max()))
    err = float(np.abs(X - P).max())
    assert err <= tol, f"largest error {err:.3g} > {tol:.3g}"


def _round_trip(data: ExportData, glb: Path) -> None:
    """The project's loader reads the file back: every frame, the faces, the parts."""
    anim = load_animation(glb, fps=data.fps)
    assert anim.n_frames == data.n_frames and anim.fps == data.fps
    _assert_same_positions(anim.X, data.positions)
    np.testing.assert_array_equal(anim.F, data.faces)
    np.testing.assert_allclose(anim.times - anim.times[0], data.times - data.times[0], atol=1e-6)
    if data.uv is not None:
        np.testing.assert_allclose(anim.attributes["TEXCOORD_0"], data.uv, atol=1e-6)


# --------------------------------------------------------------------------------------
# Built-ins baked through the CLI
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("name", ["capsule_bend", "thrown"])
def test_builtin_bake_round_trip(bakes: dict[str, Path], tmp_path: Path, name: str) -> None:
    data = collect_export(bakes[name])
    summary = write_gltf(data, tmp_path / f"{name}.glb")
    glb = tmp_path / f"{name}.glb"
    assert summary["frames"] == data.n_frames and summary["bytes"] == glb.stat().st_size
    assert summary["parts"] == len(data.parts)
    with np.load(bakes[name] / "smear.npz") as npz:
        np.testing.assert_array_equal(data.positions, npz["positions"])
    _round_trip(data, glb)

    g = pygltflib.GLTF2().load(str(glb))
    assert g.asset.version == "2.0"
    assert g.asset.extras["fps"] == data.fps and g.asset.extras["smeared"] is True
    assert g.asset.extras["source"] == f"builtin:{name}"
    names = [g.nodes[i].name for i in g.scenes[g.scene].nodes]
    assert names == [p.node_path[-1] for p in data.parts]
    (mesh,) = g.meshes
    assert mesh.extras["targetNames"] == [f"frame_{k:04d}" for k in range(data.n_frames)]
    (prim,) = mesh.primitives
    assert len(prim.targets) == data.n_frames
    assert prim.attributes.NORMAL is not None and prim.targets[3]["NORMAL"] is not None
    (anim,) = g.animations
    (channel,) = anim.channels
    assert channel.target.path == "weights" and g.nodes[channel.target.node].mesh == 0
    sampler = anim.samplers[channel.sampler]
    assert sampler.interpolation == "STEP"
    assert g.accessors[sampler.input].count == data.n_frames
    assert g.accessors[sampler.output].count == data.n_frames**2


def test_original_export_and_no_normals(bakes: dict[str, Path], tmp_path: Path) -> None:
    data = collect_export(bakes["capsule_bend"], original=True)
    glb = tmp_path / "original.glb"
    write_gltf(data, glb, normals=False)
    _round_trip(data, glb)
    _assert_same_positions(data.positions, load_animation("builtin:capsule_bend").X)
    g = pygltflib.GLTF2().load(str(glb))
    assert g.asset.extras["original"] is True and g.animations[0].name == "original"
    assert "NORMAL" not in g.meshes[0].primitives[0].targets[1]


def test_write_is_atomic_and_replaces(bakes: dict[str, Path], tmp_path: Path) -> None:
    data = collect_export(bakes["thrown"])
    glb = tmp_path / "out" / "thrown.glb"
    glb.parent.mkdir()
    glb.write_bytes(b"old")
    write_gltf(data, glb, normals=False)
    assert sorted(p.name for p in glb.parent.iterdir()) == ["thrown.glb"]
    raw = glb.read_bytes()
    magic, version, length = struct.unpack_from("<4sII", raw)
    assert (magic, version, length) == (b"glTF", 2, len(raw)) and length % 4 == 0


# --------------------------------------------------------------------------------------
# Key times against the loader's sampling
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize("fps", [24.0, 25.0, 30.0, 60.0, 24000 / 1001, 12.5])
def test_key_times_land_on_every_frame(fps: float) -> None:
    """For T = 2..300 frames, the loader's frame count and STEP sampling at
    ``start + k / fps`` pick key k exactly (plain float32 times fail for a third)."""
    for T in range(2, 301):
        start = 1.25  # bakes of clips that do not start at 0
        times = start + np.arange(T) / fps
        keys = _key_times(times).astype(np.float64)
        s, e = keys[0], keys[-1]
        assert 0 <= s <= np.spacing(np.float32(e)) and (np.diff(keys) > 0).all()
        assert math.floor((e - s) * fps + 1e-9) + 1 == T, T  # the loader's frame count
        at = s + np.arange(T) / fps
        picked = _interpolate(keys, np.eye(T), "STEP", at, rotation=False)
        np.testing.assert_array_equal(picked, np.eye(T), err_msg=f"T={T}")


# --------------------------------------------------------------------------------------
# Hierarchy and materials, on a hand-made export
# --------------------------------------------------------------------------------------


def _handmade() -> ExportData:
    rng = np.random.default_rng(7)
    T, k = 5, 4  # frames, vertices per part (one tetrahedron each)
    tet = np.array([[0, 1, 2], [0, 3, 1], [0, 2, 3], [1, 3, 2]], dtype=np.int64)
    base = rng.normal(size=(4 * k, 3))
    P = base[None] + 0.1 * rng.normal(size=(T, 4 * k, 3))
    texture = rng.uniform(size=(4, 6, 4)).astype(np.float32)
    textured = Material(
        "painted",
        base_color=np.array([0.5, 0.25, 1.0, 1.0]),
        texture=texture,
        wrap_s="mirror",
        wrap_t="clamp",
        filter="nearest",
        double_sided=True,
        alpha_mode="MASK",
        alpha_cutoff=0.3,
        metallic=0.2,
        roughness=0.7,
    )
    glass = Material("glass", base_color=np.array([0.9, 0.9, 1.0, 0.4]), alpha_mode="BLEND")
    paths = [("Root", "A"), ("Root", "A"), ("Root", "Arm", "B"), ("C",)]
    names = ["A/meshA/0", "A/meshA/1", "B/meshB/0", "C"]
    mats = [0, 1, 0, -1]
    parts = tuple(
        ExportPart(names[p], paths[p], np.arange(p * k, (p + 1) * k), tet, mats[p])
        for p in range(4)
    )
    return ExportData(
        name="handmade",
        source="handmade.glb",
        original=False,
        fps=30.0,
        frames=np.arange(3, 3 + T),
        times=(3 + np.arange(T)) / 30.0,
        positions=P,
        faces=np.concatenate([tet + p * k for p in range(4)]),
        parts=parts,
        uv=rng.uniform(size=(4 * k, 2)),
        materials=(textured, glass, textured, glass),
    )


def test_hierarchy_meshes_and_materials(tmp_path: Path) -> None:
    data = _handmade()
    glb = tmp_path / "handmade.glb"
    write_gltf(data, glb)
    _round_trip(data, glb)
    anim = load_animation(glb, fps=data.fps)
    assert anim.part_names == ("A/meshA/0", "A/meshA/1", "B/meshB/0", "C/C/0")

    g = pygltflib.GLTF2().load(str(glb))
    by_name = {n.name: n for n in g.nodes}
    assert [g.nodes[i].name for i in g.scenes[0].nodes] == ["Root", "C"]
    assert [g.nodes[i].name for i in by_name["Root"].children] == ["A", "Arm"]
    assert [g.nodes[i].name for i in by_name["Arm"].children] == ["B"]
    assert all(n.matrix is None and n.translation is None for n in g.nodes)
    meshes = {m.name: m for m in g.meshes}
    assert len(meshes["meshA"].primitives) == 2 and len(meshes["meshB"].primitives) == 1
    assert meshes["meshA"].extras["targetNames"][0] == "frame_0003"
    assert len(g.animations[0].channels) == 3  # one per mesh node
    assert g.asset.extras["frames"] == [3, 7]

    # two distinct materials, one image, written once
    assert [m.name for m in g.materials] == ["painted", "glass"]
    assert len(g.images) == 1 and g.images[0].mimeType == "image/png"
    view = g.bufferViews[g.images[0].bufferView]
    blob = g.binary_blob()
    assert blob[view.byteOffset : view.byteOffset + 8] == b"\x89PNG\r\n\x1a\n"
    s = g.samplers[g.textures[0].sampler]
    assert (s.wrapS, s.wrapT, s.magFilter) == (33648, 33071, 9728)
    assert g.meshes[0].primitives[0].material == 0 and g.meshes[0].primitives[1].material == 1
    assert meshes["C"].primitives[0].material is None

    # the project's material reader gets the same materials back (8-bit sRGB texture)
    back = read_gltf_materials(glb)
    for got, want in zip(back[:3], data.materials[:3], strict=True):
        np.testing.assert_allclose(got.base_color, want.base_color)
        for key in ("name", "wrap_s", "wrap_t", "filter", "double_sided", "alpha_mode"):
            assert getattr(got, key) == getattr(want, key), key
        for key in ("alpha_cutoff", "metallic", "roughness"):
            assert getattr(got, key) == pytest.approx(getattr(want, key)), key
    assert back[0].texture is not None and data.materials[0].texture is not None
    tex, want = back[0].texture, data.materials[0].texture
    np.testing.assert_allclose(
        linear_to_srgb(tex[..., :3]), linear_to_srgb(want[..., :3]), atol=0.5 / 255 + 1e-6
    )
    np.testing.assert_allclose(tex[..., 3], want[..., 3], atol=0.5 / 255 + 1e-6)
    assert back[3].name == "default"  # part C: no material


def test_glb_container_layout(tmp_path: Path) -> None:
    """Chunks 4-byte aligned, every accessor inside its view, POSITION min/max exact."""
    glb = tmp_path / "h.glb"
    write_gltf(_handmade(), glb)
    raw = glb.read_bytes()
    json_len, json_type = struct.unpack_from("<II", raw, 12)
    assert json_type == 0x4E4F534A and json_len % 4 == 0
    doc = json.loads(raw[20 : 20 + json_len])
    bin_len, bin_type = struct.unpack_from("<II", raw, 20 + json_len)
    assert bin_type == 0x004E4942 and bin_len == doc["buffers"][0]["byteLength"]
    blob = raw[28 + json_len :]
    for view in doc["bufferViews"]:
        assert view["byteOffset"] % 4 == 0 and view["byteOffset"] + view["byteLength"] <= bin_len
    sizes = {"SCALAR": 1, "VEC2": 2, "VEC3": 3}
    for acc in doc["accessors"]:
        view = doc["bufferViews"][acc["bufferView"]]
        width = 4 * sizes[acc["type"]] if acc["componentType"] == 5126 else 2
        stride = view.get("byteStride", width)
        assert acc.get("byteOffset", 0) + stride * (acc["count"] - 1) + width <= view["byteLength"]
    for mesh in doc["meshes"]:
        for prim in mesh["primitives"]:
            for a in [prim["attributes"]["POSITION"]] + [t["POSITION"] for t in prim["targets"]]:
                acc = doc["accessors"][a]
                view = doc["bufferViews"][acc["bufferView"]]
                start = view["byteOffset"] + acc.get("byteOffset", 0)
                x = np.frombuffer(blob, "<f4", acc["count"] * 3, start).reshape(-1, 3)
                assert acc["min"] == x.min(axis=0).tolist() and acc["max"] == x.max(0).tolist()


# --------------------------------------------------------------------------------------
# Every shared asset
# --------------------------------------------------------------------------------------


@pytest.mark.assets
@pytest.mark.slow
@pytest.mark.parametrize("rel", ASSETS)
def test_every_asset_round_trips(tmp_path: Path, rel: str) -> None:
    path = shared_assets_dir() / rel
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path}): clone ../shared beside the project")
    bake = bake_cli(str(path), tmp_path / "bake", "--frames", "0:30")
    data = collect_export(bake)
    glb = tmp_path / "asset.glb"
    write_gltf(data, glb)
    _round_trip(data, glb)
    source_parts = load_animation(path, frames=(0, 30)).part_names
    assert load_animation(glb, fps=data.fps).part_names == source_parts
    g = pygltflib.GLTF2().load(str(glb))
    meshes = [n for n in g.nodes if n.mesh is not None]
    assert sorted(n.name for n in meshes) == sorted({p.node_path[-1] for p in data.parts})
    assert all(len(m.extras["targetNames"]) == data.n_frames for m in g.meshes)
    if data.materials:
        back = read_gltf_materials(glb)
        for got, want in zip(back, data.materials, strict=True):
            assert got.name == want.name and got.double_sided == want.double_sided
            np.testing.assert_allclose(got.base_color, want.base_color)
            assert (got.texture is None) == (want.texture is None or data.uv is None)


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
@pytest.mark.assets
def test_knight_spin_export_keeps_materials_and_hierarchy(tmp_path: Path) -> None:
    # (its time is measured by `smear bench --export`, not asserted here)
    path = shared_assets_dir() / "KayKit_Knight/Knight.glb"
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path}): clone ../shared beside the project")
    bake = bake_cli(str(path), tmp_path / "bake", "--clip", "2H_Melee_Attack_Spin")
    data = collect_export(bake)
    summary = write_gltf(data, tmp_path / "knight.glb")
    assert summary["frames"] == 58 and summary["vertices"] == 7024
    g = pygltflib.GLTF2().load(str(tmp_path / "knight.glb"))
    assert len(g.images) == 1 and len(g.materials) == 1 and len(g.meshes) == 15
    chain = {n.name: n for n in g.nodes}
    assert [g.nodes[i].name for i in chain["handslot.r"].children] == ["1H_Sword", "2H_Sword"]
    _round_trip(data, tmp_path / "knight.glb")
