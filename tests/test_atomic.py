"""Atomic outputs: staged folders, atomic files, the output lock, leftovers of killed runs,
and bad output paths ending in one clear line."""

from __future__ import annotations

import errno
import json
import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

import harness.workflows.bake as bake_module
from harness.cli import main
from harness.errors import InputError
from harness.io.atomic import (
    OutputLockedError,
    atomic_path,
    check_output_file,
    cleanup_leftovers,
    lock_path,
    output_lock,
    staged_output,
    write_text,
)
from harness.io.load import load_animation
from harness.workflows.bake import bake

REPO = Path(__file__).resolve().parents[1]


@pytest.fixture(scope="module")
def anim():
    return load_animation("builtin:thrown", frames=(0, 6))


def _dead_pid() -> int:
    """The pid of a process that has ended (and been reaped)."""
    proc = subprocess.Popen([sys.executable, "-c", "pass"])
    proc.wait()
    return proc.pid


def _snapshot(folder: Path) -> dict[str, bytes]:
    return {
        str(p.relative_to(folder)): p.read_bytes() for p in sorted(folder.rglob("*")) if p.is_file()
    }


def _hidden(folder: Path) -> list[str]:
    """Temporary or lock entries in and beside ``folder``."""
    found = [p.name for p in folder.parent.iterdir() if p.name.startswith(f".{folder.name}.")]
    if folder.is_dir():
        found += [str(p.relative_to(folder)) for p in folder.rglob(".*")]
    return found


def _run(args: list[str]) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, args)
    return r.exit_code, r.stdout, r.stderr


# ----------------------------------------------------------------------------- bake


def test_failed_rebake_keeps_the_previous_bake(tmp_path, anim, monkeypatch):
    out = tmp_path / "bake"
    bake(anim, out)
    before = _snapshot(out)
    assert len([k for k in before if k.startswith("frames/")]) == 6

    import harness.io.ply as ply_module

    real = os.writev
    calls = {"n": 0}

    def failing_writev(fd, buffers):
        # frames 1.. are one writev each (frame 0 goes through write_ply): the 3rd call is
        # frame_0003.ply; half a file, then a full disk
        calls["n"] += 1
        if calls["n"] == 3:
            os.write(fd, b"ply\nformat binary_lit")
            path = os.readlink(f"/proc/self/fd/{fd}")
            raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC), path)
        return real(fd, buffers)

    monkeypatch.setattr(ply_module.os, "writev", failing_writev)
    with pytest.raises(InputError) as err:
        bake(anim, out, style=None)
    assert str(err.value).startswith(f"{out}: no space left on device")
    assert "frames/frame_0003.ply" in str(err.value)  # the file, by its public name
    assert _snapshot(out) == before  # untouched: manifest, npz and all six frames
    assert _hidden(out) == []  # no staging folder, no lock left


def test_failed_first_bake_leaves_no_folder(tmp_path, anim, monkeypatch):
    def boom(*args, **kwargs):
        raise RuntimeError("writer crashed")

    monkeypatch.setattr(bake_module, "write_ply_sequence", boom)
    out = tmp_path / "fresh"
    with pytest.raises(RuntimeError, match="writer crashed"):
        bake(anim, out)
    assert not out.exists()
    assert list(tmp_path.iterdir()) == []


def test_rebake_replaces_own_entries_and_keeps_others(tmp_path, anim):
    out = tmp_path / "bake"
    bake(anim, out)
    (out / "render").mkdir()
    (out / "render" / "manifest.json").write_text("{}")
    (out / "notes.txt").write_text("mine")
    bake(anim, out, write_frames=False)  # --no-ply: the old frames must go
    assert not (out / "frames").exists()
    assert (out / "render" / "manifest.json").read_text() == "{}"
    assert (out / "notes.txt").read_text() == "mine"
    assert json.loads((out / "manifest.json").read_text())["outputs"] == ["smear.npz"]
    assert _hidden(out) == []


def test_render_refuses_incomplete_and_foreign_folders(tmp_path, anim):
    from harness.render.job import open_source, run_render
    from harness.render.scene import SceneSpec

    out = tmp_path / "bake"
    bake(anim, out, write_frames=False)
    src = open_source(out)
    with pytest.raises(InputError, match="holds the output of `smear bake`"):
        run_render(src, out, scene=SceneSpec())  # would mix EXRs into the bake
    (out / "manifest.json").unlink()  # as a bake killed half-way through publishing
    with pytest.raises(InputError, match="incomplete bake folder"):
        open_source(out)


def test_failed_rerender_keeps_the_previous_render(tmp_path, monkeypatch):
    import harness.render.job as job

    out = tmp_path / "render"
    args = ["render", "builtin:thrown", "--out", str(out), "--res", "16", "--spp", "1"]
    args += ["--frames", "0:2", "--no-denoise"]
    code, stdout, stderr = _run(args)
    assert code == 0, stdout + stderr
    before = _snapshot(out)
    assert {"frames/frame_0000.exr", "frames/frame_0001.png", "sequence.mp4"} <= set(before)

    def full_disk(*a, **k):
        raise OSError(errno.ENOSPC, os.strerror(errno.ENOSPC))

    monkeypatch.setattr(job, "write_videos", full_disk)  # every frame rendered, then ENOSPC
    code, _, stderr = _run([*args, "--spp", "2"])
    assert code == 2
    assert _one_error_line(stderr, str(out)).endswith("no space left on device")
    assert _snapshot(out) == before  # the old frames, video and manifest, untouched
    assert _hidden(out) == []


# ----------------------------------------------------------------------------- files


def test_atomic_path_keeps_the_old_file_on_failure(tmp_path):
    target = tmp_path / "grid.png"
    target.write_bytes(b"old")
    with pytest.raises(ValueError), atomic_path(target) as tmp:
        assert tmp.suffix == ".png" and tmp.parent == tmp_path and tmp.name.startswith(".")
        tmp.write_bytes(b"half")
        raise ValueError("encoder failed")
    assert target.read_bytes() == b"old"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.png"]
    write_text(target, "new")
    assert target.read_text() == "new"
    assert sorted(p.name for p in tmp_path.iterdir()) == ["grid.png"]


def test_staged_output_publishes_markers_last_and_removes_stale_owned(tmp_path):
    out = tmp_path / "o"
    with staged_output(out, owned=("a", "b", "manifest.json")) as stage:
        assert stage.parent == tmp_path and not out.exists()  # a hidden sibling
        for name in ("a", "b", "manifest.json"):
            (stage / name).write_text("1")
    with staged_output(out, owned=("a", "b", "manifest.json")) as stage:
        assert stage.parent == out  # inside the existing folder (same file system)
        (stage / "a").write_text("2")
        (stage / "manifest.json").write_text("2")
    assert sorted(p.name for p in out.iterdir()) == ["a", "manifest.json"]
    assert (out / "a").read_text() == "2"


# ----------------------------------------------------------------------------- lock


_HOLD = """
import sys, time
from harness.io.atomic import output_lock
with output_lock(sys.argv[1], command="test holder"):
    print("locked", flush=True)
    time.sleep(60)
"""


def test_log_lines_name_published_paths(tmp_path, caplog):
    """A path inside the staging folder is logged as the path it is published as."""
    import logging

    out = tmp_path / "out"
    log = logging.getLogger("harness.test_atomic")
    with caplog.at_level(logging.INFO), staged_output(out) as stage:
        log.info("wrote mp4 %s: 12 frames", stage / "thrown" / "turntable.mp4")
        log.info("no path here: %d", 3)
        (stage / "manifest.json").write_text("{}")
    assert out.is_dir()
    assert caplog.messages == [
        f"wrote mp4 {out / 'thrown' / 'turntable.mp4'}: 12 frames",
        "no path here: 3",
    ]
    assert ".smear-stage" not in caplog.text and ".tmp-" not in caplog.text
    # the filter is gone once the folder is published
    handlers = logging.getLogger().handlers + logging.getLogger("harness").handlers
    assert caplog.handler in handlers
    assert not [f for h in handlers for f in h.filters if type(f).__name__ == "_PublicPaths"]


def test_lock_refuses_a_second_run(tmp_path, anim):
    out = tmp_path / "bake"
    holder = subprocess.Popen(
        [sys.executable, "-c", _HOLD, str(out)], stdout=subprocess.PIPE, text=True, cwd=REPO
    )
    try:
        assert holder.stdout is not None and holder.stdout.readline().strip() == "locked"
        with pytest.raises(OutputLockedError) as err:
            bake(anim, out)
        msg = str(err.value)
        assert msg.startswith(f"{out}: in use by another smear run")
        assert f"pid {holder.pid}" in msg and "test holder" in msg
        code, _, stderr = _run(["bake", "builtin:thrown", "--frames", "0:4", "--out", str(out)])
        assert code == 2
        assert stderr.strip().count("\n") == 0 and f"pid {holder.pid}" in stderr
        assert not out.exists()  # the refused runs wrote nothing
    finally:
        holder.kill()
        holder.wait()
        if holder.stdout is not None:
            holder.stdout.close()
    bake(anim, out)  # the lock of a killed run is taken over
    assert (out / "manifest.json").is_file()
    assert not lock_path(out).exists()  # released


def test_stale_lock_of_a_dead_pid_is_taken_over(tmp_path, anim):
    out = tmp_path / "bake"
    lock = lock_path(out)
    lock.write_text(json.dumps({"pid": _dead_pid(), "command": "bake"}))
    bake(anim, out)
    assert (out / "manifest.json").is_file() and not lock.exists()
    # a whole bake of the input was written, not an empty or partial folder
    assert json.loads((out / "manifest.json").read_text())["input"]["frames"] == anim.n_frames
    with np.load(out / "smear.npz") as z:
        assert z["positions"].shape == anim.X.shape
        np.testing.assert_array_equal(z["faces"], anim.F)
    assert len(list((out / "frames").glob("frame_*.ply"))) == anim.n_frames


def test_lock_is_reentrant_in_one_process(tmp_path):
    with output_lock(tmp_path / "x") as a, output_lock(tmp_path / "x") as b:
        assert a == b and a.exists()
    assert not a.exists()


# ----------------------------------------------------------------------------- leftovers


def test_leftovers_of_killed_runs_are_cleaned(tmp_path, anim):
    out = tmp_path / "bake"
    bake(anim, out)
    dead = _dead_pid()
    junk = [
        tmp_path / f".bake.tmp-{dead}-abc123",  # a staging sibling of a first run
        out / f".smear-stage.tmp-{dead}-abc123",  # a staging folder of a re-run
        out / "frames" / f".frame_0001.tmp-{dead}-0a1b2c.ply",  # a half file
        out / f".frames.old-{dead}",  # an old folder being replaced
        out / "manifest.json.tmp",  # another writer's temporary file
    ]
    for j in junk:
        if j.suffix in (".ply", ".tmp"):
            j.write_bytes(b"partial")
        else:
            j.mkdir()
            (j / "frame_0000.ply").write_bytes(b"partial")
    keep = [out / "notes.tmp", out / f".frame.tmp-{os.getpid()}-abc.ply"]  # user's; alive
    for k in keep:
        k.write_bytes(b"keep")
    removed = cleanup_leftovers(out)
    assert sorted(map(str, removed)) == sorted(map(str, junk))
    assert all(not j.exists() for j in junk) and all(k.exists() for k in keep)
    junk[0].mkdir()  # the next bake cleans on its own
    bake(anim, out)
    assert not junk[0].exists()


def test_interrupted_publish_is_finished_by_the_next_run(tmp_path):
    out = tmp_path / "o"
    with staged_output(out, owned=("data", "manifest.json")) as stage:
        (stage / "data").write_text("old")
        (stage / "manifest.json").write_text("old")
    # a re-run killed while publishing: its staging folder holds the journal
    stage = out / f".smear-stage.tmp-{_dead_pid()}-abcdef"
    stage.mkdir()
    (stage / "manifest.json").write_text("new")
    (stage / ".smear-commit.json").write_text(json.dumps({"remove": [], "last": ["manifest.json"]}))
    (out / "data").write_text("new")  # already moved in before the kill
    (out / "manifest.json").unlink()
    cleanup_leftovers(out)
    assert (out / "manifest.json").read_text() == "new"
    assert sorted(p.name for p in out.iterdir()) == ["data", "manifest.json"]


# ----------------------------------------------------------------------------- bad paths


def _one_error_line(stderr: str, path: str) -> str:
    lines = stderr.strip().splitlines()
    assert len(lines) == 1, stderr
    assert lines[0].startswith(f"error: {path}: "), stderr
    assert "Traceback" not in stderr
    return lines[0]


@pytest.mark.parametrize(
    ("make_out", "problem"),
    [
        (lambda d: d / "plain.txt" / "out", "plain.txt is a file, not a folder"),
        (lambda d: d / "plain.txt", "exists and is not a folder"),
        (lambda d: Path("/proc/smear-out"), "cannot write under /proc"),
        (lambda d: Path("/sys/smear/out"), "cannot write under /sys"),
    ],
)
@pytest.mark.parametrize("command", ["bake", "render", "run", "demo"])
def test_bad_out_paths_end_in_one_line(tmp_path, make_out, problem, command):
    (tmp_path / "plain.txt").write_text("a file")
    out = str(make_out(tmp_path))
    cfg = tmp_path / "run.toml"
    cfg.write_text('[[inputs]]\nsource = "builtin:thrown"\n')
    args = {
        "bake": ["bake", "builtin:thrown", "--frames", "0:4", "--out", out],
        "render": ["render", "builtin:thrown", "--out", out],
        "run": ["run", str(cfg), "--out", out],
        "demo": ["demo", "--quick", "--out", out],
    }[command]
    code, _, stderr = _run(args)
    assert code == 2
    assert problem in _one_error_line(stderr, out)
    assert (tmp_path / "plain.txt").read_text() == "a file"


@pytest.mark.parametrize(
    ("name", "problem"),
    [
        ("grid.jpg", "unknown image extension '.jpg' (use .png or .exr)"),
        ("grid", "no image extension (use .png or .exr)"),
        ("plain.txt/grid.png", "plain.txt is a file, not a folder"),
    ],
)
def test_compare_refuses_bad_out_before_rendering(tmp_path, name, problem, monkeypatch):
    import harness.render.mitsuba_backend as backend

    def no_render(*args, **kwargs):
        raise AssertionError("a renderer was built before the output was checked")

    monkeypatch.setattr(backend.MitsubaRenderer, "__init__", no_render)
    (tmp_path / "plain.txt").write_text("a file")
    out = str(tmp_path / name)
    code, _, stderr = _run(["compare", "builtin:thrown", "--out", out])
    assert code == 2  # refused before any rendering (no renderer was built)
    assert problem in _one_error_line(stderr, out)


def test_check_output_file_refuses_a_folder(tmp_path):
    with pytest.raises(InputError, match="is a folder, not a file"):
        check_output_file(tmp_path, suffixes=(".png",))


def test_write_grid_is_atomic(tmp_path):
    from harness.render.compare import write_grid
    from harness.render.images import linear_to_srgb, read_image

    img = np.zeros((4, 6, 4), dtype=np.float32)
    img[..., 0] = np.linspace(0.0, 1.0, 6, dtype=np.float32)  # a ramp, to see it read back
    img[..., 3] = 1.0
    (tmp_path / "sub").mkdir()
    (tmp_path / "sub" / f".g.tmp-{_dead_pid()}-abc123.png").write_bytes(b"half")  # killed
    png = write_grid(tmp_path / "sub" / "g.png", img)
    exr = write_grid(tmp_path / "sub" / "g.exr", img)
    assert png.is_file() and exr.is_file()
    assert sorted(p.name for p in (tmp_path / "sub").iterdir()) == ["g.exr", "g.png"]
    np.testing.assert_array_equal(read_image(exr), img)  # EXR: the pixels as given
    back = read_image(png)  # PNG: 8-bit sRGB
    assert back.shape == img.shape
    assert np.abs(linear_to_srgb(back) - linear_to_srgb(img)).max() <= 0.5 / 255 + 1e-6
