"""``smear bench --commands``: whole commands as a user runs them, in new processes.

* ``smear --help`` and ``smear info builtin:capsule_bend``: start-up (issue 13: <= 0.3 s);
* ``smear bake builtin:cylinder --out TMP`` (31k vertices, 100 frames, PLY files written):
  the whole process (issue 13: <= 0.95 s); with ``quick``, ``builtin:capsule_bend``;
* ``smear run experiments/batch_demo.toml`` into a fresh folder, then again with nothing left
  to do: the re-run's share of the first run (issue 13: <= 15%, and well under 2 s); skipped
  with ``quick``.

Each command runs ``repeat`` times (the batch pair once per repeat up to 3, it is long);
min and median wall seconds.
"""

from __future__ import annotations

import shutil
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path
from typing import Any

REPO = Path(__file__).resolve().parents[2]
TARGETS = {"startup": 0.3, "bake": 0.95, "rerun_share": 0.15, "rerun": 2.0}


def _smear(*args: str) -> float:
    """Wall seconds of ``smear ARGS`` in a new process (an error if it fails)."""
    cmd = [sys.executable, "-m", "harness.cli", *args]
    t0 = time.perf_counter()
    done = subprocess.run(cmd, capture_output=True, text=True, cwd=REPO, check=False)
    seconds = time.perf_counter() - t0
    if done.returncode != 0:
        raise RuntimeError(f"{' '.join(args)} failed ({done.returncode}): {done.stderr[-500:]}")
    return seconds


def _stats(xs: list[float]) -> dict[str, float]:
    return {"min": min(xs), "median": statistics.median(xs), "runs": len(xs)}


def run_e2e_bench(*, quick: bool = False, repeat: int = 5) -> dict[str, Any]:
    """Seconds of whole commands (see the module notes)."""
    out: dict[str, Any] = {}
    out["help"] = _stats([_smear("--help") for _ in range(repeat)])
    out["info"] = _stats([_smear("info", "builtin:capsule_bend") for _ in range(repeat)])
    case = "builtin:capsule_bend" if quick else "builtin:cylinder"
    with tempfile.TemporaryDirectory() as tmp:
        bake_dir = Path(tmp) / "bake"
        times = []
        for _ in range(repeat):
            shutil.rmtree(bake_dir, ignore_errors=True)
            times.append(_smear("bake", case, "--out", str(bake_dir)))
        out["bake"] = {"case": case, **_stats(times)}
        if not quick:
            first, again = [], []
            for r in range(min(repeat, 3)):
                run_dir = Path(tmp) / f"run{r}"
                config = str(REPO / "experiments" / "batch_demo.toml")
                first.append(_smear("run", config, "--out", str(run_dir)))
                again.append(_smear("run", config, "--out", str(run_dir)))
            share = [b / a for a, b in zip(first, again, strict=True)]
            out["batch_rerun"] = {
                "first": _stats(first),
                "rerun": _stats(again),
                "share": _stats(share),
            }
    return out


def format_e2e_report(r: dict[str, Any]) -> str:
    """The table ``smear bench --commands`` prints."""

    def row(name: str, s: dict[str, float], target: str = "") -> str:
        return f"  {name:<48} {s['min']:7.2f} {s['median']:7.2f}  {target}"

    def verdict(value: float, limit: float) -> str:
        return "met" if value <= limit else "MISSED"

    lines = ["end to end (new processes, wall seconds, min / median):"]
    lines.append(row("smear --help", r["help"], f"<= 0.3 s {verdict(r['help']['median'], 0.3)}"))
    lines.append(
        row(
            "smear info builtin:capsule_bend",
            r["info"],
            f"<= 0.3 s {verdict(r['info']['median'], 0.3)}",
        )
    )
    b = r["bake"]
    target = ""
    if b["case"] == "builtin:cylinder":
        target = f"<= 0.95 s {verdict(b['median'], TARGETS['bake'])}"
    lines.append(row(f"smear bake {b['case']} (PLYs written)", b, target))
    if "batch_rerun" in r:
        br = r["batch_rerun"]
        lines.append(row("smear run experiments/batch_demo.toml (first)", br["first"]))
        lines.append(
            row(
                "  ... again, nothing to do",
                br["rerun"],
                f"<= 2 s {verdict(br['rerun']['median'], TARGETS['rerun'])}",
            )
        )
        sh = br["share"]
        lines.append(
            f"  {'  re-run / first run':<48} {sh['min']:7.1%} {sh['median']:7.1%}  "
            f"<= 15% {verdict(sh['median'], TARGETS['rerun_share'])}"
        )
    return "\n".join(lines)
