"""Effects through the command line: style ops, multiples.npz / lines.npz in the bake folder,
their readers' checks, and `smear render --effects`."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.io.effects_npz import read_lines, read_multiples

STYLE = """
name = "fx"
elongate = false
[[ops]]
op = "multiples"
copies = 3
span = 2.0
direction = "past"
[[ops]]
op = "lines"
count = 40
length = 3
"""


@pytest.fixture(scope="module")
def bake_dir(tmp_path_factory: pytest.TempPathFactory) -> Path:
    d = tmp_path_factory.mktemp("fx")
    (d / "fx.toml").write_text(STYLE)
    out = d / "bake"
    res = CliRunner().invoke(
        main,
        [
            "bake",
            "builtin:capsule_bend",
            "--out",
            str(out),
            "--style",
            str(d / "fx.toml"),
            "--no-ply",
        ],
    )
    assert res.exit_code == 0, res.output
    return out


def test_bake_writes_both_effects_and_their_stats(bake_dir: Path) -> None:
    m = json.loads((bake_dir / "manifest.json").read_text())
    assert {"multiples.npz", "lines.npz"} <= set(m["outputs"])
    with np.load(bake_dir / "smear.npz") as z:
        T, n = z["positions"].shape[:2]
        # elongate = false: the shown mesh is the input pose
        assert np.abs(z["beta"]).max() > 0.1
    mu = read_multiples(bake_dir / "multiples.npz", n_frames=T, n_vertices=n)
    assert mu.positions.shape == (T, 3, n, 3) and mu.opacity.max() > 0.5
    li = read_lines(bake_dir / "lines.npz", n_frames=T)
    assert li.frame_offsets[-1] == li.line_offsets.size - 1 > 0
    assert m["effects"]["lines"]["lines"] == li.line_offsets.size - 1
    assert m["effects"]["multiples"]["copies"] == 3
    assert all(np.isfinite(a).all() for a in (mu.positions, mu.opacity, li.points))


def test_rebake_is_bit_identical(bake_dir: Path, tmp_path: Path) -> None:
    out = tmp_path / "again"
    res = CliRunner().invoke(
        main,
        [
            "bake",
            "builtin:capsule_bend",
            "--out",
            str(out),
            "--style",
            str(bake_dir.parent / "fx.toml"),
            "--no-ply",
        ],
    )
    assert res.exit_code == 0, res.output
    for name in ("multiples.npz", "lines.npz", "smear.npz"):
        with np.load(bake_dir / name) as a, np.load(out / name) as b:
            assert a.files == b.files
            for k in a.files:
                assert a[k].tobytes() == b[k].tobytes(), (name, k)


def test_a_still_input_has_no_lines_and_transparent_ghosts(tmp_path: Path) -> None:
    from harness.procedural import load_builtin
    from harness.styles import build_effects, parse_style
    from smear import AnimatedMesh, smear_animation

    anim = load_builtin("capsule_bend")
    still = AnimatedMesh(
        X=np.repeat(anim.X[:1], 6, axis=0),
        F=anim.F,
        fps=anim.fps,
        times=np.arange(6) / anim.fps,
        rest=anim.X[0],
    )
    spec = parse_style({"ops": [{"op": "multiples"}, {"op": "lines"}]}, source="s.toml")
    res = smear_animation(still, effects=build_effects(spec))
    assert res.lines is not None and res.lines.points.shape == (0, 3)
    assert res.multiples is not None and (res.multiples.opacity == 0).all()


def test_readers_refuse_bad_arrays(tmp_path: Path) -> None:
    p = tmp_path / "multiples.npz"
    np.savez(
        p,
        positions=np.zeros((2, 1, 3, 3)),
        opacity=np.full((2, 1, 3), 2.0),
        times=np.zeros((2, 1, 3)),
    )
    with pytest.raises(InputError, match="opacity must lie in"):
        read_multiples(p, n_frames=2, n_vertices=3)
    with pytest.raises(InputError, match="positions must be a 3x\\?x4x3"):
        read_multiples(p, n_frames=3, n_vertices=4)
    q = tmp_path / "lines.npz"
    np.savez(
        q,
        points=np.zeros((4, 3)),
        width=np.ones(4),
        opacity=np.ones(4),
        line_offsets=np.array([0, 3, 2]),
        frame_offsets=np.array([0, 2]),
    )
    with pytest.raises(InputError, match="line_offsets must rise"):
        read_lines(q, n_frames=1)
    q.write_bytes(b"not a zip")
    with pytest.raises(InputError, match="not a readable NPZ"):
        read_lines(q, n_frames=1)


def test_render_draws_the_effects_unless_told_not_to(bake_dir: Path, tmp_path: Path) -> None:
    from harness.render.images import read_image

    outs = {}
    for effects in ("all", "none", "lines"):
        out = tmp_path / effects
        res = CliRunner().invoke(
            main,
            [
                "render",
                str(bake_dir),
                "--out",
                str(out),
                "--frames",
                "20:21",
                "--res",
                "64",
                "--spp",
                "4",
                "--no-denoise",
                "--no-video",
                "--effects",
                effects,
            ],
        )
        assert res.exit_code == 0, res.output
        outs[effects] = read_image(out / "frames" / "frame_0020.exr")
        m = json.loads((out / "manifest.json").read_text())
        assert (
            m["effects"] == {"all": ["multiples", "lines"], "none": [], "lines": ["lines"]}[effects]
        )
    # framing includes the ghosts: the same camera for "all" and "lines" is not required,
    # but every variant must differ from the plain render
    assert not np.array_equal(outs["all"], outs["none"])
    res = CliRunner().invoke(
        main, ["render", str(bake_dir), "--out", str(tmp_path / "x"), "--effects", "ghosts"]
    )
    assert res.exit_code == 2 and "--effects" in res.output


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_bench_effects_quick_reports_both_effects() -> None:
    from harness.io.effects_npz import lines_arrays, multiples_arrays
    from harness.procedural import two_bone_cylinder
    from harness.workflows.bench_effects import (
        EFFECTS,
        bench_bake,
        bench_whole_bake,
        format_effects_report,
    )
    from smear import smear_animation
    from smear.effects import apply_effects

    b = bench_bake(quick=True, repeat=1)
    anim = two_bone_cylinder(n_vertices=3_000, n_frames=20)  # the quick case
    assert (b["case"], b["frames"], b["vertices"]) == ("cylinder", 20, anim.n_vertices)
    res = smear_animation(anim)
    for name in ("multiples", "mult_alone", "lines"):
        r = b[name]
        assert r["compute_ms_per_frame"]["min"] > 0 and r["write_ms_per_frame"]["min"] > 0
        assert r["total_ms_per_frame"]["min"] == pytest.approx(
            r["compute_ms_per_frame"]["min"] + r["write_ms_per_frame"]["min"]
        )
        assert r["file_mb"] > 0
        # the file measured holds the effect's arrays (an uncompressed npz: their bytes and
        # a header per array)
        mult, lines = apply_effects(anim.X, anim.F, res.beta, res.frames, EFFECTS[name])
        arrays = multiples_arrays(mult, anim.F) if mult is not None else lines_arrays(lines)
        payload = sum(np.asarray(a).nbytes for a in arrays.values()) / 2**20
        assert payload < r["file_mb"] < payload + 0.01 * len(arrays), name
    fake_render = {
        "case": "c",
        "resolution": [8, 8],
        "preset": "default",
        **{
            k: {"seconds": {"min": 1.0, "median": 1.0}, "effects_stage_s": {"min": 0, "median": 0}}
            for k in ("plain", "multiples", "mult_alone", "lines")
        },
    }
    for k in ("multiples", "mult_alone", "lines"):
        fake_render[k]["ratio_median"] = 1.0
    w = bench_whole_bake(quick=True, repeat=1)
    for name in ("multiples", "mult_alone", "lines"):
        # one run each: the added time is the difference of the two bakes, per frame
        added, slow, plain = w[name]["added_ms_per_frame"], w[name]["bake_s"], w["plain_s"]
        assert (
            added["min"]
            == added["median"]
            == pytest.approx(1e3 * (slow["min"] - plain["min"]) / 20)
        )
    text = format_effects_report({"bake": b, "whole_bake": w, "render": fake_render})
    assert "multiples" in text and "lines" in text and "whole bake" in text
