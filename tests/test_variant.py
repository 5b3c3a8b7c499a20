"""Mitsuba variant choice: libLLVM detection by file name, faked environments, fallback."""

from __future__ import annotations

import os
import subprocess
import sys
from pathlib import Path

import pytest

from harness.render.variant import (
    DISABLED_LLVM,
    LibLLVM,
    VariantError,
    choose_variant,
    find_libllvm,
    llvm_major,
)

ALL = ("cuda_ad_rgb", "llvm_ad_rgb", "scalar_rgb")


@pytest.mark.parametrize(
    ("name", "major"),
    [
        ("libLLVM-19.so", 19),
        ("libLLVM-19.so.1", 19),
        ("libLLVM.so.19.1", 19),
        ("libLLVM.so.18", 18),
        ("libLLVM-17.0.6.so", 17),
        ("libLLVM-15.so.1", 15),
        ("libLLVM-14.0.6.so.1", 14),
        ("libLLVM.20.dylib", 20),
        ("libLLVMSupport.a", None),
    ],
)
def test_llvm_major_from_name(name, major):
    assert llvm_major(f"/x/{name}") == major


def _fake_libs(tmp_path: Path, names: list[str]) -> Path:
    d = tmp_path / "lib"
    d.mkdir(parents=True)
    for n in names:
        (d / n).write_bytes(b"not a real library")
    return d


def test_find_libllvm_newest_first_and_resolves_symlinks(tmp_path):
    d = _fake_libs(tmp_path, ["libLLVM-15.so.1", "libLLVM.so.19.1"])
    (d / "libLLVM-19.so").symlink_to("libLLVM.so.19.1")
    (d / "libLLVM.so").symlink_to("libLLVM-15.so.1")
    libs = find_libllvm({}, search=[str(d)])
    assert [lib.major for lib in libs] == [19, 15]  # symlinks deduplicated by target


def test_search_env_and_user_path(tmp_path):
    d = _fake_libs(tmp_path, ["libLLVM-18.so"])
    env = {"SMEAR_LIBLLVM_SEARCH": str(d)}
    assert [lib.major for lib in find_libllvm(env)] == [18]
    # A user path pointing at a bad libLLVM is found, and ranked as what it is.
    bad = _fake_libs(tmp_path / "u", ["libLLVM-16.so"]) / "libLLVM-16.so"
    env = {"SMEAR_LIBLLVM_SEARCH": str(d), "DRJIT_LIBLLVM_PATH": str(bad)}
    assert [lib.major for lib in find_libllvm(env)] == [18, 16]
    env = {"SMEAR_LIBLLVM_SEARCH": str(d), "DRJIT_LIBLLVM_PATH": DISABLED_LLVM}
    assert [lib.major for lib in find_libllvm(env)] == [18]


def test_choice_order():
    good, bad = LibLLVM("/l/libLLVM-19.so", 19), LibLLVM("/l/libLLVM-15.so", 15)
    c = choose_variant(libs=[good, bad], cuda=True, available=ALL)
    assert c.variant == "cuda_ad_rgb"
    c = choose_variant(libs=[good, bad], cuda=False, available=ALL)
    assert c.variant == "llvm_ad_rgb" and c.llvm_path == good.path and "libLLVM 19" in c.reason
    c = choose_variant(libs=[bad], cuda=False, available=ALL)
    assert c.variant == "scalar_rgb" and c.fallback and c.llvm_path is None
    assert "found only libLLVM 15" in c.reason and "apt-get install libllvm19" in c.reason
    c = choose_variant(libs=[], cuda=False, available=ALL)
    assert c.variant == "scalar_rgb" and "libLLVM >= 17" in c.reason
    c = choose_variant(libs=[good], cuda=False, available=("scalar_rgb",))
    assert c.variant == "scalar_rgb" and "no llvm_ad_rgb" in c.reason


def test_requested_variants():
    good, bad = LibLLVM("/l/libLLVM-19.so", 19), LibLLVM("/l/libLLVM-16.so", 16)
    assert (
        choose_variant("scalar_rgb", libs=[bad], cuda=False, available=ALL).variant == "scalar_rgb"
    )
    assert (
        choose_variant("llvm_ad_rgb", libs=[good], cuda=False, available=ALL).llvm_path == good.path
    )
    with pytest.raises(VariantError, match="found only libLLVM 16"):
        choose_variant("llvm_ad_rgb", libs=[bad], cuda=False, available=ALL)
    with pytest.raises(VariantError, match="needs an NVIDIA GPU"):
        choose_variant("cuda_ad_rgb", libs=[good], cuda=False, available=ALL)
    with pytest.raises(VariantError, match="not available"):
        choose_variant("spectral_nonsense", libs=[good], cuda=False, available=ALL)


_SCRIPT = """
import logging, sys
logging.basicConfig(level=logging.INFO, stream=sys.stdout, format="%(message)s")
import numpy as np
from harness.render.variant import init_mitsuba
mi, choice = init_mitsuba()
import os
print("VARIANT", choice.variant, os.environ.get("DRJIT_LIBLLVM_PATH"))
scene = mi.load_dict({"type": "scene", "integrator": {"type": "path"},
    "sensor": {"type": "perspective", "film": {"type": "hdrfilm",
    "width": 8, "height": 8, "rfilter": {"type": "box"}}}, "e": {"type": "constant"},
    "s": {"type": "sphere", "center": [0, 0, 3]}})
img = np.array(mi.render(scene, spp=4))
print("RENDERED", img.shape)
# a diffuse sphere (albedo 0.5) in white light fills the middle; the corner sees the light
centre, corner = float(img[2:6, 2:6].mean()), float(img[0, 0].min())
print("SPHERE", 0.35 < centre < 0.65 and corner > 0.999, centre, corner)
"""


def _run(env_extra: dict[str, str]) -> subprocess.CompletedProcess[str]:
    env = {k: v for k, v in os.environ.items() if k not in ("DRJIT_LIBLLVM_PATH",)}
    env.update(env_extra)
    root = Path(__file__).resolve().parents[1]
    return subprocess.run(
        [sys.executable, "-c", _SCRIPT],
        env=env,
        cwd=root,
        capture_output=True,
        text=True,
        timeout=300,
    )


@pytest.mark.skipif(
    not Path("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1").exists(),
    reason="needs libLLVM 15 installed",
)
def test_bad_libllvm_is_never_loaded_and_scalar_renders(tmp_path):
    # Only libLLVM 15 visible, and DRJIT_LIBLLVM_PATH pointing at it: with it, Mitsuba's
    # first LLVM render would abort the process. The choice must fall back to scalar_rgb.
    d = tmp_path / "llvm"
    d.mkdir()
    (d / "libLLVM-15.so").symlink_to("/usr/lib/x86_64-linux-gnu/libLLVM-15.so.1")
    r = _run({"SMEAR_LIBLLVM_SEARCH": str(d), "DRJIT_LIBLLVM_PATH": str(d / "libLLVM-15.so")})
    assert r.returncode == 0, r.stderr
    assert "VARIANT scalar_rgb " + DISABLED_LLVM in r.stdout
    assert "found only libLLVM 15" in r.stdout  # the one-line notice says why
    assert "RENDERED (8, 8, 3)" in r.stdout
    assert "SPHERE True" in r.stdout  # and the picture is right


def test_good_libllvm_gives_llvm_variant():
    libs = [lib for lib in find_libllvm() if lib.major >= 17]
    if not libs:
        pytest.skip("no libLLVM >= 17 on this machine (apt-get install libllvm19)")
    r = _run({})
    assert r.returncode == 0, r.stderr
    assert "VARIANT llvm_ad_rgb " + libs[0].path in r.stdout
    assert "RENDERED (8, 8, 3)" in r.stdout and "SPHERE True" in r.stdout
