"""``smear bench --export``: seconds to export a bake in each interchange format.

Cases (issue 12's figures): the Knight's ``2H_Melee_Attack_Spin`` bake (58 frames, 7,024
vertices, 15 parts, from ``../shared/assets``; skipped with a note when absent) in every
format, and the built-in 31k-vertex, 100-frame cylinder bake in USD (``.usdc``); with
``quick``, the built-in ``capsule_bend`` instead of both. Each case is baked once into a
temporary folder (no PLY files); then, ``repeat`` times, the whole ``smear export`` work
(:func:`harness.workflows.export.export_bake`: reading the bake folder and its input, and
writing the file) is timed, split into ``read`` and ``write``. Min and median of the runs.
"""

from __future__ import annotations

import gc
import statistics
import tempfile
import time
from pathlib import Path
from typing import Any

from harness.io.assets import knight_path

#: Issue 12's targets: seconds per format for the Knight spin, USD of the 31k x 100 cylinder.
TARGETS = {"knight": 1.0, "cylinder_usd": 3.0}


def _case_bake(src: str, folder: Path, clip: str | None) -> Path:
    from harness.io.load import load_animation
    from harness.workflows.bake import bake

    anim = load_animation(src, clip=clip)
    bake(anim, folder, write_frames=False)
    return folder


def run_export_bench(*, quick: bool = False, repeat: int = 5) -> list[dict[str, Any]]:
    """One row per (case, format): total, read and write seconds (min and median)."""
    from harness.workflows.export import export_bake

    cases: list[tuple[str, str, str | None, tuple[str, ...], float | None]] = []
    if quick:
        cases.append(("capsule_bend", "builtin:capsule_bend", None, ("usd", "gltf", "pc2"), None))
    else:
        k = knight_path()
        if k.is_file():
            cases.append(
                (
                    "knight_spin",
                    str(k),
                    "2H_Melee_Attack_Spin",
                    ("usd", "gltf", "pc2"),
                    TARGETS["knight"],
                )
            )
        else:
            cases.append(("knight_spin", "", None, (), None))
        cases.append(("cylinder", "builtin:cylinder", None, ("usd",), TARGETS["cylinder_usd"]))
    rows: list[dict[str, Any]] = []
    with tempfile.TemporaryDirectory() as tmp:
        for name, src, clip, formats, target in cases:
            if not formats:
                rows.append({"case": name, "note": f"skipped: {knight_path()} not found"})
                continue
            folder = _case_bake(src, Path(tmp) / name, clip)
            for fmt in formats:
                total, read, write = [], [], []
                summary: dict[str, Any] = {}
                for _ in range(repeat):
                    gc.collect()
                    t0 = time.perf_counter()
                    summary = export_bake(folder, fmt)
                    total.append(time.perf_counter() - t0)
                    read.append(summary["collect_seconds"])
                    write.append(summary["write_seconds"])
                rows.append(
                    {
                        "case": name,
                        "format": fmt,
                        "frames": summary["frames"],
                        "vertices": summary.get("vertices"),
                        "bytes": summary.get("bytes"),
                        "seconds": {"min": min(total), "median": statistics.median(total)},
                        "read_seconds": statistics.median(read),
                        "write_seconds": statistics.median(write),
                        "target_seconds": target,
                    }
                )
    return rows


def format_export_report(rows: list[dict[str, Any]]) -> str:
    """The table ``smear bench --export`` prints."""
    lines = [
        "export benchmark: read the bake folder and its input + write the file "
        "(harness.workflows.export.export_bake), min/median of the runs",
        f"{'case':<14}{'format':<8}{'frames':>7}{'vertices':>10}{'MB':>8}"
        f"{'s min/med':>14}{'read':>7}{'write':>7}  target",
    ]
    for r in rows:
        if "note" in r:
            lines.append(f"{r['case']:<14}{r['note']}")
            continue
        s = r["seconds"]
        t = r["target_seconds"]
        verdict = "" if t is None else (f"<= {t:g} s " + ("met" if s["median"] <= t else "MISSED"))
        lines.append(
            f"{r['case']:<14}{r['format']:<8}{r['frames']:>7}{r['vertices']:>10}"
            f"{(r['bytes'] or 0) / 1e6:>8.1f}{s['min']:>7.2f}/{s['median']:<6.2f}"
            f"{r['read_seconds']:>7.2f}{r['write_seconds']:>7.2f}  {verdict}"
        )
    return "\n".join(lines)
