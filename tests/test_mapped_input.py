"""Memory-mapped NPZ input (issue 16): an uncompressed cache's positions are mapped, checked
a block of frames at a time, and a load's peak resident memory does not grow with them."""

from __future__ import annotations

import json
import mmap
import os
import subprocess
import sys
import textwrap
import zipfile
from pathlib import Path

import numpy as np
import pytest
from budgets import peak_mb

from harness import budget
from harness.errors import InputError
from harness.io.load import load_animation, select_frames, source_checksum
from harness.io.mapped import is_mapped, mapping_of, release_pages, row_blocks
from harness.io.npzcache import _Getter, load_npz, save_npz
from smear.animation import AnimatedMesh, AnimationError

ROOT = Path(__file__).resolve().parents[1]


def strip_faces(n: int) -> np.ndarray:
    """A triangle strip over ``n`` vertices."""
    i = np.arange(n - 2)
    return np.stack([i, i + 1, i + 2], axis=1).astype(np.int64)


def clip(T: int = 12, n: int = 50, source: str = "builtin:x") -> AnimatedMesh:
    rng = np.random.default_rng(3)
    X = rng.normal(size=(1, n, 3)) + np.linspace(0.0, 1.0, T)[:, None, None]
    return AnimatedMesh(
        X=X,
        F=strip_faces(n),
        fps=24.0,
        times=np.arange(T) / 24.0,
        rest=X[0],
        source=source,
    )


def _error(err: pytest.ExceptionInfo[InputError], path: Path, problem: str) -> str:
    msg = str(err.value)
    assert msg.startswith(f"{path}: "), msg
    assert problem in msg, msg
    return msg


# --------------------------------------------------------------------------------------
# load_npz


def test_stored_cache_is_mapped(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    save_npz(clip(), path)
    anim = load_npz(path)
    assert is_mapped(anim.X) and not anim.X.flags.writeable
    assert anim.positions_checked and not is_mapped(anim.rest)
    with np.load(path, allow_pickle=False) as z:
        np.testing.assert_array_equal(anim.X, z["positions"])
        np.testing.assert_array_equal(anim.rest, z["positions"][0])
    assert load_npz(path, mmap=True).X.shape == anim.X.shape


def test_load_animation_keeps_the_mapping(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    save_npz(clip(), path)
    anim = load_animation(path, fps=30.0, frames=(2, 9))
    assert anim.fps == 30.0 and anim.n_frames == 7
    assert is_mapped(anim.X) and anim.positions_checked
    np.testing.assert_array_equal(anim.X, clip().X[2:9])
    part = select_frames(anim, 1, None)
    assert is_mapped(part.X) and part.positions_checked
    with pytest.raises(InputError, match="keep 0 of 7 frames; at least 2 needed"):
        select_frames(anim, 5, 2)


def test_compressed_cache_is_read(tmp_path: Path) -> None:
    path = tmp_path / "z.npz"
    save_npz(clip(), path, compress=True)
    anim = load_npz(path)
    assert not is_mapped(anim.X) and not anim.positions_checked
    np.testing.assert_array_equal(anim.X, clip().X)
    with pytest.raises(InputError) as err:
        load_npz(path, mmap=True)
    _error(err, path, "cannot memory-map 'positions': its entry is compressed")


def test_unmappable_dtype(tmp_path: Path) -> None:
    """float32 or big-endian positions are read (and converted), or refused with mmap=True."""
    a = clip()
    for dtype in ("<f4", ">f8"):
        path = tmp_path / f"{dtype[1:]}.npz"
        np.savez(path, positions=a.X.astype(dtype), faces=a.F)
        back = load_npz(path)
        assert not is_mapped(back.X) and back.X.dtype == np.float64
        with pytest.raises(InputError) as err:
            load_npz(path, mmap=True)
        _error(err, path, f"its dtype is {dtype}, not native float64")


def test_mmap_false_reads(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    save_npz(clip(), path)
    anim = load_npz(path, mmap=False)
    assert not is_mapped(anim.X)
    np.testing.assert_array_equal(anim.X, clip().X)


def test_nonfinite_positions_same_error(tmp_path: Path) -> None:
    X = clip().X.copy()
    X[5, 7, 1] = np.nan
    X[9, 2, 0] = np.inf
    path = tmp_path / "c.npz"
    np.savez(path, positions=X, faces=strip_faces(X.shape[1]))
    msgs = []
    for how in (None, True, False):
        with pytest.raises(InputError) as err:
            load_npz(path, mmap=how)
        msgs.append(_error(err, path, "'positions' holds 2 NaN or infinite values"))
    assert len(set(msgs)) == 1 and "(first at index (5, 7, 1))" in msgs[0]
    with pytest.raises(InputError) as err:  # the whole-array check's message, as before
        _Getter(str(path), {}).finite("positions", X)
    assert str(err.value) == msgs[0]


def test_check_positions_false_skips_only_the_mapped_check(tmp_path: Path) -> None:
    """A bake's workers map a file the bake has checked: ``check_positions=False`` does
    not read mapped positions again; read positions are still checked."""
    X = clip().X.copy()
    X[3, 1, 2] = np.nan
    path = tmp_path / "c.npz"
    np.savez(path, positions=X, faces=strip_faces(X.shape[1]))
    anim = load_npz(path, mmap=True, check_positions=False)
    assert is_mapped(anim.X) and np.isnan(anim.X[3, 1, 2])
    with pytest.raises(InputError, match="NaN or infinite"):
        load_npz(path, mmap=False, check_positions=False)


def test_truncated_stored_cache(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    save_npz(clip(), path)
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 200):
        path.write_bytes(data[:cut])
        with pytest.raises(InputError) as err:
            load_npz(path)
        _error(err, path, "not a readable .npz archive")


def test_short_stored_entry(tmp_path: Path) -> None:
    """A stored entry whose .npy header declares more bytes than the entry holds (the zip
    directory intact): not mapped over the next entry's bytes, but read and refused as
    before, or, with mmap=True, refused for that."""
    a = clip()
    header = np.lib.format.header_data_from_array_1_0(a.X)
    header["shape"] = (a.X.shape[0] + 3, *a.X.shape[1:])
    path = tmp_path / "c.npz"
    with zipfile.ZipFile(path, "w") as zf:
        with zf.open("positions.npy", "w") as fh:
            np.lib.format.write_array_header_1_0(fh, header)
            fh.write(a.X.tobytes())
        with zf.open("faces.npy", "w") as fh:
            np.lib.format.write_array(fh, a.F)
    for how in (None, False):
        with pytest.raises(InputError) as err:
            load_npz(path, mmap=how)
        _error(err, path, "corrupt or truncated archive (key 'positions'")
    with pytest.raises(InputError) as err:
        load_npz(path, mmap=True)
    _error(err, path, "corrupt or truncated archive (key 'positions': its entry holds")


def test_corrupt_mapped_positions(tmp_path: Path) -> None:
    """Bytes changed inside the mapped positions: caught by the zip CRC-32, as when read."""
    path = tmp_path / "c.npz"
    save_npz(clip(), path)
    data = bytearray(path.read_bytes())
    start = data.index(b"positions.npy") + 400
    data[start : start + 16] = bytes(16)
    path.write_bytes(bytes(data))
    for how in (None, False):
        with pytest.raises(InputError) as err:
            load_npz(path, mmap=how)
        _error(err, path, "corrupt or truncated archive (key 'positions'")


def test_mapped_load_allocates_no_clip(tmp_path: Path) -> None:
    """Loading a mapped cache allocates a few frames, not a (T,n,3) array (24 MB here)."""
    a = clip(T=100, n=10_000)
    path = tmp_path / "c.npz"
    save_npz(a, path)
    with peak_mb() as peak:
        anim = load_animation(path)
        source_checksum(anim)
    assert is_mapped(anim.X)
    assert peak.mb < 0.5 * a.X.nbytes / 1e6, peak.mb


def test_budget_ignores_mapped_positions(tmp_path: Path, monkeypatch: pytest.MonkeyPatch) -> None:
    """A limit of half the positions: the mapped cache loads (a chunked bake of a frame at
    a time fits), its compressed copy is refused."""
    a = clip(T=400, n=500)
    stored, deflated = tmp_path / "c.npz", tmp_path / "z.npz"
    save_npz(a, stored)
    save_npz(a, deflated, compress=True)
    monkeypatch.setenv(budget.ENV_VAR, str(a.X.nbytes // 2))
    assert is_mapped(load_animation(stored).X)
    with pytest.raises(InputError) as err:
        load_animation(deflated)
    _error(err, deflated, "would need")
    # a chunked bake of one frame at a time past the limit: refused, naming it
    monkeypatch.setenv(budget.ENV_VAR, str(int(budget.chunked_bake_bytes(500, 1)) - 1))
    with pytest.raises(InputError) as err:
        load_animation(stored)
    _error(err, stored, "a chunked bake of this memory-mapped animation would need")


# --------------------------------------------------------------------------------------
# harness.io.mapped


def _memmap(tmp_path: Path, mode: str = "r") -> tuple[np.ndarray, np.ndarray]:
    a = np.arange(3000 * 7, dtype=np.float64).reshape(3000, 7)
    np.save(tmp_path / "a.npy", a)
    return np.load(tmp_path / "a.npy", mmap_mode=mode), a


def test_mapping_of(tmp_path: Path) -> None:
    m, a = _memmap(tmp_path)
    assert isinstance(mapping_of(m), mmap.mmap)
    assert mapping_of(m[10:20]) is mapping_of(np.asarray(m)) is mapping_of(m)
    assert mapping_of(a) is None and mapping_of(np.array(m)) is None and not is_mapped(a)


def test_release_pages(tmp_path: Path) -> None:
    plain = np.arange(10.0)
    release_pages(plain, np.zeros((0, 3)))  # no-op
    np.testing.assert_array_equal(plain, np.arange(10.0))
    m, a = _memmap(tmp_path)
    assert m.sum() == a.sum()
    release_pages(m, m[5:])
    np.testing.assert_array_equal(m, a)  # the same bytes, faulted in again
    (tmp_path / "w").mkdir()
    w, _ = _memmap(tmp_path / "w", mode="r+")
    w[0, 0] = -1.0  # a write that dropping the pages could lose: left alone
    release_pages(w)
    assert w[0, 0] == -1.0


@pytest.mark.parametrize("mapped", [False, True])
def test_row_blocks(tmp_path: Path, mapped: bool) -> None:
    m, a = _memmap(tmp_path)
    src = m if mapped else a
    blocks = list(row_blocks(src, 700))
    assert [b.shape[0] for b in blocks] == [700] * 4 + [200]
    np.testing.assert_array_equal(np.concatenate(blocks), a)
    assert all(is_mapped(b) == mapped for b in blocks)
    with pytest.raises(ValueError):
        next(row_blocks(src, 0))


def test_source_checksum_mapped_equals_in_memory(tmp_path: Path) -> None:
    a = clip(T=40, n=2000)
    path = tmp_path / "c.npz"
    save_npz(a, path)
    X = load_npz(path).X
    assert is_mapped(X)
    mapped = AnimatedMesh(X=X, F=a.F, fps=a.fps, times=a.times, rest=a.rest, source="builtin:x")
    assert is_mapped(mapped.X)
    assert source_checksum(mapped) == source_checksum(a)


def test_animated_mesh_checks_blockwise() -> None:
    a = clip(T=30, n=40)
    X = a.X.copy()
    X[17, 3, 2] = np.nan
    X[20, 1, 0] = np.inf
    with pytest.raises(AnimationError, match=r"first at frame 17, vertex 3\)"):
        AnimatedMesh(X=X, F=a.F, fps=24.0, times=a.times, rest=a.rest)
    trusted = AnimatedMesh(X=a.X, F=a.F, fps=24.0, times=a.times, rest=a.rest)
    assert not trusted.positions_checked and "positions_checked" not in repr(trusted)
    view = np.ascontiguousarray(a.X)
    kept = AnimatedMesh(X=view, F=a.F, fps=24.0, times=a.times, rest=a.rest, positions_checked=True)
    assert kept.X.base is view or kept.X is view  # no copy


# --------------------------------------------------------------------------------------
# peak resident memory of a load, in fresh processes

WRITE = """
import sys
import numpy as np
from harness.io.npzwrite import npz_writer
path, T, n = sys.argv[1], int(sys.argv[2]), int(sys.argv[3])
i = np.arange(n)
base = np.stack([np.sin(i), np.cos(i), i / n], axis=1)
with npz_writer(path) as w:
    e = w.begin("positions", np.float64, (T, n, 3))
    for t0 in range(0, T, 8):
        k = min(8, T - t0)
        e.write(base[None] + np.arange(t0, t0 + k)[:, None, None] * 0.01)
    e.close()
    w.write("faces", np.stack([i[:-2], i[1:-1], i[2:]], axis=1).astype(np.int64))
    w.write("fps", np.array(24.0))
"""

LOAD = """
import json, re, sys
from pathlib import Path
import numpy as np
from harness.io.load import load_animation, source_checksum
from harness.io.mapped import is_mapped

def hwm():
    text = Path("/proc/self/status").read_text()
    return int(re.search(r"VmHWM:\\s+(\\d+)\\s*kB", text).group(1)) * 1024

baseline = hwm()
anim = load_animation(sys.argv[1])
digest = source_checksum(anim)
print(json.dumps({
    "baseline": baseline, "peak": hwm(), "mapped": is_mapped(anim.X),
    "shape": list(anim.X.shape), "nbytes": anim.X.nbytes, "digest": digest,
}))
"""


def _python(code: str, *args: str, env: dict[str, str] | None = None) -> str:
    run = subprocess.run(
        [sys.executable, "-c", textwrap.dedent(code), *args],
        cwd=ROOT,
        env={**os.environ, **(env or {})},
        capture_output=True,
        text=True,
        check=False,
    )
    assert run.returncode == 0, run.stderr
    return run.stdout


@pytest.mark.skipif(not Path("/proc/self/status").exists(), reason="needs /proc/self/status")
def test_peak_memory_does_not_grow_with_the_clip(tmp_path: Path) -> None:
    T, n = 200, 40_000  # 192 MB of positions
    nbytes = T * n * 3 * 8
    path = tmp_path / "big.npz"
    _python(WRITE, str(path), str(T), str(n))
    # a limit of half the positions: a mapped cache is not refused
    out = json.loads(_python(LOAD, str(path), env={budget.ENV_VAR: str(nbytes // 2)}))
    print(
        f"VmHWM baseline {out['baseline'] / 1e6:.1f} MB, peak {out['peak'] / 1e6:.1f} MB "
        f"(+{(out['peak'] - out['baseline']) / 1e6:.1f} MB) for {nbytes / 1e6:.0f} MB of "
        "positions"
    )
    assert out["mapped"] and out["shape"] == [T, n, 3] and out["nbytes"] == nbytes
    assert out["peak"] < out["baseline"] + nbytes / 3, out
