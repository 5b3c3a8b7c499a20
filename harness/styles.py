"""Style files: TOML declarations of weight options and a chain of stylization functions.

Example (``experiments/styles/noise_past.toml``)::

    name = "noise-past"          # optional, defaults to the file name

    [weights]                    # optional, every key optional (paper defaults)
    smoothing = 2                # Eq. (4) half window k
    velocity = "central"         # or "forward"
    bone_axis = true             # Fig. 3c (false: Fig. 3b)
    collinearity = true          # Fig. 4c (false: Fig. 4b)
    use_skeleton = true          # false: treat a character as an object without skeleton
    per_part = false             # without skeleton: one body part per mesh part
    method = "secant"            # 2023 secant planes (also "plane"), "ribbon" (the 2024
                                 # follow-up, smear/ribbon.py) or "naive" (n.v, [JK05])
    prune = ["handslot.l"]       # bones to ignore (each uses its closest kept ancestor)

    [[ops]]                      # applied in order to beta = delta_bar (Eq. 5)
    op = "noise"                 # Eq. (8)
    scale = 0.15
    weight = 1.5
    seed = 0

    [[ops]]
    op = "clamp"
    keep = "past"                # delta_bar^- = min(delta_bar, 0)

Operations and their keys:

============  ==========================================================================
``op``        keys
============  ==========================================================================
identity      (none)
scale         ``length`` (global smear length)
lengths       ``past``, ``future`` (separate lengths toward the past and the future)
clamp         ``keep`` = ``"past"`` or ``"future"``
speed         ``alpha``, ``normalize`` (Eq. 7)
noise         ``scale``, ``weight``, ``seed`` (Eq. 8, Worley F1 on the first frame)
painted       ``file`` (``.npy`` or ``.csv``, relative to the style file) or ``attribute``
              (a vertex attribute of the input, e.g. ``_SMEAR``), optional ``column``
stepped       ``every`` (2: on twos, 3: on threes), ``offset``
custom        ``function`` = ``"module:function"`` or ``"path/to/file.py:function"``
              (relative to the style file), ``params`` = table of keyword arguments
============  ==========================================================================

Every value is read with the shared readers of :mod:`harness.validate` (types, ranges,
finiteness; booleans only as ``true`` / ``false``). Unknown keys, unknown operations and
bad values are errors naming the file, the key and the value given.

Plug-ins
--------
``path/to/file.py:function`` loads only from the style file's folder (or below, after
resolving symlinks and ``..``) or from the folders listed in ``SMEAR_PLUGIN_PATH``
(``os.pathsep``-separated; a relative path is looked up there too); an importable
``module:function`` is allowed; anything else is refused with the reason. ``params`` are
checked against the function's signature before anything runs, and a function that raises,
calls ``sys.exit`` or returns anything but a finite ``(T,n)`` array ends in one
:class:`~smear.StyleError` naming the function and the style file.
"""

from __future__ import annotations

import contextlib
import hashlib
import importlib
import importlib.util
import inspect
import os
import sys
import time
from collections.abc import Callable, Iterator, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import InputError, read_toml
from harness.validate import Where, as_name, as_str, check_keys, show
from smear import (
    AnimatedMesh,
    Clamp,
    Custom,
    Identity,
    Lengths,
    Noise,
    Painted,
    Scale,
    Speed,
    Stepped,
    Style,
    StyleError,
    WeightOptions,
)
from smear.effects import (
    DIRECTIONS,
    FALLOFFS,
    MAX_COPIES,
    MAX_LINE_COUNT,
    MAX_LINE_SAMPLES,
    EffectError,
    Effects,
    Lines,
    Multiples,
)
from smear.pipeline import WEIGHT_METHOD_ALIASES, WEIGHT_METHODS
from smear.velocity import VELOCITY_METHODS

_WEIGHT_KEYS = {
    "smoothing",
    "velocity",
    "bone_axis",
    "collinearity",
    "use_skeleton",
    "per_part",
    "method",
    "prune",
    "camera_space",
}
_OP_KEYS: dict[str, set[str]] = {
    "identity": set(),
    "scale": {"length"},
    "lengths": {"past", "future"},
    "clamp": {"keep"},
    "speed": {"alpha", "normalize"},
    "noise": {"scale", "weight", "seed"},
    "painted": {"file", "attribute", "column"},
    "stepped": {"every", "offset"},
    "custom": {"function", "params"},
    # the other two smear effects: they read the final beta and do not change it
    "multiples": {"copies", "span", "direction", "falloff", "threshold", "function", "params"},
    "lines": {
        "count",
        "length",
        "threshold",
        "width",
        "taper",
        "seed",
        "samples",
        "min_speed",
        "function",
        "params",
    },
}
#: Operations that are effects drawn from beta rather than changes of beta.
EFFECT_OPS = ("multiples", "lines")


@dataclass(frozen=True)
class StyleSpec:
    """A style file resolved: the weight options, the operations as declared, and where
    relative paths start. :func:`build_style` turns it into a :class:`smear.Style` for a
    given input (painted attributes need the mesh)."""

    name: str
    weights: WeightOptions
    ops: tuple[Mapping[str, Any], ...] = ()
    base_dir: str = "."
    source: str = "<default>"
    raw: Mapping[str, Any] = field(default_factory=dict)
    elongate: bool = True

    def to_dict(self) -> dict[str, Any]:
        """The resolved style, as written into manifests."""
        w = self.weights
        out: dict[str, Any] = {
            "name": self.name,
            "source": self.source,
            # prune only when set, so that the ids of earlier jobs do not change
            "weights": {
                k: list(w.prune) if k == "prune" else getattr(w, k)
                for k in sorted(_WEIGHT_KEYS)
                if (k != "prune" or w.prune) and (k != "camera_space" or w.camera_space)
            },
            "ops": [dict(op) for op in self.ops],
        }
        if not self.elongate:  # only when off, so that existing job ids do not change
            out["elongate"] = False
        return out

    @property
    def effects(self) -> tuple[str, ...]:
        """The effects this style draws besides elongation (``multiples``, ``lines``)."""
        return tuple(op["op"] for op in self.ops if op["op"] in EFFECT_OPS)


def default_style_spec(weights: WeightOptions | None = None) -> StyleSpec:
    """The identity style (``beta = delta_bar``) with the paper's weight options."""
    return StyleSpec(name="identity", weights=weights or WeightOptions())


def _check_keys(where: str, table: Mapping[str, Any], allowed: set[str], what: str) -> None:
    check_keys(table, allowed, where, what)


def _weight_options(where: Where, table: Mapping[str, Any]) -> WeightOptions:
    """The ``[weights]`` table read with the shared readers (:mod:`harness.validate`)."""
    d = WeightOptions()
    return WeightOptions(
        smoothing=where.get_int(table, "smoothing", d.smoothing, ge=0),
        velocity=where.get_choice(table, "velocity", VELOCITY_METHODS, d.velocity),
        bone_axis=where.get_bool(table, "bone_axis", d.bone_axis),
        collinearity=where.get_bool(table, "collinearity", d.collinearity),
        use_skeleton=where.get_bool(table, "use_skeleton", d.use_skeleton),
        per_part=where.get_bool(table, "per_part", d.per_part),
        method=where.get_choice(
            table, "method", (*WEIGHT_METHODS, *WEIGHT_METHOD_ALIASES), d.method
        ),
        prune=_prune_names(where, table),
        camera_space=where.get_bool(table, "camera_space", d.camera_space),
    )


def _prune_names(where: Where, table: Mapping[str, Any]) -> tuple[str, ...]:
    """``prune = ["bone", ...]`` (or one comma-separated string): bone names to prune."""
    if "prune" not in table:
        return ()
    v = table["prune"]
    if isinstance(v, str):
        v = [x.strip() for x in v.split(",") if x.strip()]
    if not isinstance(v, list) or not all(isinstance(x, str) and x.strip() for x in v):
        raise where.error(f"prune must be a list of bone names, got {show(v)}")
    if len(v) > 10_000:
        raise where.error(f"prune lists {len(v)} names (at most 10000)")
    return tuple(x.strip() for x in v)


def _op_args(source: str, i: int, op: Any) -> dict[str, Any]:
    """The keys of ``ops[i]`` read and checked, defaults filled in.

    Raises
    ------
    InputError
        ``"<source>: ops[i] (<op>): <key> must be ..., got ..."``.
    """
    if not isinstance(op, Mapping):
        raise InputError(source, f"ops[{i}] must be a table, got {show(op)}")
    kind = op.get("op")
    if not isinstance(kind, str) or kind not in _OP_KEYS:
        known = ", ".join(sorted(_OP_KEYS))
        if "op" not in op:
            raise InputError(source, f"ops[{i}] needs op = one of {known}")
        given = repr(kind) if isinstance(kind, str) else show(kind)
        raise InputError(source, f"ops[{i}]: unknown op {given} (known: {known})")
    w = Where(source, f"ops[{i}] ({kind}): ")
    check_keys(op, _OP_KEYS[kind] | {"op"}, source, f"ops[{i}] ({kind})")
    if kind == "identity":
        return {}
    if kind == "scale":
        return {"length": w.get_float(op, "length", 1.0)}
    if kind == "lengths":
        return {"past": w.get_float(op, "past", 1.0), "future": w.get_float(op, "future", 1.0)}
    if kind == "clamp":
        return {"keep": w.get_choice(op, "keep", ("past", "future"), "past")}
    if kind == "speed":
        return {
            "alpha": w.get_float(op, "alpha", 1.0),
            "normalize": w.get_bool(op, "normalize", False),
        }
    if kind == "noise":
        return {
            "scale": w.get_float(op, "scale", 0.1, gt=0.0),
            "weight": w.get_float(op, "weight", 1.0),
            "seed": w.get_int(op, "seed", 0, ge=0),
        }
    if kind == "stepped":
        every = w.get_int(op, "every", 2, ge=1)
        return {"every": every, "offset": w.get_int(op, "offset", 0, ge=0, lt=every)}
    if kind == "painted":
        if ("file" in op) == ("attribute" in op):
            raise w.error("give exactly one of file or attribute")
        return {
            "file": w.get_str(op, "file", None),
            "attribute": w.get_str(op, "attribute", None),
            "column": w.get_int(op, "column", None, ge=0),
        }
    if kind in EFFECT_OPS:
        return _effect_args(w, kind, op)
    # custom
    if "function" not in op:
        raise w.error("function = 'module:function' is required")
    return {
        "function": w.get_str(op, "function"),
        "params": dict(w.get_table(op, "params", {})),
    }


def _effect_args(w: Where, kind: str, op: Mapping[str, Any]) -> dict[str, Any]:
    """Keys of a ``multiples`` or ``lines`` op (defaults of :mod:`smear.effects`)."""
    if kind == "multiples":
        d: Any = Multiples()
        out: dict[str, Any] = {
            "copies": w.get_int(op, "copies", d.copies, ge=1, le=MAX_COPIES),
            "span": w.get_float(op, "span", d.span, gt=0.0, le=1000.0),
            "direction": w.get_choice(op, "direction", DIRECTIONS, d.direction),
            "falloff": w.get_choice(op, "falloff", FALLOFFS, d.falloff),
            "threshold": w.get_float(op, "threshold", d.threshold, ge=0.0),
        }
    else:
        d = Lines()
        out = {
            "count": w.get_int(op, "count", d.count, ge=1, le=MAX_LINE_COUNT),
            "length": w.get_float(op, "length", d.length, gt=0.0, le=1000.0),
            "threshold": w.get_float(op, "threshold", d.threshold, ge=0.0),
            "width": w.get_float(op, "width", d.width, gt=0.0, le=1.0),
            "taper": w.get_float(op, "taper", d.taper, ge=0.0, le=1.0),
            "seed": w.get_int(op, "seed", d.seed, ge=0),
            "samples": w.get_int(op, "samples", d.samples, ge=2, le=MAX_LINE_SAMPLES),
            "min_speed": w.get_float(op, "min_speed", d.min_speed, ge=0.0, le=1.0),
        }
    if "function" in op:
        out["function"] = w.get_str(op, "function")
        out["params"] = dict(w.get_table(op, "params", {}))
    elif "params" in op:
        raise w.error("params needs function = 'module:function'")
    return out


def parse_style(
    data: Mapping[str, Any], *, source: str, base_dir: str = ".", user_name: bool = False
) -> StyleSpec:
    """Validate a style table (from TOML) into a :class:`StyleSpec`.

    Every value is read with the shared readers of :mod:`harness.validate` (types, ranges,
    finiteness); a custom plug-in file is resolved (not run) against the trust boundary of
    :func:`plugin_file`. With ``user_name`` (a table the user wrote, e.g. a style file), a
    given ``name`` must be a name of at most :data:`~harness.validate.MAX_NAME_LENGTH`
    characters (:func:`~harness.validate.as_name`); otherwise (names a run config derives,
    e.g. ``"speed[alpha=0.5]"`` of a sweep) any non-empty string.

    Raises
    ------
    InputError
        Naming ``source`` and the unknown key, operation or bad value.
    """
    data = Where(source).check_keys(data, {"name", "weights", "ops", "elongate"}, "the style")
    weights_table = data.get("weights", {})
    if not isinstance(weights_table, Mapping):
        raise InputError(source, f"[weights] must be a table, got {show(weights_table)}")
    _check_keys(source, weights_table, _WEIGHT_KEYS, "[weights]")
    weights = _weight_options(Where(source, "[weights] "), weights_table)
    ops = data.get("ops", [])
    if not isinstance(ops, list):
        raise InputError(source, f"ops must be an array of tables ([[ops]]), got {show(ops)}")
    resolved_ops = []
    for i, op in enumerate(ops):
        args = _op_args(source, i, op)
        resolved_ops.append({"op": op["op"]} | {k: args[k] for k in op if k != "op"})
        if op["op"] == "painted" and args["file"] is not None:
            painted = Path(base_dir) / args["file"]
            if not painted.is_file():
                raise InputError(painted, "painted weights file not found")
        if op["op"] == "custom" or (op["op"] in EFFECT_OPS and "function" in args):
            try:
                module_name, _ = _split_function_ref(args["function"])
                if module_name.endswith(".py"):
                    plugin_file(module_name, base_dir)
            except StyleError as err:
                raise InputError(source, f"ops[{i}] ({op['op']}): {err}") from None
    seen_effects = [op["op"] for op in resolved_ops if op["op"] in EFFECT_OPS]
    for kind in EFFECT_OPS:
        if seen_effects.count(kind) > 1:
            raise InputError(source, f"at most one {kind} op per style")
    name = data.get("name", Path(source).stem if source != "<default>" else "identity")
    name = (
        as_name(name, source, "name")
        if user_name and "name" in data
        else as_str(name, source, "name")
    )
    spec = StyleSpec(
        name=name,
        weights=weights,
        ops=tuple(resolved_ops),
        base_dir=base_dir,
        source=source,
        raw=dict(data),
        elongate=Where(source).get_bool(data, "elongate", True),
    )
    # Build once without a mesh to surface bad parameters now rather than mid-run.
    for i, op in enumerate(spec.ops):
        if op["op"] not in ("painted", "custom", *EFFECT_OPS):
            _make_op(spec, i, op, None)
    return spec


def load_style(path: str | os.PathLike[str]) -> StyleSpec:
    """Read a style TOML file.

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown keys, bad values.
    """
    p = Path(path)
    data = read_toml(p, what="style file")
    return parse_style(data, source=str(p), base_dir=str(p.parent), user_name=True)


def build_style(spec: StyleSpec, anim: AnimatedMesh | None = None) -> Style:
    """The :class:`smear.Style` of a spec, resolving painted weights against ``anim``
    (effect ops are left to :func:`build_effects`)."""
    return Style(
        operations=tuple(
            _make_op(spec, i, op, anim)
            for i, op in enumerate(spec.ops)
            if op["op"] not in EFFECT_OPS
        ),
        name=spec.name,
    )


def build_effects(spec: StyleSpec) -> Effects:
    """The :class:`smear.Effects` of a spec: elongation on or off, multiples, lines, and
    their custom offset functions (plug-ins called as ``function(beta, ctx, **params)``)."""
    kw: dict[str, Any] = {"elongate": spec.elongate}
    for i, op in enumerate(spec.ops):
        kind = op["op"]
        if kind not in EFFECT_OPS:
            continue
        args = _op_args(spec.source, i, op)
        where = f"ops[{i}] ({kind})"
        fn_ref = args.pop("function", None)
        params = args.pop("params", {})
        try:
            kw[kind] = (Multiples if kind == "multiples" else Lines)(**args)
        except EffectError as err:
            raise InputError(spec.source, f"{where}: {err}") from None
        if fn_ref is not None:
            try:
                func, label = _load_function(spec, fn_ref)
                _check_params(func, fn_ref, params)
            except StyleError as err:
                raise InputError(spec.source, f"{where}: {err}") from None
            custom = Custom(func=func, params=params, name=f"{label!r} ({spec.source}, {where})")
            kw[f"{kind}_offset"] = custom.apply
    return Effects(**kw)


@contextlib.contextmanager
def style_errors(spec: StyleSpec) -> Iterator[None]:
    """Where a style is applied: a :class:`~smear.StyleError` or
    :class:`~smear.effects.EffectError` raised by :mod:`smear` (which names the style and
    the operation, not the file: ``smear/`` knows no files) becomes an
    :class:`~harness.errors.InputError` naming the style's file first::

        styles/fuzz.toml: style 'fuzz-style': Stepped(every=2, offset=0) produced NaN or
        infinite values

    Examples
    --------
    >>> with style_errors(spec):  # doctest: +SKIP
    ...     res = smear_animation(anim, weights=spec.weights, style=build_style(spec, anim))
    >>> check_beta(spec, res.beta)  # doctest: +SKIP
    """
    try:
        yield
    except (StyleError, EffectError) as err:
        raise InputError(spec.source, str(err)) from None


def apply_style_effects(
    anim: AnimatedMesh, spec: StyleSpec, effects: Effects, res: Any, timings: dict[str, float]
) -> Any:
    """``res`` (a :class:`smear.SmearResult` without effects) with the style's multiples
    and motion lines, each computed and timed on its own (``timings["multiples"]``,
    ``timings["lines"]``); a failure names the style's file (:func:`style_errors`)."""
    from dataclasses import replace

    from smear import StyleContext
    from smear.effects import apply_effects

    ctx = StyleContext(
        delta_bar=res.delta_bar,
        X=anim.X,
        fps=anim.fps,
        velocity=spec.weights.velocity,
        attributes=anim.attributes,
    )
    found: dict[str, Any] = {}
    for k, other in (("multiples", "lines"), ("lines", "multiples")):
        if getattr(effects, k) is None:
            continue
        t = time.perf_counter()
        with style_errors(spec):
            mult, lines = apply_effects(
                anim.X, anim.F, res.beta, res.frames, replace(effects, **{other: None}), ctx=ctx
            )
        found[k] = mult if k == "multiples" else lines
        timings[k] = time.perf_counter() - t
    return res._replace(**found)


#: Largest ``|beta|`` a bake stores: the PLY frames hold ``beta`` as float32.
BETA_MAX = float(np.finfo(np.float32).max)


def check_beta(spec: StyleSpec, beta: np.ndarray) -> None:
    """Refuse stylized weights past :data:`BETA_MAX` (finite in float64, but they would
    become infinities in the float32 outputs), naming the style's file and name.

    ``beta`` is a displacement along the trajectory in frames: values that large come
    from huge factors (a ``scale`` length of 1e39, ``lengths`` of 1e308, hundreds of
    ``stepped`` ops multiplying by ``every``, a plug-in returning huge values).

    Raises
    ------
    InputError
        ``"<style file>: style '<name>': beta reaches -3.6e+38 (frame 0, vertex 897),
        beyond the float32 range +-3.4e+38 ..."``.
    """
    b = np.asarray(beta)
    if b.size == 0 or (float(b.max()) <= BETA_MAX and float(b.min()) >= -BETA_MAX):
        return  # two reductions, no temporary (NaN is not refused here)
    big = np.abs(b) > BETA_MAX
    if not big.any():
        return
    k = int(np.flatnonzero(big.ravel())[0])
    at = ""
    if b.ndim == 2:
        f, v = np.unravel_index(k, b.shape)
        at = f"frame {int(f)}, vertex {int(v)}; "
    raise InputError(
        spec.source,
        f"style {spec.name!r}: beta reaches {float(b.ravel()[k]):.4g} "
        f"({at}{int(big.sum())} values), beyond the float32 range "
        f"+-{BETA_MAX:.4g} the frames store it in: make its factors smaller (scale length, "
        "lengths past/future, speed alpha, stepped every, a plug-in's values)",
    )


def _make_op(spec: StyleSpec, i: int, op: Mapping[str, Any], anim: AnimatedMesh | None) -> Any:
    kind = op["op"]
    args = _op_args(spec.source, i, op)
    where = f"ops[{i}] ({kind})"
    try:
        if kind == "identity":
            return Identity()
        if kind == "scale":
            return Scale(length=args["length"])
        if kind == "lengths":
            return Lengths(past=args["past"], future=args["future"])
        if kind == "clamp":
            return Clamp(keep=args["keep"])
        if kind == "speed":
            return Speed(alpha=args["alpha"], normalize=args["normalize"])
        if kind == "noise":
            return Noise(scale=args["scale"], weight=args["weight"], seed=args["seed"])
        if kind == "stepped":
            return Stepped(every=args["every"], offset=args["offset"])
        if kind == "painted":
            return Painted(_painted_values(spec, args, anim))
        if kind == "custom":
            ref = args["function"]
            func, label = _load_function(spec, ref)
            params = args["params"]
            _check_params(func, ref, params)
            return Custom(func=func, params=params, name=f"{label!r} ({spec.source}, {where})")
    except StyleError as err:
        raise InputError(spec.source, f"{where}: {err}") from None
    raise InputError(spec.source, f"{where}: unknown op")  # pragma: no cover (validated)


def _check_params(func: Callable[..., Any], ref: str, params: Mapping[str, Any]) -> None:
    """Refuse ``params`` that ``func(beta, ctx, **params)`` cannot take (unknown or missing
    keyword arguments), before anything runs."""
    try:
        sig = inspect.signature(func)
    except (TypeError, ValueError):  # builtins without a signature: checked at call time
        return
    try:
        sig.bind(None, None, **params)
    except TypeError as err:
        given = ", ".join(sorted(params)) or "none"
        raise StyleError(
            f"function {ref!r} cannot be called as {ref.rpartition(':')[2]}(beta, ctx, "
            f"**params) with params {{{given}}}: {err}"
        ) from None


def _painted_values(
    spec: StyleSpec, args: Mapping[str, Any], anim: AnimatedMesh | None
) -> np.ndarray:
    column = args.get("column")
    if args.get("attribute") is not None:
        if anim is None:
            raise StyleError("painted attribute needs an input mesh")
        name = args["attribute"]
        if name not in anim.attributes:
            have = ", ".join(sorted(anim.attributes)) or "none"
            raise StyleError(
                f"input {anim.source} has no vertex attribute {name!r} (it has: {have})"
            )
        values = np.asarray(anim.attributes[name], dtype=np.float64)
    else:
        path = Path(spec.base_dir) / args["file"]
        values = read_painted_file(path)
    if values.ndim == 2:
        if column is None:
            if values.shape[1] != 1:
                raise StyleError(
                    f"painted weights have {values.shape[1]} columns: choose one with column"
                )
            column = 0
        if not (isinstance(column, int) and 0 <= column < values.shape[1]):
            raise StyleError(f"column must be an integer in [0, {values.shape[1]})")
        values = values[:, column]
    if anim is not None and values.shape[0] != anim.n_vertices:
        raise StyleError(
            f"painted weights have {values.shape[0]} values, "
            f"{anim.source} has {anim.n_vertices} vertices"
        )
    return values


def read_painted_file(path: Path) -> np.ndarray:
    """Per-vertex values from a ``.npy`` or ``.csv`` file (one row per vertex; a header
    line is skipped)."""
    if not path.is_file():
        raise InputError(path, "painted weights file not found")
    try:
        if path.suffix.lower() == ".npy":
            values = np.load(path, allow_pickle=False)
        elif path.suffix.lower() in (".csv", ".txt"):
            try:
                values = np.loadtxt(path, delimiter=",", ndmin=1)
            except ValueError:
                values = np.loadtxt(path, delimiter=",", ndmin=1, skiprows=1)
        else:
            raise InputError(path, "painted weights must be a .npy or .csv file")
    except (OSError, ValueError) as err:
        raise InputError(path, f"cannot read painted weights: {err}") from None
    values = np.asarray(values, dtype=np.float64)
    if values.ndim not in (1, 2) or not np.isfinite(values).all():
        raise InputError(path, "painted weights must be a finite (n,) or (n,c) array")
    return values


#: Environment variable: folders (``os.pathsep``-separated) plug-in files may load from.
PLUGIN_PATH_ENV = "SMEAR_PLUGIN_PATH"


def plugin_roots(base_dir: str | os.PathLike[str]) -> list[Path]:
    """Folders a plug-in file may load from: ``base_dir`` (the style or config file's
    folder) and those of :data:`PLUGIN_PATH_ENV`, symlinks and ``..`` resolved."""
    roots = [Path(base_dir).resolve()]
    for entry in os.environ.get(PLUGIN_PATH_ENV, "").split(os.pathsep):
        if entry.strip():
            roots.append(Path(entry).expanduser().resolve())
    return roots


def plugin_file(module_name: str, base_dir: str | os.PathLike[str]) -> Path:
    """The plug-in file of ``function = "path/to/file.py:function"``, inside the trust
    boundary.

    A relative path is looked up in ``base_dir`` and then in each folder of
    ``SMEAR_PLUGIN_PATH``; an absolute one is taken as is. The file found, with symlinks
    and ``..`` resolved, must lie in ``base_dir`` or one of those folders (or below).

    Raises
    ------
    StyleError
        The file is missing, or lies outside every allowed folder (saying which they are).
    """
    roots = plugin_roots(base_dir)
    rel = Path(module_name).expanduser()
    candidates = [rel] if rel.is_absolute() else [root / rel for root in roots]
    found = next((c for c in candidates if c.is_file()), None)
    if found is None:
        looked = ", ".join(str(r) for r in ([rel] if rel.is_absolute() else roots))
        raise StyleError(f"custom style file {module_name} not found (looked in {looked})")
    file = found.resolve()
    if not any(file.is_relative_to(root) for root in roots):
        extra = [str(r) for r in roots[1:]]
        raise StyleError(
            f"refusing to load plug-in {file}: it is outside the style file's folder "
            f"{roots[0]}"
            + (f" and the {PLUGIN_PATH_ENV} folders {', '.join(extra)}" if extra else "")
            + f" (move it there, or add its folder to {PLUGIN_PATH_ENV})"
        )
    return file


def _split_function_ref(ref: str) -> tuple[str, str]:
    """``"module:function"`` or ``"path/to/file.py:function"`` split in two, checked."""
    module_name, sep, func_name = ref.rpartition(":")
    usage = (
        "function must be 'module:function' (an importable module) or "
        f"'path/to/file.py:function' (a plug-in file), got {ref!r}"
    )
    if not sep or not module_name or not func_name.isidentifier():
        raise StyleError(usage)
    if not module_name.endswith(".py") and not all(
        part.isidentifier() for part in module_name.split(".")
    ):
        raise StyleError(usage)
    return module_name, func_name


def _load_function(spec: StyleSpec, ref: str) -> tuple[Callable[..., Any], str]:
    module_name, func_name = _split_function_ref(ref)
    try:
        if module_name.endswith(".py"):
            file = plugin_file(module_name, spec.base_dir)
            mod_id = f"smear_custom_{hashlib.sha256(str(file).encode()).hexdigest()[:16]}"
            mspec = importlib.util.spec_from_file_location(mod_id, file)
            if mspec is None or mspec.loader is None:
                raise StyleError(f"cannot import {file}")
            module = importlib.util.module_from_spec(mspec)
            sys.modules[mod_id] = module
            try:
                mspec.loader.exec_module(module)
            except BaseException:
                sys.modules.pop(mod_id, None)
                raise
        else:
            module = importlib.import_module(module_name)
    except StyleError:
        raise
    except SystemExit as err:  # a plug-in must not end the program while it is imported
        raise StyleError(f"importing {module_name!r} called sys.exit({err.code!r})") from None
    except Exception as err:  # a user's module may raise anything on import
        raise StyleError(f"cannot import {module_name!r}: {type(err).__name__}: {err}") from None
    func = getattr(module, func_name, None)
    if not callable(func):
        raise StyleError(f"{module_name!r} has no function {func_name!r}")
    return func, ref
