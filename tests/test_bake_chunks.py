"""Bakes that stretch and write their frames a chunk at a time (``--chunk-frames``): the
same files, byte for byte, as the whole clip at once, with less memory."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from budgets import peak_mb
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.procedural import two_bone_cylinder
from harness.styles import parse_style
from harness.workflows import bake as bake_module
from harness.workflows.bake import bake

STYLES = {
    # frame-local styles: weights and styles computed a chunk at a time too
    "identity": None,
    "frame_local": {
        "ops": [
            {"op": "speed", "alpha": 2.0, "normalize": True},
            {"op": "noise", "scale": 0.2, "weight": 2.0},
            {"op": "clamp", "keep": "past"},
        ]
    },
    "ribbon_k3": {"weights": {"method": "ribbon", "smoothing": 3}},
    "naive_forward": {"weights": {"method": "naive", "velocity": "forward"}},
    # the others: weights of the whole clip, frames stretched and written by chunks
    # held frames (stepped timing) and a long stretch: far vertices leave the window
    "stepped_long": {"ops": [{"op": "scale", "length": 3.0}, {"op": "stepped", "every": 3}]},
    "effects": {"ops": [{"op": "multiples", "copies": 3}, {"op": "lines", "count": 20}]},
    "effects_alone": {"elongate": False, "ops": [{"op": "multiples", "copies": 2}]},
}


@pytest.fixture(scope="module")
def anim():
    return two_bone_cylinder(n_vertices=1_500, n_frames=17)


def _files(folder: Path) -> dict[str, bytes]:
    skip = {"manifest.json"}  # timings differ
    return {
        str(p.relative_to(folder)): p.read_bytes()
        for p in sorted(folder.rglob("*"))
        if p.is_file() and p.name not in skip
    }


@pytest.mark.parametrize("style", list(STYLES))
def test_chunked_bake_writes_the_same_bytes(anim, tmp_path: Path, style: str) -> None:
    spec = None if STYLES[style] is None else parse_style(STYLES[style], source=f"t:{style}")
    whole = bake(anim, tmp_path / "whole", style=spec)
    ref = _files(tmp_path / "whole")
    assert "smear.npz" in ref and sum(k.startswith("frames/") for k in ref) == anim.n_frames
    for chunk in (1, 4, anim.n_frames, anim.n_frames + 5):  # one frame, uneven, all, more
        out = tmp_path / f"c{chunk}"
        res = bake(anim, out, style=spec, chunk_frames=chunk)
        got = _files(out)
        assert sorted(got) == sorted(ref), chunk
        for name, data in ref.items():
            assert got[name] == data, (chunk, name)
        # the result's positions: a read-only map of smear.npz, the whole bake's numbers
        assert isinstance(res.result.positions, np.memmap)
        np.testing.assert_array_equal(res.result.positions, whole.result.positions)
        # delta_hat is let go once written (read back from the file); per output frame,
        # the weights are the whole bake's (a chunked bake's rows are per output frame
        # already, with stepped timing too: its result's frames are the identity)
        assert isinstance(res.result.delta_hat, np.memmap)
        for name in ("delta_hat", "delta_bar"):
            got_rows = getattr(res.result, name)[res.result.frames]
            want = getattr(whole.result, name)[whole.result.frames]
            np.testing.assert_array_equal(got_rows, want, err_msg=name)
        np.testing.assert_array_equal(res.result.beta, whole.result.beta)
        assert res.files == whole.files
        m = json.loads((out / "manifest.json").read_text())
        w = json.loads((tmp_path / "whole" / "manifest.json").read_text())
        assert m["stats"] == w["stats"] and m["outputs"] == w["outputs"]
        assert m["options"]["chunk_frames"] == chunk


def test_ascii_and_no_ply_chunks(anim, tmp_path: Path) -> None:
    bake(anim, tmp_path / "a", binary=False)
    bake(anim, tmp_path / "b", binary=False, chunk_frames=5)
    assert _files(tmp_path / "a") == _files(tmp_path / "b")
    bake(anim, tmp_path / "c", write_frames=False, chunk_frames=3)
    assert not (tmp_path / "c" / "frames").exists()
    npz = (tmp_path / "c" / "smear.npz").read_bytes()
    assert npz == (tmp_path / "a" / "smear.npz").read_bytes()


def test_chunks_hold_less_memory(tmp_path: Path) -> None:
    anim = two_bone_cylinder(n_vertices=3_000, n_frames=60)
    positions_mb = anim.X.nbytes / 1e6
    with peak_mb() as whole:
        bake(anim, tmp_path / "w", write_frames=False)
    with peak_mb() as chunked:
        bake(anim, tmp_path / "c", write_frames=False, chunk_frames=4)
    # the whole clip's smeared positions (one positions array) are never allocated
    assert chunked.mb < whole.mb - 0.8 * positions_mb, (chunked.mb, whole.mb, positions_mb)


def test_camera_space_and_bad_sizes_are_refused(anim, tmp_path: Path) -> None:
    spec = parse_style({"weights": {"camera_space": True}}, source="cam.toml")
    with pytest.raises(InputError, match="camera space"):
        bake(anim, tmp_path / "cam", style=spec, chunk_frames=4)
    assert not (tmp_path / "cam").exists()
    for bad in (0, -3, True, 2.0):
        with pytest.raises(ValueError, match="chunk_frames"):
            bake(anim, tmp_path / "bad", chunk_frames=bad)  # type: ignore[arg-type]
    res = CliRunner().invoke(
        main, ["bake", "builtin:capsule_bend", "--out", str(tmp_path / "x"), "--chunk-frames", "0"]
    )
    assert res.exit_code == 2 and "--chunk-frames" in res.output


FAILURES = {
    # a chunk's stretch fails (its third call)
    "stretch": ("stretch_frames", 3, RuntimeError("disk on fire"), "disk on fire"),
    # a PLY file cannot be written half-way through (the second chunk's files): the
    # error names the file
    "ply": (
        "write_ply_sequence",
        2,
        InputError("frames/frame_0002.ply", "cannot write vertex property 'delta'"),
        r"frame_0002\.ply: cannot write",
    ),
}


@pytest.mark.parametrize("what", list(FAILURES))
def test_a_failing_chunk_keeps_the_earlier_bake(
    anim, tmp_path: Path, monkeypatch, what: str
) -> None:
    """The failure is the bake's, no later chunk is worked on, the earlier bake is kept and
    no writer thread is left running."""
    import threading

    name, at, error, message = FAILURES[what]
    out = tmp_path / "o"
    bake(anim, out)
    before = _files(out)
    calls = {"n": 0}
    real = getattr(bake_module, name)

    def failing(*args, **kwargs):
        calls["n"] += 1
        if calls["n"] == at:
            raise error
        return real(*args, **kwargs)

    monkeypatch.setattr(bake_module, name, failing)
    with pytest.raises(type(error), match=message):
        bake(anim, out, chunk_frames=2)
    assert calls["n"] == at
    assert _files(out) == before  # the earlier bake is untouched
    assert not [t for t in threading.enumerate() if t.name.startswith("bake-")]


def test_cli_chunk_frames_bakes_the_same_files(tmp_path: Path) -> None:
    for name, extra in (("w", []), ("c", ["--chunk-frames", "3"])):
        res = CliRunner().invoke(
            main, ["bake", "builtin:capsule_bend", "--out", str(tmp_path / name), *extra]
        )
        assert res.exit_code == 0, res.output
    assert _files(tmp_path / "w") == _files(tmp_path / "c")


def test_chunked_bake_exports_the_same_files(anim, tmp_path: Path) -> None:
    # the exporters read the result's positions: a map of smear.npz in a chunked bake
    bake(anim, tmp_path / "w", write_frames=False, export=("pc2", "gltf"))
    bake(anim, tmp_path / "c", write_frames=False, export=("pc2", "gltf"), chunk_frames=6)
    w, c = _files(tmp_path / "w"), _files(tmp_path / "c")
    exported = sorted(k for k in w if k.startswith("export/"))
    assert len(exported) == 3  # .pc2, its .obj, .glb
    assert sorted(c) == sorted(w) and all(c[k] == w[k] for k in w)


@pytest.mark.parametrize("style", ["identity", "frame_local", "ribbon_k3"])
def test_frame_local_styles_never_hold_the_whole_clips_weights(
    anim, tmp_path: Path, style: str, monkeypatch
) -> None:
    """A frame-local style's chunked bake computes its weights by chunks (smear.chunks):
    the whole clip's weights are never computed, and the files are the whole bake's."""
    spec = None if STYLES[style] is None else parse_style(STYLES[style], source=f"t:{style}")
    bake(anim, tmp_path / "whole", style=spec)

    def whole_clip(*args, **kwargs):
        raise AssertionError("compute_weights on the whole clip")

    monkeypatch.setattr(bake_module, "compute_weights", whole_clip)
    res = bake(anim, tmp_path / "c3", style=spec, chunk_frames=3)
    assert _files(tmp_path / "c3") == _files(tmp_path / "whole")
    assert not list((tmp_path / "c3").glob(".*.rows"))  # the raw row files are gone
    for name in ("delta_bar", "beta", "delta_hat"):
        assert isinstance(getattr(res.result, name), np.memmap), name
    w = json.loads((tmp_path / "whole" / "manifest.json").read_text())
    m = json.loads((tmp_path / "c3" / "manifest.json").read_text())
    assert m["stats"] == w["stats"]
