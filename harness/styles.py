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
    method = "secant"            # or "naive" (n.v, [JK05])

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

Unknown keys and unknown operations are errors naming the key and the file.
"""

from __future__ import annotations

import importlib
import importlib.util
import os
import sys
from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from harness.errors import InputError, read_toml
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

_WEIGHT_KEYS = {
    "smoothing",
    "velocity",
    "bone_axis",
    "collinearity",
    "use_skeleton",
    "per_part",
    "method",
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
}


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

    def to_dict(self) -> dict[str, Any]:
        """The resolved style, as written into manifests."""
        w = self.weights
        return {
            "name": self.name,
            "source": self.source,
            "weights": {k: getattr(w, k) for k in sorted(_WEIGHT_KEYS)},
            "ops": [dict(op) for op in self.ops],
        }


def default_style_spec(weights: WeightOptions | None = None) -> StyleSpec:
    """The identity style (``beta = delta_bar``) with the paper's weight options."""
    return StyleSpec(name="identity", weights=weights or WeightOptions())


def _check_keys(where: str, table: Mapping[str, Any], allowed: set[str], what: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        known = ", ".join(sorted(allowed)) or "none"
        raise InputError(where, f"unknown key {unknown[0]!r} in {what} (allowed: {known})")


def parse_style(data: Mapping[str, Any], *, source: str, base_dir: str = ".") -> StyleSpec:
    """Validate a style table (from TOML) into a :class:`StyleSpec`.

    Raises
    ------
    InputError
        Naming ``source`` and the unknown key, operation or bad value.
    """
    _check_keys(source, data, {"name", "weights", "ops"}, "the style")
    weights_table = data.get("weights", {})
    if not isinstance(weights_table, Mapping):
        raise InputError(source, "[weights] must be a table")
    _check_keys(source, weights_table, _WEIGHT_KEYS, "[weights]")
    try:
        weights = WeightOptions(**weights_table)
    except (TypeError, ValueError) as err:
        raise InputError(source, f"[weights]: {err}") from None
    ops = data.get("ops", [])
    if not isinstance(ops, list) or not all(isinstance(o, Mapping) for o in ops):
        raise InputError(source, "ops must be an array of tables ([[ops]])")
    for i, op in enumerate(ops):
        kind = op.get("op")
        if kind not in _OP_KEYS:
            raise InputError(
                source, f"ops[{i}]: unknown op {kind!r} (known: {', '.join(sorted(_OP_KEYS))})"
            )
        _check_keys(source, op, _OP_KEYS[kind] | {"op"}, f"ops[{i}] ({kind})")
        if kind == "painted" and ("file" in op) == ("attribute" in op):
            raise InputError(source, f"ops[{i}] (painted): give exactly one of file or attribute")
        if kind == "custom" and not isinstance(op.get("function"), str):
            raise InputError(source, f"ops[{i}] (custom): function = 'module:function' is required")
    name = data.get("name", Path(source).stem if source != "<default>" else "identity")
    if not isinstance(name, str) or not name:
        raise InputError(source, "name must be a non-empty string")
    spec = StyleSpec(
        name=name,
        weights=weights,
        ops=tuple(dict(o) for o in ops),
        base_dir=base_dir,
        source=source,
        raw=dict(data),
    )
    # Build once without a mesh to surface bad parameters now rather than mid-run.
    for i, op in enumerate(spec.ops):
        if op["op"] not in ("painted", "custom"):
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
    return parse_style(data, source=str(p), base_dir=str(p.parent))


def build_style(spec: StyleSpec, anim: AnimatedMesh | None = None) -> Style:
    """The :class:`smear.Style` of a spec, resolving painted weights against ``anim``."""
    return Style(
        operations=tuple(_make_op(spec, i, op, anim) for i, op in enumerate(spec.ops)),
        name=spec.name,
    )


def _make_op(spec: StyleSpec, i: int, op: Mapping[str, Any], anim: AnimatedMesh | None) -> Any:
    kind = op["op"]
    args = {k: v for k, v in op.items() if k != "op"}
    where = f"ops[{i}] ({kind})"
    try:
        if kind == "identity":
            return Identity()
        if kind == "scale":
            return Scale(length=_num(args.get("length", 1.0), "length"))
        if kind == "lengths":
            return Lengths(
                past=_num(args.get("past", 1.0), "past"),
                future=_num(args.get("future", 1.0), "future"),
            )
        if kind == "clamp":
            return Clamp(keep=args.get("keep", "past"))
        if kind == "speed":
            return Speed(
                alpha=_num(args.get("alpha", 1.0), "alpha"),
                normalize=bool(args.get("normalize", False)),
            )
        if kind == "noise":
            seed = args.get("seed", 0)
            if not isinstance(seed, int) or seed < 0:
                raise StyleError(f"seed must be a non-negative integer, got {seed!r}")
            return Noise(
                scale=_num(args.get("scale", 0.1), "scale"),
                weight=_num(args.get("weight", 1.0), "weight"),
                seed=seed,
            )
        if kind == "stepped":
            return Stepped(every=args.get("every", 2), offset=args.get("offset", 0))
        if kind == "painted":
            return Painted(_painted_values(spec, args, anim))
        if kind == "custom":
            func, label = _load_function(spec, args["function"])
            params = args.get("params", {})
            if not isinstance(params, Mapping):
                raise StyleError("params must be a table")
            return Custom(func=func, params=dict(params), name=label)
    except StyleError as err:
        raise InputError(spec.source, f"{where}: {err}") from None
    raise InputError(spec.source, f"{where}: unknown op")  # pragma: no cover (validated)


def _num(value: Any, key: str) -> float:
    if isinstance(value, bool) or not isinstance(value, int | float) or not np.isfinite(value):
        raise StyleError(f"{key} must be a finite number, got {value!r}")
    return float(value)


def _painted_values(spec: StyleSpec, args: Mapping[str, Any], anim: AnimatedMesh | None):
    column = args.get("column")
    if "attribute" in args:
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


def _load_function(spec: StyleSpec, ref: str) -> tuple[Callable[..., Any], str]:
    module_name, sep, func_name = ref.rpartition(":")
    if not sep or not module_name or not func_name:
        raise StyleError(f"function must be 'module:function', got {ref!r}")
    try:
        if module_name.endswith(".py"):
            file = (Path(spec.base_dir) / module_name).resolve()
            if not file.is_file():
                raise StyleError(f"custom style file {file} not found")
            mod_id = f"smear_custom_{abs(hash(str(file)))}"
            mspec = importlib.util.spec_from_file_location(mod_id, file)
            if mspec is None or mspec.loader is None:
                raise StyleError(f"cannot import {file}")
            module = importlib.util.module_from_spec(mspec)
            sys.modules[mod_id] = module
            mspec.loader.exec_module(module)
        else:
            module = importlib.import_module(module_name)
    except StyleError:
        raise
    except Exception as err:  # a user's module may raise anything on import
        raise StyleError(f"cannot import {module_name!r}: {type(err).__name__}: {err}") from None
    func = getattr(module, func_name, None)
    if not callable(func):
        raise StyleError(f"{module_name!r} has no function {func_name!r}")
    return func, ref
