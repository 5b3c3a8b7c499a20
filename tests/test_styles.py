"""Style files: TOML parsing, errors naming key and file, painted and custom functions."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from harness.errors import InputError
from harness.procedural import capsule_translate
from harness.styles import build_style, load_style, parse_style
from smear import Clamp, Noise, Painted, Speed, Stepped, StyleContext, StyleError, stylize

REPO = Path(__file__).resolve().parents[1]


def _write(tmp_path: Path, text: str, name: str = "style.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


def test_shipped_styles_load():
    files = sorted((REPO / "experiments" / "styles").glob("*.toml"))
    assert len(files) >= 6
    anim = capsule_translate(n_frames=6)
    for f in files:
        spec = load_style(f)
        style = build_style(spec, anim)
        ctx = StyleContext(delta_bar=np.zeros((6, anim.n_vertices)), X=anim.X, fps=anim.fps)
        assert stylize(style, ctx).beta.shape == (6, anim.n_vertices)


def test_chain_and_weight_options(tmp_path):
    p = _write(
        tmp_path,
        """
name = "mine"
[weights]
smoothing = 3
velocity = "forward"
bone_axis = false
[[ops]]
op = "speed"
alpha = 0.2
[[ops]]
op = "noise"
scale = 0.3
seed = 0
[[ops]]
op = "clamp"
keep = "past"
[[ops]]
op = "stepped"
every = 3
""",
    )
    spec = load_style(p)
    assert spec.name == "mine"
    assert spec.weights.smoothing == 3 and spec.weights.velocity == "forward"
    assert spec.weights.bone_axis is False and spec.weights.collinearity is True
    ops = build_style(spec).operations
    assert ops == (Speed(alpha=0.2), Noise(scale=0.3, seed=0), Clamp("past"), Stepped(every=3))
    d = spec.to_dict()
    assert d["weights"]["smoothing"] == 3 and d["ops"][0]["op"] == "speed"


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("colour = 1", "unknown key 'colour' in the style"),
        ("[weights]\nsmoth = 2", "unknown key 'smoth' in [weights]"),
        ("[[ops]]\nop = 'blur'", "unknown op 'blur'"),
        ("[[ops]]\nop = 'scale'\nlenght = 2", "unknown key 'lenght' in ops[0] (scale)"),
        ("[[ops]]\nop = 'noise'\nscale = -1", "scale must be a finite number > 0, got -1"),
        ("[[ops]]\nop = 'noise'\nseed = -3", "seed must be an integer >= 0, got -3"),
        ("[[ops]]\nop = 'scale'\nlength = 'big'", "length must be a finite number"),
        ("[[ops]]\nop = 'clamp'\nkeep = 'up'", 'keep must be one of "past", "future", got "up"'),
        ("[[ops]]\nop = 'stepped'\nevery = 0", "ops[0] (stepped): every must be an integer >= 1"),
        ("[weights]\nvelocity = 'sideways'", "velocity must be one of"),
        ("[weights]\nsmoothing = -1", "smoothing must be an integer >= 0"),
        ("[[ops]]\nop = 'painted'", "exactly one of file or attribute"),
        ("[[ops]]\nop = 'custom'", "function = 'module:function' is required"),
        ("name = ", "invalid TOML"),
    ],
)
def test_errors_name_file_and_problem(tmp_path, text, message):
    p = _write(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_style(p)
    assert str(p) in str(err.value)
    assert message in str(err.value)


def test_missing_style_file(tmp_path):
    with pytest.raises(InputError, match="style file not found"):
        load_style(tmp_path / "nope.toml")


def test_painted_from_npy_csv_and_attribute(tmp_path):
    anim = capsule_translate(n_frames=5)
    n = anim.n_vertices
    w = np.linspace(0.0, 1.0, n)
    np.save(tmp_path / "w.npy", w)
    (tmp_path / "w.csv").write_text("weight\n" + "\n".join(f"{x:.17g}" for x in w) + "\n")
    two = np.stack([w, 1 - w], axis=1)
    np.savetxt(tmp_path / "two.csv", two, delimiter=",")
    for ref, extra in (("w.npy", ""), ("w.csv", ""), ("two.csv", "column = 1")):
        p = _write(tmp_path, f"[[ops]]\nop = 'painted'\nfile = '{ref}'\n{extra}\n")
        (op,) = build_style(load_style(p), anim).operations
        assert isinstance(op, Painted)
        expect = 1 - w if extra else w
        np.testing.assert_allclose(op.values, expect, atol=1e-15)
    p = _write(tmp_path, "[[ops]]\nop = 'painted'\nfile = 'two.csv'\n")
    with pytest.raises(InputError, match="2 columns"):
        build_style(load_style(p), anim)
    np.save(tmp_path / "short.npy", w[:10])
    p = _write(tmp_path, "[[ops]]\nop = 'painted'\nfile = 'short.npy'\n")
    with pytest.raises(InputError, match=f"10 values, builtin:capsule_translate has {n}"):
        build_style(load_style(p), anim)
    p = _write(tmp_path, "[[ops]]\nop = 'painted'\nfile = 'absent.npy'\n")
    with pytest.raises(InputError, match=r"absent\.npy: painted weights file not found"):
        build_style(load_style(p), anim)
    p = _write(tmp_path, "[[ops]]\nop = 'painted'\nattribute = '_PAINT'\n")
    with pytest.raises(InputError, match="no vertex attribute '_PAINT'"):
        build_style(load_style(p), anim)
    import dataclasses

    painted = dataclasses.replace(anim, attributes={"_PAINT": w})
    (op,) = build_style(load_style(p), painted).operations
    np.testing.assert_array_equal(op.values, w)


def test_custom_function_from_file_and_module(tmp_path, monkeypatch):
    (tmp_path / "mystyle.py").write_text(
        "def double(beta, ctx, *, k=2.0):\n    return beta * k\n"
        "def broken(beta, ctx):\n    raise RuntimeError('boom')\n"
    )
    anim = capsule_translate(n_frames=5)
    d = np.full((5, anim.n_vertices), 0.25)
    ctx = StyleContext(delta_bar=d, X=anim.X, fps=24.0)
    p = _write(
        tmp_path, "[[ops]]\nop = 'custom'\nfunction = 'mystyle.py:double'\nparams = {k = 3.0}\n"
    )
    np.testing.assert_allclose(stylize(build_style(load_style(p)), ctx).beta, 0.75)
    # An importable module (on sys.path) works the same way.
    pkg = tmp_path / "site"
    pkg.mkdir()
    (pkg / "smear_user_styles.py").write_text("def half(beta, ctx):\n    return beta / 2\n")
    monkeypatch.syspath_prepend(str(pkg))
    p = _write(tmp_path, "[[ops]]\nop = 'custom'\nfunction = 'smear_user_styles:half'\n")
    np.testing.assert_allclose(stylize(build_style(load_style(p)), ctx).beta, 0.125)
    # A function that raises: one StyleError naming the function and the style file.
    p = _write(tmp_path, "[[ops]]\nop = 'custom'\nfunction = 'mystyle.py:broken'\n")
    with pytest.raises(StyleError, match=r"mystyle\.py:broken.*raised RuntimeError: boom"):
        stylize(build_style(load_style(p)), ctx)
    p = _write(tmp_path, "[[ops]]\nop = 'custom'\nfunction = 'mystyle.py:absent'\n")
    with pytest.raises(InputError, match="has no function 'absent'"):
        build_style(load_style(p))
    p = _write(tmp_path, "[[ops]]\nop = 'custom'\nfunction = 'no_such_module_xyz:f'\n")
    with pytest.raises(InputError, match="cannot import 'no_such_module_xyz'"):
        build_style(load_style(p))
    p = _write(tmp_path, "[[ops]]\nop = 'custom'\nfunction = 'gone.py:f'\n")
    with pytest.raises(InputError, match=r"gone\.py not found"):
        build_style(load_style(p))


def test_parse_style_defaults():
    spec = parse_style({}, source="<default>")
    assert spec.name == "identity" and spec.ops == ()
