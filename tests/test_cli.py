"""The command line: info, bake (PLY, NPZ, manifest), demo, bench, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.io.load import load_animation, parse_frame_range, select_frames
from harness.io.npzcache import save_npz
from harness.io.ply import read_ply
from harness.procedural import capsule_translate

REPO = Path(__file__).resolve().parents[1]


def _run(args: list[str]) -> tuple[int, str, str]:
    r = CliRunner().invoke(main, args, catch_exceptions=False)
    return r.exit_code, r.stdout, r.stderr


def test_info_builtin():
    code, out, _ = _run(["info", "builtin:capsule_bend"])
    assert code == 0
    assert "frames    48 at 24 fps" in out
    assert "bones     2" in out and "vertices  1474" in out


def test_bake_writes_ply_npz_manifest(tmp_path):
    out_dir = tmp_path / "out"
    style = REPO / "experiments" / "styles" / "noise_past.toml"
    code, out, _ = _run(
        [
            "bake",
            "builtin:capsule_translate",
            "--out",
            str(out_dir),
            "--frames",
            "0:10",
            "--style",
            str(style),
            "--smoothing",
            "1",
        ]
    )
    assert code == 0, out
    assert "baked 10 frames" in out
    anim = select_frames(load_animation("builtin:capsule_translate"), 0, 10)
    plys = sorted((out_dir / "frames").glob("frame_*.ply"))
    assert len(plys) == 10
    with np.load(out_dir / "smear.npz") as npz:
        data = dict(npz)
    assert data["positions"].shape == (10, anim.n_vertices, 3)
    np.testing.assert_array_equal(data["faces"], anim.F)
    assert data["weights"].shape == data["beta"].shape == (10, anim.n_vertices)
    assert (data["beta"] <= 0).all()  # clamped to the past
    V, F, props = read_ply(plys[3])
    np.testing.assert_array_equal(F, anim.F)  # the input's connectivity
    np.testing.assert_allclose(V, data["positions"][3])
    np.testing.assert_allclose(props["beta"], data["beta"][3], atol=1e-6)
    np.testing.assert_allclose(props["delta"], data["weights"][3], atol=1e-6)
    m = json.loads((out_dir / "manifest.json").read_text())
    assert m["input"]["frames"] == 10 and len(m["input"]["sha256"]) == 64
    assert m["style"]["name"] == "noise-past" and m["style"]["weights"]["smoothing"] == 1
    assert {"weights", "stylize_stretch", "write", "load"} <= set(m["timings_s"])
    assert m["versions"]["numpy"] == np.__version__


def test_bake_npz_input_and_no_ply(tmp_path):
    anim = capsule_translate(n_frames=6)
    src = tmp_path / "anim.npz"
    save_npz(anim, src)
    code, out, _ = _run(["bake", str(src), "--out", str(tmp_path / "o"), "--no-ply", "--naive"])
    assert code == 0, out
    assert not (tmp_path / "o" / "frames").exists()
    m = json.loads((tmp_path / "o" / "manifest.json").read_text())
    assert m["style"]["weights"]["method"] == "naive"


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["info", "missing.glb"], "missing.glb: "),
        (["info", "builtin:teapot"], "unknown built-in"),
        (["bake", "data.xyz", "--out", "o"], "data.xyz: no such file or folder"),
        (
            ["bake", "builtin:thrown", "--out", "o", "--clip", "Run"],
            "built-in animations have no clips",
        ),
        (["bake", "builtin:thrown", "--out", "o", "--frames", "3:4"], "at least 2 needed"),
        (["bake", "builtin:thrown", "--out", "o", "--style", "nope.toml"], "style file not found"),
    ],
)
def test_bad_input_gives_one_clear_line(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    code, _, err = _run(args)
    assert code == 2
    assert message in err
    assert "Traceback" not in err


def test_bad_frame_range_option(tmp_path):
    code, _, err = _run(["bake", "builtin:thrown", "--out", str(tmp_path), "--frames", "x"])
    assert code == 2 and "frame range" in err


def test_frame_range_parsing():
    assert parse_frame_range("2:10") == (2, 10)
    assert parse_frame_range(":5") == (None, 5)
    assert parse_frame_range("3:") == (3, None)
    with pytest.raises(ValueError):
        parse_frame_range("7")


def test_fps_relabels_caches(tmp_path):
    anim = capsule_translate(n_frames=4)
    save_npz(anim, tmp_path / "a.npz")
    assert load_animation(tmp_path / "a.npz", fps=12).fps == 12
    with pytest.raises(InputError, match="fps must be positive"):
        load_animation(tmp_path / "a.npz", fps=-1)
    with pytest.raises(InputError, match="only glTF files have animation clips"):
        load_animation(tmp_path / "a.npz", clip="x")


def test_demo_quick(tmp_path):
    code, out, _ = _run(["demo", "--quick", "--out", str(tmp_path)])
    assert code == 0
    assert "demo: 6 bakes" in out
    for name in ("capsule_bend", "capsule_translate", "thrown"):
        assert (tmp_path / name / "ours" / "smear.npz").is_file()
        assert (tmp_path / name / "ours" / "manifest.json").is_file()
        assert (tmp_path / name / "comparison.png").is_file()
    assert (tmp_path / "thrown" / "turntable.mp4").is_file()
    assert len(list((tmp_path / "thrown" / "turntable").glob("view_*.png"))) == 4
    assert (tmp_path / "capsule_bend" / "ours" / "sequence.mp4").is_file()


def test_bench_quick(tmp_path):
    js = tmp_path / "bench.json"
    code, out, _ = _run(["bench", "--quick", "--json", str(js), "--assets", str(tmp_path)])
    assert code == 0
    assert "cylinder" in out and "knight_spin" in out and "skipped" in out
    rows = json.loads(js.read_text())["results"]
    cyl = [r for r in rows if r["case"] == "cylinder"]
    assert cyl and all(r["weights_ms_per_frame"] > 0 for r in cyl)
    assert all(0 < r["peak_over_positions"] < 10 for r in cyl)


def test_compare_grid(tmp_path):
    bakes = []
    for flag in ([], ["--naive"]):
        d = tmp_path / ("naive" if flag else "ours")
        code, out, _ = _run(
            ["bake", "builtin:thrown", "--frames", "0:6", "--no-ply", "--out", str(d), *flag]
        )
        assert code == 0, out
        bakes.append(str(d))
    png = tmp_path / "grid.png"
    code, out, _ = _run(
        [
            "compare",
            "builtin:thrown",
            *bakes,
            "--frame",
            "3",
            "--labels",
            "original,ours,naive",
            "--res",
            "32",
            "--spp",
            "2",
            "--out",
            str(png),
        ]
    )
    assert code == 0, out
    from harness.render.images import read_image

    img = read_image(png)
    assert img.shape[1] > 3 * 32 and img.shape[0] > 32  # three panels and a label row
    code, _, err = _run(["compare", "builtin:thrown", "--labels", "a,b", "--out", str(png)])
    assert code == 2 and "2 labels for 1 sources" in err
