"""One clip shared among workers (``smear bake --workers N`` / ``--scheduler ADDR``): the
same files, byte for byte, as the serial bake; refusals; errors; ``--chunk-frames auto``."""

from __future__ import annotations

import itertools
import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.budget import (
    CHUNK_BYTES_PER_VERTEX_FRAME,
    HALO_BYTES_PER_VERTEX_FRAME,
    chunk_frames_for,
    chunked_bake_bytes,
)
from harness.cli import main
from harness.errors import InputError
from harness.io.npzcache import load_npz, save_npz
from harness.procedural import two_bone_cylinder
from harness.styles import parse_style
from harness.workflows import bake_workers
from harness.workflows.bake import bake
from harness.workflows.bake_workers import _worker_input, split_frames

FRAME_LOCAL = {
    "ops": [
        {"op": "speed", "alpha": 2.0, "normalize": True},
        {"op": "noise", "scale": 0.2, "weight": 2.0},
        {"op": "clamp", "keep": "past"},
    ]
}


@pytest.fixture(scope="module")
def anim():
    return two_bone_cylinder(n_vertices=1_500, n_frames=17)


def _files(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name != "manifest.json"  # timings differ
    }


def test_split_frames_covers_the_clip() -> None:
    assert split_frames(17, 2) == [(0, 8), (8, 17)] or split_frames(17, 2) == [(0, 9), (9, 17)]
    for T, r in ((17, 1), (17, 3), (5, 8), (2, 2), (100, 7)):
        parts = split_frames(T, r)
        assert parts[0][0] == 0 and parts[-1][1] == T and len(parts) == min(r, T)
        assert all(a < b for a, b in parts)
        assert all(p[1] == q[0] for p, q in itertools.pairwise(parts))
        sizes = [b - a for a, b in parts]
        assert max(sizes) - min(sizes) <= 1


def _custom_spec():
    """A style with a custom function (the example plug-in): it needs the whole clip."""
    from harness.styles import load_style

    return load_style(Path(__file__).parents[1] / "experiments/styles/custom_pulse.toml")


STEPPED = {"ops": [{"op": "speed", "alpha": 1.0}, {"op": "stepped", "every": 3, "offset": 1}]}


@pytest.mark.slow
@pytest.mark.parametrize("style", [None, FRAME_LOCAL, {"weights": {"method": "ribbon"}}, STEPPED])
def test_workers_write_the_serial_bakes_bytes(anim, tmp_path: Path, style) -> None:
    spec = None if style is None else parse_style(style, source="t.toml")
    bake(anim, tmp_path / "serial", style=spec)
    ref = _files(tmp_path / "serial")
    for workers, chunk in ((2, 3), (3, 1)):
        out = tmp_path / f"w{workers}"
        res = bake(anim, out, style=spec, workers=workers, chunk_frames=chunk)
        assert _files(out) == ref, (workers, chunk)
        assert not (out / ".parts").exists() and not (out / ".input.npz").exists()
        m = json.loads((out / "manifest.json").read_text())
        w = json.loads((tmp_path / "serial" / "manifest.json").read_text())
        assert m["stats"] == w["stats"]
        assert m["workers"]["workers"] == workers
        assert m["workers"]["ranges"] == [list(r) for r in split_frames(anim.n_frames, workers)]
        assert len(m["workers"]["peak_rss_bytes"]) == workers
        np.testing.assert_array_equal(res.result.positions, np.load(out / "smear.npz")["positions"])


def test_dask_cluster_writes_the_serial_bakes_bytes(anim, tmp_path: Path) -> None:
    distributed = pytest.importorskip("distributed")
    spec = parse_style(FRAME_LOCAL, source="t.toml")
    bake(anim, tmp_path / "serial", style=spec, write_frames=False)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        distributed.Client(cluster) as client,
    ):
        bake(anim, tmp_path / "dask", style=spec, write_frames=False, scheduler=client)
    assert _files(tmp_path / "dask") == _files(tmp_path / "serial")
    m = json.loads((tmp_path / "dask" / "manifest.json").read_text())
    assert m["workers"]["workers"] == 2 and m["workers"]["scheduler"]


def test_styles_that_need_the_whole_clip_are_refused(anim, tmp_path: Path) -> None:
    for style, why in (
        ("custom", "custom is not frame-local"),
        ({"ops": [{"op": "multiples", "copies": 2}]}, "draws multiples"),
        ({"weights": {"camera_space": True}}, "camera space"),
    ):
        spec = _custom_spec() if style == "custom" else parse_style(style, source="s.toml")
        with pytest.raises(InputError, match="cannot be shared among workers") as err:
            bake(anim, tmp_path / "o", style=spec, workers=2)
        assert why in str(err.value) and str(err.value).startswith(spec.source + ": ")
        assert not (tmp_path / "o").exists()
    for bad in (0, -1, True, 1.5):
        with pytest.raises(ValueError, match="workers"):
            bake(anim, tmp_path / "o", workers=bad)  # type: ignore[arg-type]


def test_a_failing_range_keeps_the_earlier_bake(anim, tmp_path: Path, monkeypatch) -> None:
    distributed = pytest.importorskip("distributed")
    out = tmp_path / "o"
    bake(anim, out)
    before = _files(out)
    real = bake_workers.bake_range

    def failing(job):
        if job.start > 0:
            raise InputError(job.source, "the disk is on fire")
        return real(job)

    monkeypatch.setattr(bake_workers, "bake_range", failing)
    with (
        distributed.LocalCluster(
            n_workers=2, threads_per_worker=1, processes=False, dashboard_address=None
        ) as cluster,
        pytest.raises(InputError, match="the disk is on fire"),
    ):
        bake(anim, out, scheduler=cluster)
    assert _files(out) == before
    assert not [p for p in tmp_path.iterdir() if p.name != "o"]  # no staging folder left


def test_workers_map_an_npz_input_instead_of_copying_it(anim, tmp_path: Path) -> None:
    src = tmp_path / "in.npz"
    save_npz(anim, src)
    mapped = load_npz(src)
    assert _worker_input(mapped, tmp_path) == str(src.resolve())
    assert not (tmp_path / ".input.npz").exists()
    # an input in memory (or frames of a cache) is written for the workers
    assert _worker_input(anim, tmp_path) == str((tmp_path / ".input.npz").resolve())
    back = load_npz(tmp_path / ".input.npz")
    np.testing.assert_array_equal(back.X, anim.X)


def test_chunk_frames_for_the_budget() -> None:
    n, halo = 100_000, 3
    per_frame = n * CHUNK_BYTES_PER_VERTEX_FRAME
    fixed = chunked_bake_bytes(n, 0, halo=halo)
    assert fixed == n * 2 * (halo + 2) * HALO_BYTES_PER_VERTEX_FRAME
    assert chunked_bake_bytes(n, 7, halo=halo) == fixed + 7 * per_frame
    limit = int(fixed + 50 * per_frame)
    assert chunk_frames_for(n, halo=halo, limit=limit) == 50
    # two processes share the budget; an input in memory takes its share first
    assert chunk_frames_for(n, halo=halo, processes=2, limit=2 * limit) == 50
    assert chunk_frames_for(n, halo=halo, resident=int(20 * per_frame), limit=limit) == 30
    assert chunk_frames_for(n, halo=halo, limit=1) == 1  # never below one frame


def test_auto_chunks_when_the_clip_does_not_fit(anim, tmp_path: Path, monkeypatch) -> None:
    bake(anim, tmp_path / "whole")
    m = json.loads((tmp_path / "whole" / "manifest.json").read_text())
    assert "options" not in m  # the whole clip: no chunk_frames
    # a budget below the whole bake's estimate (17 x 1500 x 120 B = 3 MB)
    monkeypatch.setenv("SMEAR_MAX_MEMORY", "2MB")
    bake(anim, tmp_path / "auto")
    m = json.loads((tmp_path / "auto" / "manifest.json").read_text())
    assert m["options"]["chunk_frames"] >= 1
    assert m["options"]["chunk_frames_from"].startswith("auto: ")
    assert _files(tmp_path / "auto") == _files(tmp_path / "whole")


@pytest.mark.slow
def test_cli_workers(tmp_path: Path) -> None:
    for name, extra in (("s", []), ("w", ["--workers", "2", "--chunk-frames", "5"])):
        res = CliRunner().invoke(
            main, ["bake", "builtin:capsule_bend", "--out", str(tmp_path / name), *extra]
        )
        assert res.exit_code == 0, res.output
    assert _files(tmp_path / "s") == _files(tmp_path / "w")
    m = json.loads((tmp_path / "w" / "manifest.json").read_text())
    assert m["options"]["workers"] == 2 and m["workers"]["processes"] == 2
    for bad in ("0", "x", "1.5"):
        res = CliRunner().invoke(
            main,
            ["bake", "builtin:capsule_bend", "--out", str(tmp_path / "b"), "--chunk-frames", bad],
        )
        assert res.exit_code == 2 and "--chunk-frames" in res.output


def test_auto_chunks_a_large_frame_local_bake(anim, tmp_path: Path, monkeypatch) -> None:
    """Past AUTO_CHUNK_ABOVE a frame-local style bakes in chunks of AUTO_CHUNK_FRAMES even
    when the whole clip fits; a style that needs the whole clip, and camera space, bake
    whole."""
    from harness.workflows import bake as bake_module

    monkeypatch.setattr(bake_module, "AUTO_CHUNK_ABOVE", 1000)
    monkeypatch.setattr(bake_module, "AUTO_CHUNK_FRAMES", 4)
    bake(anim, tmp_path / "auto")
    m = json.loads((tmp_path / "auto" / "manifest.json").read_text())
    assert m["options"]["chunk_frames"] == 4
    assert "of a frame-local style" in m["options"]["chunk_frames_from"]
    bake(anim, tmp_path / "custom", style=_custom_spec())
    assert "options" not in json.loads((tmp_path / "custom" / "manifest.json").read_text())
    monkeypatch.setenv("SMEAR_MAX_MEMORY", "1MB")  # camera space: whole, never refused
    cam = parse_style({"weights": {"camera_space": True}}, source="c.toml")
    bake(anim, tmp_path / "cam", style=cam)
    m = json.loads((tmp_path / "cam" / "manifest.json").read_text())
    assert "chunk_frames" not in m["options"] and m["options"]["camera_space"]


def test_a_range_job_crosses_processes(tmp_path: Path) -> None:
    """What a worker gets pickles (spawned processes and Dask workers unpickle it), and
    the errors it raises come back as the same InputError."""
    import pickle

    from harness.workflows.bake_workers import RangeJob

    spec = parse_style(FRAME_LOCAL, source="t.toml")
    job = RangeJob(
        input_path="in.npz",
        source="builtin:cylinder",
        fps=24.0,
        times=np.arange(5) / 24.0,
        out_dir=str(tmp_path),
        npz_path=str(tmp_path / "smear.npz"),
        specs={"positions": (100, 120, 24)},
        start=0,
        stop=5,
        chunk=2,
        spec=spec,
        scale=1.5,
        peak_speed=None,
        write_frames=True,
        binary=True,
    )
    back = pickle.loads(pickle.dumps(job))
    assert back.spec == spec and back.specs == job.specs
    np.testing.assert_array_equal(back.times, job.times)
    err = pickle.loads(pickle.dumps(InputError("a.npz", "bad frames")))
    assert isinstance(err, InputError) and (err.path, err.problem) == ("a.npz", "bad frames")


def test_a_cache_past_the_budget_bakes_mapped_by_chunks(tmp_path: Path) -> None:
    """`smear --max-memory` below what a whole bake of an uncompressed cache needs: the
    cache is mapped (not refused), `auto` bakes it a chunk at a time, and the files are
    those of a bake with memory to spare (and of two workers sharing it)."""
    anim = two_bone_cylinder(n_vertices=1_500, n_frames=60)
    src = tmp_path / "in.npz"
    save_npz(anim, src)
    runner = CliRunner()
    res = runner.invoke(main, ["bake", str(src), "--out", str(tmp_path / "free")])
    assert res.exit_code == 0, res.output
    # a whole bake: 60 x 1490 x 120 B = 10.7 MB; the loader's 16-frame window 2.9 MB
    for name, extra in (("tight", []), ("tight2", ["--workers", "2"])):
        res = runner.invoke(
            main, ["--max-memory", "2MB", "bake", str(src), "--out", str(tmp_path / name), *extra]
        )
        assert res.exit_code == 0, res.output
        m = json.loads((tmp_path / name / "manifest.json").read_text())
        assert 1 <= m["options"]["chunk_frames"] < 10  # fewer than auto's 10: the budget
        assert "fits 2 MB" in m["options"]["chunk_frames_from"]
        assert _files(tmp_path / name) == _files(tmp_path / "free")
    # the same clip in memory (a compressed cache is read) is refused at that budget
    save_npz(anim, tmp_path / "z.npz", compress=True)
    res = runner.invoke(
        main, ["--max-memory", "2MB", "bake", str(tmp_path / "z.npz"), "--out", str(tmp_path / "z")]
    )
    assert res.exit_code == 2 and "would need" in res.output


def test_too_many_local_workers_are_refused_before_any_starts(
    anim, tmp_path: Path, monkeypatch, caplog
) -> None:
    from harness.workflows import bake as bake_module

    with pytest.raises(InputError, match="at most 64 local processes"):
        bake(anim, tmp_path / "o", workers=65)
    monkeypatch.setenv("SMEAR_MAX_MEMORY", "3MB")  # 1490 vertices x 550 B a worker
    with pytest.raises(InputError, match=r"8 workers would need .* even a frame at a time"):
        bake(anim, tmp_path / "o", workers=8)
    assert not (tmp_path / "o").exists()
    monkeypatch.delenv("SMEAR_MAX_MEMORY")
    monkeypatch.setattr(bake_module.os, "cpu_count", lambda: 1)
    with caplog.at_level("WARNING"):
        bake(anim, tmp_path / "o", workers=2, chunk_frames=9)
    assert "more workers (2) than cores (1)" in caplog.text


@pytest.mark.slow
def test_dask_worker_processes_write_the_serial_bakes_bytes(anim, tmp_path: Path) -> None:
    """A Dask cluster of separate processes (the jobs pickled, the input and the output
    read and written through the file system, as on a cluster)."""
    distributed = pytest.importorskip("distributed")
    bake(anim, tmp_path / "serial")
    with distributed.LocalCluster(
        n_workers=2, threads_per_worker=1, processes=True, dashboard_address=None
    ) as cluster:
        bake(anim, tmp_path / "dask", scheduler=cluster.scheduler_address)
    assert _files(tmp_path / "dask") == _files(tmp_path / "serial")
    m = json.loads((tmp_path / "dask" / "manifest.json").read_text())
    assert m["workers"]["processes"] == 2


@pytest.mark.slow
@pytest.mark.assets
def test_knight_shared_among_workers(tmp_path: Path) -> None:
    """The Knight (41 bones, several skinned meshes and rigid props), ribbon weights and
    a pruned plane: two workers write the serial bake's files."""
    from harness.io.assets import knight_path
    from harness.io.load import load_animation

    path = knight_path()
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path})")
    anim = load_animation(path, clip="2H_Melee_Attack_Spin")
    last = anim.skeleton.joint_names[-1]
    for name, style in (
        ("ribbon", {"weights": {"method": "ribbon"}}),
        ("pruned", {"weights": {"prune": [last]}, **FRAME_LOCAL}),
    ):
        spec = parse_style(style, source=f"{name}.toml")
        bake(anim, tmp_path / f"{name}_serial", style=spec)
        bake(anim, tmp_path / f"{name}_w2", style=spec, workers=2, chunk_frames=7)
        assert _files(tmp_path / f"{name}_w2") == _files(tmp_path / f"{name}_serial"), name
