"""PC2 point-cache export: header and positions read back, the sidecar mesh in the same
vertex order, and bad caches refused naming the file."""

from __future__ import annotations

import struct
from pathlib import Path

import numpy as np
import pytest
from export_helpers import ASSETS, bake_cli

from harness.errors import InputError
from harness.io.assets import shared_assets_dir
from harness.io.export.pc2 import read_pc2, write_pc2
from harness.io.export.source import ExportData, collect_export
from harness.io.load import load_animation
from harness.io.ply import read_ply


def _read_obj(path: Path) -> tuple[np.ndarray, np.ndarray | None, list[str], np.ndarray]:
    """Vertices, texture coordinates, group names and 0-based faces of our OBJ files."""
    V, VT, groups, F = [], [], [], []
    for line in path.read_text(encoding="utf-8").splitlines():
        key, _, rest = line.partition(" ")
        if key == "v":
            V.append([float(x) for x in rest.split()])
        elif key == "vt":
            VT.append([float(x) for x in rest.split()])
        elif key == "g":
            groups.append(rest)
        elif key == "f":
            corners = [c.split("/") for c in rest.split()]
            if VT:
                assert all(a == b for a, b in corners)  # per-vertex texture coordinates
            F.append([int(c[0]) - 1 for c in corners])
    return (
        np.array(V),
        np.array(VT) if VT else None,
        groups,
        np.array(F, dtype=np.int64).reshape(-1, 3),
    )


def _check_cache(data: ExportData, pc2: Path) -> None:
    X, start, rate = read_pc2(pc2)
    assert X.dtype == np.float32 and X.shape == data.positions.shape
    np.testing.assert_array_equal(X, data.positions.astype(np.float32))
    assert start == float(data.frames[0]) and rate == 1.0
    raw = pc2.read_bytes()
    magic, version, n, s, r, T = struct.unpack_from("<12siiffi", raw)
    assert (magic, version, n, s, r, T) == (
        b"POINTCACHE2\0",
        1,
        data.n_vertices,
        float(data.frames[0]),
        1.0,
        data.n_frames,
    )
    assert len(raw) == 32 + T * n * 12


def _check_obj(data: ExportData, obj: Path) -> None:
    V, VT, groups, F = _read_obj(obj)
    np.testing.assert_array_equal(V.astype(np.float32), data.positions[0].astype(np.float32))
    assert groups == [p.name.replace(" ", "_") for p in data.parts if p.faces.size]
    np.testing.assert_array_equal(F, np.concatenate([p.vertices[p.faces] for p in data.parts]))
    if data.uv is None:
        assert VT is None
    else:
        assert VT is not None
        np.testing.assert_allclose(VT[:, 0], data.uv[:, 0], atol=1e-6)
        np.testing.assert_allclose(VT[:, 1], 1.0 - data.uv[:, 1], atol=1e-6)


@pytest.mark.parametrize("name", ["capsule_bend", "thrown"])
def test_builtin_bake_round_trip(bakes: dict[str, Path], tmp_path: Path, name: str) -> None:
    data = collect_export(bakes[name])
    with np.load(bakes[name] / "smear.npz") as npz:
        np.testing.assert_array_equal(data.positions, npz["positions"])
    summary = write_pc2(data, tmp_path / f"{name}.pc2")
    assert summary["sidecar"] == str(tmp_path / f"{name}.obj")
    assert summary["frames"] == data.n_frames and summary["vertices"] == data.n_vertices
    assert summary["bytes"] == (tmp_path / f"{name}.pc2").stat().st_size
    _check_cache(data, tmp_path / f"{name}.pc2")
    _check_obj(data, tmp_path / f"{name}.obj")
    np.testing.assert_array_equal(data.faces, _read_obj(tmp_path / f"{name}.obj")[3])


def test_ply_sidecar_and_replacing(bakes: dict[str, Path], tmp_path: Path) -> None:
    data = collect_export(bakes["thrown"])
    out = tmp_path / "cache" / "thrown.pc2"
    out.parent.mkdir()
    out.write_bytes(b"old")
    write_pc2(data, out, sidecar="ply")
    assert sorted(p.name for p in out.parent.iterdir()) == ["thrown.pc2", "thrown.ply"]
    _check_cache(data, out)
    mesh = read_ply(out.with_suffix(".ply"))
    np.testing.assert_array_equal(mesh.V, data.positions[0].astype(np.float32))
    np.testing.assert_array_equal(mesh.F, data.faces)
    with pytest.raises(ValueError, match="sidecar"):
        write_pc2(data, out, sidecar="fbx")  # type: ignore[arg-type]


def test_original_positions_and_frame_range(tmp_path: Path) -> None:
    bake = bake_cli("builtin:capsule_bend", tmp_path / "bake", "--frames", "5:20")
    data = collect_export(bake, original=True)
    write_pc2(data, tmp_path / "o.pc2")
    X, start, _ = read_pc2(tmp_path / "o.pc2")
    assert start == float(data.frames[0]) and X.shape[0] == 15
    _check_cache(data, tmp_path / "o.pc2")
    full = load_animation("builtin:capsule_bend").X
    np.testing.assert_array_equal(X, full[5:20].astype(np.float32))


# --------------------------------------------------------------------------------------
# Bad caches
# --------------------------------------------------------------------------------------


def _cache(tmp_path: Path, T: int = 3, n: int = 4) -> Path:
    path = tmp_path / "good.pc2"
    header = struct.pack("<12siiffi", b"POINTCACHE2\0", 1, n, 0.0, 1.0, T)
    path.write_bytes(header + np.arange(T * n * 3, dtype="<f4").tobytes())
    return path


def test_reads_a_hand_written_cache(tmp_path: Path) -> None:
    X, start, rate = read_pc2(_cache(tmp_path))
    np.testing.assert_array_equal(X, np.arange(36, dtype=np.float32).reshape(3, 4, 3))
    assert (start, rate) == (0.0, 1.0)


@pytest.mark.parametrize(
    ("cut", "problem"),
    [(100, "truncated"), (20, "truncated PC2 header"), (0, "truncated PC2 header")],
)
def test_truncated_cache_is_refused(tmp_path: Path, cut: int, problem: str) -> None:
    good = _cache(tmp_path).read_bytes()
    bad = tmp_path / "bad.pc2"
    bad.write_bytes(good[:cut])
    with pytest.raises(InputError, match=problem) as err:
        read_pc2(bad)
    assert str(bad) in str(err.value)


@pytest.mark.parametrize(
    ("offset", "value", "problem"),
    [
        (0, b"POINTCACHE3\0", "not a PC2 point cache"),
        (12, struct.pack("<i", 2), "unsupported PC2 version 2"),
        (16, struct.pack("<i", 5), "announces 3 samples of 5 points"),
        (28, struct.pack("<i", 0), "announces 0 samples"),
        (20, struct.pack("<f", float("nan")), "startFrame nan"),
        (32, struct.pack("<f", float("inf")), "NaN or infinite"),
    ],
)
def test_bad_header_is_refused(tmp_path: Path, offset: int, value: bytes, problem: str) -> None:
    raw = bytearray(_cache(tmp_path).read_bytes())
    raw[offset : offset + len(value)] = value
    bad = tmp_path / "bad.pc2"
    bad.write_bytes(bytes(raw))
    with pytest.raises(InputError, match=problem) as err:
        read_pc2(bad)
    assert str(bad) in str(err.value)


def test_trailing_bytes_and_missing_file(tmp_path: Path) -> None:
    bad = _cache(tmp_path)
    bad.write_bytes(bad.read_bytes() + b"\0" * 12)
    with pytest.raises(InputError, match="trailing bytes"):
        read_pc2(bad)
    with pytest.raises(InputError, match="no such PC2 file"):
        read_pc2(tmp_path / "missing.pc2")


# --------------------------------------------------------------------------------------
# Every shared asset
# --------------------------------------------------------------------------------------


@pytest.mark.assets
@pytest.mark.parametrize("rel", ASSETS)
def test_every_asset_round_trips(tmp_path: Path, rel: str) -> None:
    path = shared_assets_dir() / rel
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path}): clone ../shared beside the project")
    bake = bake_cli(str(path), tmp_path / "bake", "--frames", "0:30")
    data = collect_export(bake)
    write_pc2(data, tmp_path / "asset.pc2")
    _check_cache(data, tmp_path / "asset.pc2")
    _check_obj(data, tmp_path / "asset.obj")
