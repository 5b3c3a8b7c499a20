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

    [metrics]
    intersections = true                # self-intersection counts (the slowest metric)
    every = 1                           # every n-th frame

    [render]                            # optional stills of each job
    frames = [12]
    width = 256
    height = 256
    spp = 16

Lists inside a style (its ``[weights]`` values and its ``ops`` parameters, not a custom
function's ``params``) are sweeps: the style expands into the cartesian product of them.
Unknown keys are errors naming the key and the file.
"""

from __future__ import annotations

import copy
import hashlib
import itertools
import json
import os
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

from harness.errors import InputError, read_toml
from harness.styles import load_style, parse_style

_TOP = {"name", "seed", "inputs", "styles", "baselines", "metrics", "render"}
_INPUT = {"source", "frames", "clip", "fps", "name"}
_STYLE = {"name", "file", "weights", "ops"}
_BASELINES = {"naive", "ablations", "swept"}
_SWEPT = {"frames", "grid_res", "steps"}
_METRICS = {"intersections", "every", "enabled"}
_RENDER = {"frames", "width", "height", "spp", "enabled", "weights"}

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
    if not isinstance(table, Mapping):
        raise InputError(where, f"{what} must be a table")
    for key in table:
        if key not in allowed:
            raise InputError(
                where, f"unknown key {key!r} in {what} (allowed: {', '.join(sorted(allowed))})"
            )
    return table


def load_run_config(path: str | os.PathLike[str], *, inputs: list[str] | None = None) -> RunConfig:
    """Read and expand a run config. ``inputs`` (``--input``) replaces its inputs.

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown keys or bad values, naming the file.
    """
    p = Path(path)
    data = read_toml(p, what="run config")
    return parse_run_config(data, source=str(p), base_dir=str(p.parent), inputs=inputs)


def parse_run_config(
    data: Mapping[str, Any],
    *,
    source: str,
    base_dir: str = ".",
    inputs: list[str] | None = None,
) -> RunConfig:
    """Validate and expand a run table into jobs (see the module notes)."""
    where = source
    _check(where, data, _TOP, "the run config")
    name = data.get("name", Path(source).stem)
    seed = data.get("seed", 0)
    if isinstance(seed, bool) or not isinstance(seed, int) or seed < 0:
        raise InputError(where, f"seed must be a non-negative integer, got {seed!r}")
    # inputs
    if inputs:
        input_tables = [
            {"source": str(Path(i).resolve()) if not i.startswith("builtin:") else i}
            for i in inputs
        ]
    else:
        input_tables = data.get("inputs", [])
        if not isinstance(input_tables, list) or not input_tables:
            raise InputError(where, "the run config needs at least one [[inputs]] table")
    resolved_inputs = []
    for i, t in enumerate(input_tables):
        _check(where, t, _INPUT, f"inputs[{i}]")
        if "source" not in t:
            raise InputError(where, f"inputs[{i}] needs a source")
        src = str(t["source"])
        if not src.startswith("builtin:") and not Path(src).is_absolute():
            src = str((Path(base_dir) / src).resolve())
        entry = {k: t[k] for k in ("frames", "clip", "fps") if k in t}
        entry["source"] = src
        entry["name"] = str(
            t.get("name", Path(src).stem if not src.startswith("builtin:") else src[8:])
        )
        if entry.get("clip") is not None and src.startswith("builtin:"):
            raise InputError(where, f"inputs[{i}]: built-in inputs have no clips")
        resolved_inputs.append(entry)
    # styles
    style_tables = list(data.get("styles", []))
    if not isinstance(style_tables, list):
        raise InputError(where, "styles must be an array of tables ([[styles]])")
    baselines = _check(where, data.get("baselines", {}), _BASELINES, "[baselines]")
    if baselines.get("naive"):
        style_tables.append(BASELINE_STYLES["naive"])
    if baselines.get("ablations"):
        style_tables += [BASELINE_STYLES["no_bone_axis"], BASELINE_STYLES["no_collinearity"]]
    if not style_tables:
        style_tables = [{"name": "ours"}]
    styles: list[dict[str, Any]] = []
    for i, t in enumerate(style_tables):
        _check(where, t, _STYLE, f"styles[{i}]")
        if "file" in t:
            if set(t) - {"file", "name"}:
                raise InputError(
                    where, f"styles[{i}]: a style file cannot be combined with weights/ops"
                )
            spec = load_style(Path(base_dir) / t["file"])
            table = {
                "name": t.get("name", spec.name),
                **{k: v for k, v in spec.raw.items() if k != "name"},
            }
            sdir = spec.base_dir
        else:
            table = dict(t)
            sdir = base_dir
        for variant in _expand_sweeps(table):
            # validate each expanded style now, so a typo fails before any job runs
            parse_style(variant, source=f"{where} (styles[{i}])", base_dir=sdir)
            styles.append({"table": variant, "base_dir": sdir})
    names = [s["table"].get("name", "style") for s in styles]
    # metrics, render, swept
    metrics = dict(_check(where, data.get("metrics", {}), _METRICS, "[metrics]"))
    metrics.setdefault("enabled", True)
    metrics.setdefault("intersections", True)
    metrics.setdefault("every", 1)
    if not isinstance(metrics["every"], int) or metrics["every"] < 1:
        raise InputError(where, "[metrics] every must be a positive integer")
    render = data.get("render")
    if render is not None:
        render = dict(_check(where, render, _RENDER, "[render]"))
        if not render.get("enabled", True):
            render = None
    swept = baselines.get("swept")
    if swept is not None:
        swept = dict(_check(where, swept, _SWEPT, "[baselines] swept"))
        if not isinstance(swept.get("frames", []), list) or not swept.get("frames"):
            raise InputError(where, "[baselines] swept needs frames = [list of frames]")
        swept.setdefault("grid_res", 128)
    jobs: list[Job] = []
    for inp in resolved_inputs:
        for style, label in zip(styles, _unique(names), strict=True):
            jobs.append(
                Job(
                    kind="style",
                    input=inp,
                    style=style["table"] | {"name": label},
                    swept=None,
                    metrics=metrics,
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
        "metrics": metrics,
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


def _expand_sweeps(table: Mapping[str, Any]) -> list[dict[str, Any]]:
    """Cartesian product over list-valued keys of ``weights`` and of each op (not params)."""
    slots: list[tuple[tuple[Any, ...], list[Any]]] = []
    for key, value in dict(table.get("weights", {})).items():
        if isinstance(value, list):
            slots.append((("weights", key), value))
    for i, op in enumerate(table.get("ops", [])):
        if isinstance(op, Mapping):
            for key, value in op.items():
                if key != "params" and isinstance(value, list):
                    slots.append((("ops", i, key), value))
    if not slots:
        return [copy.deepcopy(dict(table))]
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
