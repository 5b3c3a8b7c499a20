"""``smear export`` and ``smear bake --export``: where the files go, what they hold, and
the errors a user gets."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.io.export.pc2 import read_pc2
from harness.io.load import load_animation


def _run(*args: str) -> tuple[int, str]:
    r = CliRunner().invoke(main, list(args))
    return r.exit_code, r.output


def _bake(out: Path, *extra: str) -> np.ndarray:
    code, text = _run("bake", "builtin:capsule_bend", "--out", str(out), "--no-ply", *extra)
    assert code == 0, text
    with np.load(out / "smear.npz") as z:
        return np.asarray(z["positions"])


def test_bake_export_writes_every_format_into_export_and_they_hold_the_bake(tmp_path):
    out = tmp_path / "bake"
    P = _bake(out, "--export", "usd,gltf,pc2")
    names = sorted(p.name for p in (out / "export").iterdir())
    assert names == [
        "capsule_bend.glb",
        "capsule_bend.obj",
        "capsule_bend.pc2",
        "capsule_bend.usdc",
    ]
    cache = read_pc2(out / "export" / "capsule_bend.pc2")
    np.testing.assert_allclose(cache.positions, P, atol=1e-5)
    anim = load_animation(out / "export" / "capsule_bend.glb")
    assert anim.n_frames == P.shape[0]
    np.testing.assert_allclose(anim.X, P, atol=1e-5)
    from pxr import Usd, UsdGeom

    stage = Usd.Stage.Open(str(out / "export" / "capsule_bend.usdc"))
    meshes = [p for p in stage.Traverse() if p.IsA(UsdGeom.Mesh)]
    assert len(meshes) == 1
    pts = UsdGeom.Mesh(meshes[0]).GetPointsAttr()
    for f in (0, P.shape[0] - 1):
        np.testing.assert_allclose(np.asarray(pts.Get(float(f))), P[f], atol=1e-5)


def test_rebake_without_export_removes_the_stale_exports(tmp_path):
    out = tmp_path / "bake"
    P = _bake(out, "--export", "pc2")
    assert (out / "export" / "capsule_bend.pc2").is_file()
    np.testing.assert_allclose(
        read_pc2(out / "export" / "capsule_bend.pc2").positions, P, atol=1e-5
    )
    again = _bake(out)
    assert not (out / "export").exists()  # the folder belongs to the bake
    np.testing.assert_array_equal(again, P)  # the re-bake itself is whole
    m = json.loads((out / "manifest.json").read_text())
    assert m["outputs"] == ["smear.npz"] and m["options"]["export"] == []


def test_export_command_defaults_to_the_bake_export_folder_and_original(tmp_path):
    out = tmp_path / "bake"
    P = _bake(out)
    code, text = _run("export", str(out), "--format", "pc2")
    assert code == 0, text
    assert "capsule_bend.pc2" in text and "+ capsule_bend.obj" in text
    np.testing.assert_allclose(
        read_pc2(out / "export" / "capsule_bend.pc2").positions, P, atol=1e-5
    )
    code, text = _run("export", str(out), "--format", "pc2", "--original")
    assert code == 0, text
    orig = read_pc2(out / "export" / "capsule_bend_original.pc2").positions
    X = load_animation("builtin:capsule_bend").X
    np.testing.assert_allclose(orig, X, atol=1e-5)
    assert np.abs(orig - P).max() > 1e-3  # the smear moved something
    target = tmp_path / "elsewhere" / "c.usda"
    code, text = _run("export", str(out), "--format", "usd", "--out", str(target))
    assert code == 0, text
    assert target.read_bytes().startswith(b"#usda")


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (("--format", "gltf", "--out", "x.usd"), "needs the extension .glb"),
        (("--format", "obj"), "Invalid value for '--format'"),
    ],
)
def test_export_command_errors_name_the_problem(tmp_path, args, message):
    out = tmp_path / "bake"
    _bake(out)
    code, text = _run("export", str(out), *[a if a != "x.usd" else str(tmp_path / a) for a in args])
    assert code == 2
    assert message in text


def test_export_of_a_folder_that_is_not_a_bake_is_an_error(tmp_path):
    code, text = _run("export", str(tmp_path), "--format", "pc2")
    assert code == 2
    assert str(tmp_path) in text


def test_bake_with_an_unknown_export_format_fails_before_baking(tmp_path):
    out = tmp_path / "bake"
    code, text = _run("bake", "builtin:capsule_bend", "--out", str(out), "--export", "usd,fbx")
    assert code == 2
    assert "fbx" in text and "usd, gltf, pc2" in text
    assert not out.exists()


def test_bench_export_quick_times_every_format_on_the_capsule():
    from harness.workflows.bench_export import format_export_report, run_export_bench

    rows = run_export_bench(quick=True, repeat=2)
    assert [r["format"] for r in rows] == ["usd", "gltf", "pc2"]
    for r in rows:
        assert r["case"] == "capsule_bend" and r["frames"] == 48 and r["vertices"] == 1474
        assert r["bytes"] > 0 and 0 < r["seconds"]["min"] <= r["seconds"]["median"]
        assert r["read_seconds"] > 0 and r["write_seconds"] > 0
    text = format_export_report(rows)
    assert text.count("capsule_bend") == 3 and "pc2" in text
