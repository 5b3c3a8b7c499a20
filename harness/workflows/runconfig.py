"""Batch-run configs (``smear run CONFIG.toml``): inputs × styles (with sweeps) × baselines.

Example (``experiments/batch_demo.toml``)::

    name = "batch-demo"
    seed = 0                            # one seed per run, split per job

    [[inputs]]
    source = "builtin:capsule_bend"     # a file (relative to this config) or builtin:NAME
    frames = "0:24"                     # optional
    # clip = "Run", fps = 24            # optional

    [[styles]]
    name = "ours"                       # the paper's defaults, beta = delta_bar

    [[styles]]
    name = "speed"
    [[styles.ops]]
    op = "speed"
    alpha = [0.5, 1.0, 2.0]             # a list is a sweep: one job per value

    [[styles]]
    file = "styles/noise_past.toml"     # or a style file (relative to this config)

    [baselines]
    naive = true                        # delta = n.v ([JK05]) as a style
    ablations = true                    # no bone-axis constraint, no collinearity weighting
    swept = { frames = [12], grid_res = 64 }   # swept-volume baseline at these frames
    # (method = "sdf", the default, or "igl": libigl's swept_volume, rigid inputs only;
    #  iso = 0.5: the surface half a grid cell out, 0-2, default 0, for sub-cell parts)

    [metrics]
    intersections = true                # self-intersection counts (the slowest metric)
    every = 1                           # every n-th frame
    effect_coverage = false             # styles with multiples/lines: image coverage of
    effect_coverage_size = 128          #   each effect per frame (a small AOV-only pass)

    [render]                            # optional stills of each job
    frames = [12]
    width = 256
    height = 256
    spp = 4                             # every pixel's samples (default: the scene's, 4;
                                        # adaptive sampling adds 16 on average in the
                                        # noisiest 20%)

``effect_coverage`` applies to the jobs whose style draws multiples or motion lines (it is
left out of the other jobs, so their ids do not change): every metrics frame gets the
fraction of a ``effect_coverage_size`` x ``effect_coverage_size`` image each effect covers
(:func:`harness.render.coverage.effect_coverage`: the effect layers only, 1 sample, the
default scene's camera framing the clip).

Lists inside a style (its ``[weights]`` values and its ``ops`` parameters, not a custom
function's ``params``) are sweeps: the style expands into the cartesian product of them; an
empty list is an error (it would make no job).

The whole config is validated when it is read, before any job starts: every value's type,
range and finiteness (:mod:`harness.validate`), every expanded style, each input (a known
``builtin:`` name, an existing file, folder or glob, a clip the glTF file has, read without
its geometry) and every frame index (``frames`` of an input, ``[render] frames``,
``[baselines] swept.frames``) against the input's frame count where it can be told cheaply
(built-ins, glTF clips, NPZ headers, mesh sequences). Unknown keys and bad values are errors
naming the file, the key and the value.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.errors import InputError, read_toml
from harness.io.load import BUILTIN_PREFIX
from harness.render.scene import VALUE_RANGES
from harness.styles import load_style, parse_style
from harness.validate import (
    Where,
    check_clip,
    check_frame_range,
    int_item,
    parse_frames,
    show,
    source_frame_count,
)

_TOP = {"name", "seed", "inputs", "styles", "baselines", "metrics", "render"}
_INPUT = {"source", "frames", "clip", "fps", "name"}
_STYLE = {"name", "file", "weights", "ops", "elongate"}
_BASELINES = {"naive", "ablations", "swept"}
_SWEPT = {"frames", "grid_res", "steps", "method", "iso"}
_METRICS = {"intersections", "every", "enabled", "effect_coverage", "effect_coverage_size"}
_RENDER = {"frames", "width", "height", "spp", "enabled", "weights"}

#: ``[baselines] swept.method`` values (:data:`harness.baselines.swept.METHODS`, not imported
#: here so that reading a config stays light).
SWEPT_METHODS = ("sdf", "igl")
#: Largest ``iso`` of a swept volume, in grid cells (``[baselines] swept.iso``, the stimuli's;
#: :data:`harness.baselines.swept.MAX_ISO`, not imported here: reading a config stays light).
SWEPT_MAX_ISO = 2.0

#: Most styles one ``[[styles]]`` table may expand into (the product of its sweep lists).
MAX_SWEEP_VARIANTS = 10_000

#: Baseline styles of the paper's comparisons (Sec. 2.1, Figs. 3b and 4b, [JK05]).
BASELINE_STYLES: dict[str, dict[str, Any]] = {
    "naive": {"name": "naive", "weights": {"method": "naive"}},
    "no_bone_axis": {"name": "no_bone_axis", "weights": {"bone_axis": False}},
    "no_collinearity": {"name": "no_collinearity", "weights": {"collinearity": False}},
}


@dataclass(frozen=True)
class Job:
    """One unit of work: an input and either a style or a swept-volume baseline."""

    kind: str  # "style" or "swept"
    input: dict[str, Any]
    style: dict[str, Any] | None
    swept: dict[str, Any] | None
    metrics: dict[str, Any]
    render: dict[str, Any] | None
    seed: int
    base_dir: str
    label: str
    job_id: str = ""
    extra: dict[str, Any] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "kind": self.kind,
            "input": self.input,
            "style": self.style,
            "swept": self.swept,
            "metrics": self.metrics,
            "render": self.render,
            "seed": self.seed,
            "base_dir": self.base_dir,
            "label": self.label,
            "job_id": self.job_id,
        }


@dataclass(frozen=True)
class RunConfig:
    name: str
    seed: int
    jobs: tuple[Job, ...]
    source: str
    resolved: dict[str, Any]


def _check(where: str, table: Any, allowed: set[str], what: str) -> Mapping[str, Any]:
    return Where(where).check_keys(table, allowed, what)


def load_run_config(path: str | os.PathLike[str], *, inputs: list[str] | None = None) -> RunConfig:
    """Read, validate and expand a run config. ``inputs`` (``--input``) replaces its inputs.

    The whole config is checked here, before any job runs: every value's type and range
    (:mod:`harness.validate`), every style, that each input exists (a known ``builtin:``
    name, an existing file or folder, a clip the glTF file has) and that its frame range and
    the frames of ``[render]`` and ``[baselines] swept`` lie inside it (counted cheaply,
    without loading geometry).

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown keys or bad values, naming the file and the key.
    """
    p = Path(path)
    data = read_toml(p, what="run config")
    return parse_run_config(data, source=str(p), base_dir=str(p.parent), inputs=inputs)


def _parse_input(w: Where, t: Any, base_dir: str, what: str) -> tuple[dict[str, Any], int | None]:
    """One ``[[inputs]]`` table checked; returns the entry and its frame count after
    ``frames`` (``None`` where it cannot be told without loading the input)."""
    t = w.check_keys(t, _INPUT, what)
    if "source" not in t:
        raise InputError(w.path, f"{what} needs a source")
    src = w.get_str(t, "source")
    if not src.startswith(BUILTIN_PREFIX) and not Path(src).is_absolute():
        src = str((Path(base_dir) / src).resolve())
    entry: dict[str, Any] = {}
    frames = None
    if "frames" in t:
        frames = parse_frames(t["frames"], w.path, w.key("frames"))
        entry["frames"] = t["frames"]
    clip = check_clip(t["clip"], w.path, w.key("clip")) if "clip" in t else None
    if "clip" in t:
        entry["clip"] = clip
    fps = w.get_float(t, "fps", None, gt=0.0)
    if "fps" in t:
        entry["fps"] = t["fps"]
    entry["source"] = src
    default_name = src[len(BUILTIN_PREFIX) :] if src.startswith(BUILTIN_PREFIX) else Path(src).stem
    entry["name"] = w.get_name(t, "name", default_name)
    n = source_frame_count(src, clip=clip, fps=fps, where=w)
    return entry, check_frame_range(frames, n, w, text=t.get("frames"))


def _check_frames_inside(
    w: Where, key: str, frames: list[int], inputs: list[dict[str, Any]], counts: list[int | None]
) -> None:
    """Refuse frames past the end of an input (frame counts known at load time)."""
    for entry, n in zip(inputs, counts, strict=True):
        if n is None:
            continue
        for j, f in enumerate(frames):
            if f >= n:
                raise InputError(
                    w.path,
                    f"{w.key(key)}[{j}] = {f} is past the end of input {entry['name']!r} "
                    f"({n} frames: 0 to {n - 1})",
                )


def parse_run_config(
    data: Mapping[str, Any],
    *,
    source: str,
    base_dir: str = ".",
    inputs: list[str] | None = None,
) -> RunConfig:
    """Validate and expand a run table into jobs (see the module notes and
    :func:`load_run_config`); an empty sweep, like every other bad value, is an error."""
    where = source
    top = Where(source)
    top.check_keys(data, _TOP, "the run config")
    name = top.get_name(data, "name", Path(source).stem)
    seed = top.get_int(data, "seed", 0, ge=0)
    # inputs
    if inputs:
        input_tables: list[Any] = [
            {"source": str(Path(i).resolve()) if not i.startswith(BUILTIN_PREFIX) else i}
            for i in inputs
        ]
        what = "inputs[{i}] (--input)"
    else:
        raw_inputs = data.get("inputs", [])
        if isinstance(raw_inputs, list) and not raw_inputs:
            raise InputError(where, "the run config needs at least one [[inputs]] table")
        input_tables = top.get_list(data, "inputs", None, [])
        what = "inputs[{i}]"
    resolved_inputs = []
    counts: list[int | None] = []
    for i, t in enumerate(input_tables):
        label = what.format(i=i)
        entry, n = _parse_input(Where(source, label), t, base_dir, label)
        resolved_inputs.append(entry)
        counts.append(n)
    # styles
    style_tables = list(top.get_list(data, "styles", None, [], nonempty=False))
    baselines = _check(where, data.get("baselines", {}), _BASELINES, "[baselines]")
    bw = Where(source, "[baselines] ")
    if bw.get_bool(baselines, "naive", False):
        style_tables.append(BASELINE_STYLES["naive"])
    if bw.get_bool(baselines, "ablations", False):
        style_tables += [BASELINE_STYLES["no_bone_axis"], BASELINE_STYLES["no_collinearity"]]
    if not style_tables:
        style_tables = [{"name": "ours"}]
    styles: list[dict[str, Any]] = []
    for i, t in enumerate(style_tables):
        _check(where, t, _STYLE, f"styles[{i}]")
        sw = Where(source, f"styles[{i}]")
        if "file" in t:
            if set(t) - {"file", "name"}:
                raise InputError(
                    where, f"styles[{i}]: a style file cannot be combined with weights/ops"
                )
            spec = load_style(Path(base_dir) / sw.get_str(t, "file"))
            table = {
                "name": sw.get_name(t, "name", spec.name),
                **{k: v for k, v in spec.raw.items() if k != "name"},
            }
            sdir = spec.base_dir
        else:
            table = dict(t)
            sw.get_name(t, "name", None)
            sdir = base_dir
        for variant in _expand_sweeps(table, where=sw):
            # validate each expanded style now, so a typo fails before any job runs
            parsed = parse_style(variant, source=f"{where} (styles[{i}])", base_dir=sdir)
            styles.append({"table": variant, "base_dir": sdir, "effects": bool(parsed.effects)})
    names = [s["table"].get("name", "style") for s in styles]
    # metrics, render, swept
    metrics = dict(_check(where, data.get("metrics", {}), _METRICS, "[metrics]"))
    mw = Where(source, "[metrics] ")
    metrics["enabled"] = mw.get_bool(metrics, "enabled", True)
    metrics["intersections"] = mw.get_bool(metrics, "intersections", True)
    metrics["every"] = mw.get_int(metrics, "every", 1, ge=1)
    coverage = mw.get_bool(metrics, "effect_coverage", False)
    coverage_size = mw.get_int(metrics, "effect_coverage_size", 128, ge=8, le=4096)
    metrics.pop("effect_coverage", None)
    metrics.pop("effect_coverage_size", None)
    # only where a style draws effects, and only when on: other job ids stay as they were
    fx_metrics = (
        {"effect_coverage": True, "effect_coverage_size": coverage_size} if coverage else {}
    )
    render = data.get("render")
    if render is not None:
        render = dict(_check(where, render, _RENDER, "[render]"))
        rw = Where(source, "[render] ")
        enabled = rw.get_bool(render, "enabled", True)
        for key in ("width", "height", "spp"):
            if key in render:
                render[key] = rw.get_int(render, key, **VALUE_RANGES[("render", key)])
        if "weights" in render:
            render["weights"] = rw.get_bool(render, "weights")
        if "frames" in render:
            render["frames"] = rw.get_list(render, "frames", int_item(source, ge=0))
            _check_frames_inside(rw, "frames", render["frames"], resolved_inputs, counts)
        if not enabled:
            render = None
    swept = baselines.get("swept")
    if swept is not None:
        swept = dict(_check(where, swept, _SWEPT, "[baselines] swept"))
        sv = Where(source, "[baselines] swept.")
        if "frames" not in swept:
            raise InputError(where, "[baselines] swept needs frames = [list of frames]")
        swept["frames"] = sv.get_list(swept, "frames", int_item(source, ge=0))
        _check_frames_inside(sv, "frames", swept["frames"], resolved_inputs, counts)
        swept["grid_res"] = sv.get_int(swept, "grid_res", 128, ge=2, le=1024)
        if "steps" in swept:
            swept["steps"] = sv.get_int(swept, "steps", ge=1, le=10000)
        swept["method"] = sv.get_choice(swept, "method", SWEPT_METHODS, "sdf")
        if "iso" in swept:  # kept out of the table when not given (jobs keep their names)
            swept["iso"] = sv.get_float(swept, "iso", ge=0.0, le=SWEPT_MAX_ISO)
    jobs: list[Job] = []
    for inp in resolved_inputs:
        for style, label in zip(styles, _unique(names), strict=True):
            jobs.append(
                Job(
                    kind="style",
                    input=inp,
                    style=style["table"] | {"name": label},
                    swept=None,
                    metrics=(metrics | fx_metrics) if style["effects"] else metrics,
                    render=render,
                    seed=seed,
                    base_dir=style["base_dir"],
                    label=f"{inp['name']}/{label}",
                )
            )
        if swept is not None:
            jobs.append(
                Job(
                    kind="swept",
                    input=inp,
                    style=None,
                    swept=swept,
                    metrics=metrics,
                    render=render,
                    seed=seed,
                    base_dir=base_dir,
                    label=f"{inp['name']}/swept_volume",
                )
            )
    resolved = {
        "name": name,
        "seed": seed,
        "inputs": resolved_inputs,
        "styles": [s["table"] for s in styles],
        "baselines": dict(baselines),
        "metrics": metrics | fx_metrics,
        "render": render,
    }
    return RunConfig(
        name=str(name), seed=seed, jobs=tuple(_with_ids(jobs)), source=source, resolved=resolved
    )


def _unique(names: list[str]) -> list[str]:
    """Make style names unique (sweeps share a name): suffix the differing ones."""
    seen: dict[str, int] = {}
    for n in names:
        seen[n] = seen.get(n, 0) + 1
    count: dict[str, int] = {}
    out = []
    for n in names:
        if seen[n] == 1:
            out.append(n)
        else:
            count[n] = count.get(n, 0) + 1
            out.append(f"{n}-{count[n]}")
    return out


def _expand_sweeps(table: Mapping[str, Any], *, where: Where) -> list[dict[str, Any]]:
    """Cartesian product over list-valued keys of ``weights`` and of each op (not params).

    Raises
    ------
    InputError
        For an empty list (a sweep over no values would make no job).
    """
    slots: list[tuple[tuple[Any, ...], list[Any]]] = []
    weights = table.get("weights", {})
    ops = table.get("ops", [])
    for key, value in weights.items() if isinstance(weights, Mapping) else ():
        if isinstance(value, list):
            slots.append((("weights", key), value))
    for i, op in enumerate(ops if isinstance(ops, list) else ()):
        if isinstance(op, Mapping):
            for key, value in op.items():
                if key != "params" and isinstance(value, list):
                    slots.append((("ops", i, key), value))
    for path, values in slots:
        if not values:
            key = f"weights.{path[1]}" if path[0] == "weights" else f"ops[{path[1]}].{path[2]}"
            raise InputError(
                where.path,
                f"{where.key(key)} is an empty sweep, got {show(values)} (a list is a sweep, "
                "one job per value: give at least one value)",
            )
    if not slots:
        return [copy.deepcopy(dict(table))]
    n_variants = math.prod(len(values) for _, values in slots)
    if n_variants > MAX_SWEEP_VARIANTS:  # before expanding: 200 sweeps of 2 make 2^200
        sizes = " x ".join(str(len(values)) for _, values in slots)
        count = str(n_variants) if n_variants < 10**12 else f"about 1e{len(str(n_variants)) - 1}"
        raise InputError(
            where.path,
            f"{where.prefix}: the sweep lists make {count} styles ({sizes} values), "
            f"more than {MAX_SWEEP_VARIANTS}: sweep fewer values or split the run",
        )
    out = []
    for combo in itertools.product(*[values for _, values in slots]):
        t = copy.deepcopy(dict(table))
        tags = []
        for (path, _), value in zip(slots, combo, strict=True):
            if path[0] == "weights":
                t["weights"][path[1]] = value
                tags.append(f"{path[1]}={value}")
            else:
                t["ops"][path[1]][path[2]] = value
                tags.append(f"{t['ops'][path[1]].get('op', 'op')}.{path[2]}={value}")
        t["name"] = f"{t.get('name', 'style')}[{','.join(tags)}]"
        out.append(t)
    return out


def _with_ids(jobs: list[Job]) -> list[Job]:
    from harness.io.load import BUILTIN_PREFIX

    checks: dict[str, str] = {}
    out = []
    for job in jobs:
        src = job.input["source"]
        if src not in checks:
            checks[src] = _file_checksum(src) if not src.startswith(BUILTIN_PREFIX) else src
        identity = {**job.to_dict(), "job_id": "", "input_checksum": checks[src]}
        identity.pop("base_dir")
        digest = hashlib.sha256(
            json.dumps(identity, sort_keys=True, default=str).encode()
        ).hexdigest()
        safe = "".join(c if c.isalnum() or c in "-_" else "_" for c in job.label)[:60]
        out.append(Job(**{**job.__dict__, "job_id": f"{safe}-{digest[:12]}"}))
    return out


def _file_checksum(path: str) -> str:
    p = Path(path)
    h = hashlib.sha256()
    files = (
        [p] if p.is_file() else sorted(q for q in p.glob("*") if q.is_file()) if p.is_dir() else []
    )
    if p.is_file() and p.suffix.lower() == ".gltf":
        files += sorted(p.parent.glob("*.bin"))
    if not files:
        return f"missing:{path}"
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest()


def params_hash(style: Mapping[str, Any] | None) -> str:
    """Short hash of a resolved style table (the ``params_hash`` column)."""
    return hashlib.sha256(
        json.dumps(style or {}, sort_keys=True, default=str).encode()
    ).hexdigest()[:12]
