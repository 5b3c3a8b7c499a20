"""The nightly render regression (harness.workflows.regress): goldens, planted regressions, reports.

A tiny suite (32x32, 4 spp) is written into a temporary folder with goldens made there by
``update_golden=True``; the real suite (experiments/regress_suite.toml) is validated and
compared with the goldens in tests/golden/regress/.
"""

from __future__ import annotations

import json
import zipfile
from pathlib import Path

import numpy as np
import pytest

from harness.errors import InputError
from harness.render.images import compare_images, read_image
from harness.workflows import regress
from harness.workflows.regress import DEFAULT_SUITE, load_suite, run_regression

TINY_SUITE = """
name = "tiny"
variant = "llvm_ad_rgb"
golden_dir = "golden"

[image]
mean_abs = 1e-3
max_abs = 0.1
psnr = 45.0
fail_fraction = 0.005
pixel_threshold = 0.00784313725490196

[geometry]
positions = 1e-5
weights = 1e-5

[scene.render]
width = 32
height = 32
spp = 4
seed = 0
filter = "box"

[scene.light]
key_azimuth = {key_azimuth}

[styles.ours]
weights = {{ smoothing = {smoothing} }}

[styles.speed]
ops = [{{ op = "speed", alpha = 1.5, normalize = true }}]

[[cases]]
name = "bend-still"
source = "builtin:capsule_bend"
style = "ours"
view = "still"
frames = [20]

[[cases]]
name = "bend-speed-seq"
source = "builtin:capsule_bend"
input_frames = "8:32"
style = "speed"
view = "sequence"
frames = [10, 11]

[[cases]]
name = "absent-asset"
source = "assets:no_such_folder/none.glb"
style = "ours"
view = "still"
frames = [0]
"""


def _write_suite(folder: Path, *, smoothing: int = 2, key_azimuth: float = -40.0) -> Path:
    folder.mkdir(parents=True, exist_ok=True)
    p = folder / "suite.toml"
    p.write_text(TINY_SUITE.format(smoothing=smoothing, key_azimuth=key_azimuth))
    return p


@pytest.fixture(scope="module")
def tiny(tmp_path_factory):
    """A tiny suite with goldens made by update_golden=True; returns (folder, report)."""
    folder = tmp_path_factory.mktemp("tiny")
    suite = _write_suite(folder)
    report = run_regression(suite, folder / "update", update_golden=True)
    return folder, report


def _summary(report) -> dict:
    return json.loads(report.summary_json.read_text())


def _case(summary: dict, name: str) -> dict:
    return next(c for c in summary["cases"] if c["name"] == name)


def _status_of_checks(case: dict, kind: str) -> set[str]:
    return {ch["status"] for ch in case["checks"] if ch["kind"] == kind}


# ----------------------------------------------------------------------------- goldens


def test_update_writes_goldens(tiny):
    folder, report = tiny
    assert report.status == "updated" and report.exit_code == 0
    golden = folder / "golden"
    assert (golden / "manifest.json").is_file()
    assert sorted(p.name for p in (golden / "bend-still").iterdir()) == [
        "case.json",
        "frame_0020.exr",
        "geometry.npz",
    ]
    assert {p.name for p in (golden / "bend-speed-seq").glob("*.exr")} == {
        "frame_0010.exr",
        "frame_0011.exr",
    }
    with np.load(golden / "bend-still" / "geometry.npz") as z:
        assert z["positions"].dtype == np.float32 and z["positions"].shape == (1, 1474, 3)
        assert z["delta_bar"].shape == z["beta"].shape == (1, 1474)
        assert z["frames"].tolist() == [20]
    with zipfile.ZipFile(golden / "bend-still" / "geometry.npz") as zf:  # compressed
        assert all(i.compress_type == zipfile.ZIP_DEFLATED for i in zf.infolist())
    s = _summary(report)
    assert _case(s, "absent-asset")["status"] == "skipped"
    assert "shared asset not found" in _case(s, "absent-asset")["message"]
    assert not (golden / "absent-asset").exists()


def test_goldens_are_byte_stable(tiny, tmp_path):
    """Regenerating gives the same bytes (no timestamps in NPZ or EXR files)."""
    folder, _ = tiny
    suite = _write_suite(tmp_path)
    run_regression(suite, tmp_path / "out", update_golden=True)
    for name in ("geometry.npz", "frame_0020.exr"):
        a = (folder / "golden" / "bend-still" / name).read_bytes()
        b = (tmp_path / "golden" / "bend-still" / name).read_bytes()
        assert a == b, name


def test_unchanged_tree_passes(tiny):
    folder, _ = tiny
    report = run_regression(folder / "suite.toml", folder / "same")
    assert report.status == "pass" and report.exit_code == 0
    s = _summary(report)
    assert s["status"] == "pass" and s["exit_code"] == 0 and s["failed_cases"] == []
    assert s["counts"] == {"pass": 2, "skipped": 1}
    still = _case(s, "bend-still")
    assert _status_of_checks(still, "geometry") == {"pass"}
    assert _status_of_checks(still, "image") == {"pass"}
    image = next(ch for ch in still["checks"] if ch["name"] == "image frame_0020")
    metrics = {m["metric"]: m for m in image["metrics"]}
    assert metrics["mean_abs"]["value"] == 0.0 and metrics["psnr"]["value"] == "inf"
    assert metrics["oiio_mean_abs"]["value"] == 0.0  # OpenImageIO's compare agrees
    assert metrics["psnr"]["limit"] == 45.0 and metrics["psnr"]["compare"] == ">="
    for key in ("golden", "new", "diff"):
        assert (report.out_dir / image["files"][key]).is_file()
    assert (report.out_dir / "cases" / "bend-still" / "frame_0020.exr").is_file()
    assert (report.out_dir / "manifest.json").is_file()
    html = report.html.read_text()
    assert "PASS" in html and "bend-still" in html and "frame_0020.golden.png" in html


# ----------------------------------------------------------------------------- planted regressions


def test_smoothing_change_is_caught_by_geometry(tiny, tmp_path):
    folder, _ = tiny
    suite = _write_suite(tmp_path, smoothing=4)
    report = run_regression(suite, tmp_path / "out", golden_dir=folder / "golden")
    assert report.exit_code == 1 and report.status == "fail"
    s = _summary(report)
    assert "bend-still" in s["failed_cases"]
    case = _case(s, "bend-still")
    assert case["status"] == "fail"
    assert {"delta_bar", "beta", "positions"} <= set(case["failed_checks"])
    dbar = next(ch for ch in case["checks"] if ch["name"] == "delta_bar")
    err = next(m for m in dbar["metrics"] if m["metric"] == "max_abs")
    assert err["value"] > 100 * err["limit"] and not err["ok"]
    assert any("style.weights.smoothing: 2 -> 4" in n for n in case["notes"])
    html = report.html.read_text()
    assert "FAIL" in html and "bend-still" in html and "delta_bar" in html


def test_moved_light_is_caught_by_images(tiny, tmp_path):
    folder, _ = tiny
    suite = _write_suite(tmp_path, key_azimuth=20.0)
    report = run_regression(suite, tmp_path / "out", golden_dir=folder / "golden")
    assert report.exit_code == 1
    s = _summary(report)
    assert set(s["failed_cases"]) == {"bend-still", "bend-speed-seq"}
    case = _case(s, "bend-still")
    assert _status_of_checks(case, "geometry") == {"pass"}  # the light moves no vertex
    assert case["failed_checks"] == ["image frame_0020"]
    image = next(ch for ch in case["checks"] if ch["name"] == "image frame_0020")
    metrics = {m["metric"]: m for m in image["metrics"]}
    assert not metrics["mean_abs"]["ok"] and not metrics["fail_fraction"]["ok"]
    # OpenImageIO's ImageBufAlgo.compare gives the same numbers as compare_images
    assert metrics["oiio_mean_abs"]["value"] == pytest.approx(
        metrics["mean_abs"]["value"], rel=1e-4
    )
    assert metrics["oiio_fail_fraction"]["value"] == pytest.approx(
        metrics["fail_fraction"]["value"], abs=1.0 / (32 * 32)
    )
    html = report.html.read_text()
    assert "image frame_0020" in html and "frame_0020.diff.png" in html
    assert (report.out_dir / "cases" / "bend-still" / "frame_0020.diff.png").is_file()


def _real_suite_one_case(tmp_path: Path, *, denoise: bool, key_scale: float) -> Path:
    """The repository's suite cut to its first case (capsule_bend-identity-still), with
    denoising on or off and the key light scaled, in ``tmp_path``."""
    from harness.render.scene import LightSpec

    text = DEFAULT_SUITE.read_text()
    first = text.index("[[cases]]")
    cut = text.find("[[cases]]", first + 1)
    text = text[:cut] if cut > 0 else text
    text = text.replace("denoise = true", f"denoise = {'true' if denoise else 'false'}")
    key = LightSpec().key_intensity * key_scale
    text += f"scene = {{ light = {{ key_intensity = {key!r} }} }}\n"
    p = tmp_path / "suite.toml"
    p.write_text(text)
    return p


@pytest.mark.parametrize("denoise", [True, False], ids=["denoised", "raw"])
def test_two_percent_key_light_is_caught(tmp_path, denoise):
    """A key light 2 % brighter fails the real suite's image check, with and without
    denoising (the denoiser must not hide a lighting regression)."""
    golden = tmp_path / "golden"
    same = _real_suite_one_case(tmp_path, denoise=denoise, key_scale=1.0)
    assert (
        run_regression(same, tmp_path / "up", update_golden=True, golden_dir=golden).exit_code == 0
    )
    if denoise:  # the committed goldens are the denoised look: the same images
        for exr in golden.glob("*/*.exr"):
            committed = DEFAULT_SUITE.parent.parent / "tests" / "golden" / "regress"
            ref = committed / exr.parent.name / exr.name
            # bit-identical on the machine that wrote them; the renderer's and the
            # denoiser's kernels differ by CPU (1.6e-6 measured on an AMD EPYC), far below
            # the 2e-3 the brighter key light below changes
            assert compare_images(read_image(exr), read_image(ref)).max_abs <= 1e-4
    assert run_regression(same, tmp_path / "again", golden_dir=golden).exit_code == 0
    brighter = _real_suite_one_case(tmp_path, denoise=denoise, key_scale=1.02)
    report = run_regression(brighter, tmp_path / "out", golden_dir=golden)
    assert report.exit_code == 1
    case = _case(_summary(report), "capsule_bend-identity-still")
    assert case["failed_checks"] == ["image frame_0020"]
    image = next(ch for ch in case["checks"] if ch["name"] == "image frame_0020")
    metrics = {m["metric"]: m for m in image["metrics"]}
    assert not metrics["mean_abs"]["ok"]
    assert metrics["mean_abs"]["value"] > 1.5e-3  # measured 2.2e-3, limit 1e-3


def test_missing_golden_fails_and_says_how_to_fix(tmp_path):
    suite = _write_suite(tmp_path)
    report = run_regression(suite, tmp_path / "out", golden_dir=tmp_path / "empty")
    assert report.exit_code == 1
    case = _case(_summary(report), "bend-still")
    assert case["status"] == "fail" and "--update-golden" in case["message"]
    assert _status_of_checks(case, "geometry") == {"missing"}
    assert _status_of_checks(case, "image") == {"missing"}
    assert (report.out_dir / "cases" / "bend-still" / "frame_0020.png").is_file()


def test_unusable_variant_skips_images_never_switches(tiny, tmp_path, monkeypatch):
    folder, _ = tiny
    monkeypatch.setattr(regress, "_init_variant", lambda v: (False, f"{v} needs libLLVM >= 17"))
    report = run_regression(folder / "suite.toml", tmp_path / "out")
    assert report.exit_code == 0 and not report.images_enabled
    s = _summary(report)
    assert s["image_checks"] == "skipped" and "libLLVM" in s["image_checks_reason"]
    case = _case(s, "bend-still")
    assert _status_of_checks(case, "geometry") == {"pass"}
    assert _status_of_checks(case, "image") == {"skipped"}
    assert not list((tmp_path / "out" / "cases" / "bend-still").glob("*.exr"))
    assert "image comparisons skipped" in report.html.read_text()
    with pytest.raises(InputError, match="cannot update the golden images"):
        run_regression(folder / "suite.toml", tmp_path / "out2", update_golden=True)


def test_a_crashing_case_is_a_regression(tmp_path):
    suite = _write_suite(tmp_path)
    text = suite.read_text().replace("frames = [20]", "frames = [480]")  # past the end
    suite.write_text(text)
    report = run_regression(suite, tmp_path / "out", golden_dir=tmp_path / "golden")
    case = _case(_summary(report), "bend-still")
    assert case["status"] == "error" and "past the 48 output frames" in case["message"]
    assert report.exit_code == 1


# ----------------------------------------------------------------------------- suite files


def test_real_suite_loads_and_validates():
    suite = load_suite(DEFAULT_SUITE)
    assert suite.variant == "llvm_ad_rgb"
    assert suite.golden_dir.resolve() == (Path(__file__).parent / "golden" / "regress").resolve()
    names = [c.name for c in suite.cases]
    assert len(names) == len(set(names)) >= 8
    assert {c.view for c in suite.cases} == {"still", "turntable", "sequence"}
    assert {c.style.name for c in suite.cases} >= {
        "identity",
        "noise_past",
        "speed",
        "on_twos",
        "naive",
    }
    sources = {c.source for c in suite.cases}
    assert {
        f"builtin:{n}" for n in ("capsule_bend", "capsule_translate", "thrown", "cylinder")
    } <= (sources)
    assert any(s.startswith("assets:") for s in sources)
    for c in suite.cases:
        r = c.scene.render
        assert (r.width, r.height, r.spp, r.seed, r.filter) == (64, 64, 16, 0, "box")
        if c.view == "turntable":
            assert c.views == 4
        if c.view == "sequence":
            assert len(c.frames) == 4
    assert suite.image.pixel_threshold == pytest.approx(2.0 / 255.0)
    assert suite.image.mean_abs <= 1e-3 and suite.geometry.weights <= 1e-5


@pytest.mark.parametrize(
    "old, new, what",
    [
        ('name = "tiny"', 'name = "tiny"\ncolour = 1', "'colour' in the suite"),
        ("psnr = 45.0", "psnr = 45.0\npsnr_db = 40", "'psnr_db' in [image]"),
        ("weights = 1e-5", "weights = 1e-5\nnormals = 1", "'normals' in [geometry]"),
        ('view = "still"', 'view = "still"\nviewz = 2', "'viewz' in [[cases]] #1"),
        ("spp = 4", "spp = 4\nsamples = 4", "'samples' in [render]"),
        ("smoothing = 2", "smoothing = 2, window = 3", "'window' in [weights]"),
        ("frames = [20]\n", "frames = [20]\nscene = { light = { key_az = 1 } }\n", "'key_az'"),
    ],
)
def test_unknown_keys_are_errors_naming_key_and_file(tmp_path, old, new, what):
    p = _write_suite(tmp_path)
    text = p.read_text()
    assert old in text
    p.write_text(text.replace(old, new, 1))
    with pytest.raises(InputError) as err:
        load_suite(p)
    msg = str(err.value)
    assert str(p) in msg and what in msg and "unknown key" in msg


@pytest.mark.parametrize(
    "old, new, what",
    [
        ("mean_abs = 1e-3\n", "", "[image] needs mean_abs"),
        ('style = "ours"', 'style = "theirs"', "style 'theirs' is not in [styles]"),
        ('view = "still"', 'view = "turntable"', "a turntable needs views"),
        ("frames = [10, 11]", "frames = [10]", "a sequence needs at least 2 frames"),
        ('variant = "llvm_ad_rgb"', 'variant = "llvm_rgb"', "variant must be one of"),
        ('name = "bend-speed-seq"', 'name = "bend-still"', "duplicate case name"),
    ],
)
def test_bad_values_are_errors(tmp_path, old, new, what):
    p = _write_suite(tmp_path)
    p.write_text(p.read_text().replace(old, new, 1))
    with pytest.raises(InputError) as err:
        load_suite(p)
    assert str(p) in str(err.value) and what in str(err.value)


@pytest.fixture(scope="module")
def shipped_run(tmp_path_factory):
    """`smear regress` on the shipped suite and goldens, run once for the tests below
    (about 3 s on 2 cores): its CLI result and output folder."""
    from click.testing import CliRunner

    from harness.cli import main

    out = tmp_path_factory.mktemp("shipped") / "ok"
    return CliRunner().invoke(main, ["regress", "--out", str(out)]), out


@pytest.mark.slow  # shares the 5 s shipped_run
def test_real_suite_matches_its_goldens(shipped_run):
    """The nightly suite against tests/golden/regress."""
    r, out = shipped_run
    s = json.loads((out / "summary.json").read_text())
    bad = {
        c["name"]: c["failed_checks"] or c["message"] for c in s["cases"] if c["status"] != "pass"
    }
    assert r.exit_code == 0, f"regressions: {bad}; report {out / 'report.html'}"
    assert {c["status"] for c in s["cases"]} <= {"pass", "skipped"}
    # a run where everything is skipped checks nothing: the built-in cases always run, and
    # with ../shared present the asset cases too
    passed = {c["name"] for c in s["cases"] if c["status"] == "pass"}
    assert any(not n.startswith(("knight", "riggedfigure")) for n in passed), s["cases"]
    from harness.io.assets import shared_assets_dir

    if (shared_assets_dir() / "KayKit_Knight" / "Knight.glb").is_file():
        assert all(c["status"] == "pass" for c in s["cases"]), bad


@pytest.mark.slow  # shares the 5 s shipped_run
def test_regress_cli_exit_codes(shipped_run, tmp_path):
    """`smear regress` exits 0 on the shipped suite and goldens, 2 on a bad suite file."""
    from click.testing import CliRunner

    from harness.cli import main

    r, out = shipped_run
    assert r.exit_code == 0, r.output
    assert (out / "report.html").is_file() and (out / "summary.json").is_file()
    # the report covers every case of the shipped suite, and agrees with the exit code
    s = json.loads((out / "summary.json").read_text())
    names = [c.name for c in load_suite(DEFAULT_SUITE).cases]
    assert [c["name"] for c in s["cases"]] == names
    assert s["exit_code"] == 0 and s["failed_cases"] == []
    html = (out / "report.html").read_text()
    assert all(name in html for name in names)
    bad = tmp_path / "bad.toml"
    bad.write_text("nonsense = 1\n")
    r = CliRunner().invoke(main, ["regress", str(bad), "--out", str(tmp_path / "bad")])
    assert r.exit_code == 2 and "nonsense" in r.stderr
