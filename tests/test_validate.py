"""One validation layer for every config value (issue 9, item 1), custom plug-ins that
misbehave, the plug-in trust boundary (item 7) and the command line's safety net.

Every bad value must end in one :class:`InputError` (or, for a plug-in failing while it
runs, one :class:`StyleError`) whose message names the file, the key and the value given.
"""

from __future__ import annotations

import base64
import json
import math
import os
from pathlib import Path

import numpy as np
import pytest
from click.testing import CliRunner

from harness.cli import main
from harness.errors import InputError
from harness.procedural import capsule_translate
from harness.render.scene import load_scene, parse_scene
from harness.styles import PLUGIN_PATH_ENV, build_style, load_style
from harness.validate import (
    Where,
    as_bool,
    as_choice,
    as_float,
    as_int,
    as_list,
    as_str,
    show,
)
from harness.workflows.runconfig import load_run_config
from harness.workflows.stimuli import load_design
from smear import StyleContext, StyleError, stylize

# ----------------------------------------------------------------------------- readers


@pytest.mark.parametrize(
    ("value", "shown"),
    [("x", '"x"'), (math.nan, "nan"), (math.inf, "inf"), ([2], "[2]"), (True, "true"),
     (2.5, "2.5"), (None, "None"), ({"a": 1}, "a table {a = 1}")],
)  # fmt: skip
def test_int_refuses_non_integers(value, shown):
    with pytest.raises(InputError) as err:
        as_int(value, "style.toml", "ops[1] (stepped): every", ge=1)
    assert str(err.value) == (
        f"style.toml: ops[1] (stepped): every must be an integer >= 1, got {shown}"
    )


def test_int_accepts_integral_floats_and_checks_ranges():
    assert as_int(2.0, "f", "k") == 2 and isinstance(as_int(2.0, "f", "k"), int)
    assert as_int(np.int64(3), "f", "k", ge=0, le=3) == 3
    with pytest.raises(InputError, match=r"f: k must be an integer in \[0, 2\], got 3"):
        as_int(3, "f", "k", ge=0, le=2)
    with pytest.raises(InputError, match=r"k must be an integer < 2, got 2"):
        as_int(2, "f", "k", lt=2)


@pytest.mark.parametrize("value", [True, "1.5", math.nan, math.inf, -math.inf, 10**400, [1.0]])
def test_float_refuses_non_finite_bools_and_strings(value):
    with pytest.raises(InputError, match=r"^f: k must be a finite number > 0, got "):
        as_float(value, "f", "k", gt=0)


def test_float_ranges():
    assert as_float(3, "f", "k") == 3.0 and isinstance(as_float(3, "f", "k"), float)
    with pytest.raises(InputError, match=r"k must be a finite number in \(0, 180\), got 180"):
        as_float(180, "f", "k", gt=0, lt=180)
    with pytest.raises(InputError, match=r"k must be a finite number <= 1, got 1.5"):
        as_float(1.5, "f", "k", le=1)


@pytest.mark.parametrize(("value", "shown"), [("no", '"no"'), ("true", '"true"'), (1, "1")])
def test_bool_only_real_booleans(value, shown):
    assert as_bool(True, "f", "k") is True and as_bool(False, "f", "k") is False
    with pytest.raises(InputError) as err:
        as_bool(value, "f", "k")
    assert str(err.value) == f"f: k must be true or false, got {shown}"


def test_str_choice_list():
    assert as_str("a", "f", "k") == "a"
    with pytest.raises(InputError, match=r"k must be a non-empty string, got \"\""):
        as_str("", "f", "k")
    with pytest.raises(InputError, match=r'k must be one of "a", "b", got "c"'):
        as_choice("c", ("a", "b"), "f", "k")
    with pytest.raises(InputError, match=r"k must be a non-empty list, got \[\]"):
        as_list([], "f", "k")
    with pytest.raises(InputError, match=r"k\[1\] must be an integer >= 0, got -1"):
        as_list([0, -1], "f", "k", lambda v, key: as_int(v, "f", key, ge=0))
    assert show("x" * 100).endswith('..."'[:3]) and len(show("x" * 100)) == 60


def test_where_keys():
    assert Where("f", "ops[1] (stepped): ").key("every") == "ops[1] (stepped): every"
    assert Where("f", "[render] ").key("width") == "[render] width"
    assert Where("f", "inputs[0]").key("fps") == "inputs[0].fps"
    assert Where("f").key("seed") == "seed"
    with pytest.raises(InputError, match=r"f: inputs\[0\]\.source is required"):
        Where("f", "inputs[0]").get_str({}, "source")


# ----------------------------------------------------------------------------- styles


def _style(tmp_path: Path, text: str, name: str = "style.toml") -> Path:
    p = tmp_path / name
    p.write_text(text)
    return p


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[weights]\nsmoothing = 2.5", "[weights] smoothing must be an integer >= 0, got 2.5"),
        ("[weights]\nsmoothing = true", "[weights] smoothing must be an integer >= 0, got true"),
        ("[weights]\nsmoothing = inf", "[weights] smoothing must be an integer >= 0, got inf"),
        ("[weights]\nbone_axis = 'no'", '[weights] bone_axis must be true or false, got "no"'),
        ("[weights]\nper_part = 1", "[weights] per_part must be true or false, got 1"),
        (
            "[weights]\nmethod = 3",
            'method must be one of "secant", "ribbon", "naive", "plane", got 3',
        ),
        ("weights = 3", "[weights] must be a table, got 3"),
        ("ops = 3", "ops must be an array of tables ([[ops]]), got 3"),
        ("ops = [3]", "ops[0] must be a table, got 3"),
        ("[[ops]]\nop = ['x']", 'ops[0]: unknown op ["x"]'),
        ("[[ops]]\nevery = 2", "ops[0] needs op = one of"),
        (
            "[[ops]]\nop = 'stepped'\nevery = 'x'",
            'ops[0] (stepped): every must be an integer >= 1, got "x"',
        ),
        ("[[ops]]\nop = 'stepped'\nevery = nan", "every must be an integer >= 1, got nan"),
        ("[[ops]]\nop = 'stepped'\nevery = inf", "every must be an integer >= 1, got inf"),
        ("[[ops]]\nop = 'stepped'\nevery = [2, 3]", "every must be an integer >= 1, got [2, 3]"),
        ("[[ops]]\nop = 'stepped'\nevery = 2\noffset = 2", "offset must be an integer in [0, 2)"),
        ("[[ops]]\nop = 'noise'\nscale = nan", "ops[0] (noise): scale must be a finite number > 0"),
        ("[[ops]]\nop = 'noise'\nweight = true", "weight must be a finite number, got true"),
        ("[[ops]]\nop = 'noise'\nseed = 1.5", "seed must be an integer >= 0, got 1.5"),
        ("[[ops]]\nop = 'speed'\nalpha = inf", "ops[0] (speed): alpha must be a finite number"),
        ("[[ops]]\nop = 'speed'\nnormalize = 'no'", 'normalize must be true or false, got "no"'),
        ("[[ops]]\nop = 'scale'\nlength = true", "length must be a finite number, got true"),
        ("[[ops]]\nop = 'lengths'\npast = nan", "ops[0] (lengths): past must be a finite number"),
        ("[[ops]]\nop = 'clamp'\nkeep = 1", 'keep must be one of "past", "future", got 1'),
        ("[[ops]]\nop = 'painted'\nfile = 3", "ops[0] (painted): file must be a non-empty string"),
        (
            "[[ops]]\nop = 'painted'\nfile = 'w.npy'\ncolumn = -1",
            "column must be an integer >= 0, got -1",
        ),
        ("[[ops]]\nop = 'custom'\nfunction = 3", "function must be a non-empty string, got 3"),
        (
            "[[ops]]\nop = 'custom'\nfunction = 'm:f'\nparams = 3",
            "ops[0] (custom): params must be a table, got 3",
        ),
        ("[[ops]]\nop = 'custom'\nfunction = 'a/b:f'", "function must be 'module:function'"),
        ("[[ops]]\nop = 'custom'\nfunction = 'plug.py'", "function must be 'module:function'"),
        ("name = 3", "name must be a non-empty string, got 3"),
    ],
)
def test_style_values(tmp_path, text, message):
    p = _style(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_style(p)
    assert str(err.value).startswith(f"{p}: ")
    assert message in str(err.value)


def test_style_integral_float_is_read_as_int(tmp_path):
    spec = load_style(
        _style(tmp_path, "[weights]\nsmoothing = 3.0\n[[ops]]\nop='stepped'\nevery=2.0")
    )
    assert spec.weights.smoothing == 3 and isinstance(spec.weights.smoothing, int)
    assert spec.ops[0]["every"] == 2 and isinstance(spec.ops[0]["every"], int)


# ----------------------------------------------------------------------------- plug-ins

PLUGIN = """
import sys
import numpy as np

def ok(beta, ctx, *, k=2.0):
    return beta * k

def boom(beta, ctx):
    raise RuntimeError("boom")

def text(beta, ctx):
    return "not an array"

def short(beta, ctx):
    return beta[:1]

def nan(beta, ctx):
    return beta * np.nan

def leave(beta, ctx):
    sys.exit(3)

def strict(beta, ctx, *, gain):
    return beta * gain
"""


def _ctx() -> StyleContext:
    anim = capsule_translate(n_frames=5)
    return StyleContext(delta_bar=np.full((5, anim.n_vertices), 0.25), X=anim.X, fps=24.0)


def _custom(tmp_path: Path, ref: str, params: str = "") -> Path:
    text = f"[[ops]]\nop = 'custom'\nfunction = '{ref}'\n" + (
        f"params = {params}\n" if params else ""
    )
    return _style(tmp_path, text)


@pytest.mark.parametrize(
    ("func", "message"),
    [
        ("boom", "raised RuntimeError: boom"),
        ("text", "returned str"),
        ("short", "returned shape (1, "),
        ("nan", "returned NaN or infinite values"),
        ("leave", "called sys.exit(3)"),
    ],
)
def test_misbehaving_plugin_is_one_style_error(tmp_path, func, message):
    (tmp_path / "plug.py").write_text(PLUGIN)
    p = _custom(tmp_path, f"plug.py:{func}")
    style = build_style(load_style(p))
    with pytest.raises(StyleError) as err:
        stylize(style, _ctx())
    text = str(err.value)
    assert message in text and f"plug.py:{func}" in text and str(p) in text


def test_plugin_params_checked_before_running(tmp_path):
    (tmp_path / "plug.py").write_text(PLUGIN)
    p = _custom(tmp_path, "plug.py:ok", "{ j = 1 }")
    with pytest.raises(InputError) as err:
        build_style(load_style(p))
    assert str(err.value).startswith(f"{p}: ops[0] (custom): function 'plug.py:ok'")
    assert "unexpected keyword argument 'j'" in str(err.value)
    with pytest.raises(InputError, match="missing a required argument: 'gain'"):
        build_style(load_style(_custom(tmp_path, "plug.py:strict")))
    beta = stylize(build_style(load_style(_custom(tmp_path, "plug.py:ok", "{k = 4}"))), _ctx())
    np.testing.assert_allclose(beta.beta, 1.0)


def test_plugin_exit_or_error_on_import(tmp_path):
    (tmp_path / "bye.py").write_text("import sys\nsys.exit(0)\n")
    with pytest.raises(InputError, match=r"importing 'bye.py' called sys.exit\(0\)"):
        build_style(load_style(_custom(tmp_path, "bye.py:f")))
    (tmp_path / "bad.py").write_text("raise ValueError('nope')\n")
    with pytest.raises(InputError, match=r"cannot import 'bad\.py': ValueError: nope"):
        build_style(load_style(_custom(tmp_path, "bad.py:f")))


def test_plugin_failure_through_the_cli_is_one_line(tmp_path, monkeypatch):
    (tmp_path / "plug.py").write_text(PLUGIN)
    for func in ("boom", "text", "leave"):
        p = _custom(tmp_path, f"plug.py:{func}")
        r = CliRunner().invoke(
            main, ["bake", "builtin:thrown", "--out", str(tmp_path / "o"), "--style", str(p)]
        )
        assert r.exit_code == 2, r.output
        lines = r.stderr.strip().splitlines()
        assert len(lines) == 1 and lines[0].startswith("error: ")
        assert f"plug.py:{func}" in lines[0] and str(p) in lines[0]
        assert "Traceback" not in r.output


# ----------------------------------------------------------------------------- trust boundary


def test_plugin_trust_boundary(tmp_path, monkeypatch):
    monkeypatch.delenv(PLUGIN_PATH_ENV, raising=False)
    styles = tmp_path / "styles"
    (styles / "sub").mkdir(parents=True)
    outside = tmp_path / "elsewhere"
    outside.mkdir()
    for folder in (styles, styles / "sub", outside):
        (folder / "plug.py").write_text(PLUGIN)
    # inside the style file's folder, and below: allowed
    for ref in ("plug.py:ok", "sub/plug.py:ok", f"{styles / 'sub' / 'plug.py'}:ok"):
        build_style(load_style(_custom(styles, ref)))
    # climbing out, an absolute path elsewhere, a symlink pointing out: refused, with why
    (styles / "link.py").symlink_to(outside / "plug.py")
    for ref in ("../elsewhere/plug.py:ok", f"{outside / 'plug.py'}:ok", "link.py:ok"):
        p = _custom(styles, ref)
        with pytest.raises(InputError) as err:
            load_style(p)
        text = str(err.value)
        assert text.startswith(f"{p}: ops[0] (custom): refusing to load plug-in")
        assert f"outside the style file's folder {styles.resolve()}" in text
        assert PLUGIN_PATH_ENV in text
    # SMEAR_PLUGIN_PATH opens a folder: absolute paths in it, and relative look-ups
    monkeypatch.setenv(PLUGIN_PATH_ENV, os.pathsep.join(["", str(outside)]))
    build_style(load_style(_custom(styles, f"{outside / 'plug.py'}:ok")))
    build_style(load_style(_custom(styles, "link.py:ok")))
    (outside / "only_here.py").write_text(PLUGIN)
    build_style(load_style(_custom(styles, "only_here.py:ok")))


def test_plugin_module_and_missing_file(tmp_path, monkeypatch):
    site = tmp_path / "site"
    site.mkdir()
    (site / "smear_validate_plugin.py").write_text(PLUGIN)
    monkeypatch.syspath_prepend(str(site))
    build_style(load_style(_custom(tmp_path, "smear_validate_plugin:ok")))
    with pytest.raises(InputError, match=r"custom style file gone\.py not found \(looked in"):
        load_style(_custom(tmp_path, "gone.py:f"))


# ----------------------------------------------------------------------------- scenes


@pytest.mark.parametrize(
    ("text", "message"),
    [
        ("[render]\nwidth = 0", "[render] width must be an integer in [1, 16384], got 0"),
        ("[render]\nheight = 0", "[render] height must be an integer in [1, 16384], got 0"),
        ("[render]\nspp = true", "[render] spp must be an integer in [1, 1048576], got true"),
        ("[render]\nspp = 1.5", "spp must be an integer in [1, 1048576], got 1.5"),
        ("[render]\ndenoise = 'no'", '[render] denoise must be true or false, got "no"'),
        ("[render]\nexposure = nan", "exposure must be a finite number in [-20, 20], got nan"),
        ("[render]\nseed = -1", "[render] seed must be an integer in [0, 4294967295], got -1"),
        ("[camera]\nfov = inf", "[camera] fov must be a finite number in [0.01, 179], got inf"),
        ("[camera]\nfov = 0", "[camera] fov must be a finite number in [0.01, 179], got 0"),
        ("[camera]\nfov = 1e-320", "fov must be a finite number in [0.01, 179], got 1e-320"),
        ("[camera]\nfov = 179.5", "fov must be a finite number in [0.01, 179], got 179.5"),
        ("[camera]\nelevation = 90", "elevation must be a finite number in [-89.9, 89.9], got 90"),
        (
            "[camera]\nelevation = 89.99999999999999",
            "elevation must be a finite number in [-89.9, 89.9], got 89.99999999999999",
        ),
        ("[light]\nfill_intensity = 1e30", "fill_intensity must be a finite number in [0, 1e+06]"),
        ("[light]\nenv_intensity = 1e308", "env_intensity must be a finite number in [0, 1e+06]"),
        ("[light]\nkey_size = 1e308", "[light] key_size must be a finite number in [0, 1]"),
        ("[camera]\nmargin = 0", "[camera] margin must be a finite number in [0.1, 100], got 0"),
        ("[camera]\npath = 3", "[camera] path must be one of"),
        ("[ground]\nenabled = 'yes'", '[ground] enabled must be true or false, got "yes"'),
        ("[ground]\ncolor = [0.1, 0.2]", "[ground] color must be a list of 3 items"),
        ("[material]\nunlit_weights = 0", "unlit_weights must be true or false, got 0"),
        ("[light]\nkey_intensity = -1", "key_intensity must be a finite number in [0, 1e+06]"),
        ("[light]\nrim_azimuth = inf", "[light] rim_azimuth must be a finite number, got inf"),
        ("[render]\nwidth = 64\n[render.x]\ny = 1", "unknown key 'x' in [render]"),
        ("render = 3", "[render] must be a table"),
    ],
)
def test_scene_values(tmp_path, text, message):
    p = tmp_path / "scene.toml"
    p.write_text(text)
    with pytest.raises(InputError) as err:
        load_scene(p)
    assert str(err.value).startswith(f"{p}: ") and message in str(err.value)


def test_scene_normalizes_values():
    s = parse_scene({"render": {"width": 64.0}, "ground": {"color": [0, 0, 1]}})
    assert s.render.width == 64 and isinstance(s.render.width, int)
    assert s.ground.color == (0.0, 0.0, 1.0)
    assert s.replace(render={"spp": 4}).render.spp == 4
    with pytest.raises(InputError, match=r"<arguments>: \[render\] spp must be an integer"):
        s.replace(render={"spp": 0})


# ----------------------------------------------------------------------------- run configs


def _gltf(path: Path, *, seconds: float = 1.0, clip: str = "move") -> Path:
    """A triangle translated along x over ``seconds``, one clip named ``clip``."""
    tri = np.array([[0, 0, 0], [1, 0, 0], [0, 1, 0]], dtype=np.float32)
    times = np.array([0.0, seconds], dtype=np.float32)
    moves = np.array([[0, 0, 0], [1, 0, 0]], dtype=np.float32)
    blob = tri.tobytes() + times.tobytes() + moves.tobytes()
    views = [(0, 36), (36, 8), (44, 24)]
    doc = {
        "asset": {"version": "2.0"},
        "scene": 0,
        "scenes": [{"nodes": [0]}],
        "nodes": [{"mesh": 0}],
        "meshes": [{"primitives": [{"attributes": {"POSITION": 0}}]}],
        "buffers": [
            {
                "byteLength": len(blob),
                "uri": "data:application/octet-stream;base64," + base64.b64encode(blob).decode(),
            }
        ],
        "bufferViews": [{"buffer": 0, "byteOffset": o, "byteLength": n} for o, n in views],
        "accessors": [
            {
                "bufferView": 0,
                "componentType": 5126,
                "count": 3,
                "type": "VEC3",
                "min": [0, 0, 0],
                "max": [1, 1, 0],
            },
            {
                "bufferView": 1,
                "componentType": 5126,
                "count": 2,
                "type": "SCALAR",
                "min": [0.0],
                "max": [seconds],
            },
            {"bufferView": 2, "componentType": 5126, "count": 2, "type": "VEC3"},
        ],
        "animations": [
            {
                "name": clip,
                "samplers": [{"input": 1, "output": 2, "interpolation": "LINEAR"}],
                "channels": [{"sampler": 0, "target": {"node": 0, "path": "translation"}}],
            }
        ],
    }
    path.write_text(json.dumps(doc))
    return path


def _run_config(tmp_path: Path, text: str) -> Path:
    p = tmp_path / "run.toml"
    p.write_text(text)
    return p


THROWN = "[[inputs]]\nsource = 'builtin:thrown'\n"  # 24 frames


@pytest.mark.parametrize(
    ("text", "message"),
    [
        (THROWN + "fps = 0", "inputs[0].fps must be a finite number > 0, got 0"),
        (THROWN + "fps = nan", "inputs[0].fps must be a finite number > 0, got nan"),
        (THROWN + "frames = 5", 'inputs[0].frames must be a frame range "A:B" (a string), got 5'),
        (THROWN + "frames = 'x'", 'inputs[0].frames must be a frame range "A:B" with integers'),
        (THROWN + "frames = '30:40'", 'inputs[0].frames = "30:40" goes past the end'),
        (THROWN + "frames = '0:40'", "(24 frames: the widest range is 0:24)"),
        (THROWN + "frames = '5:6'", 'inputs[0].frames = "5:6" keeps 1 of 24 frames'),
        (THROWN + "name = 3", "inputs[0].name must be a non-empty string, got 3"),
        ("[[inputs]]\nsource = 'builtin:teapot'", "inputs[0].source must be builtin:NAME with"),
        ("[[inputs]]\nsource = 3", "inputs[0].source must be a non-empty string, got 3"),
        ("[[inputs]]\nsource = 'gone.glb'", "inputs[0]: source "),
        ("inputs = 3", "inputs must be a non-empty list, got 3"),
        ("inputs = []", "needs at least one [[inputs]] table"),
        ("name = 3\n" + THROWN, "name must be a non-empty string, got 3"),
        ("seed = 1.5\n" + THROWN, "seed must be an integer >= 0, got 1.5"),
        ("styles = 3\n" + THROWN, "styles must be a list, got 3"),
        (THROWN + "[render]\nwidth = 0", "[render] width must be an integer in [1, 16384], got 0"),
        (THROWN + "[render]\nspp = 'x'", "[render] spp must be an integer in [1, 1048576]"),
        (THROWN + "[render]\nenabled = 'no'", '[render] enabled must be true or false, got "no"'),
        (THROWN + "[render]\nframes = [30]", "[render] frames[0] = 30 is past the end of input"),
        (THROWN + "[render]\nframes = 3", "[render] frames must be a non-empty list, got 3"),
        (THROWN + "[metrics]\nevery = 0", "[metrics] every must be an integer >= 1, got 0"),
        (THROWN + "[metrics]\nintersections = 'no'", "intersections must be true or false"),
        (THROWN + "[baselines]\nnaive = 'yes'", "[baselines] naive must be true or false"),
        (
            THROWN + "[baselines]\nswept = { frames = [3], grid_res = 0 }",
            "[baselines] swept.grid_res must be an integer in [2, 1024], got 0",
        ),
        (
            THROWN + "[baselines]\nswept = { frames = [30] }",
            "[baselines] swept.frames[0] = 30 is past the end of input 'thrown' (24 frames",
        ),
        (THROWN + "[baselines]\nswept = { frames = [] }", "swept.frames must be a non-empty list"),
        (
            THROWN + "[baselines]\nswept = { frames = [3], steps = 0 }",
            "[baselines] swept.steps must be an integer in [1, 10000], got 0",
        ),
        (
            THROWN + "[[styles]]\nname = 's'\n[[styles.ops]]\nop = 'speed'\nalpha = []",
            "styles[0].ops[0].alpha is an empty sweep, got []",
        ),
        (
            THROWN + "[[styles]]\nname = 's'\nweights = { smoothing = [] }",
            "styles[0].weights.smoothing is an empty sweep",
        ),
        (
            THROWN + "[[styles]]\nname = 's'\n[[styles.ops]]\nop = 'stepped'\nevery = ['x']",
            'ops[0] (stepped): every must be an integer >= 1, got "x"',
        ),
        (THROWN + "[[styles]]\nname = 's'\nweights = 3", "[weights] must be a table, got 3"),
        (THROWN + "[[styles]]\nname = 3", "styles[0].name must be a non-empty string, got 3"),
    ],
)
def test_run_config_fully_validated_at_load(tmp_path, text, message):
    p = _run_config(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_run_config(p)
    assert str(err.value).startswith(str(p)) and message in str(err.value), str(err.value)


def test_run_config_checks_gltf_clips_and_frames(tmp_path):
    _gltf(tmp_path / "tri.gltf", seconds=1.0)  # 25 frames at 24 fps, 13 at 12 fps
    base = "[[inputs]]\nsource = 'tri.gltf'\n"
    assert len(load_run_config(_run_config(tmp_path, base + "clip = 'move'")).jobs) == 1
    assert len(load_run_config(_run_config(tmp_path, base + "clip = 0\nframes='0:25'")).jobs) == 1
    for extra, message in [
        ("clip = 'run'", 'inputs[0].clip must be one of the clips of the file ("move"), got "run"'),
        ("clip = 1", "inputs[0].clip must be a clip index in [0, 1), got 1"),
        ("clip = -1", "inputs[0].clip must be a clip name or an index >= 0, got -1"),
        ("clip = true", "inputs[0].clip must be a clip name or an index >= 0, got true"),
        ("frames = '0:26'", "(25 frames: the widest range is 0:25)"),
        ("fps = 12\nframes = '0:20'", "(13 frames: the widest range is 0:13)"),
        ("[baselines]\nswept = { frames = [25] }", "swept.frames[0] = 25 is past the end"),
    ]:
        p = _run_config(tmp_path, base + extra)
        with pytest.raises(InputError) as err:
            load_run_config(p)
        assert str(err.value).startswith(str(p)) and message in str(err.value), str(err.value)
    # a sweep list with values expands into one job per value
    text = base + "[[styles]]\nname = 's'\n[[styles.ops]]\nop = 'scale'\nlength = [1, 2]"
    assert len(load_run_config(_run_config(tmp_path, text)).jobs) == 2


def test_run_config_input_option_is_validated(tmp_path):
    p = _run_config(tmp_path, THROWN)
    with pytest.raises(InputError, match=r"inputs\[0\] \(--input\).source must be builtin:NAME"):
        load_run_config(p, inputs=["builtin:teapot"])
    with pytest.raises(InputError, match="no such file or folder"):
        load_run_config(p, inputs=[str(tmp_path / "gone.npz")])


# ----------------------------------------------------------------------------- study designs

DESIGN = """
participants = 2
[video]
width = 64
height = 64
fps = 24
duration = 0.5
{video}
[[factors]]
name = "intensity"
levels = [0.5, 1.5]
[animations.a]
source = "builtin:thrown"
{anim}
[presentation]
{presentation}
"""


@pytest.mark.parametrize(
    ("video", "anim", "presentation", "message"),
    [
        ("spp = 0", "", "", "[video] spp must be an integer in [1, 1048576], got 0"),
        ("crf = nan", "", "", "[video] crf must be a finite number in [0, 51], got nan"),
        ("fit = 1", "", "", '[video] fit must be one of "loop", "hold", "strict", got 1'),
        ("", "frames = 5", "", '[animations.a] frames must be a frame range "A:B"'),
        ("", "frames = '20:30'", "", '[animations.a] frames = "20:30" goes past the end'),
        ("", "clip = 'x'", "", "[animations.a]: built-in animations have no clips"),
        ("fit = 'strict'", "frames = '0:6'", "", "[animations.a] has 6 frames at 24 fps"),
        ("", "", "no_repeat = 'no'", '[presentation] no_repeat must be true or false, got "no"'),
        ("", "", "max_tries = 0", "[presentation] max_tries must be an integer in [1, 1000000]"),
        ("", "", "order = 'random'", '[presentation] order must be one of "latin", "shuffle"'),
    ],
)
def test_design_values(tmp_path, video, anim, presentation, message):
    p = tmp_path / "design.toml"
    p.write_text(DESIGN.format(video=video, anim=anim, presentation=presentation))
    with pytest.raises(InputError) as err:
        load_design(p)
    assert str(err.value).startswith(str(p)) and message in str(err.value), str(err.value)


def test_design_counts_and_levels(tmp_path):
    p = tmp_path / "design.toml"
    good = DESIGN.format(video="", anim="", presentation="")
    p.write_text(good)
    assert len(load_design(p).stimuli) == 2
    for old, new, message in [
        ("participants = 2", "participants = 2.5", "participants must be an integer in [1, "),
        (
            "duration = 0.5",
            "duration = inf",
            "[video] duration must be a finite number in (0, 3600]",
        ),
        ("fps = 24", "fps = 0", "[video] fps must be a finite number in (0, 1000], got 0"),
        ("participants = 2", "participants = true", "participants must be an integer"),
        ("[0.5, 1.5]", "[0.5, 'x']", 'levels[1]: intensity must be a finite number >= 0, got "x"'),
        ('"intensity"', '"stepped"', "levels[0]: stepped must be an integer >= 1, got 0.5"),
    ]:
        p.write_text(good.replace(old, new))
        with pytest.raises(InputError) as err:
            load_design(p)
        assert message in str(err.value), str(err.value)


# ----------------------------------------------------------------------------- command line


@pytest.mark.parametrize(
    ("args", "message"),
    [
        (["info", "builtin:thrown", "--fps", "inf"], "must be a finite number in (0, 1000]"),
        (["info", "builtin:thrown", "--fps", "nan"], "must be a finite number in (0, 1000]"),
        (["info", "builtin:thrown", "--fps", "0"], "must be a finite number in (0, 1000]"),
        (["bake", "builtin:thrown", "--out", "o", "--smoothing", "inf"], "--smoothing"),
        (["run", "c.toml", "--out", "o", "--scheduler", "nohost"], "HOST:PORT or tcp://HOST:PORT"),
        (["run", "c.toml", "--out", "o", "--scheduler", "tcp://h:0"], "port in [1, 65535]"),
        (["run", "c.toml", "--out", "o", "--scheduler", "udp://h:1"], "HOST:PORT"),
        (["render", "builtin:thrown", "--out", "o", "--res", "0x8"], "in [1, 16384] pixels"),
    ],
)
def test_cli_options_are_validated(tmp_path, monkeypatch, args, message):
    monkeypatch.chdir(tmp_path)
    (tmp_path / "c.toml").write_text(THROWN)
    r = CliRunner().invoke(main, args)
    assert r.exit_code == 2 and message in r.stderr and "Traceback" not in r.output


def test_cli_scheduler_address_forms():
    from harness.cli import _scheduler_option

    for ok in ("127.0.0.1:8786", "tcp://host.example:8786", "tcp://[::1]:8786", "h:1"):
        assert _scheduler_option(None, None, ok) == ok  # type: ignore[arg-type]


def test_cli_safety_net(monkeypatch):
    import harness.cli as cli

    def raise_(err):
        def load(*args, **kwargs):
            raise err

        return load

    monkeypatch.setattr(
        cli, "load_animation", raise_(PermissionError(13, "Permission denied", "/x/y.glb"))
    )
    r = CliRunner().invoke(main, ["info", "builtin:thrown"])
    assert r.exit_code == 2 and r.stderr == "error: /x/y.glb: Permission denied\n"
    monkeypatch.setattr(cli, "load_animation", raise_(KeyError("positions")))
    r = CliRunner().invoke(main, ["info", "builtin:thrown"])
    assert r.exit_code == 1
    assert r.stderr == (
        "error: internal error (KeyError: 'positions'); run with -vv for the traceback\n"
    )
    r = CliRunner().invoke(main, ["-vv", "info", "builtin:thrown"])
    assert r.exit_code == 1 and "Traceback (most recent call last)" in r.stderr
    assert r.stderr.rstrip().splitlines()[-1].startswith("error: internal error (KeyError")
    # click's own usage errors stay as they are
    r = CliRunner().invoke(main, ["info"])
    assert r.exit_code == 2 and "Missing argument 'INPUT'" in r.stderr


def test_run_config_counts_npz_and_mesh_sequence_frames(tmp_path):
    from harness.io.npzcache import save_npz

    save_npz(capsule_translate(n_frames=7), tmp_path / "a.npz", compress=True)
    p = _run_config(tmp_path, "[[inputs]]\nsource = 'a.npz'\nframes = '0:8'")
    with pytest.raises(InputError, match=r"\(7 frames: the widest range is 0:7\)"):
        load_run_config(p)
    assert len(load_run_config(_run_config(tmp_path, "[[inputs]]\nsource = 'a.npz'")).jobs) == 1
    (tmp_path / "empty").mkdir()
    p = _run_config(tmp_path, "[[inputs]]\nsource = 'empty'")
    with pytest.raises(InputError, match=r"inputs\[0\]: source .*empty: directory holds no"):
        load_run_config(p)
    p = _run_config(tmp_path, "[[inputs]]\nsource = 'a.npz'\nclip = 'x'")
    with pytest.raises(InputError, match=r"inputs\[0\]: only glTF inputs have animation clips"):
        load_run_config(p)


# ----------------------------------------------------------------------------- names

LONG = "x" * 5000


def test_names_are_bounded():
    from harness.validate import MAX_NAME_LENGTH, as_name

    assert MAX_NAME_LENGTH == 200
    assert as_name("y" * 200, "f", "name") == "y" * 200
    with pytest.raises(InputError) as err:
        as_name("y" * 201, "f", "name")
    assert str(err.value).startswith(
        'f: name must be a name of at most 200 characters, got 201 characters: "yyy'
    )
    assert len(str(err.value)) < 200  # the name itself is cut in the message
    with pytest.raises(InputError, match=r'one line \(no control characters\), got "a\\nb"'):
        as_name("a\nb", "f", "name")
    with pytest.raises(InputError, match="name must be a non-empty string, got 3"):
        as_name(3, "f", "name")
    assert show("a\tb\x00") == '"a\\tb\\x00"'  # messages stay on one line


def test_style_file_name_is_bounded(tmp_path):
    p = _style(tmp_path, f'name = "{LONG}"\n')
    with pytest.raises(InputError) as err:
        load_style(p)
    assert str(err.value).startswith(f"{p}: name must be a name of at most 200 characters")
    assert "got 5000 characters" in str(err.value)
    long_stem = _style(tmp_path, "", name="s" * 220 + ".toml")  # a default name: the stem
    assert load_style(long_stem).name == "s" * 220


@pytest.mark.parametrize(
    ("text", "key"),
    [
        (f'name = "{LONG}"\n' + THROWN, "name"),
        (THROWN + f'name = "{LONG}"\n', "inputs[0].name"),
        (THROWN + f'[[styles]]\nname = "{LONG}"\n', "styles[0].name"),
        (THROWN + f'[[styles]]\nfile = "s.toml"\nname = "{LONG}"\n', "styles[0].name"),
        (THROWN + '[[styles]]\nname = "a\\nb"\n', "styles[0].name"),
    ],
)
def test_run_config_names_are_bounded(tmp_path, text, key):
    (tmp_path / "s.toml").write_text('name = "s"\n')
    p = _run_config(tmp_path, text)
    with pytest.raises(InputError) as err:
        load_run_config(p)
    assert str(err.value).startswith(f"{p}: {key} must be a name"), str(err.value)


def test_run_with_a_5000_character_style_name_fails_fast(tmp_path):
    import budgets

    p = _run_config(tmp_path, THROWN + f'[[styles]]\nname = "{LONG}"\n')
    with budgets.at_most_lines(200_000):  # refused while reading the config
        result = CliRunner().invoke(main, ["run", str(p), "--out", str(tmp_path / "out")])
    assert result.exit_code == 2
    lines = result.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith(f"error: {p}: styles[0].name must be a name")
    assert not (tmp_path / "out").exists()


def test_run_config_sweep_names_may_grow_past_the_bound(tmp_path):
    name = "n" * 200
    p = _run_config(
        tmp_path,
        THROWN + f'[[styles]]\nname = "{name}"\n[[styles.ops]]\nop = "speed"\nalpha = [0.5, 1]\n',
    )
    cfg = load_run_config(p)
    assert [j.style["name"] for j in cfg.jobs] == [
        f"{name}[speed.alpha=0.5]",
        f"{name}[speed.alpha=1]",
    ]


def test_run_config_sweep_of_2_pow_200_is_refused_at_once(tmp_path):
    import budgets

    p = _run_config(
        tmp_path,
        THROWN
        + "[[styles]]\nname = 's'\n"
        + "[[styles.ops]]\nop = 'speed'\nalpha = [1, 2]\n" * 200,
    )
    with budgets.at_most_lines(200_000), pytest.raises(InputError, match=r"about 1e60 styles"):
        load_run_config(p)  # counted, never enumerated


def test_run_config_sweep_size_is_bounded(tmp_path):
    values = "[" + ", ".join(str(v) for v in range(1, 101)) + "]"
    p = _run_config(
        tmp_path,
        THROWN
        + "[[styles]]\nname = 's'\n"
        + f"[[styles.ops]]\nop = 'stepped'\nevery = {values}\n"
        + f"[[styles.ops]]\nop = 'scale'\nlength = {values}\n"
        + "[[styles.ops]]\nop = 'speed'\nalpha = [1, 2]\n",
    )
    with pytest.raises(InputError) as err:
        load_run_config(p)
    assert str(err.value) == (
        f"{p}: styles[0]: the sweep lists make 20000 styles (100 x 100 x 2 values), more "
        "than 10000: sweep fewer values or split the run"
    )
