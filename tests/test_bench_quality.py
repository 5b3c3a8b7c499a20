"""``smear bench --quality`` on its quick case (64x64): structure, sane values, the cache."""

from __future__ import annotations

import math
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from harness.workflows.bench_quality import (
    default_cache_dir,
    flicker_levels,
    format_quality_report,
    psnr,
    rel_mse,
    run_quality_bench,
)

PRESET_NAMES = ("draft", "default", "final")


@pytest.fixture(scope="module")
def runs(tmp_path_factory: pytest.TempPathFactory) -> tuple[dict[str, Any], dict[str, Any], Path]:
    """Two quick runs on one cache folder: the first renders the reference, the second
    loads it."""
    cache = tmp_path_factory.mktemp("reference")
    first = run_quality_bench(quick=True, cache_dir=cache)
    second = run_quality_bench(quick=True, cache_dir=cache)
    return first, second, cache


@pytest.mark.slow  # shares a 4 s quick benchmark run
def test_structure_and_values(runs: tuple[dict[str, Any], dict[str, Any], Path]) -> None:
    d, _, cache = runs
    assert d["resolution"] == [64, 64] and d["quick"] is True
    assert d["case"] and d["variant"] and d["vertices"] > 0 and d["faces"] > 0
    assert tuple(d["presets"]) == PRESET_NAMES
    for name, p in d["presets"].items():
        assert p["spp_used"] >= p["spp_requested"] > 0, name
        assert isinstance(p["denoised"], bool) and p["denoise_note"]
        for key in ("psnr_db", "psnr_raw_db"):
            assert math.isfinite(p[key]) and p[key] > 15.0, (name, key, p[key])
        assert 0.0 < p["relmse"] < 1.0
        assert p["setup_s"] > 0 and p["first_s"] > 0
        assert p["warm_runs"] == 3
        for stage in ("total", "render", "aux", "denoise"):
            s = p["warm"][stage]
            assert 0.0 <= s["min"] <= s["median"], (name, stage)
        assert p["warm"]["total"]["min"] > 0 and p["warm"]["render"]["min"] > 0
        if p["denoised"]:
            # denoising must help, and the shown image must be the denoised one
            assert p["psnr_db"] > p["psnr_raw_db"], name
    pr = d["presets"]
    assert pr["final"]["psnr_db"] >= pr["draft"]["psnr_db"] - 1.0
    assert pr["final"]["psnr_raw_db"] > pr["draft"]["psnr_raw_db"]  # 16 + 64 spp vs 4 spp
    # adaptive sampling: default and final add a second pass over a fifth of the pixels,
    # in two tiers (the noisiest quarter of them with 2.5x the others' samples)
    for name in ("default", "final"):
        p = pr[name]
        high, low = p["adaptive_spp_used"]
        assert high > low > 0 and p["adaptive_spp"] > 0
        assert low <= p["adaptive_spp"] <= high
        assert p["adaptive_pixels"] == round(p["adaptive_fraction"] * 64 * 64)
        assert sum(p["adaptive_tier_pixels"]) == p["adaptive_pixels"]
        assert p["adaptive_tier_pixels"][0] == round(p["adaptive_fraction"] / 4 * 64 * 64)
        tiers = zip(p["adaptive_spp_used"], p["adaptive_tier_pixels"], strict=True)
        want = p["spp_used"] + sum(k * n for k, n in tiers) / 64**2
        assert p["mean_spp"] == pytest.approx(want)
        assert 0 < p["warm"]["adaptive"]["min"] <= p["warm"]["render"]["min"]
    assert pr["draft"]["adaptive_pixels"] == 0 and pr["draft"]["mean_spp"] == 4
    ref = d["reference"]
    assert ref["cached"] is False and ref["seconds"] > 0
    assert ref["spp_used"] == 256 and ref["passes"] * ref["pass_spp"] == 256
    assert Path(ref["path"]).parent == cache and Path(ref["path"]).is_file()
    fl = d["flicker"]
    assert fl["frames"] == 3 and set(fl["policies"]) == {"fixed", "frame"}
    for f in fl["policies"].values():
        assert len(f["shown_pairs"]) == 2 and len(f["raw_pairs"]) == 2
        assert f["shown_levels"] >= 0 and f["raw_levels"] >= 0
    # a new seed every frame: the raw noise changes
    assert fl["policies"]["frame"]["raw_levels"] > 0
    text = format_quality_report(d)
    for word in (*PRESET_NAMES, "reference", "rendered", "flicker", "targets", "first"):
        assert word in text


@pytest.mark.slow  # shares a 4 s quick benchmark run
def test_second_run_uses_the_cache(runs: tuple[dict[str, Any], dict[str, Any], Path]) -> None:
    a, b, _ = runs
    assert b["reference"]["cached"] is True
    assert b["reference"]["path"] == a["reference"]["path"]
    assert b["reference"]["seconds"] == pytest.approx(a["reference"]["seconds"])
    for name in PRESET_NAMES:
        for key in ("psnr_db", "psnr_raw_db", "relmse"):
            assert b["presets"][name][key] == a["presets"][name][key], (name, key)
    assert "cached" in format_quality_report(b)


@pytest.mark.slow  # shares a 4 s quick benchmark run
def test_fixed_seed_still_subject_does_not_flicker(
    runs: tuple[dict[str, Any], dict[str, Any], Path],
) -> None:
    """The same seed, pose and camera give the same picture every frame (Mitsuba and OIDN
    on the CPU are deterministic), so a still subject does not flicker at all, and every
    frame is the first one again."""
    d, _, _ = runs
    for name, p in d["presets"].items():
        assert p["warm_same_as_first"], (
            f"{name}: the warm frames differ from the first one with the same seed (does a "
            "pass given spp=N in mi.render change the sample count of the next beauty?)"
        )
    fixed = d["flicker"]["policies"]["fixed"]
    assert fixed["shown_levels"] == 0.0 and fixed["shown_max"] == 0, fixed
    assert fixed["raw_levels"] == 0.0, fixed


def test_metrics() -> None:
    rng = np.random.default_rng(0)
    ref = rng.uniform(0.1, 0.9, (8, 8, 3)).astype(np.float32)
    assert psnr(ref, ref) == math.inf
    assert rel_mse(ref, ref) == 0.0
    noisy = ref + np.float32(0.01)
    assert 20.0 < psnr(noisy, ref) < 60.0
    expected = np.mean(1e-4 / (ref.astype(np.float64) ** 2 + 1e-2))
    assert rel_mse(noisy, ref) == pytest.approx(expected, rel=1e-3)
    a = np.zeros((4, 4, 3), np.uint8)
    b = np.full((4, 4, 3), 2, np.uint8)
    assert flicker_levels([a, a, a]) == (0.0, 0, [0.0, 0.0])
    assert flicker_levels([a, b, b]) == (1.0, 2, [2.0, 0.0])


def test_cache_dir_env(monkeypatch: pytest.MonkeyPatch, tmp_path: Path) -> None:
    monkeypatch.setenv("SMEAR_CACHE", str(tmp_path))
    assert default_cache_dir() == tmp_path / "reference"
    monkeypatch.delenv("SMEAR_CACHE")
    assert default_cache_dir() == Path.home() / ".cache" / "smear-frames" / "reference"
