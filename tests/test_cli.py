"""The command line: info, bake (PLY, NPZ, manifest), demo, bench, and bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner
from image_checks import assert_shows_subject, grid_cells

from harness.cli import main
from harness.errors import InputError
from harness.io.load import load_animation, parse_frame_range, select_frames
from harness.io.npzcache import save_npz
from harness.io.ply import read_ply
from harness.procedural import capsule_translate
from harness.render.images import label_band, linear_to_srgb, weight_colorbar
from smear import WeightOptions, compute_weights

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
    assert m["input"]["source"] == str(src) and m["input"]["frames"] == 6
    assert m["outputs"] == ["smear.npz"]
    with np.load(tmp_path / "o" / "smear.npz") as npz:
        data = dict(npz)
    assert data["positions"].shape == (6, anim.n_vertices, 3)
    np.testing.assert_array_equal(data["faces"], anim.F)
    # the weights are the naive method's, not the default's
    naive = compute_weights(anim, WeightOptions(method="naive")).delta_bar
    np.testing.assert_allclose(data["weights"], naive, atol=1e-6)
    assert not np.allclose(data["weights"], compute_weights(anim, WeightOptions()).delta_bar)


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


@pytest.mark.slow  # over 1.4 s here: the default run stays under 90 s
def test_demo_quick(tmp_path):
    from harness.render.images import read_image
    from harness.render.video import video_info
    from harness.workflows.demo import DEMO_JOBS

    code, out, _ = _run(["demo", "--quick", "--out", str(tmp_path)])
    assert code == 0
    # 6 bakes of the first 12 frames; 3 x 6 comparison panels, 4 turntable views, 12 frames
    assert f"demo: 6 bakes, 72 frames of 3 built-ins, 34 renders written to {tmp_path}" in out
    names = ("capsule_bend", "capsule_translate", "thrown")
    anims = {n: load_animation(f"builtin:{n}", frames=(0, 12)) for n in names}
    positions = {}
    for name, variant, weights in DEMO_JOBS:
        anim = anims[name]
        with np.load(tmp_path / name / variant / "smear.npz") as npz:
            positions[(name, variant)] = P = npz["positions"]
            assert P.shape == (12, anim.n_vertices, 3)
            np.testing.assert_array_equal(npz["faces"], anim.F)
            assert np.abs(npz["weights"]).max() <= 1.0
        m = json.loads((tmp_path / name / variant / "manifest.json").read_text())
        assert m["input"]["source"] == f"builtin:{name}" and m["input"]["frames"] == 12
        assert m["style"]["name"] == variant
        w = m["style"]["weights"]
        assert (w["method"], w["bone_axis"], w["collinearity"]) == (
            weights.method,
            weights.bone_axis,
            weights.collinearity,
        )
    for name, other in (
        ("capsule_bend", "no_bone_axis"),
        ("capsule_translate", "no_collinearity"),
        ("thrown", "naive"),
    ):  # each comparison shows a different result, and ours moved the input
        ours = positions[(name, "ours")]
        assert np.abs(ours - anims[name].X).max() > 1e-3, name
        assert np.abs(ours - positions[(name, other)]).max() > 1e-3, (name, other)
        # original | ours | other over their weights: six 64-pixel panels in three columns
        # and under them the weight views' colorbar (-1 black, +1 white)
        img = read_image(tmp_path / name / "comparison.png")
        bar = weight_colorbar(img.shape[1], colormap="gray", text_height=label_band(64))
        assert img.shape[0] > bar.shape[0]
        shown = np.round(linear_to_srgb(img[-bar.shape[0] :, :, :3]) * 255)
        np.testing.assert_allclose(shown, np.round(linear_to_srgb(bar) * 255), atol=1)
        cells = grid_cells(img[: -bar.shape[0]], 6, (64, 64), columns=3)
        for i, cell in enumerate(cells):
            assert_shows_subject(cell, f"{name} comparison panel {i}")
        assert not np.array_equal(cells[0], cells[1])  # the smear shows
    views = [read_image(p) for p in sorted((tmp_path / "thrown" / "turntable").glob("view_*.png"))]
    assert len(views) == 4
    for k, view in enumerate(views):
        assert view.shape[:2] == (64, 64)
        assert_shows_subject(view, f"turntable view {k}")
        assert not np.array_equal(view, views[k - 1])  # the camera turned
    info = video_info(tmp_path / "thrown" / "turntable.mp4")
    assert (info.n_frames, info.width, info.height) == (4, 64, 64)
    info = video_info(tmp_path / "capsule_bend" / "ours" / "sequence.mp4")
    assert (info.n_frames, info.width, info.height) == (12, 64, 64)
    assert_shows_subject(read_image(tmp_path / "capsule_bend" / "ours" / "still.png"), "still")


def test_bench_quick(tmp_path):
    js = tmp_path / "bench.json"
    code, out, _ = _run(["bench", "--quick", "--json", str(js), "--assets", str(tmp_path)])
    assert code == 0
    assert "cylinder" in out and "knight_spin" in out and "skipped" in out
    data = json.loads(js.read_text())
    rows = data["results"]
    from smear.parallel import threads

    assert data["settings"]["threads"] == threads()  # what the numbers were measured with
    assert data["settings"]["malloc"]["choice"] in ("tuned", "system")
    cyl = [r for r in rows if r["case"] == "cylinder"]
    assert cyl and all(r["weights_ms_per_frame"] > 0 for r in cyl)
    for r in cyl:  # the best and the median of --repeat runs (one run with --quick)
        assert r["weights_ms_median"] == pytest.approx(r["weights_ms"])
        assert r["ribbon_weights_ms_median"] == pytest.approx(r["ribbon_weights_ms"])
        assert r["ribbon_over_plane"] == pytest.approx(r["ribbon_weights_ms"] / r["weights_ms"])
    c = cyl[0]
    assert (
        f"cylinder {c['weights_ms']:>13.1f} {c['weights_ms_median']:>7.1f} "
        f"{c['ribbon_weights_ms']:>10.1f} {c['ribbon_weights_ms_median']:>7.1f}"
    ) in out
    assert all(0 < r["peak_over_positions"] < 10 for r in cyl)
    from harness.procedural import two_bone_cylinder
    from harness.workflows.bench import BENCH_STYLES

    ref = two_bone_cylinder(n_vertices=3_000, n_frames=20)  # the quick case
    assert [r["style"] for r in cyl] == list(BENCH_STYLES)
    for r in cyl:
        assert (r["frames"], r["vertices"], r["bones"]) == (20, ref.n_vertices, 2)
        assert r["positions_mb"] == pytest.approx(ref.X.nbytes / 2**20)
        assert r["weights_ms"] == pytest.approx(20 * r["weights_ms_per_frame"])
        assert f"cylinder     {r['style']:<17} {20:>6} {ref.n_vertices:>6}" in out
    knight = tmp_path / "KayKit_Knight" / "Knight.glb"  # --assets has no Knight
    assert [r for r in rows if r["case"] == "knight_spin"] == [
        {"case": "knight_spin", "note": f"skipped: {knight} not found"}
    ]


def test_bench_weights_report_best_and_median() -> None:
    from harness.procedural import two_bone_cylinder
    from harness.workflows.bench import bench_case, format_report

    rows = bench_case("tiny", two_bone_cylinder(n_vertices=300, n_frames=6), repeat=3, load_s=0.0)
    for r in rows:
        assert 0 < r["weights_ms"] <= r["weights_ms_median"]
        assert 0 < r["ribbon_weights_ms"] <= r["ribbon_weights_ms_median"]
    lines = format_report(rows).splitlines()
    head = lines.index(next(x for x in lines if x.startswith("case") and "ribbon ms" in x))
    assert lines[head].split() == [
        "case",
        "plane",
        "ms",
        "median",
        "ribbon",
        "ms",
        "median",
        "ribbon/plane",
        "paired",
    ]
    assert lines[head + 1].split()[0] == "tiny" and len(lines[head + 1].split()) == 7
    r = rows[0]
    assert lines[head + 1].split()[-1] == f"{r['ribbon_over_plane_paired']:.2f}"


def test_bench_interleaves_the_methods(monkeypatch) -> None:
    """The runs alternate, in an order reversed every other round."""
    from types import SimpleNamespace

    from harness.workflows import bench

    now = [0.0]
    monkeypatch.setattr(bench, "time", SimpleNamespace(perf_counter=lambda: now[0]))
    calls = []

    def run(name, seconds):
        def fn():
            calls.append(name)
            now[0] += seconds.pop(0)

        return fn

    out = bench._interleaved({"a": run("a", [1, 2, 1, 4]), "b": run("b", [3, 3, 1, 2])}, 4)
    assert calls == ["a", "b", "b", "a", "a", "b", "b", "a"]
    assert out == {"a": [1, 2, 1, 4], "b": [3, 3, 1, 2]}


def test_bench_ratio_best_against_best_and_paired(monkeypatch) -> None:
    """ribbon/plane is best against best; the paired ratio the median of each round's
    ribbon time over its plane time."""
    from harness.procedural import two_bone_cylinder
    from harness.workflows import bench

    fixed = {"plane": [0.010, 0.020, 0.010, 0.040], "ribbon": [0.030, 0.030, 0.010, 0.020]}
    seen = []

    def interleaved(fns, repeat):
        seen.append((sorted(fns), repeat))
        return fixed

    monkeypatch.setattr(bench, "_interleaved", interleaved)
    anim = two_bone_cylinder(n_vertices=300, n_frames=6)
    r = bench.bench_case("tiny", anim, repeat=4, load_s=0.0)[0]
    assert seen == [(["plane", "ribbon"], 4)]
    assert (r["weights_ms"], r["ribbon_weights_ms"]) == pytest.approx((10.0, 10.0))
    assert (r["weights_ms_median"], r["ribbon_weights_ms_median"]) == pytest.approx((15.0, 25.0))
    assert r["ribbon_over_plane"] == pytest.approx(1.0)
    assert r["ribbon_over_plane_paired"] == pytest.approx(np.median([3.0, 1.5, 1.0, 0.5]))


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
    original, ours, naive = grid_cells(img, 3, (32, 32))  # and exactly that size
    for label, cell in (("original", original), ("ours", ours), ("naive", naive)):
        assert_shows_subject(cell, label)
    # the bakes differ at frame 3 and so do their panels
    at_3 = {}
    for d in ("ours", "naive"):
        with np.load(tmp_path / d / "smear.npz") as z:
            at_3[d] = z["positions"][3]
    assert np.abs(at_3["ours"] - at_3["naive"]).max() > 1e-3
    assert not np.array_equal(ours, original) and not np.array_equal(ours, naive)
    code, _, err = _run(["compare", "builtin:thrown", "--labels", "a,b", "--out", str(png)])
    assert code == 2 and "2 labels for 1 sources" in err
