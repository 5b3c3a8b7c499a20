"""``smear regress``: the nightly CPU render regression against stored golden data.

A suite (TOML, ``experiments/regress_suite.toml``) lists fixed cases: an input (a built-in,
a shared asset or a file), a style, and a view (one still frame, a turntable of one frame,
or a short sequence), rendered small at fixed samples, seed and variant. Every case is
compared with its golden data in two ways:

* **geometry**: the stretched positions ``p'`` (Eq. 6), ``delta_bar`` (Eq. 4), ``beta``
  (Eq. 5) and the source frame of every output frame, at the rendered frames, against a
  compressed NPZ (float32), with tight numeric tolerances;
* **images**: each render, written as EXR and read back through OpenImageIO, against the
  golden EXR with :func:`harness.render.images.compare_images` (mean and max absolute
  error, PSNR, fraction of pixels off by more than a threshold), cross-checked with
  ``OpenImageIO.ImageBufAlgo.compare``.

Suite file::

    name = "nightly-cpu"
    variant = "llvm_ad_rgb"          # never replaced by another variant: when it cannot
                                     # run here, image checks are skipped (and say why)
    golden_dir = "../tests/golden/regress"   # relative to this file (default "golden")

    [image]                          # thresholds (all required); a check fails when any
    mean_abs = 1e-3                  # metric is past its limit
    max_abs = 0.1
    psnr = 45.0                      # dB, minimum
    fail_fraction = 0.005            # of pixels with any channel off by > pixel_threshold
    pixel_threshold = 0.00784313725490196

    [geometry]                       # thresholds (all required)
    positions = 1e-5                 # max |dp| / bounding-box diagonal of the golden frames
    weights = 1e-5                   # max |d delta_bar|, max |d beta|

    [scene]                          # base scene of every case (scene-file sections)
    render = { width = 64, height = 64, spp = 16, seed = 0, filter = "box" }

    [styles.identity]                # inline styles in the style-file format
    [styles.speed]
    ops = [{ op = "speed", alpha = 1.5, normalize = true }]

    [[cases]]
    name = "capsule_bend-identity-still"  # letters, digits, "_", "-", "."; unique
    source = "builtin:capsule_bend"  # builtin:NAME, assets:REL/PATH (the shared assets;
                                     # the case is skipped when absent) or a file path
    clip = "2H_Melee_Attack_Spin"    # optional, glTF inputs
    input_frames = "0:48"            # optional, frames kept on loading (A:B)
    style = "identity"               # a key of [styles]
    view = "still"                   # "still" (1 frame), "turntable" (1 frame, views) or
    frames = [20]                    # "sequence" (>= 2 frames), output frame indices
    views = 4                        # turntable only
    scene = { material = { mode = "weights" } }   # optional, merged over [scene]

Unknown keys are errors naming the key and the file.

Output folder::

    OUT/report.html               summary, then per case: checks with numbers and pass/fail,
                                  golden | new | difference images side by side
    OUT/summary.json              per case and check: metrics, limits, status (machine-
                                  readable; non-finite numbers are the strings "inf"/"nan")
    OUT/manifest.json             resolved suite, variant and why, versions, git, timings
    OUT/cases/<case>/<label>.exr  the new renders (and .png, .golden.png, .diff.png)
    OUT/cases/<case>/geometry.npz the new geometry

Golden folder::

    <golden_dir>/manifest.json            who made the goldens: variant, versions, git
    <golden_dir>/<case>/case.json         the case's resolved settings and input checksum
    <golden_dir>/<case>/geometry.npz      positions, delta_bar, beta (float32), frames
    <golden_dir>/<case>/<label>.exr       renders (float32, ZIP)

Goldens are (re)written only with ``update_golden=True`` (``smear regress --update-golden``).

Both folders are written atomically (:func:`harness.io.atomic.staged_output`): the report
folder is published when the report is complete (a run that dies leaves the previous report
as it was), and each golden case folder when all its files are written.
"""

from __future__ import annotations

import dataclasses
import hashlib
import html
import json
import logging
import math
import os
import re
import time
import tomllib
import traceback
from collections.abc import Mapping
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError
from harness.io.manifest import dumps_json, jsonable
from harness.io.npzwrite import save_npz
from harness.styles import StyleSpec, parse_style

log = logging.getLogger(__name__)

#: The nightly suite of this repository.
DEFAULT_SUITE = Path(__file__).resolve().parents[2] / "experiments" / "regress_suite.toml"

BUILTIN_PREFIX = "builtin:"
ASSETS_PREFIX = "assets:"
VIEWS = ("still", "turntable", "sequence")

_TOP = {"name", "variant", "golden_dir", "image", "geometry", "scene", "styles", "cases"}
_IMAGE = {"mean_abs", "max_abs", "psnr", "fail_fraction", "pixel_threshold"}
_GEOMETRY = {"positions", "weights"}
_CASE = {"name", "source", "clip", "input_frames", "style", "view", "frames", "views", "scene"}
_NAME_RE = re.compile(r"^[A-Za-z0-9_.-]+$")

#: Relative tolerance of the OpenImageIO cross-check (float32 sums in another order).
_OIIO_RTOL = 1e-4
_GOLDEN_FILES = ("case.json", "geometry.npz")
#: Geometry checks, one per array of ``geometry.npz``.
_GEOMETRY_KEYS = ("positions", "delta_bar", "beta", "frames")

Status = Literal["pass", "fail", "missing", "skipped", "updated", "error"]
_FAILING = ("fail", "missing", "error")


# ----------------------------------------------------------------------------- the suite


@dataclass(frozen=True)
class ImageThresholds:
    """Limits of an image check (see the suite file for their justification)."""

    mean_abs: float
    max_abs: float
    psnr: float
    fail_fraction: float
    pixel_threshold: float


@dataclass(frozen=True)
class GeometryThresholds:
    """Limits of a geometry check: positions relative to the bounding-box diagonal,
    weights (``delta_bar``, ``beta``) absolute."""

    positions: float
    weights: float


@dataclass(frozen=True)
class RegressionCase:
    """One case of a suite: an input, a style, a view and its scene."""

    name: str
    source: str
    style: StyleSpec
    view: Literal["still", "turntable", "sequence"]
    frames: tuple[int, ...]
    scene: Any  # harness.render.scene.SceneSpec (imported lazily)
    clip: str | int | None = None
    input_frames: str | None = None
    views: int | None = None

    def settings(self, variant: str) -> dict[str, Any]:
        """Everything that decides the case's results, as stored in ``case.json``."""
        style = self.style.to_dict()
        style.pop("source", None)  # where the suite file lives does not change results
        return {
            "source": self.source,
            "clip": self.clip,
            "input_frames": self.input_frames,
            "style": style,
            "view": self.view,
            "frames": list(self.frames),
            "views": self.views,
            "scene": jsonable(self.scene.to_dict()),
            "variant": variant,
        }


@dataclass(frozen=True)
class RegressionSuite:
    """A suite file resolved (see the module docstring)."""

    name: str
    source: str
    variant: str
    golden_dir: Path
    image: ImageThresholds
    geometry: GeometryThresholds
    cases: tuple[RegressionCase, ...]
    checksum: str = ""

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "source": self.source,
            "checksum": self.checksum,
            "variant": self.variant,
            "golden_dir": str(self.golden_dir),
            "image": dataclasses.asdict(self.image),
            "geometry": dataclasses.asdict(self.geometry),
            "cases": [{"name": c.name, **c.settings(self.variant)} for c in self.cases],
        }


def _check_keys(src: str, table: Mapping[str, Any], allowed: set[str], what: str) -> None:
    unknown = sorted(set(table) - allowed)
    if unknown:
        raise InputError(
            src, f"unknown key {unknown[0]!r} in {what} (allowed: {', '.join(sorted(allowed))})"
        )


def _table(src: str, data: Mapping[str, Any], key: str, what: str) -> Mapping[str, Any]:
    value = data.get(key, {})
    if not isinstance(value, Mapping):
        raise InputError(src, f"{what} must be a table")
    return value


def _thresholds(src: str, table: Mapping[str, Any], cls: type, what: str) -> Any:
    keys = {f.name for f in dataclasses.fields(cls)}
    _check_keys(src, table, keys, what)
    missing = sorted(keys - set(table))
    if missing:
        raise InputError(src, f"{what} needs {', '.join(missing)} (thresholds are explicit)")
    values = {}
    for key in sorted(keys):
        v = table[key]
        if isinstance(v, bool) or not isinstance(v, int | float) or not math.isfinite(v) or v < 0:
            raise InputError(src, f"{what} {key} must be a finite number >= 0, got {v!r}")
        values[key] = float(v)
    return cls(**values)


def _merge_scene(base: Mapping[str, Any], extra: Mapping[str, Any]) -> dict[str, Any]:
    out: dict[str, Any] = {k: dict(v) if isinstance(v, Mapping) else v for k, v in base.items()}
    for section, values in extra.items():
        if isinstance(values, Mapping) and isinstance(out.get(section, {}), Mapping):
            out[section] = {**out.get(section, {}), **values}
        else:
            out[section] = values
    return out


def parse_suite(
    data: Mapping[str, Any], *, source: str, base_dir: str | os.PathLike[str] = "."
) -> RegressionSuite:
    """Validate a suite table (from TOML) into a :class:`RegressionSuite`.

    Raises
    ------
    InputError
        Naming ``source`` and the unknown key or bad value.
    """
    from harness.render.scene import parse_scene
    from harness.render.variant import VARIANTS

    src = source
    _check_keys(src, data, _TOP, "the suite")
    name = data.get("name", Path(src).stem)
    if not isinstance(name, str) or not name:
        raise InputError(src, "name must be a non-empty string")
    variant = data.get("variant")
    if variant not in VARIANTS:
        raise InputError(src, f"variant must be one of {VARIANTS}, got {variant!r}")
    golden = data.get("golden_dir", "golden")
    if not isinstance(golden, str) or not golden:
        raise InputError(src, "golden_dir must be a non-empty string")
    golden_dir = Path(os.path.normpath(Path(base_dir) / golden))
    image = _thresholds(src, _table(src, data, "image", "[image]"), ImageThresholds, "[image]")
    geometry = _thresholds(
        src, _table(src, data, "geometry", "[geometry]"), GeometryThresholds, "[geometry]"
    )
    base_scene = _table(src, data, "scene", "[scene]")
    try:
        parse_scene(dict(base_scene), source=src)
    except TypeError as err:  # pragma: no cover (keys are checked first)
        raise InputError(src, f"[scene]: {err}") from None

    styles: dict[str, StyleSpec] = {}
    for sname, table in _table(src, data, "styles", "[styles]").items():
        if not isinstance(table, Mapping):
            raise InputError(src, f"[styles.{sname}] must be a table")
        table = {"name": sname, **table}
        try:
            styles[sname] = parse_style(table, source=src, base_dir=str(base_dir))
        except InputError as err:
            raise InputError(src, f"[styles.{sname}]: {err.problem}") from None

    cases_data = data.get("cases", [])
    if not isinstance(cases_data, list) or not all(isinstance(c, Mapping) for c in cases_data):
        raise InputError(src, "cases must be an array of tables ([[cases]])")
    if not cases_data:
        raise InputError(src, "the suite has no [[cases]]")
    cases: list[RegressionCase] = []
    seen: set[str] = set()
    for i, c in enumerate(cases_data):
        where = f"[[cases]] #{i + 1}" + (f" ({c['name']!r})" if "name" in c else "")
        _check_keys(src, c, _CASE, where)
        cname = c.get("name")
        if not isinstance(cname, str) or not _NAME_RE.match(cname):
            raise InputError(src, f"{where}: name must be letters, digits, '_', '-' or '.'")
        if cname in seen:
            raise InputError(src, f"{where}: duplicate case name {cname!r}")
        seen.add(cname)
        csrc = c.get("source")
        if not isinstance(csrc, str) or not csrc:
            raise InputError(src, f"{where}: source is required")
        if not (csrc.startswith((BUILTIN_PREFIX, ASSETS_PREFIX)) or Path(csrc).is_absolute()):
            csrc = str(Path(base_dir) / csrc)
        sref = c.get("style")
        if sref not in styles:
            raise InputError(
                src, f"{where}: style {sref!r} is not in [styles] (have: {', '.join(styles)})"
            )
        view = c.get("view")
        if view not in VIEWS:
            raise InputError(src, f"{where}: view must be one of {VIEWS}, got {view!r}")
        frames = c.get("frames")
        if (
            not isinstance(frames, list)
            or not frames
            or not all(isinstance(f, int) and not isinstance(f, bool) and f >= 0 for f in frames)
        ):
            raise InputError(src, f"{where}: frames must be a list of output frame indices >= 0")
        if view in ("still", "turntable") and len(frames) != 1:
            raise InputError(src, f"{where}: a {view} renders exactly one frame, got {frames}")
        if view == "sequence" and len(frames) < 2:
            raise InputError(src, f"{where}: a sequence needs at least 2 frames, got {frames}")
        views = c.get("views")
        if view == "turntable":
            if isinstance(views, bool) or not isinstance(views, int) or views < 1:
                raise InputError(src, f"{where}: a turntable needs views = N >= 1")
        elif views is not None:
            raise InputError(src, f"{where}: views is only for view = 'turntable'")
        clip = c.get("clip")
        if clip is not None and (isinstance(clip, bool) or not isinstance(clip, str | int)):
            raise InputError(src, f"{where}: clip must be a name or an index")
        input_frames = c.get("input_frames")
        if input_frames is not None:
            from harness.io.load import parse_frame_range

            try:
                parse_frame_range(str(input_frames))
            except ValueError as err:
                raise InputError(src, f"{where}: input_frames: {err}") from None
        extra = c.get("scene", {})
        if not isinstance(extra, Mapping):
            raise InputError(src, f"{where}: scene must be a table")
        try:
            scene = parse_scene(_merge_scene(base_scene, extra), source=src)
        except InputError as err:
            raise InputError(src, f"{where}: scene: {err.problem}") from None
        cases.append(
            RegressionCase(
                name=cname,
                source=csrc,
                style=styles[sref],
                view=view,
                frames=tuple(frames),
                scene=scene,
                clip=clip,
                input_frames=None if input_frames is None else str(input_frames),
                views=views,
            )
        )
    return RegressionSuite(
        name=name,
        source=src,
        variant=variant,
        golden_dir=golden_dir,
        image=image,
        geometry=geometry,
        cases=tuple(cases),
    )


def load_suite(path: str | os.PathLike[str]) -> RegressionSuite:
    """Read and validate a suite TOML file.

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown keys (named with the file), bad values.
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(p, "suite file not found")
    raw = p.read_bytes()
    try:
        data = tomllib.loads(raw.decode("utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InputError(p, f"invalid TOML: {err}") from None
    suite = parse_suite(data, source=str(p), base_dir=p.parent)
    return dataclasses.replace(suite, checksum=hashlib.sha256(raw).hexdigest())


# ----------------------------------------------------------------------------- results


@dataclass(frozen=True)
class Metric:
    """One number of a check and its limit (``compare`` is ``"<="`` or ``">="``)."""

    name: str
    value: float
    limit: float | None = None
    compare: str = "<="

    @property
    def ok(self) -> bool:
        if self.limit is None:
            return True
        if self.compare == ">=":
            return bool(self.value >= self.limit)  # NaN fails
        return bool(self.value <= self.limit)

    def to_dict(self) -> dict[str, Any]:
        return {
            "metric": self.name,
            "value": _num(self.value),
            "limit": None if self.limit is None else _num(self.limit),
            "compare": self.compare if self.limit is not None else None,
            "ok": self.ok,
        }


@dataclass(frozen=True)
class CheckResult:
    """One comparison of a case: an image (``kind="image"``) or a geometry array."""

    name: str
    kind: Literal["image", "geometry"]
    status: Status
    metrics: tuple[Metric, ...] = ()
    message: str = ""
    files: Mapping[str, str] = field(default_factory=dict)

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "kind": self.kind,
            "status": self.status,
            "message": self.message,
            "metrics": [m.to_dict() for m in self.metrics],
            "files": dict(self.files),
        }


@dataclass(frozen=True)
class CaseResult:
    """All checks of one case; ``status`` is ``fail`` when any check fails or is missing."""

    name: str
    status: Status
    checks: tuple[CheckResult, ...] = ()
    message: str = ""
    notes: tuple[str, ...] = ()
    seconds: float = 0.0
    timings: Mapping[str, float] = field(default_factory=dict)
    settings: Mapping[str, Any] = field(default_factory=dict)

    @property
    def failed_checks(self) -> list[CheckResult]:
        return [c for c in self.checks if c.status in _FAILING]

    def to_dict(self) -> dict[str, Any]:
        return {
            "name": self.name,
            "status": self.status,
            "message": self.message,
            "notes": list(self.notes),
            "seconds": round(self.seconds, 4),
            "timings": {k: round(v, 4) for k, v in self.timings.items()},
            "failed_checks": [c.name for c in self.failed_checks],
            "checks": [c.to_dict() for c in self.checks],
            "settings": jsonable(self.settings),
        }


@dataclass(frozen=True)
class RegressionReport:
    """What :func:`run_regression` found, and where it wrote it."""

    suite: RegressionSuite
    out_dir: Path
    golden_dir: Path
    update_golden: bool
    cases: tuple[CaseResult, ...]
    variant: str
    images_enabled: bool
    images_reason: str
    seconds: float
    html: Path
    summary_json: Path

    @property
    def failed(self) -> list[CaseResult]:
        """Cases that regressed (a failed or missing check, or an error)."""
        return [c for c in self.cases if c.status in _FAILING]

    @property
    def status(self) -> str:
        if self.failed:
            return "fail"
        return "updated" if self.update_golden else "pass"

    @property
    def exit_code(self) -> int:
        """1 on any regression, else 0 (the CLI's exit status)."""
        return 1 if self.failed else 0

    def counts(self) -> dict[str, int]:
        out: dict[str, int] = {}
        for c in self.cases:
            out[c.status] = out.get(c.status, 0) + 1
        return out

    def format_summary(self) -> str:
        """A few lines for the terminal: one per case, then the verdict."""
        lines = []
        for c in self.cases:
            why = ", ".join(ch.name for ch in c.failed_checks) or c.message
            lines.append(f"{c.status:<8} {c.name:<40} {c.seconds:6.2f} s  {why}".rstrip())
        if not self.images_enabled:
            lines.append(f"warning: image comparisons skipped: {self.images_reason}")
        counts = ", ".join(f"{n} {s}" for s, n in sorted(self.counts().items()))
        lines.append(
            f"regress {self.suite.name}: {self.status.upper()} ({counts}) in "
            f"{self.seconds:.1f} s; report {self.html}"
        )
        return "\n".join(lines)

    def to_dict(self) -> dict[str, Any]:
        return {
            "suite": self.suite.name,
            "suite_file": self.suite.source,
            "suite_checksum": self.suite.checksum,
            "golden_dir": str(self.golden_dir),
            "update_golden": self.update_golden,
            "status": self.status,
            "exit_code": self.exit_code,
            "variant": self.variant,
            "image_checks": "enabled" if self.images_enabled else "skipped",
            "image_checks_reason": self.images_reason,
            "seconds": round(self.seconds, 3),
            "counts": self.counts(),
            "failed_cases": [c.name for c in self.failed],
            "thresholds": {
                "image": dataclasses.asdict(self.suite.image),
                "geometry": dataclasses.asdict(self.suite.geometry),
            },
            "cases": [c.to_dict() for c in self.cases],
        }


# ----------------------------------------------------------------------------- running


def run_regression(
    suite_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    update_golden: bool = False,
    golden_dir: str | os.PathLike[str] | None = None,
    progress: bool = False,
) -> RegressionReport:
    """Render and compute every case of a suite and compare it with its golden data.

    Parameters
    ----------
    suite_path : path-like
        Suite TOML file (see the module docstring).
    out_dir : path-like
        Where ``report.html``, ``summary.json``, ``manifest.json`` and the new images go.
    update_golden : bool
        (Re)write the goldens instead of comparing; every case then reports ``updated``.
    golden_dir : path-like, optional
        Golden folder; default the suite's ``golden_dir``.
    progress : bool
        Show a progress bar over the cases.

    Returns
    -------
    RegressionReport
        ``exit_code`` is 1 when any case regressed (a failed check, a missing golden, an
        error), else 0. Cases whose shared asset is absent are ``skipped``; when the
        suite's variant cannot run here, image checks are ``skipped`` with the reason.

    Raises
    ------
    InputError
        A bad suite file, or ``update_golden`` where the suite's variant cannot run.
    """
    from harness.io.atomic import check_output_dir, staged_output

    t0 = time.perf_counter()
    suite = load_suite(suite_path)
    gdir = Path(golden_dir) if golden_dir is not None else suite.golden_dir
    out = check_output_dir(out_dir)
    if update_golden:
        check_output_dir(gdir)
    with staged_output(
        out, owned=REPORT_OUTPUTS, last=REPORT_OUTPUTS[1:], command="regress"
    ) as stage:
        return _run_regression_into(
            suite, stage, out, gdir=gdir, update_golden=update_golden, progress=progress, t0=t0
        )


#: The entries of a report folder (the last three mark it complete).
REPORT_OUTPUTS = ("cases", "summary.json", "manifest.json", "report.html")


def _run_regression_into(
    suite: RegressionSuite,
    stage: Path,
    final: Path,
    *,
    gdir: Path,
    update_golden: bool,
    progress: bool,
    t0: float,
) -> RegressionReport:
    """The work of :func:`run_regression`, written into the staging folder ``stage`` of the
    report folder ``final``."""
    from tqdm import tqdm

    from harness.io.manifest import base_manifest, write_json

    out = stage

    images_enabled, variant_reason = _init_variant(suite.variant)
    if not images_enabled:
        if update_golden:
            raise InputError(
                suite.source,
                f"cannot update the golden images: variant {suite.variant} cannot run here "
                f"({variant_reason})",
            )
        log.warning("image comparisons skipped: %s", variant_reason)
    golden_meta = _read_json(gdir / "manifest.json")

    results = []
    for case in tqdm(suite.cases, desc="regress", unit="case", disable=not progress):
        results.append(
            _run_case(
                case,
                suite,
                out=out,
                golden=gdir / case.name,
                golden_meta=golden_meta,
                update=update_golden,
                images=images_enabled,
            )
        )
        log.info("%s: %s", case.name, results[-1].status)

    if update_golden:
        gdir.mkdir(parents=True, exist_ok=True)
        meta = base_manifest("regress --update-golden")
        meta.update({"suite": suite.name, "variant": suite.variant})
        meta["cases"] = [c.name for c in results if c.status == "updated"]
        write_json(gdir / "manifest.json", meta)
        stale = sorted(
            p.name
            for p in gdir.iterdir()
            if p.is_dir() and p.name not in {c.name for c in suite.cases}
        )
        if stale:
            log.warning("golden folders of no case in the suite: %s", ", ".join(stale))

    seconds = time.perf_counter() - t0
    report = RegressionReport(
        suite=suite,
        out_dir=final,
        golden_dir=gdir,
        update_golden=update_golden,
        cases=tuple(results),
        variant=suite.variant,
        images_enabled=images_enabled,
        images_reason=variant_reason,
        seconds=seconds,
        html=final / "report.html",
        summary_json=final / "summary.json",
    )
    write_json(out / "summary.json", _strict(report.to_dict()))
    manifest = base_manifest("regress")
    manifest.update(
        {
            "suite": suite.to_dict(),
            "golden_dir": str(gdir),
            "golden_manifest": golden_meta,
            "update_golden": update_golden,
            "variant": {"name": suite.variant, "usable": images_enabled, "reason": variant_reason},
            "timings": {"total": seconds, **{c.name: c.seconds for c in results}},
        }
    )
    write_json(out / "manifest.json", _strict(manifest))
    (out / "report.html").write_text(_html_report(report), encoding="utf-8")
    return report


def _init_variant(variant: str) -> tuple[bool, str]:
    """Whether ``variant`` runs here, and why (never another variant in its place)."""
    from harness.render.variant import VariantError, init_mitsuba

    try:
        _, choice = init_mitsuba(variant)
    except VariantError as err:
        return False, str(err)
    return True, choice.reason


def _load_input(case: RegressionCase) -> tuple[Any, str]:
    from harness.io.assets import shared_assets_dir
    from harness.io.load import load_animation, parse_frame_range

    src = case.source
    if src.startswith(ASSETS_PREFIX):
        path = Path(shared_assets_dir()) / src[len(ASSETS_PREFIX) :]
        if not path.exists():
            return None, f"shared asset not found: {path} (set SMEAR_ASSETS to the assets folder)"
        src = str(path)
    frames = None if case.input_frames is None else parse_frame_range(case.input_frames)
    return load_animation(src, clip=case.clip, frames=frames), ""


def _run_case(
    case: RegressionCase,
    suite: RegressionSuite,
    *,
    out: Path,
    golden: Path,
    golden_meta: Mapping[str, Any] | None,
    update: bool,
    images: bool,
) -> CaseResult:
    t0 = time.perf_counter()
    timings: dict[str, float] = {}
    settings = case.settings(suite.variant)
    try:
        anim, why = _load_input(case)
        if anim is None:
            log.warning("%s skipped: %s", case.name, why)
            return CaseResult(case.name, "skipped", message=why, settings=settings)
        from harness.io.load import source_checksum

        settings["input_checksum"] = source_checksum(anim)
        settings["n_vertices"] = int(anim.n_vertices)
        settings["n_faces"] = int(anim.n_faces)
        timings["load"] = time.perf_counter() - t0
        geometry = _compute_geometry(case, anim)
        timings["smear"] = time.perf_counter() - t0 - sum(timings.values())
        case_out = out / "cases" / case.name
        case_out.mkdir(parents=True, exist_ok=True)
        _write_npz(case_out / "geometry.npz", geometry)
        rendered: list[tuple[str, NDArray[np.float32]]] = []
        if images:
            t = time.perf_counter()
            rendered = _render_case(case, suite, anim, geometry)
            timings["render"] = time.perf_counter() - t
        from harness.render.images import write_exr, write_png

        new_files: dict[str, Path] = {}
        for label, img in rendered:
            write_exr(case_out / f"{label}.exr", img)
            write_png(case_out / f"{label}.png", img, background=None)
            new_files[label] = case_out / f"{label}.exr"
        t = time.perf_counter()
        if update:
            _write_golden(golden, case, geometry, new_files, settings)
            checks = [CheckResult(k, "geometry", "updated") for k in _GEOMETRY_KEYS] + [
                CheckResult(
                    f"image {label}",
                    "image",
                    "updated",
                    files={"new": _rel(case_out / f"{label}.png", out)},
                )
                for label in new_files
            ]
            timings["compare"] = time.perf_counter() - t
            return CaseResult(
                case.name,
                "updated",
                tuple(checks),
                message=f"golden written to {golden}",
                seconds=time.perf_counter() - t0,
                timings=timings,
                settings=settings,
            )
        checks = _compare_geometry(geometry, golden / "geometry.npz", suite.geometry)
        if images:
            for label, new_file in new_files.items():
                checks.append(
                    _compare_image(label, new_file, golden / f"{label}.exr", suite.image, out)
                )
        else:
            checks.append(
                CheckResult(
                    "images",
                    "image",
                    "skipped",
                    message=f"variant {suite.variant} cannot run here: not compared",
                )
            )
        timings["compare"] = time.perf_counter() - t
        notes = _notes(settings, golden, golden_meta)
        failed = [c for c in checks if c.status in _FAILING]
        status: Status = "fail" if failed else "pass"
        message = ""
        if any(c.status == "missing" for c in checks):
            message = f"golden data missing in {golden}: run `smear regress --update-golden`"
        elif failed:
            message = "regressed: " + ", ".join(c.name for c in failed)
        return CaseResult(
            case.name,
            status,
            tuple(checks),
            message=message,
            notes=tuple(notes),
            seconds=time.perf_counter() - t0,
            timings=timings,
            settings=settings,
        )
    except Exception as err:  # a case that crashes is a regression, not the end of the run
        log.error("%s failed with an error", case.name, exc_info=True)
        tb = traceback.format_exception_only(type(err), err)[-1].strip()
        return CaseResult(
            case.name,
            "error",
            message=tb,
            seconds=time.perf_counter() - t0,
            timings=timings,
            settings=settings,
        )


def _compute_geometry(case: RegressionCase, anim: Any) -> dict[str, NDArray[Any]]:
    """The smear of a case at its output frames: float32 positions and weights."""
    from harness.styles import build_style
    from smear import smear_animation

    res = smear_animation(anim, weights=case.style.weights, style=build_style(case.style, anim))
    n_out = res.positions.shape[0]
    bad = [f for f in case.frames if f >= n_out]
    if bad:
        raise ValueError(f"frames {bad} are past the {n_out} output frames of {anim.source}")
    idx = np.asarray(case.frames, dtype=np.int64)
    return {
        # float32 rounding (<= 6e-8 of the coordinates) is far below the tolerances
        "positions": res.positions[idx].astype(np.float32),
        "delta_bar": res.delta_bar[res.frames[idx]].astype(np.float32),
        "beta": res.beta[idx].astype(np.float32),
        "frames": res.frames[idx].astype(np.int64),
        "output_frames": idx,
    }


def _render_case(
    case: RegressionCase, suite: RegressionSuite, anim: Any, geometry: Mapping[str, NDArray[Any]]
) -> list[tuple[str, NDArray[np.float32]]]:
    from harness.render.pipeline import render_frames

    mode = case.scene.material.mode
    weights = None
    if mode == "weights":
        weights = np.asarray(geometry["delta_bar"], dtype=np.float64)
    elif mode == "beta":
        weights = np.asarray(geometry["beta"], dtype=np.float64)
    P = np.asarray(geometry["positions"], dtype=np.float64)
    result = render_frames(
        P,
        anim.F,
        spec=case.scene,
        anim=anim,
        weights=weights,
        variant=suite.variant,
        turntable=case.views if case.view == "turntable" else None,
    )
    if case.view == "turntable":
        labels = [f"view_{k:03d}" for k in range(len(result.images))]
    else:
        labels = [f"frame_{f:04d}" for f in case.frames]
    return list(zip(labels, result.images, strict=True))


# ----------------------------------------------------------------------------- goldens


def _write_npz(path: Path, arrays: Mapping[str, NDArray[Any]]) -> None:
    """A compressed NPZ with fixed timestamps: the same arrays give the same bytes."""
    tmp = path.with_name(path.name + ".tmp")
    save_npz(tmp, {k: arrays[k] for k in sorted(arrays)}, compress=True, compresslevel=9)
    os.replace(tmp, path)


def _write_golden(
    golden: Path,
    case: RegressionCase,
    geometry: Mapping[str, NDArray[Any]],
    images: Mapping[str, Path],
    settings: Mapping[str, Any],
) -> None:
    import shutil

    from harness.io.atomic import staged_output

    # only what this module writes: the old renders and files; published together
    owned = {*_GOLDEN_FILES, *(p.name for p in golden.glob("*.exr") if p.is_file())}
    with staged_output(golden, owned=owned, last=("case.json",)) as stage:
        _write_npz(stage / "geometry.npz", geometry)
        for label, src in images.items():
            shutil.copyfile(src, stage / f"{label}.exr")
        data = {"case": case.name, "settings": jsonable(settings), "images": sorted(images)}
        (stage / "case.json").write_text(dumps_json(data, indent=2) + "\n", encoding="utf-8")


def _read_json(path: Path) -> dict[str, Any] | None:
    try:
        data = json.loads(path.read_text(encoding="utf-8"))
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


def _notes(
    settings: Mapping[str, Any], golden: Path, golden_meta: Mapping[str, Any] | None
) -> list[str]:
    """Why results may legitimately differ from the goldens (settings, inputs, versions)."""
    notes = []
    stored = _read_json(golden / "case.json")
    if stored is not None:
        old = _flatten(stored.get("settings", {}))
        new = _flatten(jsonable(settings))
        changed = sorted(k for k in set(old) | set(new) if old.get(k) != new.get(k))
        inputs = [k for k in changed if k == "input_checksum"]
        changed = [k for k in changed if k != "input_checksum"]
        if inputs:
            notes.append("the input file changed since the goldens were made")
        if changed:
            shown = ", ".join(f"{k}: {old.get(k)!r} -> {new.get(k)!r}" for k in changed[:6])
            more = f" (+{len(changed) - 6} more)" if len(changed) > 6 else ""
            notes.append(
                f"settings changed since the goldens were made: {shown}{more}; if intended, "
                "run `smear regress --update-golden`"
            )
    if golden_meta:
        from harness.io.manifest import package_versions

        now = package_versions()
        then = golden_meta.get("versions", {})
        for pkg in ("mitsuba", "drjit", "numpy", "OpenImageIO"):
            if pkg in then and then[pkg] != now.get(pkg):
                notes.append(f"goldens made with {pkg} {then[pkg]}, this run uses {now.get(pkg)}")
    return notes


def _flatten(d: Any, prefix: str = "") -> dict[str, Any]:
    if isinstance(d, Mapping):
        out: dict[str, Any] = {}
        for k, v in d.items():
            out.update(_flatten(v, f"{prefix}{k}."))
        return out
    return {prefix.rstrip("."): d}


# ----------------------------------------------------------------------------- comparisons


def _compare_geometry(
    new: Mapping[str, NDArray[Any]], golden_file: Path, tol: GeometryThresholds
) -> list[CheckResult]:
    if not golden_file.is_file():
        msg = f"no golden {golden_file}: run `smear regress --update-golden`"
        return [CheckResult(k, "geometry", "missing", message=msg) for k in _GEOMETRY_KEYS]
    with np.load(golden_file, allow_pickle=False) as z:
        ref = {k: z[k] for k in z.files}
    checks = []
    for key in _GEOMETRY_KEYS:
        if key not in ref:
            checks.append(
                CheckResult(key, "geometry", "missing", message=f"{golden_file} has no {key!r}")
            )
            continue
        a = np.asarray(new[key])
        b = ref[key]
        if a.shape != b.shape:
            checks.append(
                CheckResult(
                    key,
                    "geometry",
                    "fail",
                    message=f"shape {a.shape} differs from the golden's {b.shape}",
                )
            )
            continue
        metrics: tuple[Metric, ...]
        if key == "frames":
            n = int(np.count_nonzero(a != b))
            metrics = (Metric("mismatches", float(n), 0.0),)
        else:
            d = np.abs(a.astype(np.float64) - b.astype(np.float64))
            if key == "positions":
                P = b.reshape(-1, 3).astype(np.float64)
                diag = float(np.linalg.norm(P.max(axis=0) - P.min(axis=0))) if P.size else 1.0
                diag = max(diag, 1e-12)
                metrics = (
                    Metric("max_abs_rel_diag", _max(d) / diag, tol.positions),
                    Metric("mean_abs_rel_diag", _mean(d) / diag),
                    Metric("bbox_diagonal", diag),
                )
            else:
                metrics = (Metric("max_abs", _max(d), tol.weights), Metric("mean_abs", _mean(d)))
        ok = all(m.ok for m in metrics)
        checks.append(CheckResult(key, "geometry", "pass" if ok else "fail", metrics))
    return checks


def _max(d: NDArray[np.float64]) -> float:
    return float(np.max(d)) if d.size else 0.0


def _mean(d: NDArray[np.float64]) -> float:
    return float(np.mean(d)) if d.size else 0.0


def _compare_image(
    label: str, new_file: Path, golden_file: Path, tol: ImageThresholds, out: Path
) -> CheckResult:
    from harness.render.images import (
        compare_images,
        difference_image,
        read_image,
        write_png,
    )

    name = f"image {label}"
    files = {"new": _rel(new_file.with_suffix(".png"), out)}
    if not golden_file.is_file():
        return CheckResult(
            name,
            "image",
            "missing",
            message=f"no golden {golden_file}: run `smear regress --update-golden`",
            files=files,
        )
    new = read_image(new_file)
    ref = read_image(golden_file)
    golden_png = new_file.with_name(f"{label}.golden.png")
    write_png(golden_png, ref, background=None)
    files["golden"] = _rel(golden_png, out)
    if new.shape != ref.shape:
        return CheckResult(
            name,
            "image",
            "fail",
            message=f"shape {new.shape} differs from the golden's {ref.shape}",
            files=files,
        )
    d = compare_images(new, ref, threshold=tol.pixel_threshold)
    diff_png = new_file.with_name(f"{label}.diff.png")
    write_png(diff_png, difference_image(new, ref), background=None)
    files["diff"] = _rel(diff_png, out)
    metrics = [
        Metric("mean_abs", d.mean_abs, tol.mean_abs),
        Metric("max_abs", d.max_abs, tol.max_abs),
        Metric("psnr", d.psnr, tol.psnr, ">="),
        Metric("fail_fraction", d.fail_fraction, tol.fail_fraction),
        Metric("rmse", d.rmse),
    ]
    message = ""
    disagree = False
    cross = _oiio_compare(new_file, golden_file, tol.pixel_threshold)
    if cross is None:
        message = "OpenImageIO cross-check unavailable (see the log)"
    else:
        o_mean, o_max, o_nfail = cross
        n_pixels = new.shape[0] * new.shape[1]
        metrics += [
            Metric("oiio_mean_abs", o_mean),
            Metric("oiio_max_abs", o_max),
            Metric("oiio_fail_fraction", o_nfail / n_pixels),
        ]
        agree = (
            abs(o_mean - d.mean_abs) <= _OIIO_RTOL * d.mean_abs + 1e-9
            and abs(o_max - d.max_abs) <= _OIIO_RTOL * d.max_abs + 1e-9
            and abs(o_nfail - d.fail_fraction * n_pixels) <= 1
        )
        if not agree:
            disagree = True
            message = (
                "OpenImageIO's compare disagrees with compare_images "
                f"(mean {o_mean:.3g} vs {d.mean_abs:.3g}, max {o_max:.3g} vs {d.max_abs:.3g}, "
                f"failing pixels {o_nfail} vs {d.fail_fraction * n_pixels:.0f})"
            )
    ok = all(m.ok for m in metrics) and not disagree
    if not all(m.ok for m in metrics):
        past = "past the limits: " + ", ".join(m.name for m in metrics if not m.ok)
        message = f"{past}; {message}" if message else past
    return CheckResult(name, "image", "pass" if ok else "fail", tuple(metrics), message, files)


def _oiio_compare(a: Path, b: Path, threshold: float) -> tuple[float, float, int] | None:
    """Mean and max absolute error and failing pixels by ``ImageBufAlgo.compare``."""
    import OpenImageIO as oiio

    r = oiio.ImageBufAlgo.compare(oiio.ImageBuf(str(a)), oiio.ImageBuf(str(b)), threshold, 1.0)
    # (``r.error`` is also set when pixels fail the threshold: look for a real error.)
    problem = oiio.geterror()
    if problem or not math.isfinite(r.meanerror):
        log.warning("OpenImageIO compare failed on %s: %s", a, problem or "no result")
        return None
    return float(r.meanerror), float(r.maxerror), int(r.nfail)


# ----------------------------------------------------------------------------- output


def _rel(path: Path, root: Path) -> str:
    try:
        return path.relative_to(root).as_posix()
    except ValueError:
        return path.as_posix()


def _num(x: float) -> float | str:
    x = float(x)
    if math.isnan(x):
        return "nan"
    if math.isinf(x):
        return "inf" if x > 0 else "-inf"
    return x


def _strict(value: Any) -> Any:
    return jsonable(value, strict=True)


_CSS = """
body { font-family: sans-serif; margin: 1.5em; color: #222; }
table { border-collapse: collapse; margin: 0.5em 0; }
td, th { border: 1px solid #ccc; padding: 2px 8px; font-size: 90%; text-align: left; }
.pass, .updated { color: #070; font-weight: bold; }
.fail, .missing, .error { color: #b00; font-weight: bold; }
.skipped { color: #a60; font-weight: bold; }
.bad { background: #fdd; }
section { border-top: 2px solid #999; margin-top: 1.5em; }
figure { display: inline-block; margin: 0 8px 4px 0; text-align: center; }
figure img { width: 192px; height: auto; image-rendering: pixelated; border: 1px solid #888; }
figcaption { font-size: 80%; }
.note { color: #555; font-style: italic; }
"""


def _fmt(x: float | str | None) -> str:
    if x is None:
        return ""
    if isinstance(x, str):
        return x
    if math.isnan(x) or math.isinf(x):
        return str(x)
    if x == int(x) and abs(x) < 1e6:
        return str(int(x))
    return f"{x:.4g}"


def _html_report(report: RegressionReport) -> str:
    e = html.escape
    s = report.suite
    parts = [
        "<!DOCTYPE html><html><head><meta charset='utf-8'>",
        f"<title>regress {e(s.name)}: {report.status}</title><style>{_CSS}</style></head><body>",
        f"<h1>Render regression {e(s.name)}: "
        f"<span class='{report.status}'>{report.status.upper()}</span></h1>",
        "<table>",
        f"<tr><th>suite</th><td>{e(s.source)}</td></tr>",
        f"<tr><th>goldens</th><td>{e(str(report.golden_dir))}</td></tr>",
        f"<tr><th>variant</th><td>{e(report.variant)}: "
        f"{'' if report.images_enabled else '<b>image comparisons skipped</b>: '}"
        f"{e(report.images_reason)}</td></tr>",
        f"<tr><th>runtime</th><td>{report.seconds:.1f} s</td></tr>",
        "<tr><th>cases</th><td>"
        + e(", ".join(f"{n} {st}" for st, n in sorted(report.counts().items())))
        + "</td></tr>",
        "<tr><th>image limits</th><td>"
        + e(", ".join(f"{k} {v:g}" for k, v in dataclasses.asdict(s.image).items()))
        + "</td></tr>",
        "<tr><th>geometry limits</th><td>"
        + e(", ".join(f"{k} {v:g}" for k, v in dataclasses.asdict(s.geometry).items()))
        + "</td></tr></table>",
        "<h2>Cases</h2><table><tr><th>case</th><th>status</th><th>seconds</th>"
        "<th>failing checks / message</th></tr>",
    ]
    for c in report.cases:
        why = ", ".join(ch.name for ch in c.failed_checks) or c.message
        parts.append(
            f"<tr><td><a href='#case-{e(c.name)}'>{e(c.name)}</a></td>"
            f"<td class='{c.status}'>{c.status}</td><td>{c.seconds:.2f}</td><td>{e(why)}</td></tr>"
        )
    parts.append("</table>")
    for c in report.cases:
        parts.append(
            f"<section id='case-{e(c.name)}'><h2>{e(c.name)}: "
            f"<span class='{c.status}'>{c.status}</span></h2>"
        )
        st = c.settings
        if st:
            parts.append(
                f"<p>{e(str(st.get('source')))} · style {e(str(st.get('style', {}).get('name')))}"
                f" · {e(str(st.get('view')))} frames {e(str(st.get('frames')))}</p>"
            )
        if c.message:
            parts.append(f"<p class='{c.status}'>{e(c.message)}</p>")
        for note in c.notes:
            parts.append(f"<p class='note'>{e(note)}</p>")
        geo = [ch for ch in c.checks if ch.kind == "geometry"]
        if geo:
            parts.append("<table><tr><th>geometry</th><th>status</th><th>metrics</th></tr>")
            for ch in geo:
                parts.append(
                    f"<tr><td>{e(ch.name)}</td><td class='{ch.status}'>{ch.status}</td>"
                    f"<td>{_metrics_html(ch)}</td></tr>"
                )
            parts.append("</table>")
        for ch in c.checks:
            if ch.kind != "image":
                continue
            parts.append(
                f"<h3>{e(ch.name)}: <span class='{ch.status}'>{ch.status}</span></h3>"
                f"<p>{_metrics_html(ch)}</p>"
            )
            if ch.message:
                parts.append(f"<p class='{ch.status}'>{e(ch.message)}</p>")
            for key in ("golden", "new", "diff"):
                if key in ch.files:
                    cap = "difference (|Δ|×10)" if key == "diff" else key
                    parts.append(
                        f"<figure><img src='{e(ch.files[key])}' alt='{key}'>"
                        f"<figcaption>{e(cap)}</figcaption></figure>"
                    )
        parts.append("</section>")
    parts.append("</body></html>\n")
    return "\n".join(parts)


def _metrics_html(ch: CheckResult) -> str:
    out = []
    for m in ch.metrics:
        text = f"{m.name} {_fmt(m.value)}"
        if m.limit is not None:
            text += f" ({m.compare} {_fmt(m.limit)})"
        cls = "" if m.ok else " class='bad'"
        out.append(f"<span{cls}>{html.escape(text)}</span>")
    return " · ".join(out)


__all__ = [
    "DEFAULT_SUITE",
    "CaseResult",
    "CheckResult",
    "GeometryThresholds",
    "ImageThresholds",
    "Metric",
    "RegressionCase",
    "RegressionReport",
    "RegressionSuite",
    "load_suite",
    "parse_suite",
    "run_regression",
]
