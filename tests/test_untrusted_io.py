"""Hostile input (issue 9): trust boundary, memory budgets, finite outputs, strict parsers.

Every malformed file is built by hand in ``tmp_path``; nothing here reads outside it except
to prove that ``/etc/passwd`` and friends are refused.
"""

from __future__ import annotations

import base64
import ctypes
import dataclasses
import json
import math
import os
import struct
import subprocess
import sys
import zipfile
from pathlib import Path
from typing import Any

import budgets
import igl
import numpy as np
import pytest
from click.testing import CliRunner

from harness import budget
from harness.cli import main
from harness.errors import InputError
from harness.io.gltf import load_gltf
from harness.io.load import load_animation
from harness.io.manifest import dumps_json, write_json
from harness.io.meshseq import load_mesh_sequence, read_mesh
from harness.io.npzcache import load_npz, read_npz_arrays
from harness.io.ply import read_ply, write_ply
from harness.metrics import frame_metrics, is_closed
from harness.native import captured_native_output
from harness.procedural import load_builtin
from harness.render.checks import check_render_geometry
from harness.render.job import open_source
from smear import AnimatedMesh, AnimationError, WeightOptions, compute_weights
from smear.weights import smoothing_kernel, temporal_smoothing

SMEAR = [sys.executable, "-c", "from harness.cli import main; main()"]


def _limit(monkeypatch: pytest.MonkeyPatch, size: str) -> None:
    monkeypatch.setenv(budget.ENV_VAR, size)


# --------------------------------------------------------------------------------------
# Hand-built inputs
# --------------------------------------------------------------------------------------


def _gltf(
    path: Path,
    *,
    uri: str | None = None,
    duration: float = 1.0,
    image_uri: str | None = None,
) -> Path:
    """An animated triangle; its buffer is a data URI unless ``uri`` names an external
    file (whose bytes, when it is inside ``tmp_path``, are written by the caller)."""
    V = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], np.float32)
    t = np.array([0.0, duration], np.float32)
    moves = np.array([[0, 0, 0], [1, 0, 0]], np.float32)
    blob = V.tobytes() + t.tobytes() + moves.tobytes()
    data_uri = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
    doc: dict[str, Any] = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"name": "tri", "mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}, "material": 0}]}],
        "materials": [{"pbrMetallicRoughness": {"baseColorFactor": [1, 1, 1, 1]}}],
        "buffers": [{"byteLength": len(blob), "uri": data_uri if uri is None else uri}],
        "bufferViews": [
            {"buffer": 0, "byteOffset": 0, "byteLength": 36},
            {"buffer": 0, "byteOffset": 36, "byteLength": 8},
            {"buffer": 0, "byteOffset": 44, "byteLength": 24},
        ],
        "accessors": [
            {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
            {"bufferView": 1, "componentType": 5126, "count": 2, "type": "SCALAR"},
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"},
        ],
        "animations": [
            {
                "name": "go",
                "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}],
                "samplers": [{"input": 1, "output": 2}],
            }
        ],
    }
    if image_uri is not None:
        doc["images"] = [{"uri": image_uri}]
        doc["textures"] = [{"source": 0}]
        doc["materials"][0]["pbrMetallicRoughness"]["baseColorTexture"] = {"index": 0}
    path.write_text(json.dumps(doc))
    (path.parent / "tri.bin").write_bytes(blob)
    return path


def _ascii_ply(path: Path, faces: str, n_faces: int) -> Path:
    path.write_text(
        "ply\nformat ascii 1.0\nelement vertex 3\nproperty float x\nproperty float y\n"
        f"property float z\nelement face {n_faces}\nproperty list uchar int vertex_indices\n"
        "end_header\n0 0 0\n1 0 0\n0 1 0\n" + faces
    )
    return path


def _obj(path: Path, faces: str) -> Path:
    path.write_text("v 0 0 0\nv 1 0 0\nv 0 1 0\n" + faces)
    return path


def _box() -> tuple[np.ndarray, np.ndarray]:
    """A closed, outward-oriented unit cube (8 vertices, 12 triangles)."""
    V = np.array([[x, y, z] for z in (0, 1) for y in (0, 1) for x in (0, 1)], dtype=np.float64)
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    F = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))], dtype=np.int64)
    return V, F


def _bake_folder(folder: Path, **arrays: Any) -> Path:
    folder.mkdir()
    np.savez(folder / "smear.npz", **arrays)
    (folder / "manifest.json").write_text("{}")
    return folder


def _run(*args: str, cwd: Path) -> subprocess.CompletedProcess[str]:
    return subprocess.run(
        [*SMEAR, *args], cwd=cwd, capture_output=True, text=True, timeout=120, check=False
    )


def _one_clean_line(proc: subprocess.CompletedProcess[str]) -> str:
    assert proc.returncode == 2, (proc.stdout, proc.stderr)
    assert "Traceback" not in proc.stderr
    lines = [line for line in proc.stderr.splitlines() if line.strip()]
    assert len(lines) == 1, proc.stderr
    assert proc.stdout == ""
    return lines[0]


# --------------------------------------------------------------------------------------
# Item 7: glTF references stay inside the file's folder
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("uri", "why"),
    [
        ("/etc/passwd", "absolute path"),
        ("../../../../../../etc/passwd", "outside the glTF file's folder"),
        ("..%2F..%2F..%2F..%2F..%2Fetc%2Fpasswd", "outside the glTF file's folder"),
        ("sub/../../tri.bin", "outside the glTF file's folder"),
        ("file:///etc/passwd", "URL scheme"),
        ("http://example.com/tri.bin", "URL scheme"),
    ],
)
def test_gltf_buffer_uri_outside_folder_refused(tmp_path: Path, uri: str, why: str) -> None:
    (tmp_path / "scene").mkdir()
    path = _gltf(tmp_path / "scene" / "a.gltf", uri=uri)
    with pytest.raises(InputError) as err:
        load_gltf(path)
    assert err.value.path == str(path)
    assert repr(uri) in err.value.problem and why in err.value.problem
    assert "buffers[0]" in err.value.problem


def test_gltf_symlink_out_of_folder_refused(tmp_path: Path) -> None:
    outside = tmp_path / "outside.bin"
    scene = tmp_path / "scene"
    scene.mkdir()
    path = _gltf(scene / "a.gltf", uri="tri.bin")
    outside.write_bytes((scene / "tri.bin").read_bytes())
    (scene / "link.bin").symlink_to(outside)
    path = _gltf(scene / "a.gltf", uri="link.bin")
    with pytest.raises(InputError, match="outside the glTF file's folder"):
        load_gltf(path)


def test_gltf_relative_and_data_uris_still_load(tmp_path: Path) -> None:
    sub = tmp_path / "sub"
    sub.mkdir()
    path = _gltf(tmp_path / "a.gltf", uri="tri.bin")
    (sub / "tri%20x.bin").write_bytes((tmp_path / "tri.bin").read_bytes())
    assert load_gltf(path).n_frames == 25
    assert load_gltf(_gltf(tmp_path / "b.gltf", uri="sub/../sub/tri%2520x.bin")).n_vertices == 3
    assert load_gltf(_gltf(tmp_path / "c.gltf")).n_frames == 25  # data URI


def test_gltf_image_uri_outside_folder_refused(tmp_path: Path) -> None:
    from harness.render.materials import read_gltf_materials

    path = _gltf(tmp_path / "a.gltf", image_uri="/etc/passwd")
    with pytest.raises(InputError) as err:
        read_gltf_materials(path)
    assert err.value.path == str(path)
    assert "images[0]" in err.value.problem and "'/etc/passwd'" in err.value.problem
    path = _gltf(tmp_path / "b.gltf", image_uri="../../etc/hostname")
    with pytest.raises(InputError, match="outside the glTF file's folder"):
        read_gltf_materials(path)


def test_obj_mtllib_is_not_followed(tmp_path: Path) -> None:
    """OBJ references (mtllib) are never opened: a missing or hostile one changes nothing."""
    for k in range(2):
        (tmp_path / f"f{k}.obj").write_text(
            "mtllib /etc/passwd\nmtllib ../../nowhere.mtl\nusemtl x\n"
            f"v 0 0 0\nv 1 0 0\nv 0 {k + 1} 0\nf 1 2 3\n"
        )
    assert load_mesh_sequence(tmp_path).n_frames == 2


# --------------------------------------------------------------------------------------
# Item 2: memory budgets and bounded loops
# --------------------------------------------------------------------------------------


def test_parse_and_format_sizes() -> None:
    assert budget.parse_size("4G") == 4_000_000_000
    assert budget.parse_size("1.5GB") == 1_500_000_000
    assert budget.parse_size("2GiB") == 2 * 1024**3
    assert budget.parse_size("512m") == 512_000_000
    assert budget.parse_size("1000") == 1000
    for bad in ("", "x", "4X", "-1G", "0", "inf", "nanG", "1e400"):
        with pytest.raises(ValueError, match="memory size"):
            budget.parse_size(bad)
    assert budget.format_bytes(12.5e9) == "12.5 GB"
    assert budget.format_bytes(999) == "999 B"


def test_memory_limit_sources(monkeypatch: pytest.MonkeyPatch) -> None:
    default = budget.memory_limit()
    assert default >= 1
    avail = budget.available_memory()
    if avail is not None:
        assert default == max(1, int(avail * budget.DEFAULT_FRACTION))
    _limit(monkeypatch, "3G")
    assert budget.memory_limit() == 3_000_000_000
    budget.set_memory_limit(5000)  # --max-memory wins, and is passed on to workers
    assert budget.memory_limit() == 5000
    assert os.environ[budget.ENV_VAR] == "5000"
    budget.set_memory_limit(None)
    _limit(monkeypatch, "lots")
    with pytest.raises(InputError, match="SMEAR_MAX_MEMORY: invalid memory size 'lots'"):
        budget.memory_limit()


def test_check_allocation_message(monkeypatch: pytest.MonkeyPatch) -> None:
    _limit(monkeypatch, "7.8G")
    budget.check_allocation("k.glb", "x", 7.8e9)  # at the limit: fine
    with pytest.raises(InputError) as err:
        budget.check_frames("knight.glb", 'clip "Run"', 240000, 1234)
    msg = str(err.value)
    assert msg.startswith('knight.glb: clip "Run" would need 35.5 GB (240000 frames x 1234 ')
    assert "the limit is 7.8 GB (set by SMEAR_MAX_MEMORY)" in msg and "--max-memory" in msg
    for n in (math.inf, math.nan):
        with pytest.raises(InputError, match="would need unbounded memory"):
            budget.check_allocation("k.glb", "x", n)


def test_gltf_long_clip_refused_before_allocating(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    _limit(monkeypatch, "1G")
    path = _gltf(tmp_path / "long.gltf", duration=1e7)
    with budgets.peak_mb() as peak, pytest.raises(InputError) as err:
        load_gltf(path)
    assert peak.mb < 50  # refused before allocating 240M frames
    assert err.value.path == str(path)
    assert "clip 'go'" in err.value.problem and "240000001 frames x 3 vertices" in str(err.value)
    assert "the limit is 1 GB" in err.value.problem
    with pytest.raises(InputError, match="would need"):
        load_gltf(_gltf(tmp_path / "short.gltf"), fps=1e7)
    with pytest.raises(InputError, match="not a finite number of frames"):
        load_gltf(_gltf(tmp_path / "huge.gltf", duration=3e38), fps=1e300)
    assert load_gltf(_gltf(tmp_path / "ok.gltf"), fps=100).n_frames == 101


def test_builtin_and_sequence_budgets(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    _limit(monkeypatch, "100M")
    with pytest.raises(InputError, match=r"builtin:thrown: 1000000000 frames would need"):
        load_builtin("thrown", n_frames=10**9)
    assert load_builtin("thrown", n_frames=3).n_frames == 3
    for k in range(3):
        _obj(tmp_path / f"f{k}.obj", "f 1 2 3\n")
    _limit(monkeypatch, "1K")
    with pytest.raises(InputError, match=r"a sequence of 3 mesh files would need 1.08 kB"):
        load_mesh_sequence(tmp_path)


def _npz_with_header(path: Path, members: dict[str, tuple[tuple[int, ...], str]]) -> Path:
    """A zip whose members are .npy headers declaring ``shape`` and ``dtype``, with no data."""
    with zipfile.ZipFile(path, "w") as zf:
        for name, (shape, dtype) in members.items():
            header = repr({"descr": dtype, "fortran_order": False, "shape": shape}).encode()
            header += b" " * (-(10 + len(header) + 1) % 64) + b"\n"
            zf.writestr(
                name + ".npy", b"\x93NUMPY\x01\x00" + struct.pack("<H", len(header)) + header
            )
    return path


def test_npz_declared_sizes_checked_before_reading(tmp_path: Path) -> None:
    path = _npz_with_header(
        tmp_path / "bomb.npz",
        {"positions": ((100_000, 1_000_000, 3), "<f8"), "faces": ((1, 3), "<i8")},
    )
    with pytest.raises(InputError) as err:
        load_npz(path)
    assert err.value.path == str(path) and "would need 2.4 TB" in err.value.problem
    assert "the sizes their .npy headers declare" in err.value.problem


def test_part_id_of_1e9_builds_no_names(tmp_path: Path) -> None:
    X = np.zeros((2, 4, 3))
    X[1] += 1
    ids = np.array([0, 0, 1, 10**9])
    np.savez(tmp_path / "p.npz", positions=X, faces=np.array([[0, 1, 2]]), part_ids=ids)
    with budgets.peak_mb() as peak:  # no list of 10^9 names (tens of GB) is built
        with pytest.raises(AnimationError, match=r"part ids in \[0, 1000000000\] without part"):
            AnimatedMesh(
                X=X, F=np.array([[0, 1, 2]]), fps=24, times=np.arange(2.0), rest=X[0], part_ids=ids
            )
        with pytest.raises(InputError, match="must lie in"):
            load_npz(tmp_path / "p.npz")
    assert peak.mb < 50
    named = AnimatedMesh(
        X=X,
        F=np.array([[0, 1, 2]]),
        fps=24,
        times=np.arange(2.0),
        rest=X[0],
        part_ids=np.array([0, 0, 1, 3]),
    )
    assert named.part_names == ("part0", "part1", "part2", "part3")
    with pytest.raises(AnimationError, match="3 part_skinned flags for 4 parts"):
        dataclasses.replace(named, part_skinned=(True, False, True))
    assert dataclasses.replace(named, part_skinned=(1, 0, 0, 1)).part_skinned == (
        True,
        False,
        False,
        True,
    )


def test_huge_smoothing_window_is_exact_and_fast() -> None:
    rng = np.random.default_rng(9)
    for T in (1, 2, 5, 9):
        D = rng.uniform(-1, 1, (T, 4))
        for k in (T, T + 3, 4 * T):
            w = smoothing_kernel(k)
            ref = np.zeros_like(D)
            for f in range(T):
                for j in range(-k, k + 1):
                    ref[f] += w[k + j] * D[min(max(f + j, 0), T - 1)]
            np.testing.assert_allclose(temporal_smoothing(D, k=k), ref, rtol=0, atol=1e-14)
    D = rng.uniform(-1, 1, (60, 2000))
    with budgets.peak_mb() as peak:  # a closed form: no 2e8-tap kernel (1.6 GB) is built
        out = temporal_smoothing(D, k=100_000_000)
    assert peak.mb < 20 * D.nbytes / 1e6
    assert np.isfinite(out).all() and np.abs(out).max() <= 1.0
    # far wider than the clip: nearly every offset is clamped onto an end frame, so every
    # output frame tends to the mean of the first and the last frame
    np.testing.assert_allclose(out, np.broadcast_to((D[0] + D[-1]) / 2, out.shape), atol=1e-5)
    with pytest.raises(ValueError, match="k must be >= 0"):
        temporal_smoothing(D, k=-1)


def test_normal_smoothing_unchanged() -> None:
    """For k < T the result is a plain loop's over the frames, bit for bit: each pair of
    frames at +-j added first, then weighed (the kernel is even)."""
    rng = np.random.default_rng(3)
    D = rng.uniform(-1, 1, (12, 5))
    for k in (0, 1, 2, 5, 11):
        w = smoothing_kernel(k)
        np.testing.assert_array_equal(w, w[::-1])
        ref = np.empty_like(D)
        for f in range(12):
            row = ref[f]
            np.multiply(D[f], w[k], out=row)
            for j in range(1, k + 1):
                row += (D[min(f + j, 11)] + D[max(f - j, 0)]) * w[k + j]
        np.testing.assert_array_equal(temporal_smoothing(D, k=k), ref)


def test_cli_max_memory(tmp_path: Path) -> None:
    runner = CliRunner()
    res = runner.invoke(main, ["--max-memory", "1K", "info", "builtin:thrown"])
    assert res.exit_code == 2
    assert "would need" in res.output and "set by --max-memory" in res.output
    budget.set_memory_limit(None)
    res = runner.invoke(main, ["--max-memory", "lots", "info", "builtin:thrown"])
    assert res.exit_code == 2 and "invalid memory size 'lots'" in res.output


def test_cli_smoothing_huge_does_not_hang(tmp_path: Path) -> None:
    proc = _run(
        "bake", "builtin:capsule_bend", "--out", str(tmp_path / "out"), "--no-ply",
        "--smoothing", "100000000", cwd=tmp_path,
    )  # fmt: skip
    assert proc.returncode == 0, proc.stderr
    with np.load(tmp_path / "out" / "smear.npz") as z:
        assert np.isfinite(z["weights"]).all()
        D, W = z["delta_hat"], z["weights"]
    # a window far wider than the clip: every frame's delta_bar is the mean of the first
    # and the last frame's delta_hat (see test_huge_smoothing_window_is_exact_and_fast)
    assert np.abs(D[0] + D[-1]).max() > 0.1  # (not all zero)
    ref = compute_weights(load_animation("builtin:capsule_bend"), WeightOptions())
    np.testing.assert_allclose(D, ref.delta_hat, atol=1e-6)  # no smoothing in delta_hat
    np.testing.assert_allclose(W, np.broadcast_to((D[0] + D[-1]) / 2, W.shape), atol=1e-5)
    m = json.loads((tmp_path / "out" / "manifest.json").read_text())
    assert m["style"]["weights"]["smoothing"] == 100000000


# --------------------------------------------------------------------------------------
# Item 3: finite outputs
# --------------------------------------------------------------------------------------


def test_ply_writer_refuses_float32_overflow_and_nonfinite(tmp_path: Path) -> None:
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    F = np.array([[0, 1, 2]])
    path = tmp_path / "frame_0000.ply"
    for binary in (True, False):
        with pytest.raises(InputError) as err:
            write_ply(path, V, F, vertex_properties={"beta": [0.0, 1e39, -1e40]}, binary=binary)
        assert err.value.path == str(path)
        assert "'beta'" in err.value.problem and "float32" in err.value.problem
        assert "2 values" in err.value.problem and "vertex 1" in err.value.problem
    with pytest.raises(InputError, match=r"'delta'.*NaN or infinite"):
        write_ply(path, V, F, vertex_properties={"delta": [0.0, np.nan, 0.0]})
    with pytest.raises(InputError, match=r"cannot write positions.*vertex 2"):
        write_ply(path, np.where(np.arange(9).reshape(3, 3) == 7, np.inf, V), F)
    write_ply(path, V, F, vertex_properties={"beta": [0.0, 3.0e38, -1.0]})  # in range
    assert read_ply(path).properties["beta"][1] == np.float32(3.0e38)


def test_json_writers_never_write_nan(tmp_path: Path) -> None:
    data = {
        "a": math.nan,
        "b": [math.inf, -math.inf, 1.5],
        "c": np.float32("nan"),
        "d": np.array([1.0, np.nan]),
        "e": {"f": (np.float64(np.inf),)},
    }
    write_json(tmp_path / "m.json", data)
    text = (tmp_path / "m.json").read_text()

    def refuse(token: str) -> None:
        raise AssertionError(f"invalid JSON token {token}")

    back = json.loads(text, parse_constant=refuse)
    assert back == {
        "a": None,
        "b": [None, None, 1.5],
        "c": None,
        "d": [1.0, None],
        "e": {"f": [None]},
    }
    assert json.loads(dumps_json({"x": math.nan}), parse_constant=refuse) == {"x": None}


def test_metrics_on_flat_and_open_meshes() -> None:
    V, F = _box()
    assert is_closed(V, F)
    m = frame_metrics(V, V * 2, F, intersections=False)
    assert m["input_closed"] == 1.0 and m["volume_ratio"] == pytest.approx(8.0)
    # a valid flat frame: the box squashed to z = 0 (closed, zero volume)
    flat = V * [1, 1, 0]
    m = frame_metrics(flat, V, F, intersections=False)
    assert m["input_closed"] == 1.0 and m["volume_input"] == 0.0
    assert math.isnan(m["volume_ratio"]) and m["area_ratio"] == pytest.approx(3.0)
    # an open mesh (the box without its top): no enclosed volume, no ratio of 1e13
    open_F = F[[i for i in range(12) if i not in (2, 3)]]
    assert not is_closed(V, open_F)
    sheet = np.array([[0, 0, 0], [1, 0, 0], [1, 1, 0], [0, 1, 0]], dtype=np.float64)
    sheet_F = np.array([[0, 1, 2], [0, 2, 3]])
    for VV, FF in ((V, open_F), (sheet, sheet_F)):
        m = frame_metrics(VV, VV + np.array([0.1, 0, 1e-3]), FF, intersections=False)
        assert m["input_closed"] == 0.0 and math.isnan(m["volume_ratio"])
        assert m["area_ratio"] == pytest.approx(1.0)
    # every triangle degenerate: no area ratio either
    point = np.zeros((8, 3))
    m = frame_metrics(point, V, F, intersections=False)
    assert math.isnan(m["area_ratio"]) and math.isnan(m["volume_ratio"])
    # flipped triangle or seam-split vertices
    flipped = F.copy()
    flipped[0] = flipped[0, ::-1]
    assert not is_closed(V, flipped)
    split_V = np.concatenate([V, V[:1]])
    split_F = F.copy()
    split_F[F == 0] = 8
    split_F[0, 0] = 0
    assert is_closed(split_V, split_F)


def test_render_geometry_refused() -> None:
    F = np.array([[0, 1, 2]])
    P = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 2)
    check_render_geometry("ok", P, F)
    with pytest.raises(InputError, match=r"bake: cannot render NaN .*frame 1, vertex 2"):
        Q = P.copy()
        Q[1, 2, 0] = np.nan
        check_render_geometry("bake", Q, F)
    with pytest.raises(InputError, match="coordinates up to 1e\\+30"):
        check_render_geometry("x", P * 1e30, F)
    with pytest.raises(InputError, match="subject of size 0"):
        check_render_geometry("x", np.zeros_like(P), F)
    with pytest.raises(InputError, match=r"face indices in \[0, 7\] are outside \[0, 3\)"):
        check_render_geometry("x", P, np.array([[0, 1, 7]]))
    with pytest.raises(InputError, match="no faces"):
        check_render_geometry("x", P, np.zeros((0, 3), dtype=np.int64))


def test_render_frames_refuses_before_rendering() -> None:
    from harness.render.pipeline import render_frames

    P = np.full((2, 3, 3), np.nan)
    with pytest.raises(InputError, match="render input: cannot render NaN"):
        render_frames(P, np.array([[0, 1, 2]]), spec=None)  # type: ignore[arg-type]


def test_render_bake_folder_bad_contents(tmp_path: Path) -> None:
    P = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 2)
    folder = _bake_folder(tmp_path / "faces", positions=P, faces=np.array([[0, 1, 9]]))
    with pytest.raises(InputError) as err:
        open_source(folder)
    assert err.value.path == str(folder / "smear.npz")
    assert "face indices in [0, 9] are outside [0, 3)" in err.value.problem
    folder = _bake_folder(tmp_path / "nan", positions=P * np.nan, faces=np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="cannot render NaN"):
        open_source(folder)
    folder = _bake_folder(tmp_path / "big", positions=P * 1e30, faces=np.array([[0, 1, 2]]))
    with pytest.raises(InputError, match="beyond 1e\\+12 scene units"):
        open_source(folder)
    folder = _bake_folder(
        tmp_path / "beta", positions=P, faces=np.array([[0, 1, 2]]), beta=np.full((2, 3), np.inf)
    )
    with pytest.raises(InputError, match="'beta' holds NaN or infinite values"):
        open_source(folder)
    folder = _bake_folder(tmp_path / "ok", positions=P, faces=np.array([[0, 1, 2]]))
    assert open_source(folder).positions.shape == (2, 3, 3)
    proc = _run("render", str(tmp_path / "faces"), "--out", str(tmp_path / "r"), cwd=tmp_path)
    assert "outside [0, 3)" in _one_clean_line(proc)


# --------------------------------------------------------------------------------------
# Item 4: strict parsers, libigl's output captured
# --------------------------------------------------------------------------------------


@pytest.mark.parametrize(
    ("faces", "line", "problem"),
    [
        ("f 1 2 99999999999999999999\n", 4, "the reference 99999999999999999999 is past the 3"),
        ("f 1 2 3\nf 1 2 4\n", 5, "face indices outside [0, 3): the reference 4 is past"),
        ("f 1 2 -4\n", 4, "the relative reference -4 reaches above the first vertex"),
        ("f 1 2 -99999999999999999999999\n", 4, "reaches above the first vertex"),
        ("f 1 2 0\n", 4, "face vertex reference 0 (OBJ vertices count from 1)"),
        ("f 1 2 x\n", 4, "face vertex reference 'x' is not an integer"),
        ("f 1/1 2/2 3.5/3\n", 4, "face vertex reference '3.5' is not an integer"),
        ("f 1 2 3 # 777\n", 4, "'#' is not an integer"),
    ],
)
def test_obj_bad_face_index_names_line(tmp_path: Path, faces: str, line: int, problem: str) -> None:
    path = _obj(tmp_path / "m.obj", faces)
    with pytest.raises(InputError) as err:
        read_mesh(path)
    assert err.value.path == str(path)
    assert err.value.problem.startswith(f"line {line}: ")
    assert problem in err.value.problem, err.value.problem


def test_obj_valid_references_match_libigl(tmp_path: Path) -> None:
    text = (
        "# comment 99999\nv 0 0 0\nv 1 0 0\nv 0 1 0\nvt 0 0\nvt 1 0\nvt 0 1\nvn 0 0 1\n"
        "f 1/1/1 2/2/1 3/3/1\nf -3//1 -2//1 -1//1\nv 1 1 0\nf\t+2 4 3\nf 1 2 3 4   \r\n"
    )
    path = tmp_path / "ok.obj"
    path.write_bytes(text.encode())
    V, F = read_mesh(path)
    V_igl, F_igl = igl.read_triangle_mesh(str(path))
    np.testing.assert_array_equal(F, F_igl)
    np.testing.assert_array_equal(V, V_igl)


def test_obj_libigl_messages_captured(tmp_path: Path, capfd: pytest.CaptureFixture[str]) -> None:
    path = _obj(tmp_path / "mixed.obj", "f 1/1 2/4 3\n")  # libigl prints "invalid format"
    capfd.readouterr()
    with pytest.raises(InputError) as err:
        read_mesh(path)
    out, errs = capfd.readouterr()
    assert "readOBJ" not in out + errs
    assert "libigl could not parse it" in err.value.problem
    assert "it printed: Error: readOBJ()" in err.value.problem


def test_captured_native_output(capfd: pytest.CaptureFixture[str]) -> None:
    libc = ctypes.CDLL(None)
    capfd.readouterr()
    with captured_native_output("test") as printed:
        os.write(1, b"to fd 1\n")
        os.write(2, b"to fd 2\n")
        libc.printf(b"buffered C stdout\n")
    print("after")
    out, errs = capfd.readouterr()
    assert out == "after\n" and errs == ""
    assert printed.text.splitlines() == ["to fd 1", "to fd 2", "buffered C stdout"]
    assert printed.summary() == "to fd 1; to fd 2; buffered C stdout"


def test_ply_bad_indices_name_face_and_line(tmp_path: Path) -> None:
    path = _ascii_ply(tmp_path / "big.ply", "3 0 1 99999999999999999999\n", 1)
    with pytest.raises(InputError) as err:
        read_ply(path)
    assert err.value.path == str(path) and "line 13" in err.value.problem
    path = _ascii_ply(tmp_path / "neg.ply", "3 0 1 2\n4 0 1 2 -7\n", 2)
    with pytest.raises(InputError) as err:
        read_ply(path)
    assert "face indices outside [0, 3): face 1 (line 14) refers to vertex -7" in str(err.value)
    V = np.array([[0.0, 0, 0], [1, 0, 0], [0, 1, 0]])
    write_ply(tmp_path / "bin.ply", V, [[0, 1, 2], [0, 1, 2]])
    data = bytearray((tmp_path / "bin.ply").read_bytes())
    data[-4:] = struct.pack("<i", 5)
    (tmp_path / "bin.ply").write_bytes(bytes(data))
    with pytest.raises(InputError, match=r"face 1 refers to vertex 5 \(the file has 3"):
        read_ply(tmp_path / "bin.ply")


def test_ply_header_counts_beyond_file_refused(tmp_path: Path) -> None:
    for fmt in ("ascii", "binary_little_endian"):
        path = tmp_path / f"{fmt}.ply"
        path.write_bytes(
            f"ply\nformat {fmt} 1.0\nelement vertex 100000000000\nproperty float x\n"
            "property float y\nproperty float z\nelement face 1\n"
            "property list uchar int vertex_indices\nend_header\n".encode()
            + b"0 0 0\n1 0 0\n0 1 0\n3 0 1 2\n"
        )
        with budgets.peak_mb() as peak, pytest.raises(InputError) as err:
            read_ply(path)
        assert peak.mb < 50  # refused from the header, nothing allocated for 1e11 rows
        assert err.value.path == str(path)
        assert "header declares 100000000000 'vertex' rows" in err.value.problem


def test_zip_that_is_not_npz(tmp_path: Path) -> None:
    with zipfile.ZipFile(tmp_path / "a.npz", "w") as zf:
        zf.writestr("readme.txt", "hello")
    with zipfile.ZipFile(tmp_path / "b.npz", "w") as zf:
        zf.writestr("positions.npy", "garbage")
        zf.writestr("faces.npy", "garbage")
    with zipfile.ZipFile(tmp_path / "c.npz", "w"):
        pass
    for name, problem in (
        ("a.npz", "member 'readme.txt' is not a .npy array"),
        ("b.npz", "member 'positions.npy' is not a .npy array"),
        ("c.npz", "the zip archive is empty: not an .npz archive"),
    ):
        with pytest.raises(InputError) as err:
            load_npz(tmp_path / name)
        assert err.value.path == str(tmp_path / name)
        assert problem in err.value.problem, err.value.problem
    with pytest.raises(InputError, match=r"not a \.npy array"):
        read_npz_arrays(tmp_path / "b.npz")
    proc = _run("info", "b.npz", cwd=tmp_path)
    assert _one_clean_line(proc).startswith("error: b.npz: member 'positions.npy'")


def test_npz_with_wrong_arrays(tmp_path: Path) -> None:
    X = np.zeros((2, 3, 3))
    cases = {
        "strings": dict(positions=np.array(["a", "b"]), faces=np.array([[0, 1, 2]])),
        "shape": dict(positions=np.zeros((2, 3)), faces=np.array([[0, 1, 2]])),
        "float-faces": dict(positions=X, faces=np.array([[0.0, 1, 2]])),
        "faces": dict(positions=X, faces=np.array([[0, 1, 3]])),
        "object": dict(positions=X, faces=np.array([[0, 1, 2]]), clip=np.array([None, 1])),
    }
    problems = {
        "strings": "'positions' has dtype <U1, expected floats",
        "shape": "'positions' has shape (2, 3), expected (?,?,3)",
        "float-faces": "'faces' has dtype float64, expected integers",
        "faces": "'faces' has values in [0, 3], expected within [0, 3)",
        "object": "holds pickled Python objects",
    }
    for name, arrays in cases.items():
        path = tmp_path / f"{name}.npz"
        np.savez(path, allow_pickle=True, **arrays)
        with pytest.raises(InputError) as err:
            load_animation(path)
        assert problems[name] in err.value.problem, err.value.problem


def test_cli_obj_overflowing_index_one_line(tmp_path: Path) -> None:
    seq = tmp_path / "seq"
    seq.mkdir()
    _obj(seq / "f0.obj", "f 1 2 3\n")
    _obj(seq / "f1.obj", "f 1 2 99999999999999999999\n")
    line = _one_clean_line(_run("info", str(seq), cwd=tmp_path))
    assert line == (
        f"error: {seq / 'f1.obj'}: line 4: face indices outside [0, 3): the reference "
        "99999999999999999999 is past the 3 vertices of the file (OBJ counts from 1)"
    )


# --------------------------------------------------------------------------------------
# Fuzz findings: accessor counts, node TRS, NPZ times and skeletons, bake manifests,
# staging paths in errors, style errors naming their file, render sizes
# --------------------------------------------------------------------------------------


def _gltf_doc(path: Path) -> dict[str, Any]:
    return json.loads(_gltf(path).read_text())


def _put(path: Path, doc: dict[str, Any]) -> Path:
    path.write_text(json.dumps(doc))
    return path


def _with_morph(doc: dict[str, Any], accessor: dict[str, Any]) -> dict[str, Any]:
    doc["accessors"].append(accessor)
    doc["meshes"][0]["primitives"][0]["targets"] = [{"POSITION": len(doc["accessors"]) - 1}]
    return doc


@pytest.mark.parametrize(
    ("what", "accessor", "message"),
    [
        (
            "morph",
            {"componentType": 5126, "count": 10**8, "type": "VEC3"},
            "accessors[3] (morph target 0 of primitive 'tri/mesh0/0') has count 100000000, "
            "expected 3 (the 3 vertices of its POSITION)",
        ),
        (
            "attribute",
            {"componentType": 5126, "count": 10**9, "type": "SCALAR"},
            "accessors[3] (_SMEAR of primitive 'tri/mesh0/0') has count 1000000000, expected 3",
        ),
        (
            "sparse morph",
            {
                "componentType": 5126,
                "count": 10**9,
                "type": "VEC3",
                "sparse": {
                    "count": 1,
                    "indices": {"bufferView": 1, "componentType": 5125},
                    "values": {"bufferView": 0},
                },
            },
            "has count 1000000000, expected 3",
        ),
    ],
)
def test_gltf_accessor_count_checked_before_allocating(
    tmp_path: Path, what: str, accessor: dict[str, Any], message: str
) -> None:
    doc = _gltf_doc(tmp_path / "a.gltf")
    if what == "attribute":
        doc["accessors"].append(accessor)
        doc["meshes"][0]["primitives"][0]["attributes"]["_SMEAR"] = 3
    else:
        _with_morph(doc, accessor)
    path = _put(tmp_path / "a.gltf", doc)
    with budgets.peak_mb() as peak, pytest.raises(InputError) as err:
        load_gltf(path)
    assert peak.mb < 100  # refused, not allocated
    assert err.value.path == str(path)
    assert message in err.value.problem, err.value.problem


def test_gltf_accessor_budget_and_sparse_count(
    monkeypatch: pytest.MonkeyPatch, tmp_path: Path
) -> None:
    # an accessor with no count to match (POSITION) is checked against the memory budget
    doc = _gltf_doc(tmp_path / "a.gltf")
    doc["accessors"][0] = {"componentType": 5126, "count": 10**10, "type": "VEC3"}
    path = _put(tmp_path / "a.gltf", doc)
    with pytest.raises(InputError) as err:
        load_gltf(path)
    assert "accessors[0] (POSITION of primitive 'tri/mesh0/0') would need 360 GB" in str(err.value)
    assert "10000000000 elements of VEC3 x (4 + 8) bytes" in str(err.value)
    _limit(monkeypatch, "1K")
    doc["accessors"][0] = {"componentType": 5126, "count": 1000, "type": "VEC3"}
    with pytest.raises(InputError, match=r"would need 36 kB .*the limit is 1 kB"):
        load_gltf(_put(tmp_path / "a.gltf", doc))
    monkeypatch.delenv(budget.ENV_VAR)
    # a sparse accessor cannot hold more replaced elements than it has
    doc = _gltf_doc(tmp_path / "b.gltf")
    doc["accessors"][0]["sparse"] = {
        "count": 5,
        "indices": {"bufferView": 1, "componentType": 5121},
        "values": {"bufferView": 0},
    }
    with pytest.raises(InputError, match=r"sparse count of 5, more than its 3 elements"):
        load_gltf(_put(tmp_path / "b.gltf", doc))


@pytest.mark.parametrize(
    ("node", "message"),
    [
        ({"translation": ["1", "2", "3"]}, "has a non-numeric 'translation': expected 3 finite"),
        ({"rotation": [0, 0, 0, "1"]}, "has a non-numeric 'rotation'"),
        ({"scale": [True, 1, 1]}, "has a non-numeric 'scale'"),
        ({"scale": [1, 1]}, "has an invalid 'scale': expected 3 finite numbers, got [1, 1]"),
        ({"translation": "1 2 3"}, "has an invalid 'translation'"),
        ({"translation": [[1], 2, 3]}, "has a non-numeric 'translation'"),
        ({"matrix": ["1"] * 16}, "has a non-numeric 'matrix': expected 16 finite"),
        ({"translation": [10**400, 0, 0]}, "has an invalid 'translation'"),
        ({"weights": ["0.5"]}, "has a non-numeric 'weights'"),
    ],
)
def test_gltf_node_trs_must_be_finite_numbers(
    tmp_path: Path, node: dict[str, Any], message: str
) -> None:
    doc = _with_morph(
        _gltf_doc(tmp_path / "a.gltf"),
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
    )
    doc["nodes"][0].update(node)
    path = tmp_path / "a.gltf"
    path.write_text(json.dumps(doc))
    with pytest.raises(InputError) as err:
        load_gltf(path)
    assert err.value.path == str(path)
    assert err.value.problem.startswith('nodes[0] ("tri") '), err.value.problem
    assert message in err.value.problem, err.value.problem


def test_gltf_mesh_default_weights_must_be_numbers(tmp_path: Path) -> None:
    doc = _with_morph(
        _gltf_doc(tmp_path / "a.gltf"),
        {"bufferView": 0, "componentType": 5126, "count": 3, "type": "VEC3"},
    )
    doc["meshes"][0]["weights"] = ["0.5"]
    with pytest.raises(InputError, match=r"the mesh of primitive 'tri/mesh0/0' has a non-num"):
        load_gltf(_put(tmp_path / "a.gltf", doc))
    doc["meshes"][0]["weights"] = [0.5]
    assert load_gltf(_put(tmp_path / "a.gltf", doc)).n_frames == 25


def _skinned_npz(path: Path, **changes: Any) -> Path:
    from harness.io.npzcache import save_npz

    save_npz(load_builtin("capsule_bend", n_frames=6), path)
    with np.load(path) as z:
        arrays = {k: z[k] for k in z.files}
    for key, value in changes.items():
        if value is None:
            arrays.pop(key)
        else:
            arrays[key] = value
    np.savez(path, **arrays)
    return path


@pytest.mark.parametrize(
    ("changes", "message"),
    [
        (
            {"times": np.arange(6.0)[::-1] / 24},
            "'times' must be strictly increasing (one time per frame, in order), but they "
            "decrease at frame 1: 0.208333 then 0.166667",
        ),
        ({"times": np.array([0, 1, 1, 2, 3, 4.0])}, "but they repeat at frame 2: 1 then 1"),
        ({"times": np.array([0, 1, np.nan, 2, 3, 4])}, "'times' holds 1 NaN or infinite values"),
        (
            {"times": None, "frames": np.array([0, 1, 2, 5, 4, 6])},
            "'frames' must be strictly increasing",
        ),
        ({"joint_parents": np.array([-1, 1])}, "'joint_parents': joint 1 is its own parent"),
        (
            {"joint_parents": np.array([1, 0])},
            "'joint_parents' holds a cycle: the ancestors of joint 0 never reach a root",
        ),
        ({"joint_parents": np.array([-1, 7])}, "'joint_parents' has values in [-1, 7]"),
        ({"joint_parents": np.array([-2, 0])}, "expected within [-1, 2)"),
    ],
)
def test_npz_times_and_skeleton_forest(
    tmp_path: Path, changes: dict[str, Any], message: str
) -> None:
    path = _skinned_npz(tmp_path / "a.npz", **changes)
    with pytest.raises(InputError) as err:
        load_npz(path)
    assert err.value.path == str(path)
    assert message in err.value.problem, err.value.problem


def test_npz_forest_check_is_vectorised() -> None:
    from harness.io.npzcache import _Getter

    get = _Getter("f.npz", {})
    chain = np.arange(-1, 200_000 - 1)  # one chain 200,000 joints deep: a valid tree
    with budgets.at_most_lines(20_000):  # vectorised: not a Python step per joint
        get.forest("joint_parents", chain)
    ring = np.roll(np.arange(200_000), 1)  # one cycle through every joint
    ring_with_root = np.concatenate([[-1], np.arange(2, 200_000), [1]])  # a root and a cycle
    for parents in (ring, ring_with_root):
        with pytest.raises(InputError, match="holds a cycle"):
            get.forest("joint_parents", parents)
    get.forest("joint_parents", np.array([-1, 0, 0, 2, -1, 4]))  # two trees


@pytest.mark.parametrize(
    ("manifest", "message"),
    [
        ({"options": {"frames": 12}}, 'options.frames must be a frame range "A:B" (a string)'),
        ({"options": {"frames": "a:b"}}, 'options.frames must be a frame range "A:B" with int'),
        ({"input": {"source": "builtin:capsule_bend", "fps": "24"}}, "input.fps must be a fin"),
        ({"input": {"source": "x.glb", "clip": [1]}}, "input.clip must be a clip name or an"),
        ({"input": {"source": 5}}, "input.source must be a non-empty string, got 5"),
        ({"input": [1]}, "input must be a table, got [1]"),
        ({"options": "0:4"}, 'options must be a table, got "0:4"'),
        ([1, 2], "invalid manifest: expected a JSON object, got [1, 2]"),
    ],
)
def test_render_of_a_bake_checks_its_manifest(tmp_path: Path, manifest: Any, message: str) -> None:
    P = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 2)
    folder = _bake_folder(tmp_path / "bake", positions=P, faces=np.array([[0, 1, 2]]))
    if isinstance(manifest, dict):
        manifest.setdefault("input", {"source": "builtin:capsule_bend"})
    (folder / "manifest.json").write_text(json.dumps(manifest))
    with pytest.raises(InputError) as err:
        open_source(folder, original=True)
    assert err.value.path == str(folder / "manifest.json")
    assert message in err.value.problem, err.value.problem


def test_render_original_with_manifest_frames_int_is_one_line(tmp_path: Path) -> None:
    P = np.array([[[0.0, 0, 0], [1, 0, 0], [0, 1, 0]]] * 2)
    folder = _bake_folder(tmp_path / "bake", positions=P, faces=np.array([[0, 1, 2]]))
    manifest = {"input": {"source": "builtin:capsule_bend"}, "options": {"frames": 12}}
    (folder / "manifest.json").write_text(json.dumps(manifest))
    proc = _run("render", "bake", "--original", "--out", "r", cwd=tmp_path)
    line = _one_clean_line(proc)
    assert line.startswith(f"error: {Path('bake') / 'manifest.json'}: options.frames must be")
    assert "partition" not in line and not (tmp_path / "r").exists()


@pytest.mark.parametrize("existing", [False, True])
def test_errors_inside_a_staging_folder_name_the_output(tmp_path: Path, existing: bool) -> None:
    from harness.io.atomic import staged_output

    out = tmp_path / "out"
    if existing:  # a re-run: the staging folder is inside the output folder
        out.mkdir()
    for exc in (InputError, ValueError):
        with pytest.raises(exc) as err:
            with staged_output(out) as stage:
                (stage / "frames").mkdir()
                bad = stage / "frames" / ".frame_0003.tmp-12-ab.ply"
                if exc is InputError:
                    raise InputError(bad, f"cannot write it (in {stage}, see {bad})")
                raise ValueError(f"{bad}: bad")
        text = str(err.value)
        assert ".tmp" not in text, text
        assert text.startswith(str(out / "frames" / "frame_0003.ply")), text
        if exc is InputError:
            assert err.value.path == str(out / "frames" / "frame_0003.ply")
            assert err.value.problem == f"cannot write it (in {out}, see {err.value.path})"
        assert sorted(p.name for p in tmp_path.iterdir()) == (["out"] if existing else [])


def _style_file(folder: Path, text: str) -> Path:
    p = folder / "huge.toml"
    p.write_text('name = "huge"\n' + text)
    return p


@pytest.mark.parametrize(
    ("ops", "message"),
    [
        ("[[ops]]\nop = 'scale'\nlength = 1e39\n", "style 'huge': beta reaches "),
        ("[[ops]]\nop = 'lengths'\npast = 1e308\n", "beyond the float32 range +-3.403e+38"),
        ("[[ops]]\nop = 'stepped'\nevery = 2\n" * 200, "e+59 (frame 0, vertex 1;"),
        (
            "[[ops]]\nop = 'scale'\nlength = 1e300\n[[ops]]\nop = 'stepped'\nevery = 1000000000\n",
            "style 'huge': Stepped(every=1000000000, offset=0) produced NaN or infinite values",
        ),
    ],
)
def test_bake_style_errors_name_the_style_file(tmp_path: Path, ops: str, message: str) -> None:
    from harness.styles import load_style
    from harness.workflows.bake import bake

    style = _style_file(tmp_path, ops)
    anim = load_builtin("capsule_bend", n_frames=4)
    with pytest.raises(InputError) as err:
        bake(anim, tmp_path / "out", style=load_style(style))
    assert err.value.path == str(style)
    assert message in err.value.problem, err.value.problem
    assert ".tmp" not in str(err.value)
    assert not (tmp_path / "out").exists()


def test_cli_bake_huge_length_one_line_naming_the_style(tmp_path: Path) -> None:
    _style_file(tmp_path, "[[ops]]\nop = 'scale'\nlength = 1e39\n")
    (tmp_path / "out").mkdir()  # a re-bake: the staging folder would be inside it
    proc = _run(
        "bake", "builtin:capsule_bend", "--frames", "0:4", "--style", "huge.toml",
        "--out", "out", cwd=tmp_path,
    )  # fmt: skip
    line = _one_clean_line(proc)
    assert line.startswith("error: huge.toml: style 'huge': beta reaches"), line
    assert ".tmp" not in line and list((tmp_path / "out").iterdir()) == []


def test_render_size_checked_against_the_budget(monkeypatch: pytest.MonkeyPatch) -> None:
    from harness.render.pipeline import render_frames
    from harness.render.scene import SceneSpec

    _limit(monkeypatch, "100G")
    anim = load_builtin("capsule_bend", n_frames=2)
    spec = SceneSpec().replace(render={"width": 16384, "height": 16384})
    with budgets.peak_mb() as peak, pytest.raises(InputError) as err:
        render_frames(anim.X, anim.F, spec=spec, anim=anim)
    assert peak.mb < 100  # refused before any image buffer
    assert err.value.path == "builtin:capsule_bend"
    assert err.value.problem.startswith(
        "rendering 2 image(s) of 16384x16384 pixels would need 283 GB (268435456 pixels x "
        "(1024 bytes while rendering + 16 bytes per image kept)); the limit is 100 GB"
    ), err.value.problem
