"""harness.io.npzcache: exact NPZ round trips and clear errors on bad caches."""

from __future__ import annotations

import dataclasses
import logging
import pickle
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.errors import InputError
from harness.io.npzcache import SKELETON_KEYS, load_npz, save_npz
from smear.animation import AnimatedMesh, Skeleton, SkinWeights

T, N = 4, 8


def box() -> tuple[np.ndarray, np.ndarray]:
    """A closed box made of 8 vertices and 12 triangles, elongated along y."""
    V = np.array(
        [[x, y, z] for z in (0.0, 1.0) for y in (0.0, 3.0) for x in (0.0, 1.0)], dtype=np.float64
    )
    F = np.array(
        [
            [0, 2, 3], [0, 3, 1], [4, 5, 7], [4, 7, 6], [0, 1, 5], [0, 5, 4],
            [2, 6, 7], [2, 7, 3], [1, 3, 7], [1, 7, 5], [0, 4, 6], [0, 6, 2],
        ],
        dtype=np.int64,
    )  # fmt: skip
    return V, F


def unskinned() -> AnimatedMesh:
    rng = np.random.default_rng(1)
    V, F = box()
    X = V[None] + rng.normal(scale=0.1, size=(T, N, 3))
    return AnimatedMesh(
        X=X,
        F=F,
        fps=30.0,
        times=np.array([0.5, 0.5 + 1 / 30, 0.5 + 2 / 30, 0.6]),
        rest=V,
        part_ids=np.array([0, 0, 0, 0, 1, 1, 1, 1]),
        part_names=("bottom", "top"),
        part_skinned=(False, True),
        attributes={
            "TEXCOORD_0": rng.random((N, 2)).astype(np.float32),
            "_ID": np.arange(N, dtype=np.int32),
        },
        source="builtin:box",
        clip="wobble",
        clips=("wobble", "idle"),
    )


def skinned() -> AnimatedMesh:
    """Two bones along y; the upper bone rotates about z by a growing angle."""
    V, F = box()
    heads = np.zeros((T, 2, 3))
    heads[:, 1] = [0.0, 1.5, 0.0]
    tails = np.zeros((T, 2, 3))
    world = np.tile(np.eye(4), (T, 2, 1, 1))
    world[:, 1, :3, 3] = heads[:, 1]
    X = np.empty((T, N, 3))
    for t in range(T):
        a = 0.2 * t
        R = np.array([[np.cos(a), -np.sin(a), 0], [np.sin(a), np.cos(a), 0], [0, 0, 1]])
        world[t, 1, :3, :3] = R
        tails[t, 0] = heads[t, 1]
        tails[t, 1] = heads[t, 1] + R @ [0.0, 1.5, 0.0]
        upper = (V - heads[t, 1]) @ R.T + heads[t, 1]
        X[t] = np.where(V[:, 1:2] > 1.5, upper, V)
    upper = V[:, 1] > 1.5
    idx = np.stack([upper.astype(np.int64), np.zeros(N, np.int64)], axis=1)
    w = np.stack([np.full(N, 0.75), np.full(N, 0.25)], axis=1)
    w[~upper] = [1.0, 0.0]
    return AnimatedMesh(
        X=X,
        F=F,
        fps=24.0,
        times=np.arange(T) / 24.0,
        rest=V,
        skeleton=Skeleton(("root", "upper"), np.array([-1, 0]), heads, tails, world),
        skin=SkinWeights(idx, w),
        source="builtin:bend",
    )


def assert_same(a: Any, b: Any, where: str) -> None:
    if isinstance(a, np.ndarray):
        assert isinstance(b, np.ndarray), where
        assert a.dtype == b.dtype, f"{where}: {a.dtype} vs {b.dtype}"
        np.testing.assert_array_equal(a, b, err_msg=where)
    elif dataclasses.is_dataclass(a):
        assert type(a) is type(b), where
        for f in dataclasses.fields(a):
            if not f.compare:  # e.g. positions_checked: how X was checked, not what it is
                continue
            assert_same(getattr(a, f.name), getattr(b, f.name), f"{where}.{f.name}")
    elif hasattr(a, "keys"):
        assert list(a.keys()) == list(b.keys()), where
        for k in a:
            assert_same(a[k], b[k], f"{where}[{k!r}]")
    else:
        assert type(a) is type(b) and a == b, f"{where}: {a!r} vs {b!r}"


@pytest.mark.parametrize("make", [unskinned, skinned])
@pytest.mark.parametrize("compress", [False, True])
def test_round_trip_exact(tmp_path: Path, make, compress: bool) -> None:
    anim = make()
    path = tmp_path / "cache.npz"
    save_npz(anim, path, compress=compress)
    back = load_npz(path)
    assert back.source == str(path)
    assert_same(dataclasses.replace(back, source=anim.source), anim, "anim")
    assert list(tmp_path.iterdir()) == [path]  # no temporary file left behind


def test_saved_keys_and_dtypes(tmp_path: Path) -> None:
    save_npz(skinned(), tmp_path / "c.npz")
    with np.load(tmp_path / "c.npz", allow_pickle=False) as z:
        got = {k: (z[k].dtype.kind, z[k].shape) for k in z.files}
        np.testing.assert_array_equal(z["frames"], np.arange(T))
    assert got["positions"] == ("f", (T, N, 3)) and got["faces"] == ("i", (12, 3))
    assert got["joint_world"] == ("f", (T, 2, 4, 4))
    assert got["joint_names"][0] == "U" and got["fps"] == ("f", ())
    assert set(SKELETON_KEYS) <= set(got)


def test_save_keeps_path_without_npz_suffix(tmp_path: Path) -> None:
    path = tmp_path / "cache.bin"
    save_npz(unskinned(), path)
    assert path.exists() and not (tmp_path / "cache.bin.npz").exists()
    assert load_npz(path).n_frames == T


def test_save_refuses_object_attribute(tmp_path: Path) -> None:
    anim = dataclasses.replace(
        unskinned(), attributes={"names": np.array(list("abcdefgh"), dtype=object)}
    )
    with pytest.raises(ValueError, match="'names' holds Python objects"):
        save_npz(anim, tmp_path / "c.npz")
    assert list(tmp_path.iterdir()) == []


def test_minimal_cache_defaults(tmp_path: Path) -> None:
    V, F = box()
    X = V[None] + np.arange(3)[:, None, None]
    np.savez(tmp_path / "m.npz", positions=X.astype(np.float32), faces=F.astype(np.int32))
    anim = load_npz(tmp_path / "m.npz")
    assert anim.fps == 24.0
    np.testing.assert_array_equal(anim.times, np.arange(3) / 24.0)
    np.testing.assert_array_equal(anim.rest, X[0])
    assert anim.X.dtype == np.float64 and anim.F.dtype == np.int64
    assert anim.skeleton is None and anim.part_names == ("part0",)


def test_frames_give_times_when_times_absent(tmp_path: Path) -> None:
    V, F = box()
    X = np.stack([V, V + 1])
    np.savez(tmp_path / "m.npz", positions=X, faces=F, fps=12.0, frames=np.array([10, 11]))
    np.testing.assert_array_equal(load_npz(tmp_path / "m.npz").times, [10 / 12, 11 / 12])


def test_unknown_keys_warn(tmp_path: Path, caplog: pytest.LogCaptureFixture) -> None:
    V, F = box()
    np.savez(tmp_path / "m.npz", positions=np.stack([V, V]), faces=F, colour=np.zeros(3), zz=1)
    with caplog.at_level(logging.WARNING, logger="harness.io.npzcache"):
        anim = load_npz(tmp_path / "m.npz")
    assert anim.n_frames == 2
    (rec,) = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert str(tmp_path / "m.npz") in rec.getMessage()
    assert "unknown keys: colour, zz" in rec.getMessage()


def test_skin_weights_renormalised_with_warning(
    tmp_path: Path, caplog: pytest.LogCaptureFixture
) -> None:
    arrays = _saved(skinned(), tmp_path)
    w = arrays["skin_weights"].copy()
    w[[1, 4, 6]] *= 2.0  # three rows summing to 2
    w[2] = 0.0  # an uninfluenced vertex stays at 0
    arrays["skin_weights"] = w
    path = _write(tmp_path, arrays)
    with caplog.at_level(logging.WARNING, logger="harness.io.npzcache"):
        anim = load_npz(path)
    assert anim.skin is not None
    sums = anim.skin.weights.sum(axis=1)
    np.testing.assert_allclose(np.delete(sums, 2), 1.0, rtol=0, atol=1e-15)
    assert sums[2] == 0.0
    np.testing.assert_array_equal(anim.skin.weights[0], w[0])  # untouched rows stay exact
    (rec,) = [r for r in caplog.records if r.levelno == logging.WARNING]
    assert str(path) in rec.getMessage() and "of 3 vertices" in rec.getMessage()


# --- bad caches -------------------------------------------------------------------------


def _saved(anim: AnimatedMesh, tmp_path: Path) -> dict[str, np.ndarray]:
    """The arrays :func:`save_npz` writes for ``anim``."""
    save_npz(anim, tmp_path / "src.npz")
    with np.load(tmp_path / "src.npz", allow_pickle=False) as z:
        return {k: z[k] for k in z.files}


def _write(tmp_path: Path, arrays: dict[str, Any]) -> Path:
    path = tmp_path / "bad.npz"
    np.savez(path, **arrays)
    return path


def _check(err: pytest.ExceptionInfo[InputError], path: Path, problem: str) -> None:
    assert err.value.path == str(path)
    assert str(err.value).startswith(f"{path}: ")
    assert problem in err.value.problem, err.value.problem


def _edit(tmp_path: Path, make, changes: dict[str, Any]) -> dict[str, Any]:
    arrays = _saved(make(), tmp_path)
    for k, v in changes.items():
        if v is None:
            del arrays[k]
        else:
            arrays[k] = v(arrays[k]) if callable(v) else v
    return arrays


def _nan_at_2_5(X: np.ndarray) -> np.ndarray:
    X = X.copy()
    X[2, 5, 1] = np.nan
    return X


BAD_CONTENTS = {
    "no-positions": (unskinned, {"positions": None}, "missing required key 'positions'"),
    "no-faces": (unskinned, {"faces": None}, "missing required key 'faces'"),
    "positions-2d": (
        unskinned,
        {"positions": lambda X: X[..., :2], "rest": None},
        "'positions' has shape (4, 8, 2), expected (?,?,3)",
    ),
    "positions-str": (unskinned, {"positions": np.array(["a", "b"])}, "expected floats"),
    "one-frame": (
        unskinned,
        {"positions": lambda X: X[:1], "times": None, "frames": None},
        "1 frame(s); smear frames need at least 2",
    ),
    "nan": (
        unskinned,
        {"positions": _nan_at_2_5},
        "1 NaN or infinite values (first at index (2, 5, 1))",
    ),
    "faces-float": (unskinned, {"faces": lambda F: F.astype(float)}, "expected integers"),
    "faces-4": (unskinned, {"faces": np.zeros((3, 4), np.int64)}, "'faces' has shape (3, 4)"),
    "faces-range": (unskinned, {"faces": lambda F: F + 1}, "'faces' has values in [1, 8]"),
    "no-triangles": (unskinned, {"faces": np.zeros((0, 3), np.int64)}, "holds no triangles"),
    "fps": (unskinned, {"fps": np.array(-1.0)}, "'fps' must be one positive number"),
    "times-shape": (unskinned, {"times": np.zeros(3)}, "'times' has shape (3,), expected (4)"),
    "frames-shape": (unskinned, {"frames": np.zeros(3, np.int64)}, "'frames' has shape (3,)"),
    "rest-shape": (unskinned, {"rest": np.zeros((7, 3))}, "'rest' has shape (7, 3)"),
    "part-ids": (unskinned, {"part_ids": np.full(N, 2)}, "'part_ids' has values in [2, 2]"),
    "part-names": (unskinned, {"part_names": np.array([1, 2])}, "'part_names' has dtype"),
    "part-skinned-shape": (
        unskinned,
        {"part_skinned": np.array([True])},
        "'part_skinned' has shape (1,), expected (2)",
    ),
    "part-skinned-float": (
        unskinned,
        {"part_skinned": np.array([0.5, 1.0])},
        "'part_skinned' must hold booleans, got dtype float64",
    ),
    "part-skinned-int": (
        unskinned,
        {"part_skinned": np.array([0, 2])},
        "'part_skinned' must hold booleans",
    ),
    "attr-rows": (unskinned, {"attr__ID": np.zeros(3)}, "'attr__ID' has shape (3,)"),
    "partial-skeleton": (
        skinned,
        {"skin_weights": None, "bone_tails": None},
        "incomplete skeleton: has joint_names, joint_parents, bone_heads, skin_indices "
        "but lacks bone_tails, skin_weights",
    ),
    "world-alone": (unskinned, {"joint_world": np.zeros((T, 1, 4, 4))}, "'joint_world' is present"),
    "heads-shape": (
        skinned,
        {"bone_heads": np.zeros((T, 3, 3))},
        "'bone_heads' has shape (4, 3, 3)",
    ),
    "world-shape": (skinned, {"joint_world": np.zeros((T, 2, 3, 4))}, "'joint_world' has shape"),
    "parents": (
        skinned,
        {"joint_parents": np.array([-1, 2])},
        "'joint_parents' has values in [-1, 2]",
    ),
    "skin-index": (
        skinned,
        {"skin_indices": lambda i: i + 1},
        "'skin_indices' has values in [1, 2]",
    ),
    "skin-shape": (skinned, {"skin_weights": np.zeros((N, 3))}, "'skin_weights' has shape (8, 3)"),
    "skin-negative": (skinned, {"skin_weights": lambda w: w - 0.5}, "negative values"),
    "skin-nan": (skinned, {"skin_weights": lambda w: w * np.nan}, "NaN or infinite"),
    "no-joints": (
        skinned,
        {"joint_names": np.array([], dtype=str), "joint_parents": np.zeros(0, np.int64)},
        "'joint_names' is empty",
    ),
}


@pytest.mark.parametrize(("make", "changes", "problem"), BAD_CONTENTS.values(), ids=BAD_CONTENTS)
def test_bad_contents(tmp_path: Path, make, changes, problem: str) -> None:
    path = _write(tmp_path, _edit(tmp_path, make, changes))
    with pytest.raises(InputError) as err:
        load_npz(path)
    _check(err, path, problem)


def test_missing_file(tmp_path: Path) -> None:
    with pytest.raises(InputError) as err:
        load_npz(tmp_path / "nope.npz")
    _check(err, tmp_path / "nope.npz", "no such file")


@pytest.mark.parametrize("compress", [False, True])
def test_truncated_archive(tmp_path: Path, compress: bool) -> None:
    path = tmp_path / "c.npz"
    save_npz(skinned(), path, compress=compress)
    data = path.read_bytes()
    for cut in (len(data) // 2, len(data) - 30, 10):
        path.write_bytes(data[:cut])
        with pytest.raises(InputError) as err:
            load_npz(path)
        _check(err, path, "not a readable .npz archive")


@pytest.mark.parametrize("compress", [False, True])
def test_corrupt_member(tmp_path: Path, compress: bool) -> None:
    """Bytes flipped inside the positions array: caught by the zip CRC (or zlib)."""
    path = tmp_path / "c.npz"
    save_npz(skinned(), path, compress=compress)
    data = bytearray(path.read_bytes())
    start = data.index(b"positions.npy") + len("positions.npy") + 200
    data[start : start + 16] = bytes(16)
    path.write_bytes(bytes(data))
    with pytest.raises(InputError) as err:
        load_npz(path)
    _check(err, path, "corrupt or truncated archive (key 'positions'")


@pytest.mark.parametrize(
    ("content", "problem"),
    [
        (b"", "not a readable .npz archive"),
        (b"hello, world", "not a readable .npz archive"),
        (pickle.dumps({"positions": 1}), "not a readable .npz archive"),
    ],
    ids=["empty", "text", "pickle"],
)
def test_not_an_archive(tmp_path: Path, content: bytes, problem: str) -> None:
    path = tmp_path / "c.npz"
    path.write_bytes(content)
    with pytest.raises(InputError) as err:
        load_npz(path)
    _check(err, path, problem)


def test_npy_file(tmp_path: Path) -> None:
    path = tmp_path / "c.npz"
    with open(path, "wb") as fh:
        np.save(fh, np.zeros((2, 3, 3)))
    with pytest.raises(InputError) as err:
        load_npz(path)
    _check(err, path, "single .npy array, not an .npz archive")


def test_pickled_member_refused(tmp_path: Path) -> None:
    V, F = box()
    path = _write(
        tmp_path, {"positions": np.stack([V, V]), "faces": F, "evil": np.array([{}], dtype=object)}
    )
    with pytest.raises(InputError) as err:
        load_npz(path)
    _check(err, path, "key 'evil' holds pickled Python objects")
