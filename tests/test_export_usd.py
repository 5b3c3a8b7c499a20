"""USD export (harness/io/export/usd.py): bakes made with the CLI, written as .usdc/.usda,
read back with pxr and compared with the bake's own files (smear.npz, multiples.npz,
lines.npz) at every frame."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from export_helpers import ASSETS, bake_cli
from pxr import Gf, Sdf, Usd, UsdGeom, UsdShade

from harness.errors import InputError
from harness.io.assets import shared_assets_dir
from harness.io.export.source import collect_export
from harness.io.export.usd import _vertex_normals, write_usd

EFFECTS_STYLE = """\
name = "effects"
[[ops]]
op = "multiples"
copies = 3
[[ops]]
op = "lines"
count = 40
"""


def _asset(rel: str) -> Path:
    path = shared_assets_dir() / rel
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path}): clone ../shared beside the project")
    return path


def _f32_close(got, want) -> None:
    """Equal up to float32 rounding (the file stores float32)."""
    want = np.asarray(want, dtype=np.float64)
    scale = max(1.0, float(np.abs(want).max(initial=0.0)))
    np.testing.assert_allclose(np.asarray(got, np.float64), want, rtol=0, atol=4e-7 * scale)


def _meshes(stage) -> dict[int, Usd.Prim]:
    """Part index -> Mesh prim (ghosts excluded)."""
    out = {}
    for prim in stage.Traverse():
        index = prim.GetCustomDataByKey("smear:partIndex")
        if prim.IsA(UsdGeom.Mesh) and index is not None:
            out[int(index)] = prim
    return out


def _check_round_trip(bake_dir: Path, usd: Path) -> tuple[Usd.Stage, object]:
    """Export ``bake_dir`` to ``usd``, read it back, check stage metadata, names and the
    positions of every part at every frame against smear.npz."""
    data = collect_export(bake_dir)
    summary = write_usd(data, usd)
    assert summary["path"] == str(usd) and summary["bytes"] == usd.stat().st_size > 0
    assert summary["frames"] == data.n_frames and summary["parts"] == len(data.parts)
    npz = np.load(bake_dir / "smear.npz")
    X, frames, fps = npz["positions"], npz["frames"], float(npz["fps"])
    T = X.shape[0]

    stage = Usd.Stage.Open(str(usd))
    assert stage.GetTimeCodesPerSecond() == fps == stage.GetFramesPerSecond()
    assert (stage.GetStartTimeCode(), stage.GetEndTimeCode()) == (frames[0], frames[-1])
    assert UsdGeom.GetStageUpAxis(stage) == UsdGeom.Tokens.y
    assert UsdGeom.GetStageMetersPerUnit(stage) == 1.0
    root = stage.GetDefaultPrim()
    assert root and root.IsA(UsdGeom.Xform)

    meshes = _meshes(stage)
    assert sorted(meshes) == list(range(len(data.parts)))
    for p, part in enumerate(data.parts):
        prim = meshes[p]
        assert prim.GetDisplayName() == part.name
        assert prim.GetCustomDataByKey("smear:part") == part.name
        assert root.GetPath() in prim.GetPath().GetPrefixes()
        mesh = UsdGeom.Mesh(prim)
        F = np.asarray(mesh.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        np.testing.assert_array_equal(F, part.faces)
        assert set(mesh.GetFaceVertexCountsAttr().Get()) <= {3}
        assert mesh.GetSubdivisionSchemeAttr().Get() == UsdGeom.Tokens.none
        points = mesh.GetPointsAttr()
        np.testing.assert_array_equal(points.GetTimeSamples(), frames.astype(float))
        for t in range(T):
            _f32_close(points.Get(float(frames[t])), X[t, part.vertices])
        # the transform above every mesh is the identity (positions are world space)
        assert UsdGeom.Xformable(prim).ComputeLocalToWorldTransform(0) == Gf.Matrix4d(1)
        n = np.asarray(mesh.GetNormalsAttr().Get(float(frames[T // 2])))
        assert mesh.GetNormalsInterpolation() == UsdGeom.Tokens.vertex
        assert n.shape == (part.vertices.size, 3)
        ext = np.asarray(mesh.GetExtentAttr().Get(float(frames[-1])))
        _f32_close(ext, [X[-1, part.vertices].min(0), X[-1, part.vertices].max(0)])
    return stage, data


# ----------------------------------------------------------------------------- built-ins


@pytest.fixture(scope="module")
def capsule(tmp_path_factory) -> Path:
    """builtin:capsule_bend baked with multiples and motion lines."""
    tmp = tmp_path_factory.mktemp("capsule")
    style = tmp / "effects.toml"
    style.write_text(EFFECTS_STYLE)
    return bake_cli("builtin:capsule_bend", tmp / "bake", "--style", str(style))


def test_capsule_round_trip_with_effects_as_usda(capsule: Path, tmp_path: Path) -> None:
    usd = tmp_path / "capsule.usda"
    stage, _ = _check_round_trip(capsule, usd)
    raw = usd.read_bytes()
    assert raw.startswith(b"#usda 1.0") and raw.decode("ascii")
    npz = np.load(capsule / "smear.npz")
    frames = npz["frames"].astype(float)
    (prim,) = _meshes(stage).values()
    assert prim.GetPath() == Sdf.Path("/capsule_bend/capsule_bend")
    pv = UsdGeom.PrimvarsAPI(prim)
    for key, name in (("weights", "delta"), ("beta", "beta")):
        primvar = pv.GetPrimvar(name)
        assert primvar.GetInterpolation() == UsdGeom.Tokens.vertex
        for t in (0, 17, len(frames) - 1):
            _f32_close(primvar.Get(frames[t]), npz[key][t])

    # multiples: ghost_k meshes with the input's faces, points and opacity per frame
    mult = np.load(capsule / "multiples.npz")
    K = mult["positions"].shape[1]
    ghosts = stage.GetPrimAtPath("/capsule_bend/Multiples")
    assert [c.GetName() for c in ghosts.GetChildren()] == [f"ghost_{k}" for k in range(K)]
    for k in range(K):
        ghost = UsdGeom.Mesh(ghosts.GetChild(f"ghost_{k}"))
        F = np.asarray(ghost.GetFaceVertexIndicesAttr().Get()).reshape(-1, 3)
        np.testing.assert_array_equal(F, mult["faces"])
        opacity = ghost.GetDisplayOpacityPrimvar()
        assert opacity.GetInterpolation() == UsdGeom.Tokens.vertex
        for t in range(len(frames)):
            _f32_close(ghost.GetPointsAttr().Get(frames[t]), mult["positions"][t, k])
            _f32_close(opacity.Get(frames[t]), mult["opacity"][t, k])

    # motion lines: one linear BasisCurves whose curves change from frame to frame
    lines = np.load(capsule / "lines.npz")
    curves = UsdGeom.BasisCurves(stage.GetPrimAtPath("/capsule_bend/MotionLines"))
    assert curves.GetTypeAttr().Get() == UsdGeom.Tokens.linear
    assert curves.GetWidthsInterpolation() == UsdGeom.Tokens.vertex
    lo, fo = lines["line_offsets"], lines["frame_offsets"]
    counts_seen = set()
    for t in range(len(frames)):
        a, b = fo[t], fo[t + 1]
        s, e = lo[a], lo[b]
        counts = np.asarray(curves.GetCurveVertexCountsAttr().Get(frames[t]))
        np.testing.assert_array_equal(counts, np.diff(lo[a : b + 1]))
        counts_seen.add(counts.size)
        _f32_close(
            np.asarray(curves.GetPointsAttr().Get(frames[t])).reshape(-1, 3), lines["points"][s:e]
        )
        _f32_close(curves.GetWidthsAttr().Get(frames[t]), lines["width"][s:e])
        _f32_close(curves.GetDisplayOpacityPrimvar().Get(frames[t]), lines["opacity"][s:e])
    assert len(counts_seen) > 1  # the number of lines does change


@pytest.fixture(scope="module")
def thrown(tmp_path_factory) -> Path:
    out = tmp_path_factory.mktemp("thrown") / "bake"
    return bake_cli("builtin:thrown", out, "--frames", "0:16")


def test_usdc_is_crate_and_usd_follows_ascii(thrown: Path, tmp_path: Path) -> None:
    _check_round_trip(thrown, tmp_path / "thrown.usdc")
    assert (tmp_path / "thrown.usdc").read_bytes()[:8] == b"PXR-USDC"
    data = collect_export(thrown)
    assert write_usd(data, tmp_path / "a.usd")["format"] == "usdc"
    assert (tmp_path / "a.usd").read_bytes()[:8] == b"PXR-USDC"
    assert write_usd(data, tmp_path / "b.usd", ascii=True)["format"] == "usda"
    assert (tmp_path / "b.usd").read_bytes().startswith(b"#usda 1.0")
    # the stage opens as text too, with the same points
    a, b = Usd.Stage.Open(str(tmp_path / "a.usd")), Usd.Stage.Open(str(tmp_path / "b.usd"))
    pa, pb = _meshes(a)[0], _meshes(b)[0]
    assert UsdGeom.Mesh(pa).GetPointsAttr().Get(5) == UsdGeom.Mesh(pb).GetPointsAttr().Get(5)
    # no temporary files are left beside the outputs
    assert not [p.name for p in tmp_path.iterdir() if p.name.startswith(".")]


def test_original_positions_have_no_weights(thrown: Path, tmp_path: Path) -> None:
    data = collect_export(thrown, original=True)
    write_usd(data, tmp_path / "orig.usdc")
    stage = Usd.Stage.Open(str(tmp_path / "orig.usdc"))  # keep it: prims do not own it
    prim = _meshes(stage)[0]
    assert not UsdGeom.PrimvarsAPI(prim).HasPrimvar("delta")
    got = UsdGeom.Mesh(prim).GetPointsAttr().Get(3)
    _f32_close(got, data.positions[3])


@pytest.mark.parametrize(
    ("name", "ascii", "problem"),
    [
        ("x.obj", None, "unknown USD extension"),
        ("x", None, "no USD extension"),
        ("x.usdc", True, "binary"),
        ("x.usda", False, "text"),
    ],
)
def test_bad_output_names_are_refused(thrown, tmp_path, name, ascii, problem) -> None:
    data = collect_export(thrown)
    with pytest.raises(InputError, match=problem) as err:
        write_usd(data, tmp_path / name, ascii=ascii)
    assert str(tmp_path / name) in str(err.value)


def test_unwritable_path_names_the_file(thrown: Path, tmp_path: Path) -> None:
    blocker = tmp_path / "a_file"
    blocker.write_text("x")
    out = blocker / "out.usdc"
    with pytest.raises(InputError, match="is a file") as err:
        write_usd(collect_export(thrown), out)
    assert str(out) in str(err.value)


def test_failed_write_keeps_the_previous_file(thrown, tmp_path, monkeypatch) -> None:
    """A write that fails half-way leaves the old file as it was and no temporary file."""
    import harness.io.export.usd as usd_mod

    out = tmp_path / "keep.usdc"
    data = collect_export(thrown)
    write_usd(data, out)
    before = out.read_bytes()

    class _Layer:
        def Export(self, path, args=None):
            Path(path).write_bytes(b"PXR-USDC half")
            return False

    class _Stage:
        def GetRootLayer(self):
            return _Layer()

    monkeypatch.setattr(usd_mod, "_build_stage", lambda data, tex_dir: (_Stage(), []))
    with pytest.raises(InputError) as err:
        write_usd(data, out)
    assert str(out) in str(err.value)
    assert out.read_bytes() == before
    assert [p.name for p in tmp_path.iterdir()] == ["keep.usdc"]


def test_vertex_normals_by_hand_and_against_smear() -> None:
    from harness.procedural import capsule_translate
    from smear.weights import vertex_normals

    # two triangles of a unit square in z = 0 (counter-clockwise seen from +z) and a
    # vertex used by no face
    V = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0], [5, 5, 5]], np.float32)
    F = np.array([[0, 1, 2], [0, 2, 3]])
    N = _vertex_normals(np.stack([V, V[:, [1, 2, 0]]]), F)
    np.testing.assert_array_equal(N[0, :4], np.tile([0, 0, 1], (4, 1)))
    np.testing.assert_array_equal(N[1, :4], np.tile([0, 1, 0], (4, 1)))  # (x,y,z) -> (y,z,x)
    np.testing.assert_array_equal(N[:, 4], 0)
    anim = capsule_translate()
    X = anim.X[:4]
    got = _vertex_normals(X.astype(np.float32), anim.F)
    want = np.stack([vertex_normals(x, anim.F) for x in X])
    np.testing.assert_allclose(got, want, atol=1e-5)


# ----------------------------------------------------------------------------- assets


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
@pytest.mark.assets
def test_knight_spin_parts_hierarchy_uvs_materials(tmp_path: Path) -> None:
    knight = _asset("KayKit_Knight/Knight.glb")
    bake = bake_cli(str(knight), tmp_path / "bake", "--clip", "2H_Melee_Attack_Spin")
    usd = tmp_path / "out" / "Knight.usdc"
    stage, data = _check_round_trip(bake, usd)
    assert data.n_frames == 58 and data.n_vertices == 7024 and len(data.parts) == 15
    meshes = _meshes(stage)
    names = {meshes[p].GetDisplayName(): meshes[p] for p in meshes}
    (sword,) = [prim for name, prim in names.items() if name.startswith("1H_Sword/")]
    path = sword.GetPath().pathString
    assert path.startswith("/Knight/Rig/root/hips/spine/chest/")
    assert "/hand_r/handslot_r/_1H_Sword/" in path
    assert sword.GetParent().GetDisplayName() == "1H_Sword"
    assert sword.GetParent().GetParent().GetDisplayName() == "handslot.r"
    helmet = next(prim for name, prim in names.items() if name.startswith("Knight_Helmet/"))
    assert "/chest/head/Knight_Helmet/" in helmet.GetPath().pathString

    # texture coordinates: st = (u, 1 - v)
    for p, part in enumerate(data.parts):
        st = UsdGeom.PrimvarsAPI(meshes[p]).GetPrimvar("st")
        assert st.GetTypeName() == Sdf.ValueTypeNames.TexCoord2fArray
        assert st.GetInterpolation() == UsdGeom.Tokens.vertex
        uv = data.uv[part.vertices]
        _f32_close(st.Get(), np.stack([uv[:, 0], 1.0 - uv[:, 1]], axis=1))

    # one UsdPreviewSurface (all parts share the glTF material), textured by a PNG beside
    # the file, bound to every part
    mats = [prim for prim in stage.Traverse() if prim.IsA(UsdShade.Material)]
    assert [m.GetPath().pathString for m in mats] == ["/Knight/Materials/knight_texture"]
    material = data.materials[0]
    for prim in meshes.values():
        bound, _ = UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()
        assert bound.GetPath() == mats[0].GetPath()
    surface = UsdShade.Shader(
        stage.GetPrimAtPath("/Knight/Materials/knight_texture/PreviewSurface")
    )
    assert surface.GetIdAttr().Get() == "UsdPreviewSurface"
    diffuse = surface.GetInput("diffuseColor")
    _f32_close(diffuse.Get(), material.base_color[:3])
    _f32_close(surface.GetInput("roughness").Get(), material.roughness)
    _f32_close(surface.GetInput("metallic").Get(), material.metallic)
    (source,) = diffuse.GetConnectedSources()[0]
    tex = UsdShade.Shader(source.source.GetPrim())
    assert tex.GetIdAttr().Get() == "UsdUVTexture"
    asset = tex.GetInput("file").Get()
    assert asset.path == "./Knight_textures/knight_texture.png"
    png = Path(asset.resolvedPath)
    assert png == usd.parent / "Knight_textures" / "knight_texture.png"
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    (st_source,) = tex.GetInput("st").GetConnectedSources()[0]
    reader = UsdShade.Shader(st_source.source.GetPrim())
    assert reader.GetIdAttr().Get() == "UsdPrimvarReader_float2"
    assert reader.GetInput("varname").Get() == "st"

    # delta and beta as vertex primvars at a frame
    npz = np.load(bake / "smear.npz")
    t = 30
    for p, part in enumerate(data.parts):
        pv = UsdGeom.PrimvarsAPI(meshes[p])
        _f32_close(
            pv.GetPrimvar("delta").Get(float(npz["frames"][t])), npz["weights"][t, part.vertices]
        )
        _f32_close(
            pv.GetPrimvar("beta").Get(float(npz["frames"][t])), npz["beta"][t, part.vertices]
        )


@pytest.mark.assets
@pytest.mark.parametrize("rel", ASSETS)
def test_every_asset_exports_and_reads_back(rel: str, tmp_path: Path) -> None:
    bake = bake_cli(str(_asset(rel)), tmp_path / "bake", "--frames", "0:12")
    stage, data = _check_round_trip(bake, tmp_path / f"{Path(rel).stem}.usdc")
    # every part has its glTF node chain as Xforms under the root
    meshes = _meshes(stage)
    for p, part in enumerate(data.parts):
        names = [prim.GetDisplayName() for prim in _ancestors(meshes[p])]
        assert names == [data.name, *part.node_path]
    if data.materials:
        for prim in meshes.values():
            assert UsdShade.MaterialBindingAPI(prim).ComputeBoundMaterial()[0]


def _ancestors(prim: Usd.Prim) -> list[Usd.Prim]:
    out = []
    prim = prim.GetParent()
    while prim and not prim.IsPseudoRoot():
        out.append(prim)
        prim = prim.GetParent()
    return out[::-1]
