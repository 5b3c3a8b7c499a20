"""smear.parallel: the weights' blocks of frames on threads give the same bits as one
thread, and the thread count is read and checked as documented."""

from __future__ import annotations

import threading

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.io.load import load_animation
from harness.procedural import two_bone_cylinder
from smear import WeightOptions, compute_weights, parallel
from smear.ribbon import ribbon_weights
from smear.weights import displacement_weights, temporal_smoothing


@pytest.fixture(autouse=True)
def _default_threads(monkeypatch):
    import smear.weights

    monkeypatch.delenv(parallel.ENV, raising=False)
    # the small cases here would stay on one thread (below MIN_WORK): thread them anyway
    monkeypatch.setattr(parallel, "MIN_WORK", 0)
    monkeypatch.setattr(smear.weights, "MIN_WORK", 0)
    parallel.set_threads(None)
    yield
    parallel.set_threads(None)


def test_default_is_the_cpus_at_most_max(monkeypatch):
    monkeypatch.setattr(parallel, "_cpus", lambda: 64)
    assert parallel.threads() == parallel.MAX_THREADS
    monkeypatch.setattr(parallel, "_cpus", lambda: 1)
    assert parallel.threads() == 1


def test_environment_and_set_threads(monkeypatch):
    monkeypatch.setenv(parallel.ENV, "3")
    assert parallel.threads() == 3
    parallel.set_threads(2)  # set_threads wins over the environment
    assert parallel.threads() == 2
    parallel.set_threads(None)
    assert parallel.threads() == 3
    for bad in ("0", "-2", "two", "1.5"):
        monkeypatch.setenv(parallel.ENV, bad)
        with pytest.raises(ValueError, match="SMEAR_THREADS must be a positive integer"):
            parallel.threads()
    for bad in (0, -1, 1.5, True, "2"):
        with pytest.raises(ValueError, match="threads must be a positive integer"):
            parallel.set_threads(bad)  # type: ignore[arg-type]


def test_cli_threads_option_and_bad_environment(monkeypatch):
    runner = CliRunner()
    monkeypatch.setenv(parallel.ENV, "lots")
    res = runner.invoke(main, ["info", "builtin:capsule_bend"])
    assert res.exit_code == 2 and "SMEAR_THREADS must be a positive integer" in res.output
    res = runner.invoke(main, ["--threads", "0", "info", "builtin:capsule_bend"])
    assert res.exit_code == 2 and "--threads" in res.output
    res = runner.invoke(main, ["--threads", "2", "info", "builtin:capsule_bend"])
    assert res.exit_code == 0, res.output
    assert parallel.threads() == 2


def test_map_blocks_runs_every_block_once_on_threads():
    parallel.set_threads(3)
    seen: list[tuple[int, str]] = []
    lock = threading.Lock()

    def fn(s: int) -> None:
        with lock:
            seen.append((s, threading.current_thread().name))

    parallel.map_blocks(fn, range(0, 100, 10))
    assert sorted(s for s, _ in seen) == list(range(0, 100, 10))
    assert all(name.startswith("smear-blocks") for _, name in seen)
    seen.clear()
    parallel.set_threads(1)  # one thread: the caller's own
    parallel.map_blocks(fn, [0, 5])
    assert [s for s, _ in seen] == [0, 5]
    assert {name for _, name in seen} == {threading.current_thread().name}


def test_small_work_stays_on_the_callers_thread(monkeypatch):
    monkeypatch.setattr(parallel, "MIN_WORK", 1000)
    parallel.set_threads(4)
    names = set()
    parallel.map_blocks(lambda s: names.add(threading.current_thread().name), range(8), work=999)
    assert names == {threading.current_thread().name}
    parallel.map_blocks(lambda s: names.add(threading.current_thread().name), range(8), work=1000)
    assert any(n.startswith("smear-blocks") for n in names)


def test_map_blocks_raises_a_blocks_error():
    parallel.set_threads(2)

    def fn(s: int) -> None:
        if s == 3:
            raise RuntimeError("block 3")

    with pytest.raises(RuntimeError, match="block 3"):
        parallel.map_blocks(fn, range(6))


@pytest.fixture
def blocks(monkeypatch):
    """The number of blocks of each map_blocks call of the weights modules."""
    import smear.ribbon
    import smear.weights

    seen: list[int] = []

    def counting(fn, starts, **kw):
        starts = list(starts)
        seen.append(len(starts))
        parallel.map_blocks(fn, starts, **kw)

    monkeypatch.setattr(smear.ribbon, "map_blocks", counting)
    monkeypatch.setattr(smear.weights, "map_blocks", counting)
    return seen


def _each_thread_count(fn):
    out = {}
    for n in (1, 2, 3):
        parallel.set_threads(n)
        out[n] = fn()
    return out


def _assert_same_bits(results):
    first = results[1]
    for n, r in results.items():
        for a, b in zip(first, r, strict=True):
            np.testing.assert_array_equal(a, b, err_msg=f"{n} threads")


def test_plane_weights_dense_and_sparse_same_bits_on_threads(blocks):
    cyl = two_bone_cylinder(n_vertices=2_000, n_frames=40)
    sk, skin = cyl.skeleton, cyl.skin
    kw = dict(skin_indices=skin.indices, skin_weights=skin.weights, heads=sk.heads, tails=sk.tails)

    def dense():  # 2 bones: the dense path, in blocks of 2 frames
        return (displacement_weights(cyl.X, **kw, chunk_bytes=8 * 2_000 * 2 * 2),)

    results = _each_thread_count(dense)
    assert np.abs(results[1][0]).max() > 0.5
    assert blocks == []  # its products are BLAS's, on BLAS's own threads
    _assert_same_bits(results)

    def sparse():  # many bones, one each: the pairs path (gathered once, or per block)
        rng = np.random.default_rng(1)
        T, n, B = 30, 600, 12
        heads = rng.normal(size=(T, B, 3)).cumsum(axis=0) * 0.1
        tails = heads + rng.normal(size=(1, B, 3))
        idx = rng.integers(0, B, size=(n, 1))
        X = heads[:, idx[:, 0]] + rng.normal(size=(1, n, 3))
        w = np.ones((n, 1))
        a = displacement_weights(X, skin_indices=idx, skin_weights=w, heads=heads, tails=tails)
        b = displacement_weights(
            X, skin_indices=idx, skin_weights=w, heads=heads, tails=tails, chunk_bytes=64
        )
        return a, b

    results = _each_thread_count(sparse)
    # per thread count: gathered once, in a block per thread (for the centroids, then the
    # weights), then a block per frame
    assert blocks == [1, 1, 30, 30, 2, 2, 30, 30, 3, 3, 30, 30]
    np.testing.assert_array_equal(results[1][0], results[1][1])  # blocks or not
    _assert_same_bits(results)


def test_ribbon_and_smoothing_same_bits_on_threads(blocks):
    cyl = two_bone_cylinder(n_vertices=3_000, n_frames=60)
    sk, skin = cyl.skeleton, cyl.skin

    def run():
        r = ribbon_weights(
            cyl.X,
            skin_indices=skin.indices,
            skin_weights=skin.weights,
            heads=sk.heads,
            tails=sk.tails,
            parents=sk.parents,
            chunk_bytes=1 << 16,  # many blocks of frames
        )
        return r, temporal_smoothing(r, k=2), temporal_smoothing(r, k=7)

    results = _each_thread_count(run)
    assert np.abs(results[1][0]).max() > 0.5
    ribbon_blocks = blocks[0::3]
    assert ribbon_blocks[0] > 3 and len(set(ribbon_blocks)) == 1  # the same blocks each time
    assert blocks[1::3] == [1, 2, 3]  # smoothing: a block of frames per thread
    _assert_same_bits(results)


def test_compute_weights_same_bits_on_threads():
    anim = load_animation("builtin:capsule_bend")  # the procedural two-bone character
    assert anim.skeleton is not None
    for method in ("plane", "ribbon"):

        def run(method=method):
            w = compute_weights(anim, WeightOptions(method=method))
            return w.delta_hat, w.delta_bar

        _assert_same_bits(_each_thread_count(run))


def test_batch_workers_get_one_thread(monkeypatch):
    from harness.workflows.batch import _single_threaded_children

    monkeypatch.setenv(parallel.ENV, "4")
    with _single_threaded_children():
        assert parallel.threads() == 1  # what a spawned worker reads
    assert parallel.threads() == 4
