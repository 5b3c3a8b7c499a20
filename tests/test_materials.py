"""Tests of harness.render.materials: glTF base-color materials and the reference lookup."""

from __future__ import annotations

import base64
import io
import json
import logging
import struct
from pathlib import Path
from typing import Any

import numpy as np
import OpenImageIO as oiio
import pytest
from PIL import Image

from harness.errors import InputError
from harness.io.gltf import _open, load_gltf
from harness.render.materials import (
    CLAY,
    DEFAULT_MATERIAL,
    Material,
    _part_materials,
    read_gltf_materials,
    sample_texture,
    vertex_base_colors,
)

ASSETS = Path(__file__).resolve().parents[2] / "shared" / "assets"
ASSET_FILES = [
    "KayKit_Knight/Knight.glb",
    "RobotExpressive/RobotExpressive.glb",
    "RiggedFigure/RiggedFigure.glb",
    "SimpleSkin/SimpleSkin.gltf",
    "BoxAnimated/BoxAnimated.gltf",
    "AnimatedTriangle/AnimatedTriangle.gltf",
    "BevyAnimations/animations.gltf",
    "AnimatedMorphCube/AnimatedMorphCube.gltf",
]
KNIGHT = ASSETS / "KayKit_Knight" / "Knight.glb"
BOX = ASSETS / "BoxAnimated" / "BoxAnimated.gltf"


def _asset(name: str) -> Path:
    path = ASSETS / name
    if not path.is_file():
        pytest.skip(f"test asset {path} is absent (expected the shared assets at {ASSETS})")
    return path


def _srgb_reference(c: np.ndarray) -> np.ndarray:
    """IEC 61966-2-1 decoding, written independently of the module under test."""
    c = np.asarray(c, dtype=np.float64)
    low = c / 12.92
    high = np.power((c + 0.055) / 1.055, 2.4)
    return np.where(c > 0.04045, high, low)


@pytest.fixture(scope="module")
def knight() -> tuple[Any, tuple[Material, ...]]:
    path = _asset("KayKit_Knight/Knight.glb")
    return load_gltf(path), read_gltf_materials(path)


# --------------------------------------------------------------------------------------
# Real assets
# --------------------------------------------------------------------------------------


def _read_container(path: Path) -> tuple[dict[str, Any], bytes | None]:
    """JSON and BIN chunk of a .gltf / .glb, parsed here independently of harness.io.gltf
    (pygltflib takes about 9 s to load Knight.glb's 8,712 channels)."""
    data = path.read_bytes()
    if data[:4] != b"glTF":
        return json.loads(data), None
    length, _ = struct.unpack_from("<II", data, 12)
    gltf = json.loads(data[20 : 20 + length])
    bin_length, _ = struct.unpack_from("<II", data, 20 + length)
    start = 28 + length
    return gltf, data[start : start + bin_length]


def _independent_parts(gltf: dict[str, Any]) -> list[tuple[str, int | None]]:
    """(part name, material index), walking the default scene recursively."""
    out: list[tuple[str, int | None]] = []

    def visit(n: int) -> None:
        node = gltf["nodes"][n]
        if "mesh" in node:
            mesh = gltf["meshes"][node["mesh"]]
            for p, prim in enumerate(mesh["primitives"]):
                if "POSITION" in prim["attributes"] and prim.get("mode", 4) in (4, 5, 6):
                    node_name = node.get("name") or f"node{n}"
                    mesh_name = mesh.get("name") or f"mesh{node['mesh']}"
                    out.append((f"{node_name}/{mesh_name}/{p}", prim.get("material")))
        for c in node.get("children", []):
            visit(c)

    for root in gltf["scenes"][gltf.get("scene", 0)]["nodes"]:
        visit(root)
    return out


@pytest.mark.assets
@pytest.mark.parametrize("name", ASSET_FILES)
def test_one_material_per_part_in_part_order(name: str) -> None:
    path = _asset(name)
    anim = load_gltf(path)
    materials = read_gltf_materials(path)
    assert len(materials) == len(anim.part_names)
    # the module's own part enumeration gives exactly the loader's part names
    assert [n for n, _ in _part_materials(_open(path))] == list(anim.part_names)
    # and an independent walk agrees on the order and on each part's material
    gltf, _ = _read_container(path)
    expected = _independent_parts(gltf)
    assert [n for n, _ in expected] == list(anim.part_names)
    for material, (_, index) in zip(materials, expected, strict=True):
        if index is None:
            assert material is DEFAULT_MATERIAL
            continue
        ref = gltf["materials"][index]
        assert material.name == ref["name"]
        pbr = ref.get("pbrMetallicRoughness", {})
        np.testing.assert_array_equal(material.base_color, pbr.get("baseColorFactor", [1] * 4))
        assert material.metallic == pbr.get("metallicFactor", 1.0)
        assert material.roughness == pbr.get("roughnessFactor", 1.0)
        assert material.double_sided == ref.get("doubleSided", False)
        assert material.alpha_mode == ref.get("alphaMode", "OPAQUE")
        assert (material.texture is None) == ("baseColorTexture" not in pbr)
    # parts with the same glTF material share one object
    by_index: dict[int, Material] = {}
    for material, (_, index) in zip(materials, expected, strict=True):
        if index is not None:
            assert by_index.setdefault(index, material) is material


@pytest.mark.assets
def test_knight_texture_matches_independent_decode(knight: Any) -> None:
    _, materials = knight
    tex = materials[0].texture
    assert tex is not None
    assert tex.shape == (1024, 1024, 4)
    assert tex.dtype == np.float32
    assert not tex.flags.writeable
    assert 0.0 <= tex.min() and tex.max() <= 1.0
    # one decode shared by all 15 parts
    assert all(m.texture is tex for m in materials)
    m = materials[0]
    assert (m.name, m.texcoord, m.wrap_s, m.wrap_t, m.filter) == (
        "knight_texture",
        0,
        "repeat",
        "repeat",
        "bilinear",
    )
    assert m.double_sided
    # independent decode: the PNG bytes cut out of the GLB here, decoded by Pillow
    gltf, blob = _read_container(KNIGHT)
    assert blob is not None
    view = gltf["bufferViews"][gltf["images"][0]["bufferView"]]
    start = view.get("byteOffset", 0)
    png = blob[start : start + view["byteLength"]]
    assert png[:8] == b"\x89PNG\r\n\x1a\n"
    ref = np.asarray(Image.open(io.BytesIO(png)).convert("RGBA"), dtype=np.float64) / 255.0
    assert ref.shape == tex.shape
    np.testing.assert_allclose(tex[..., :3], _srgb_reference(ref[..., :3]), atol=1e-6)
    np.testing.assert_allclose(tex[..., 3], ref[..., 3], atol=1e-7)  # alpha stays linear


def test_srgb_decoding_known_values(tmp_path: Path) -> None:
    """Encoded 0, 10, 128, 255 decode to the exact sRGB EOTF values (gray PNG)."""
    px = np.array([[0, 10], [128, 255]], dtype=np.uint8)
    _write_png(tmp_path / "gray.png", px[:, :, None])
    path = _write_gltf(tmp_path / "g.gltf", images=[{"uri": "gray.png"}])
    tex = read_gltf_materials(path)[0].texture
    assert tex is not None
    expected = np.array([[0.0, 10 / 255 / 12.92], [0.21586050011389926, 1.0]])
    for c in range(3):
        np.testing.assert_allclose(tex[..., c], expected, rtol=1e-6)
    np.testing.assert_array_equal(tex[..., 3], 1.0)


@pytest.mark.assets
def test_box_animated_inner_outer_factors() -> None:
    path = _asset("BoxAnimated/BoxAnimated.gltf")
    anim = load_gltf(path)
    materials = read_gltf_materials(path)
    # the loader puts the outer box first (scene order), although material 0 is "inner"
    assert anim.part_names == ("node3/outer_box/0", "node2/inner_box/0")
    outer, inner = materials
    assert (outer.name, inner.name) == ("outer", "inner")
    np.testing.assert_array_equal(
        outer.base_color, [0.3016040027141571, 0.5335419774055481, 0.800000011920929, 1.0]
    )
    np.testing.assert_array_equal(
        inner.base_color, [0.800000011920929, 0.4159420132637024, 0.7952920198440552, 1.0]
    )
    assert outer.texture is None and inner.texture is None
    colors = vertex_base_colors(anim, materials)
    for k, material in enumerate(materials):
        rows = colors[anim.part_ids == k]
        np.testing.assert_array_equal(rows, np.broadcast_to(material.base_color, rows.shape))


@pytest.mark.assets
def test_primitive_without_material_gets_gltf_default() -> None:
    path = _asset("BevyAnimations/animations.gltf")
    materials = read_gltf_materials(path)
    assert materials[3] is DEFAULT_MATERIAL
    d = DEFAULT_MATERIAL
    np.testing.assert_array_equal(d.base_color, [1.0, 1.0, 1.0, 1.0])
    assert d.texture is None
    assert (d.metallic, d.roughness, d.double_sided, d.alpha_mode) == (1.0, 1.0, False, "OPAQUE")


@pytest.mark.slow
@pytest.mark.assets
def test_knight_vertex_base_colors(knight: Any) -> None:
    anim, materials = knight
    colors = vertex_base_colors(anim, materials)
    n = anim.rest.shape[0]
    assert colors.shape == (n, 4) and colors.dtype == np.float64
    assert np.isfinite(colors).all()
    assert colors.min() >= 0.0 and colors.max() <= 1.0
    assert np.unique(colors[:, :3].round(4), axis=0).shape[0] > 20  # not all equal
    # against an independent lookup: the glTF's own PNG decoded by Pillow, the sRGB curve
    # of the glTF spec, and a bilinear, repeat-wrapped lookup written out per vertex
    uv = anim.attributes["TEXCOORD_0"]
    import pygltflib

    doc = pygltflib.GLTF2().load(str(_asset("KayKit_Knight/Knight.glb")))
    view = doc.bufferViews[doc.images[0].bufferView]
    blob = doc.binary_blob()[view.byteOffset or 0 : (view.byteOffset or 0) + view.byteLength]
    srgb = np.asarray(Image.open(io.BytesIO(blob)).convert("RGB"), dtype=np.float64) / 255.0
    lin = np.where(srgb <= 0.04045, srgb / 12.92, ((srgb + 0.055) / 1.055) ** 2.4)
    H, W = lin.shape[:2]
    factor = np.asarray(materials[0].base_color, dtype=np.float64)[:3]
    for i in np.random.default_rng(0).choice(n, 40, replace=False):
        x, y = uv[i, 0] * W - 0.5, uv[i, 1] * H - 0.5
        x0, y0 = int(np.floor(x)), int(np.floor(y))
        fx, fy = x - x0, y - y0
        ref = np.zeros(3)
        for dy, wy in ((0, 1 - fy), (1, fy)):
            for dx, wx in ((0, 1 - fx), (1, fx)):
                ref += wx * wy * lin[(y0 + dy) % H, (x0 + dx) % W]
        np.testing.assert_allclose(colors[i, :3], factor * ref, atol=2e-3)
    with pytest.raises(ValueError, match="one material per part"):
        vertex_base_colors(anim, materials[:-1])


# --------------------------------------------------------------------------------------
# sample_texture on hand-computed cases
# --------------------------------------------------------------------------------------

A = np.array([1.0, 0.0, 0.0, 1.0])
B = np.array([0.0, 1.0, 0.0, 1.0])
C = np.array([0.0, 0.0, 1.0, 1.0])
D = np.array([1.0, 1.0, 1.0, 0.0])


def _tex2x2(**kwargs: Any) -> Material:
    """A B (top row) / C D (bottom row)."""
    tex = np.array([[A, B], [C, D]], dtype=np.float32)
    return Material(name="t", texture=tex, **kwargs)


def test_sample_texture_2x2_bilinear_top_left_convention() -> None:
    m = _tex2x2(base_color=(0.5, 1.0, 1.0, 1.0))
    f = m.base_color
    uv = [
        [0.25, 0.25],  # texel centres
        [0.75, 0.25],
        [0.25, 0.75],
        [0.75, 0.75],
        [0.5, 0.5],  # middle: mean of four
        [0.5, 0.25],  # between A and B
        [0.375, 0.25],  # a quarter of the way from A to B
        [0.25, 0.625],  # a quarter of the way from C back to A: 0.25 A + 0.75 C
    ]
    expected = np.array(
        [A, B, C, D, (A + B + C + D) / 4, (A + B) / 2, 0.75 * A + 0.25 * B, 0.25 * A + 0.75 * C]
    )
    np.testing.assert_allclose(sample_texture(m, uv), f * expected, atol=1e-12)


def test_sample_texture_2x2_edges_by_wrap_mode() -> None:
    uv = [[0.0, 0.25], [0.25, 0.0], [0.0, 0.0]]
    repeat = sample_texture(_tex2x2(), uv)
    np.testing.assert_allclose(repeat, [(A + B) / 2, (A + C) / 2, (A + B + C + D) / 4])
    clamp = sample_texture(_tex2x2(wrap_s="clamp", wrap_t="clamp"), uv)
    np.testing.assert_allclose(clamp, [A, A, A])
    mirror = sample_texture(_tex2x2(wrap_s="mirror", wrap_t="mirror"), uv)
    np.testing.assert_allclose(mirror, [A, A, A])
    mixed = sample_texture(_tex2x2(wrap_s="clamp", wrap_t="repeat"), uv)
    np.testing.assert_allclose(mixed, [A, (A + C) / 2, (A + C) / 2])


def _tex4x4(**kwargs: Any) -> Material:
    """Red channel = column + 10 * row; other channels 0, alpha 1."""
    tex = np.zeros((4, 4, 4), dtype=np.float32)
    tex[..., 0] = np.arange(4)[None, :] + 10 * np.arange(4)[:, None]
    tex[..., 3] = 1.0
    return Material(name="t4", texture=tex, **kwargs)


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        # u:         1.125  1.25  1.375  -0.125  0.5 (between columns 1 and 2)
        ("repeat", [0.0, 0.5, 1.0, 3.0, 1.5]),
        ("clamp", [3.0, 3.0, 3.0, 0.0, 1.5]),
        ("mirror", [3.0, 2.5, 2.0, 0.0, 1.5]),
    ],
)
def test_sample_texture_4x4_wrap_s(mode: str, expected: list[float]) -> None:
    u = np.array([1.125, 1.25, 1.375, -0.125, 0.5])
    v = np.full_like(u, 0.125)  # centre of row 0
    out = sample_texture(_tex4x4(wrap_s=mode), np.stack([u, v], axis=1))
    np.testing.assert_allclose(out[:, 0], expected, atol=1e-12)
    np.testing.assert_allclose(out[:, 3], 1.0)
    # the same along v (rows are 10 apart), u at the centre of column 0
    out = sample_texture(_tex4x4(wrap_t=mode), np.stack([np.full_like(u, 0.125), u], axis=1))
    np.testing.assert_allclose(out[:, 0], 10 * np.array(expected), atol=1e-12)


@pytest.mark.parametrize(
    ("mode", "expected"),
    [
        # u:         0.3  1.0  -0.1  0.99  2.3
        ("repeat", [1.0, 0.0, 3.0, 3.0, 1.0]),
        ("clamp", [1.0, 3.0, 0.0, 3.0, 3.0]),
        ("mirror", [1.0, 3.0, 0.0, 3.0, 1.0]),
    ],
)
def test_sample_texture_4x4_nearest(mode: str, expected: list[float]) -> None:
    u = np.array([0.3, 1.0, -0.1, 0.99, 2.3])
    uv = np.stack([u, np.full_like(u, 0.6)], axis=1)  # row floor(2.4) = 2
    out = sample_texture(_tex4x4(wrap_s=mode, filter="nearest"), uv)
    np.testing.assert_allclose(out[:, 0], np.array(expected) + 20.0)


def test_sample_texture_without_texture_and_bad_input() -> None:
    m = Material(name="f", base_color=(0.1, 0.2, 0.3, 0.4))
    out = sample_texture(m, np.zeros((5, 2)))
    assert out.shape == (5, 4) and out.dtype == np.float64
    np.testing.assert_array_equal(out, np.tile([0.1, 0.2, 0.3, 0.4], (5, 1)))
    assert sample_texture(_tex2x2(), np.zeros((0, 2))).shape == (0, 4)
    with pytest.raises(ValueError, match=r"\(n,2\)"):
        sample_texture(m, np.zeros(2))
    with pytest.raises(ValueError, match="NaN"):
        sample_texture(_tex2x2(), [[np.nan, 0.0]])


def test_material_validation_and_clay() -> None:
    assert CLAY.name == "clay"
    np.testing.assert_array_equal(CLAY.base_color, [0.8, 0.8, 0.8, 1.0])
    assert CLAY.texture is None and CLAY.metallic == 0.0
    assert not CLAY.base_color.flags.writeable
    with pytest.raises(ValueError, match="wrap_s"):
        Material(name="x", wrap_s="wrap")  # type: ignore[arg-type]
    with pytest.raises(ValueError, match="texture"):
        Material(name="x", texture=np.zeros((2, 2, 3), np.float32))
    with pytest.raises(ValueError, match="base_color"):
        Material(name="x", base_color=(1.0, 1.0, 1.0))


# --------------------------------------------------------------------------------------
# Synthetic files
# --------------------------------------------------------------------------------------


def _write_png(path: Path, pixels: np.ndarray) -> None:
    """Write uint8 (H,W,C) pixels with OIIO, straight (unassociated) alpha."""
    H, W, C = pixels.shape
    spec = oiio.ImageSpec(W, H, C, "uint8")
    spec.attribute("oiio:UnassociatedAlpha", 1)
    out = oiio.ImageOutput.create(str(path))
    assert out is not None and out.open(str(path), spec), oiio.geterror()
    assert out.write_image(np.ascontiguousarray(pixels)), out.geterror()
    out.close()


def _write_gltf(
    path: Path,
    *,
    images: list[dict[str, Any]],
    base_color_texture: dict[str, Any] | None = None,
    sampler: dict[str, Any] | None = None,
    n_materials: int = 1,
) -> Path:
    """An animated triangle scene with ``n_materials`` materials on image 0.

    Parts (loader order): ``tri/m0/0`` (material 0), ``tri/m0/2`` (no material),
    ``child/m1/0`` (last material); ``tri/m0/1`` (points) and ``tri/m0/3`` (no
    POSITION) are skipped.
    """
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    UV = np.array([[0.25, 0.25], [0.75, 0.25], [0.25, 0.75]], np.float32)
    times = np.array([0.0, 1.0], np.float32)
    moves = np.array([[0, 0, 0], [1, 0, 0]], np.float32)
    blobs = [V.tobytes(), UV.tobytes(), times.tobytes(), moves.tobytes()]
    offsets = np.cumsum([0] + [len(b) for b in blobs])
    data = b"".join(blobs)
    views = [
        {"buffer": 0, "byteOffset": int(o), "byteLength": len(b)}
        for o, b in zip(offsets, blobs, strict=False)
    ]
    accessors = [
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
        {"bufferView": 1, "componentType": 5126, "count": 3, "type": "VEC2"},
        {"bufferView": 2, "componentType": 5126, "count": 2, "type": "SCALAR"},
        {"bufferView": 3, "componentType": 5126, "count": 2, "type": "VEC3"},
    ]
    attrs = {"POSITION": 0, "TEXCOORD_0": 1}
    texture: dict[str, Any] = {"source": 0}
    if sampler is not None:
        texture["sampler"] = 0
    info = base_color_texture if base_color_texture is not None else {"index": 0}
    materials = [
        {
            "name": f"mat{i}",
            "pbrMetallicRoughness": {
                "baseColorFactor": [1.0, 0.5, 0.25, 1.0],
                "baseColorTexture": info,
                "metallicFactor": 0.0,
                "roughnessFactor": 0.7,
            },
            "doubleSided": True,
            "alphaMode": "MASK",
            "alphaCutoff": 0.3,
        }
        for i in range(n_materials)
    ]
    gltf = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "tri", "mesh": 0, "children": [1]}, {"name": "child", "mesh": 1}],
        "meshes": [
            {
                "name": "m0",
                "primitives": [
                    {"attributes": attrs, "material": 0},
                    {"attributes": attrs, "material": 0, "mode": 0},
                    {"attributes": attrs},
                    {"attributes": {"TEXCOORD_0": 1}, "material": 0},
                ],
            },
            {"name": "m1", "primitives": [{"attributes": attrs, "material": n_materials - 1}]},
        ],
        "materials": materials,
        "textures": [texture],
        "images": images,
        "samplers": [sampler] if sampler is not None else [],
        "animations": [
            {
                "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}],
                "samplers": [{"input": 2, "output": 3}],
            }
        ],
        "buffers": [
            {
                "byteLength": len(data),
                "uri": "data:application/octet-stream;base64," + base64.b64encode(data).decode(),
            }
        ],
        "bufferViews": views,
        "accessors": accessors,
    }
    path.write_text(json.dumps(gltf))
    return path


PIXELS = np.array(
    [[[255, 0, 0, 255], [0, 255, 0, 128]], [[0, 0, 255, 64], [10, 128, 200, 0]]], np.uint8
)


def _data_uri_png(tmp_path: Path, pixels: np.ndarray = PIXELS) -> str:
    file = tmp_path / "scratch.png"
    _write_png(file, pixels)
    uri = "data:image/png;base64," + base64.b64encode(file.read_bytes()).decode()
    file.unlink()
    return uri


def _expected_texture(pixels: np.ndarray) -> np.ndarray:
    out = pixels.astype(np.float64) / 255.0
    out[..., :3] = _srgb_reference(out[..., :3])
    return out


def test_data_uri_png_texture(tmp_path: Path) -> None:
    sampler = {"magFilter": 9728, "minFilter": 9987, "wrapS": 33071, "wrapT": 33648}
    path = _write_gltf(
        tmp_path / "data.gltf", images=[{"uri": _data_uri_png(tmp_path)}], sampler=sampler
    )
    anim = load_gltf(path)
    materials = read_gltf_materials(path)
    assert anim.part_names == ("tri/m0/0", "tri/m0/2", "child/m1/0")
    assert [n for n, _ in _part_materials(_open(path))] == list(anim.part_names)
    assert len(materials) == 3
    m, default, child = materials
    assert default is DEFAULT_MATERIAL and child is m  # one material index, one object
    assert (m.wrap_s, m.wrap_t, m.filter) == ("clamp", "mirror", "nearest")
    assert (m.double_sided, m.alpha_mode, m.alpha_cutoff) == (True, "MASK", 0.3)
    assert (m.metallic, m.roughness) == (0.0, 0.7)
    assert m.texture is not None and m.texture.shape == (2, 2, 4)
    # straight alpha, not premultiplied; RGB decoded from sRGB
    np.testing.assert_allclose(m.texture, _expected_texture(PIXELS), rtol=1e-6, atol=1e-7)
    # top-left convention: uv (0.25, 0.25) is row 0, column 0 of the PNG
    out = sample_texture(m, [[0.25, 0.25], [0.75, 0.25], [0.25, 0.75]])
    np.testing.assert_allclose(
        out, m.base_color * _expected_texture(PIXELS)[[0, 0, 1], [0, 1, 0]], rtol=1e-6
    )
    colors = vertex_base_colors(anim, materials)
    np.testing.assert_allclose(colors[anim.part_ids == 1], 1.0)
    np.testing.assert_allclose(colors[anim.part_ids == 0], out, rtol=1e-12)


def test_external_image_shared_between_materials(tmp_path: Path) -> None:
    folder = tmp_path / "tex dir"
    folder.mkdir()
    _write_png(folder / "albedo.png", PIXELS)
    path = _write_gltf(
        tmp_path / "ext.gltf", images=[{"uri": "tex%20dir/albedo.png"}], n_materials=2
    )
    m0, _, m1 = read_gltf_materials(path)
    assert (m0.name, m1.name) == ("mat0", "mat1")
    assert m0 is not m1 and m0.texture is m1.texture  # decoded once
    assert m0.texture is not None
    np.testing.assert_allclose(m0.texture, _expected_texture(PIXELS), rtol=1e-6, atol=1e-7)
    assert (m0.wrap_s, m0.wrap_t, m0.filter) == ("repeat", "repeat", "bilinear")  # no sampler


def test_external_jpeg_texture(tmp_path: Path) -> None:
    pixels = np.empty((8, 8, 3), np.uint8)
    pixels[:] = [200, 100, 50]
    file = tmp_path / "albedo.jpg"
    spec = oiio.ImageSpec(8, 8, 3, "uint8")
    out = oiio.ImageOutput.create(str(file))
    assert out is not None and out.open(str(file), spec)
    out.write_image(pixels)
    out.close()
    path = _write_gltf(tmp_path / "jpeg.gltf", images=[{"uri": "albedo.jpg"}])
    tex = read_gltf_materials(path)[0].texture
    assert tex is not None and tex.shape == (8, 8, 4)
    expected = _srgb_reference(np.array([200, 100, 50]) / 255.0)
    np.testing.assert_allclose(tex[..., :3], np.broadcast_to(expected, (8, 8, 3)), atol=0.01)
    np.testing.assert_array_equal(tex[..., 3], 1.0)


def test_missing_image_file_names_file_and_image(tmp_path: Path) -> None:
    path = _write_gltf(tmp_path / "missing.gltf", images=[{"uri": "nowhere/albedo.png"}])
    with pytest.raises(InputError, match=r"images\[0\]") as info:
        read_gltf_materials(path)
    assert info.value.path == str(path)
    assert "nowhere/albedo.png" in str(info.value) and "not found" in str(info.value)


def test_undecodable_image_names_file_and_image(tmp_path: Path) -> None:
    bad = "data:image/png;base64," + base64.b64encode(b"\x89PNG\r\n\x1a\nnot a png").decode()
    path = _write_gltf(tmp_path / "bad.gltf", images=[{"uri": bad}])
    with pytest.raises(InputError, match=r"cannot decode images\[0\]") as info:
        read_gltf_materials(path)
    assert str(path) in str(info.value)
    external = tmp_path / "garbage.png"
    external.write_bytes(b"garbage")
    path = _write_gltf(tmp_path / "bad2.gltf", images=[{"uri": "garbage.png"}])
    with pytest.raises(InputError, match=r"images\[0\].*garbage\.png"):
        read_gltf_materials(path)


def test_texture_transform_is_warned_and_ignored(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    info = {"index": 0, "extensions": {"KHR_texture_transform": {"scale": [2.0, 2.0]}}}
    path = _write_gltf(
        tmp_path / "tt.gltf", images=[{"uri": _data_uri_png(tmp_path)}], base_color_texture=info
    )
    with caplog.at_level(logging.WARNING, logger="harness.render.materials"):
        m = read_gltf_materials(path)[0]
    warnings = [r for r in caplog.records if "KHR_texture_transform" in r.getMessage()]
    assert len(warnings) == 1 and str(path) in warnings[0].getMessage()
    assert m.texture is not None
    np.testing.assert_allclose(m.texture, _expected_texture(PIXELS), rtol=1e-6, atol=1e-7)
