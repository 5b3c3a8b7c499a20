"""The NPZ writer (harness.io.npzwrite): ordinary archives numpy reads back exactly."""

from __future__ import annotations

import io
import zipfile
from pathlib import Path

import numpy as np
import pytest

from harness.io.npzwrite import FIXED_DATE, save_npz


def _arrays() -> dict[str, np.ndarray]:
    rng = np.random.default_rng(3)
    big = rng.random((7, 3, 50_000))  # several write chunks
    return {
        "positions": big,
        "strided": big[:, 1, ::7],  # not C-contiguous: copied, same values
        "faces": rng.integers(0, 1000, (999, 3)).astype(np.int32),
        "fps": np.float64(24.0),  # 0-d stays 0-d
        "empty": np.zeros((0, 3)),
        "mask": rng.random(17) > 0.5,
        "fortran": np.asfortranarray(rng.random((4, 5))),
        "f32": rng.random((2, 3)).astype(np.float32),
    }


@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_exact(tmp_path: Path, compress: bool) -> None:
    arrays = _arrays()
    path = tmp_path / "a.npz"
    save_npz(path, arrays, compress=compress)
    with np.load(path, allow_pickle=False) as z:
        assert z.files == list(arrays)
        for k, a in arrays.items():
            b = z[k]
            assert b.dtype == np.asarray(a).dtype and b.shape == np.shape(a), k
            assert np.array_equal(b, a), k
    with zipfile.ZipFile(path) as zf:
        assert zf.testzip() is None  # every CRC-32 right
        kinds = {i.compress_type for i in zf.infolist()}
        assert kinds == {zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED}
        assert all(i.date_time == FIXED_DATE for i in zf.infolist())
    if compress:
        assert path.stat().st_size < arrays["positions"].nbytes


def test_same_arrays_same_bytes_and_file_objects(tmp_path: Path) -> None:
    arrays = _arrays()
    save_npz(tmp_path / "a.npz", arrays)
    buf = io.BytesIO()
    save_npz(buf, arrays)
    assert buf.getvalue() == (tmp_path / "a.npz").read_bytes()
    # numpy's own writer gives the same arrays back from the same archive layout
    ref = io.BytesIO()
    np.savez(ref, **arrays)
    ref.seek(0)
    with np.load(ref) as z, np.load(io.BytesIO(buf.getvalue())) as w:
        assert z.files == w.files
        for k in z.files:
            assert z[k].tobytes() == w[k].tobytes() and z[k].dtype == w[k].dtype


def test_objects_refused(tmp_path: Path) -> None:
    with pytest.raises(ValueError, match="Python objects"):
        save_npz(tmp_path / "o.npz", {"x": np.array([{}, 1], dtype=object)})


def test_blocks_of_rows_and_a_read_only_map(tmp_path: Path) -> None:
    from harness.io.npzwrite import map_npz_array, npz_writer

    rng = np.random.default_rng(8)
    whole = rng.random((10, 4, 3))
    path = tmp_path / "s.npz"
    with npz_writer(path) as w:
        entry = w.begin("positions", np.float64, whole.shape)
        for r0 in (0, 3, 4, 9):  # uneven blocks
            entry.write(whole[r0 : {0: 3, 3: 4, 4: 9, 9: 10}[r0]])
        entry.close()
        w.write("faces", np.arange(6).reshape(2, 3))
        w.write("empty", np.zeros((0, 3)))
    with np.load(path) as z:
        assert z["positions"].tobytes() == whole.tobytes() and z["faces"].shape == (2, 3)
    mapped = map_npz_array(path, "positions")
    assert isinstance(mapped, np.memmap) and not mapped.flags.writeable
    np.testing.assert_array_equal(mapped, whole)
    assert map_npz_array(path, "empty").shape == (0, 3)
    with pytest.raises(KeyError):
        map_npz_array(path, "nothing")
    save_npz(tmp_path / "c.npz", {"x": whole}, compress=True)
    with pytest.raises(ValueError, match="compressed"):
        map_npz_array(tmp_path / "c.npz", "x")


def test_blocks_must_continue_and_complete_the_array(tmp_path: Path) -> None:
    from harness.io.npzwrite import npz_writer

    with npz_writer(tmp_path / "b.npz") as w:
        entry = w.begin("a", np.float64, (4, 3))
        with pytest.raises(ValueError, match="does not continue"):
            entry.write(np.zeros((2, 2)))
        entry.write(np.zeros((3, 3)))
        with pytest.raises(ValueError, match="does not continue"):
            entry.write(np.zeros((2, 3)))  # past the 4 rows
        with pytest.raises(ValueError, match="3 of 4 rows"):
            entry.close()


# ------------------------------------------------------------------ preallocated archives


def test_crc32_combine_is_zlibs() -> None:
    import zlib

    from harness.io.npzwrite import crc32_combine

    rng = np.random.default_rng(3)
    for _ in range(300):
        a = rng.bytes(int(rng.integers(0, 400)))
        b = rng.bytes(int(rng.integers(0, 400)))
        assert crc32_combine(zlib.crc32(a), zlib.crc32(b), len(b)) == zlib.crc32(a + b)
    big = bytes(3 << 20)  # lengths past 2^20 bytes use the table's high powers
    assert crc32_combine(zlib.crc32(b"x"), zlib.crc32(big), len(big)) == zlib.crc32(b"x" + big)


def _preallocated_case(tmp_path, rng, *, order):
    from harness.io.npzwrite import PreallocatedNpz, write_rows

    X = rng.normal(size=(9, 5, 3))
    W = rng.normal(size=(9, 5))
    F = np.arange(12, dtype=np.int64).reshape(4, 3)
    E = np.empty((0, 5))
    arrays = {"a": W, "faces": F, "empty": E, "b": W * 2, "fps": np.float64(24), "x": X}
    ref = tmp_path / "ref.npz"
    save_npz(ref, arrays)
    holes = {"a": W, "b": W * 2, "x": X, "empty": E}
    layout = {k: (v.dtype, v.shape) if k in holes else v for k, v in arrays.items()}
    pre = PreallocatedNpz(tmp_path / "pre.npz", layout)
    pieces: dict[str, list] = {}
    for name, a in holes.items():
        spec = pre.spec(name)
        cuts = [(0, 4), (4, 5), (5, 9)] if a.shape[0] else []
        for r0, r1 in cuts if order == "forward" else cuts[::-1]:
            crc = write_rows(pre.path, spec, r0, a[r0:r1])
            pieces.setdefault(name, []).append((r0, crc, a[r0:r1].nbytes))
    pre.finish(pieces)
    return ref.read_bytes(), (tmp_path / "pre.npz").read_bytes(), arrays


@pytest.mark.parametrize("order", ["forward", "backward"])
def test_preallocated_npz_writes_npzwriters_bytes(tmp_path, order) -> None:
    ref, got, arrays = _preallocated_case(tmp_path, np.random.default_rng(0), order=order)
    assert got == ref
    with zipfile.ZipFile(tmp_path / "pre.npz") as zf:
        assert zf.testzip() is None
    with np.load(tmp_path / "pre.npz") as z:
        for k, v in arrays.items():
            np.testing.assert_array_equal(z[k], v)


def test_preallocated_npz_zip64_records(tmp_path, monkeypatch) -> None:
    """Past ZIP64's limits (sizes and offsets over 4 GiB, here made small) the headers
    are still zipfile's."""
    monkeypatch.setattr(zipfile, "ZIP64_LIMIT", 64)
    ref, got, _ = _preallocated_case(tmp_path, np.random.default_rng(1), order="forward")
    assert got == ref
    assert zipfile.ZipFile(tmp_path / "pre.npz").testzip() is None


def test_preallocated_npz_refuses_gaps_and_overflows(tmp_path) -> None:
    from harness.io.npzwrite import PreallocatedNpz, write_rows

    pre = PreallocatedNpz(tmp_path / "p.npz", {"a": (np.float64, (4, 2))})
    spec = pre.spec("a")
    with pytest.raises(ValueError, match="do not fit"):
        write_rows(pre.path, spec, 3, np.zeros((2, 2)))
    with pytest.raises(ValueError, match="do not fit"):
        write_rows(pre.path, spec, 0, np.zeros(3))  # not whole rows
    c = write_rows(pre.path, spec, 2, np.ones((2, 2)))
    with pytest.raises(ValueError, match="expected 0"):
        pre.finish({"a": [(2, c, 32)]})
    with pytest.raises(ValueError, match="32 of 64 bytes"):
        pre.finish({"a": [(0, c, 32)]})
