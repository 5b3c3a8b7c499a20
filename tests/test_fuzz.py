"""Fuzz suite: malformed and edge-case inputs from a fixed seed (issue 9, item 8).

Every case (see ``tests/fuzz_inputs.py``) writes a mutated glTF/GLB/NPZ/OBJ/PLY/TOML input
into its own folder and runs ``smear info``/``bake``/``render``/``run`` on it in process
(click's ``CliRunner`` against ``harness.cli.main``), each command under a time limit
(``SMEAR_FUZZ_TIMEOUT`` s, default 60: a hang is a failure) and an address-space limit
(``SMEAR_FUZZ_MEM_GB`` above the current size, default 2: an unbounded allocation ends in
``MemoryError`` instead of exhausting the machine). Each command must:

* exit with status 0 (input acceptable) or 2 (bad input), and 2 whenever the case is known
  to be invalid (0 when known valid);
* print no ``Traceback``; on status 2 end its stderr with exactly one ``error: ...`` line
  that names the input file (option cases may end with click's ``Error: ...`` usage line);
* on success, write only finite values (``smear.npz`` arrays, PLY properties, EXR pixels,
  CSV/Parquet tables) and strict JSON (no NaN/Infinity) and a complete output folder;
* on failure, leave no half-written folder: ``--out`` does not exist, or is the previous
  complete result untouched; and nowhere a stray ``*.tmp*`` file.

A failing case prints its id, mutation, how to regenerate its files, and each command's
arguments, exit status and output. ``SMEAR_FUZZ_N=2000`` runs a bigger suite (the first
cases stay the same); ``SMEAR_FUZZ_SEED`` another seed; ``SMEAR_FUZZ_REPORT=FILE`` writes
one JSON line per case.
"""

from __future__ import annotations

import contextlib
import faulthandler
import hashlib
import json
import logging
import os
import resource
import shutil
import signal
import sys
import time
import traceback
import warnings
from collections.abc import Iterator
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
import pytest
from click.testing import CliRunner

sys.path.insert(0, str(Path(__file__).resolve().parent))
import fuzz_inputs as fz

from harness.cli import main

# the whole module is slow (run in CI, deselected by a plain `pytest`)
pytestmark = pytest.mark.slow


TIMEOUT_S = int(os.environ.get("SMEAR_FUZZ_TIMEOUT", "60"))
MEM_GB = float(os.environ.get("SMEAR_FUZZ_MEM_GB", "2"))
REPORT = os.environ.get("SMEAR_FUZZ_REPORT")

CASES = fz.all_cases()
_STATS: dict[str, Any] = {
    "start": None,
    "cases": 0,
    "commands": 0,
    "failed": 0,
    "kinds": {},
    "slowest": [],
}


# --------------------------------------------------------------------------------------
# running one command in process, with a time and a memory limit
# --------------------------------------------------------------------------------------


class CaseTimeout(BaseException):
    """The command ran past the time limit (not an Exception: the CLI must not catch it)."""


@dataclass
class Outcome:
    args: list[str]
    exit_code: int | None
    stdout: str
    stderr: str
    seconds: float
    exception: str = ""  # the traceback of an exception that escaped the CLI
    timed_out: bool = False
    warnings: list[str] = field(default_factory=list)
    problems: list[str] = field(default_factory=list)
    skipped: bool = False


def _vm_bytes() -> int:
    with open("/proc/self/status") as fh:
        for line in fh:
            if line.startswith("VmSize:"):
                return int(line.split()[1]) * 1024
    return 0


@contextlib.contextmanager
def _limits(seconds: int) -> Iterator[None]:
    """SIGALRM after ``seconds`` (raises CaseTimeout), an address-space cap of MEM_GB above
    the current size, and a hard backstop that dumps every thread and exits should a C loop
    ignore the alarm."""

    def on_alarm(signum: int, frame: Any) -> None:
        raise CaseTimeout(f"still running after {seconds} s")

    old_handler = signal.signal(signal.SIGALRM, on_alarm)
    soft, hard = resource.getrlimit(resource.RLIMIT_AS)
    cap = _vm_bytes() + int(MEM_GB * 2**30)
    if hard != resource.RLIM_INFINITY:
        cap = min(cap, hard)
    set_cap = MEM_GB > 0
    if set_cap:
        resource.setrlimit(resource.RLIMIT_AS, (cap, hard))
    faulthandler.dump_traceback_later(seconds + 120, exit=True)
    signal.alarm(seconds)
    try:
        yield
    finally:
        signal.alarm(0)
        faulthandler.cancel_dump_traceback_later()
        if set_cap:
            resource.setrlimit(resource.RLIMIT_AS, (soft, hard))
        signal.signal(signal.SIGALRM, old_handler)


def invoke(args: list[str], cwd: Path) -> Outcome:
    root = logging.getLogger()
    saved_handlers, saved_level = list(root.handlers), root.level
    runner = CliRunner()
    t0 = time.perf_counter()
    exc_text = ""
    timed_out = False
    result = None
    old_cwd = os.getcwd()
    os.chdir(cwd)
    with warnings.catch_warnings(record=True) as caught:
        warnings.simplefilter("always")
        try:
            with _limits(TIMEOUT_S):
                result = runner.invoke(main, args, catch_exceptions=True)
        except CaseTimeout as err:
            timed_out = True
            exc_text = "".join(traceback.format_exception(err))
        except BaseException as err:  # KeyboardInterrupt, GeneratorExit, ... from a plug-in
            exc_text = "".join(traceback.format_exception(err))
        finally:
            os.chdir(old_cwd)
            root.handlers[:] = saved_handlers
            root.setLevel(saved_level)
    seconds = time.perf_counter() - t0
    if result is None:
        return Outcome(
            args, None, "", "", seconds, exc_text, timed_out, [str(w.message) for w in caught]
        )
    if result.exception is not None and not isinstance(result.exception, SystemExit):
        exc_text = "".join(traceback.format_exception(*result.exc_info))  # type: ignore[misc]
    return Outcome(
        args,
        result.exit_code,
        result.stdout,
        result.stderr,
        seconds,
        exc_text,
        False,
        [f"{w.category.__name__}: {w.message}" for w in caught],
    )


# --------------------------------------------------------------------------------------
# checks of outputs
# --------------------------------------------------------------------------------------


def _no_constant(name: str) -> Any:
    raise ValueError(f"non-standard JSON constant {name}")


def _nonfinite_in(a: np.ndarray) -> bool:
    if a.dtype.kind in "fc":
        return not bool(np.isfinite(a).all())
    return False


def check_finite_outputs(folder: Path) -> list[str]:
    """Problems with the files under ``folder``: non-finite numbers, invalid JSON."""
    problems: list[str] = []
    for p in sorted(folder.rglob("*")):
        if not p.is_file():
            continue
        rel = p.relative_to(folder)
        suffix = p.suffix.lower()
        try:
            if suffix == ".npz":
                with np.load(p, allow_pickle=False) as z:
                    for k in z.files:
                        if _nonfinite_in(z[k]):
                            problems.append(f"{rel}: array {k!r} holds NaN or inf")
            elif suffix == ".json":
                json.loads(p.read_text(), parse_constant=_no_constant)
            elif suffix == ".ply":
                from plyfile import PlyData

                ply = PlyData.read(str(p))
                for el in ply.elements:
                    for name in el.data.dtype.names or ():
                        col = el.data[name]
                        if col.dtype.kind in "fc" and not np.isfinite(col).all():
                            problems.append(f"{rel}: {el.name}.{name} holds NaN or inf")
            elif suffix == ".exr":
                import OpenImageIO as oiio

                img = oiio.ImageInput.open(str(p))
                if img is None:
                    problems.append(f"{rel}: unreadable EXR")
                    continue
                try:
                    pixels = img.read_image(format="float")
                finally:
                    img.close()
                if pixels is None or not np.isfinite(pixels).all():
                    problems.append(f"{rel}: EXR pixels hold NaN or inf")
            elif suffix == ".csv":
                for n, line in enumerate(p.read_text().splitlines()):
                    cells = {c.strip().lower() for c in line.split(",")}
                    if cells & {"inf", "-inf", "infinity", "-infinity"}:
                        problems.append(f"{rel}: line {n + 1} holds an infinite value")
                        break
            elif suffix == ".parquet":
                import pandas as pd

                df = pd.read_parquet(p)
                num = df.select_dtypes("number")
                if num.size and np.isinf(num.to_numpy(dtype=np.float64)).any():
                    problems.append(f"{rel}: Parquet table holds an infinite value")
        except ValueError as err:
            problems.append(f"{rel}: {type(err).__name__}: {err}")
        except Exception as err:  # a truncated or corrupt output file
            problems.append(f"{rel}: unreadable ({type(err).__name__}: {err})")
    return problems


def check_complete(produces: str, out: Path, args: list[str]) -> list[str]:
    if not out.is_dir():
        return [f"exit 0 but the output folder {out} does not exist"]
    missing: list[str] = []
    if produces == "bake":
        missing = [f for f in ("manifest.json", "smear.npz") if not (out / f).is_file()]
        if "--no-ply" not in args and not list(out.glob("frames/frame_*.ply")):
            missing.append("frames/frame_*.ply")
    elif produces == "render":
        if not (out / "manifest.json").is_file():
            missing.append("manifest.json")
        if not list(out.rglob("*.png")):
            missing.append("*.png")
    elif produces == "run":
        missing = [f for f in ("jobs.csv", "summary.csv") if not (out / f).is_file()]
    return [f"exit 0 but the output is incomplete: no {', '.join(missing)}"] if missing else []


def snapshot(folder: Path) -> dict[str, str]:
    if not folder.exists():
        return {}
    out: dict[str, str] = {}
    for p in sorted(folder.rglob("*")):
        rel = str(p.relative_to(folder))
        out[rel] = hashlib.sha1(p.read_bytes()).hexdigest() if p.is_file() else "<dir>"
    return out


def stray_tmp(case_dir: Path) -> list[str]:
    return sorted(str(p.relative_to(case_dir)) for p in case_dir.rglob("*") if ".tmp" in p.name)


def check_error_line(out: Outcome, cmd: fz.Command, names: list[str]) -> list[str]:
    lines = [ln for ln in out.stderr.splitlines() if ln.strip()]
    if not lines:
        return ["exit 2 with nothing on stderr"]
    last = lines[-1]
    errors = [ln for ln in lines if ln.lower().startswith("error:")]
    if cmd.usage_ok and last.startswith("Error: "):
        named = any(n in last for n in names)
        return [] if named else [f"usage error names none of {names}: {last!r}"]
    problems = []
    if not last.startswith("error: "):
        problems.append(f"last stderr line is not 'error: ...': {last[:200]!r}")
    elif len(errors) != 1:
        problems.append(f"{len(errors)} 'error:' lines, expected one: {errors[:3]}")
    if last.startswith("error: ") and not any(n in last for n in names):
        if ".tmp" in last:
            problems.append(
                "the error line names a temporary staging path, not the input (nor --out): "
                f"{last[:300]!r}"
            )
        else:
            problems.append(f"the error line names none of {names}: {last[:300]!r}")
    return problems


def _subst(text: str, paths: dict[str, str]) -> str:
    try:
        return text.format(**paths)
    except (KeyError, IndexError, ValueError):
        return text


# --------------------------------------------------------------------------------------
# fixtures
# --------------------------------------------------------------------------------------


@pytest.fixture(scope="module")
def templates(tmp_path_factory: pytest.TempPathFactory, request: pytest.FixtureRequest):
    """Previous complete results (a bake, a render of it, a run), written once."""
    root = tmp_path_factory.mktemp("fuzz_templates")
    saved_env = os.environ.get("SMEAR_FUZZ_TEMPLATES")
    os.environ["SMEAR_FUZZ_TEMPLATES"] = str(root)
    steps = [
        ["bake", "builtin:capsule_bend", "--frames", "0:4", "--out", str(root / "bake")],
        [
            "render",
            str(root / "bake"),
            "--out",
            str(root / "render"),
            "--frames",
            "0:2",
            *fz.TINY_RENDER,
        ],
    ]
    cfg = fz.base_run()
    cfg["styles"] = [{"name": "ours"}]
    cfg["baselines"] = {"naive": False}
    (root / "run.toml").write_text(fz.toml_dumps(cfg))
    steps.append(["run", str(root / "run.toml"), "--out", str(root / "run"), "--workers", "0"])
    for args in steps:
        out = invoke(args, root)
        if out.exit_code != 0:
            pytest.fail(
                f"template {' '.join(args)} failed with {out.exit_code}:\n{out.stderr[-3000:]}"
                f"\n{out.exception}"
            )
    _STATS["start"] = time.perf_counter()
    if not request.config.pluginmanager.has_plugin("smear-fuzz-summary"):
        request.config.pluginmanager.register(_Summary(), "smear-fuzz-summary")
    yield root
    _STATS["seconds"] = time.perf_counter() - _STATS["start"]
    if saved_env is None:
        os.environ.pop("SMEAR_FUZZ_TEMPLATES", None)
    else:
        os.environ["SMEAR_FUZZ_TEMPLATES"] = saved_env


class _Summary:
    """Prints the suite's size and time in pytest's terminal summary."""

    def pytest_terminal_summary(self, terminalreporter: Any) -> None:
        if _STATS["start"] is None:
            return
        dt = _STATS.get("seconds") or time.perf_counter() - _STATS["start"]
        kinds = ", ".join(f"{k} {v}" for k, v in sorted(_STATS["kinds"].items()))
        terminalreporter.write_line(
            f"fuzz: {_STATS['cases']} generated inputs ({kinds}), {_STATS['commands']} "
            f"commands, {_STATS['failed']} failing, {dt:.1f} s (seed {fz.SEED})"
        )
        slow = sorted(_STATS["slowest"], reverse=True)[:3]
        if slow:
            terminalreporter.write_line(
                "fuzz: slowest commands: " + ", ".join(f"{c} {t:.1f} s" for t, c in slow)
            )


# --------------------------------------------------------------------------------------
# the cases
# --------------------------------------------------------------------------------------


def _format_report(case: fz.Case, outcomes: list[Outcome], paths: dict[str, str]) -> str:
    parts = [
        f"case {case.case_id} ({case.kind}, expect {case.expect}): {case.mutation}",
        f"  {case.regenerate_hint()}",
        f"  files under {paths.get('case')}" + (" (--out pre-filled)" if case.preexisting else ""),
    ]
    for o in outcomes:
        if o.skipped:
            continue
        parts.append(f"--- smear {' '.join(o.args)}")
        parts.append(f"    exit {o.exit_code} in {o.seconds:.2f} s")
        for p in o.problems:
            parts.append(f"    PROBLEM: {p}")
        if o.warnings:
            parts.append(f"    warnings: {o.warnings[:5]}")
        tail = (o.stdout[-1500:] + "\n[stderr]\n" + o.stderr[-3000:]).strip()
        parts.append("    output:\n" + "\n".join("      " + ln for ln in tail.splitlines()))
        if o.exception:
            lines = o.exception.strip().splitlines()
            parts.append(
                "    exception (last lines):\n" + "\n".join("      " + ln for ln in lines[-25:])
            )
    return "\n".join(parts)


def run_case(case: fz.Case, case_dir: Path) -> tuple[list[Outcome], dict[str, str]]:
    case_dir.mkdir(parents=True, exist_ok=True)
    paths = case.write(case_dir)
    paths.update(
        case=str(case_dir),
        out=str(case_dir / "out"),
        out2=str(case_dir / "out2"),
        out3=str(case_dir / "out3"),
    )
    templates = Path(os.environ["SMEAR_FUZZ_TEMPLATES"])
    outcomes: list[Outcome] = []
    prev_ok = True
    for k, cmd in enumerate(case.commands):
        args = [_subst(a, paths) for a in cmd.args]
        if cmd.after_ok and not prev_ok:
            outcomes.append(Outcome(args, None, "", "", 0.0, skipped=True))
            continue
        out_path = Path(paths[cmd.out]) if cmd.produces else None
        if (
            out_path is not None
            and case.preexisting
            and k == 0
            and cmd.produces in ("bake", "render", "run")
        ):
            shutil.copytree(templates / cmd.produces, out_path, dirs_exist_ok=False)
        before = snapshot(out_path) if out_path is not None else {}
        existed = out_path is not None and out_path.exists()
        o = invoke(args, case_dir)
        outcomes.append(o)
        _STATS["commands"] += 1
        _STATS["slowest"] = sorted(
            [*_STATS["slowest"], (o.seconds, f"{case.case_id}/{args[0]}")], reverse=True
        )[:3]
        names = []
        for n in cmd.names:
            s = _subst(n, paths)
            names += [s, os.path.realpath(s)] if s.startswith("/") else [s]
        # status and traceback
        if o.timed_out:
            o.problems.append(f"hang: no result after {TIMEOUT_S} s")
        elif o.exit_code is None:
            o.problems.append("a BaseException escaped the command")
        elif o.exit_code not in (0, 2):
            o.problems.append(f"exit status {o.exit_code} (expected 0 or 2)")
        if o.exception and not o.timed_out:
            last = o.exception.strip().splitlines()[-1]
            o.problems.append(f"uncaught exception: {last[:300]}")
        if "Traceback" in o.stdout or "Traceback" in o.stderr:
            o.problems.append("'Traceback' in the output")
        if "Unable to allocate" in o.stderr or "MemoryError" in o.stderr + o.exception:
            o.problems.append(
                f"tried to allocate past the fuzz memory cap ({MEM_GB:g} GB above the process "
                "size): no budget check before allocating"
            )
        if cmd.expect == fz.REJECT and o.exit_code == 0:
            o.problems.append("accepted an invalid input (exit 0; expected 2)")
        if cmd.expect == fz.ACCEPT and o.exit_code == 2:
            o.problems.append("refused a valid input (exit 2; expected 0)")
        if o.exit_code == 2:
            o.problems += check_error_line(o, cmd, names)
        # outputs
        if out_path is not None:
            if o.exit_code == 0:
                o.problems += check_complete(cmd.produces, out_path, args)
                if out_path.is_dir():
                    o.problems += check_finite_outputs(out_path)
            elif o.exit_code is not None or o.timed_out:
                if existed:
                    after = snapshot(out_path)
                    if after != before:
                        changed = sorted(
                            k for k in set(before) | set(after) if before.get(k) != after.get(k)
                        )
                        o.problems.append(
                            "failed run changed the previous complete result in --out: "
                            f"{changed[:8]}"
                        )
                elif out_path.exists():
                    listing = sorted(snapshot(out_path))[:8]
                    o.problems.append(f"failed run left a new --out folder: {listing}")
        tmp = stray_tmp(case_dir)
        if tmp:
            o.problems.append(f"stray temporary files: {tmp[:8]}")
        prev_ok = o.exit_code == 0 and not o.problems
    return outcomes, paths


def _record(case: fz.Case, outcomes: list[Outcome], failed: bool) -> None:
    _STATS["cases"] += 1
    _STATS["kinds"][case.kind] = _STATS["kinds"].get(case.kind, 0) + 1
    _STATS["failed"] += int(failed)
    if REPORT:
        with open(REPORT, "a") as fh:
            fh.write(
                json.dumps(
                    {
                        "id": case.case_id,
                        "kind": case.kind,
                        "mutation": case.mutation,
                        "expect": case.expect,
                        "failed": failed,
                        "commands": [
                            {
                                "args": [*o.args[:2], "..."] if len(o.args) > 2 else o.args,
                                "argv": o.args,
                                "exit": o.exit_code,
                                "seconds": round(o.seconds, 3),
                                "skipped": o.skipped,
                                "problems": o.problems,
                                "error_line": next(
                                    (ln for ln in reversed(o.stderr.splitlines()) if ln.strip()), ""
                                )[:400],
                                "exception_last": (o.exception.strip().splitlines() or [""])[-1][
                                    :400
                                ],
                                "warnings": o.warnings[:3],
                            }
                            for o in outcomes
                        ],
                    },
                    default=str,
                )
                + "\n"
            )


@pytest.mark.parametrize("case", CASES, ids=[c.case_id for c in CASES])
def test_fuzz_case(case: fz.Case, templates: Path, tmp_path: Path) -> None:
    outcomes, paths = run_case(case, tmp_path / "case")
    failed = any(o.problems for o in outcomes)
    _record(case, outcomes, failed)
    if failed:
        pytest.fail(_format_report(case, outcomes, paths), pytrace=False)
    # keep tmp_path small: the next cases do not need this one's files
    shutil.rmtree(tmp_path / "case", ignore_errors=True)


def test_fuzz_suite_size() -> None:
    """The default suite generates several hundred inputs, all with unique ids."""
    ids = [c.case_id for c in CASES]
    assert len(ids) == len(set(ids))
    if not os.environ.get("SMEAR_FUZZ_N"):
        assert len(ids) >= 500
    kinds = {c.kind for c in CASES}
    assert kinds >= {"gltf", "glb", "npz", "obj", "ply", "style", "scene", "run", "bakedir"}


def test_generation_is_deterministic() -> None:
    """The same seed gives the same cases (ids, mutations, expectations)."""
    again = fz.all_cases()
    assert [(c.case_id, c.mutation, c.expect) for c in again] == [
        (c.case_id, c.mutation, c.expect) for c in CASES
    ]
