"""Manifests written next to every output: options, input checksums, versions, timings."""

from __future__ import annotations

import datetime as _dt
import importlib.metadata
import json
import math
import os
import platform
import subprocess
import sys
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

_PACKAGES = (
    "smear-frames",
    "numpy",
    "libigl",
    "pygltflib",
    "plyfile",
    "mitsuba",
    "drjit",
    "OpenImageIO",
    "pandas",
)


def package_versions() -> dict[str, str | None]:
    """Installed versions of the packages that shape the results."""
    out: dict[str, str | None] = {"python": platform.python_version()}
    for name in _PACKAGES:
        try:
            out[name] = importlib.metadata.version(name)
        except importlib.metadata.PackageNotFoundError:
            out[name] = None
    return out


def git_commit() -> str | None:
    """Commit of the source tree this code runs from (with ``+dirty`` if modified)."""
    root = Path(__file__).resolve().parents[2]
    try:
        head = subprocess.run(
            ["git", "-C", str(root), "rev-parse", "HEAD"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
        dirty = subprocess.run(
            ["git", "-C", str(root), "status", "--porcelain", "--untracked-files=no"],
            capture_output=True,
            text=True,
            timeout=10,
            check=True,
        ).stdout.strip()
    except (OSError, subprocess.SubprocessError):
        return None
    return head + ("+dirty" if dirty else "")


def jsonable(value: Any, *, strict: bool = False, finite: bool = False) -> Any:
    """``value`` with numpy scalars/arrays, paths and tuples turned into JSON types.

    JSON has no literal for NaN or the infinities (``json.dumps`` would write the invalid
    tokens ``NaN``/``Infinity``). With ``strict``, non-finite floats become the strings
    ``"nan"``, ``"inf"``, ``"-inf"``; with ``finite``, they become ``None`` (``null``), the
    rule of every JSON file the harness writes (:func:`dumps_json`): a ``null`` number
    means "not defined" (e.g. a ratio over a zero volume).
    """
    if isinstance(value, Mapping):
        return {str(k): jsonable(v, strict=strict, finite=finite) for k, v in value.items()}
    if isinstance(value, list | tuple):
        return [jsonable(v, strict=strict, finite=finite) for v in value]
    if isinstance(value, np.ndarray):
        return jsonable(value.tolist(), strict=strict, finite=finite)
    if isinstance(value, np.generic):
        value = value.item()
    if isinstance(value, Path):
        return str(value)
    if isinstance(value, float) and not math.isfinite(value):
        if strict:
            return "nan" if math.isnan(value) else ("inf" if value > 0 else "-inf")
        if finite:
            return None
    return value


def dumps_json(data: Any, **kwargs: Any) -> str:
    """``json.dumps`` of ``jsonable(data, finite=True)`` with ``allow_nan=False``: valid JSON
    always, NaN and infinities written as ``null`` (see :func:`jsonable`). ``kwargs`` go to
    ``json.dumps`` (``indent``, ``sort_keys``, ``default``, ...)."""
    kwargs.setdefault("allow_nan", False)
    return json.dumps(jsonable(data, finite=True), **kwargs)


def base_manifest(command: str) -> dict[str, Any]:
    """Fields every manifest carries."""
    return {
        "command": command,
        "argv": sys.argv,
        "created": _dt.datetime.now(_dt.UTC).isoformat(timespec="seconds"),
        "git_commit": git_commit(),
        "versions": package_versions(),
        "platform": {"system": platform.system(), "machine": platform.machine()},
    }


def write_json(path: str | os.PathLike[str], data: dict[str, Any]) -> None:
    """Write JSON atomically (temporary file, then rename); NaN and infinities are written as
    ``null`` (:func:`dumps_json`), never as the invalid ``NaN``/``Infinity``."""
    p = Path(path)
    tmp = p.with_name(p.name + ".tmp")
    tmp.write_text(dumps_json(data, indent=2, sort_keys=False) + "\n")
    os.replace(tmp, p)
