"""smear bench --scale: bakes of growing cylinders, each in a new process, skipped when they
would not fit (no assertion on seconds)."""

from __future__ import annotations

import json

import pytest
from click.testing import CliRunner

from harness.budget import format_bytes
from harness.cli import main
from harness.procedural import two_bone_cylinder
from harness.workflows import bench_scale
from harness.workflows.bench_scale import format_scale_report, run_scale_bench


def _mesh(n: int) -> tuple[int, int]:
    ref = two_bone_cylinder(n_vertices=n, n_frames=2)
    return ref.n_vertices, ref.n_faces


def _check_measured(row: dict, n: int, faces: int, frames: int) -> None:
    positions = frames * n * 3 * 8
    assert (row["vertices"], row["faces"], row["frames"]) == (n, faces, frames)
    assert row["positions_bytes"] == positions
    assert (
        positions == two_bone_cylinder(n_vertices=row["vertices_asked"], n_frames=frames).X.nbytes
    )
    assert 0 < row["baseline_rss_bytes"] <= row["peak_rss_bytes"] <= row["ru_maxrss_bytes"]
    assert row["peak_over_positions"] == pytest.approx(row["peak_rss_bytes"] / positions)
    assert row["ply_files"] == frames
    # at least the PLY files' vertex records (position, delta, beta: 20 bytes) and faces
    assert row["bytes_written"] > frames * (n * 20 + faces * 13)
    for key in ("build_s", "weights_s", "stylize_stretch_s", "write_s", "total_s"):
        assert key in row


def test_quick_scale_table():
    r = run_scale_bench(quick=True)
    n, faces = _mesh(3_000)
    rows = r["cases"]
    assert [(c["vertices_asked"], c["frames"]) for c in rows] == [(3_000, 20), (3_000, 60)]
    assert [c["case"] for c in rows] == ["3k x 20", "3k x 60"]
    for row in rows:
        assert "note" not in row
        _check_measured(row, n, faces, row["frames"])
    # the first estimate from the constants, the second from the first case's measures
    # (too small to give a ratio of its own: the default ratio stays)
    first, second = rows
    est = first["estimate"]
    assert est["ratio_from"] == "default" and est["ratio"] == bench_scale.PEAK_RATIO
    assert est["memory_bytes"] == pytest.approx(
        bench_scale.BASELINE_BYTES + bench_scale.PEAK_RATIO * first["positions_bytes"]
    )
    est = second["estimate"]
    assert est["memory_bytes"] == pytest.approx(
        first["baseline_rss_bytes"] + bench_scale.PEAK_RATIO * second["positions_bytes"]
    )
    assert est["disk_bytes"] == pytest.approx(
        first["bytes_written"] / first["positions_bytes"] * second["positions_bytes"]
    )
    # the first case's disk ratio predicts the second's bytes (both grow with frames), a
    # little over (the faces in smear.npz and the manifest do not)
    assert second["bytes_written"] <= est["disk_bytes"] <= 1.05 * second["bytes_written"]

    lines = format_scale_report(r).splitlines()
    assert lines[0].startswith("scale: `smear bake` of the two-bone cylinder")
    assert lines[1].split() == [
        "case",
        "vertices",
        "frames",
        "chunk",
        "positions",
        "build",
        "weights",
        "styl+str",
        "write",
        "total",
        "written",
        "peak",
        "RSS",
        "peak/pos",
    ]
    assert set(lines[2]) == {"-"}
    for line, row in zip(lines[3:5], rows, strict=True):
        assert line.split() == [
            *row["case"].split(),
            f"{n:,}",
            str(row["frames"]),
            "whole",  # --chunk-frames auto: a small clip fits the budget whole
            *format_bytes(row["positions_bytes"]).split(),
            f"{row['build_s']:.2f}",
            f"{row['weights_s']:.2f}",
            f"{row['stylize_stretch_s']:.2f}",
            f"{row['write_s']:.2f}",
            f"{row['total_s']:.2f}",
            *format_bytes(row["bytes_written"]).split(),
            *format_bytes(row["peak_rss_total_bytes"]).split(),
            f"{row['peak_over_positions']:.2f}",
        ]
    assert lines[5].startswith(f"budget {format_bytes(rows[-1]['budget_bytes'])} of memory")
    assert len(lines) == 6


def test_case_past_the_budget_is_skipped(monkeypatch):
    budgets = iter([10**12, 10**6])  # room for the first case, 1 MB for the second
    monkeypatch.setattr(bench_scale, "memory_limit", lambda: next(budgets))
    r = run_scale_bench(quick=True)
    n, faces = _mesh(3_000)
    first, second = r["cases"]
    _check_measured(first, n, faces, 20)
    assert second["budget_bytes"] == 10**6
    need = second["estimate"]["memory_bytes"]
    assert need > 10**6
    assert second["note"] == f"skipped: needs about {format_bytes(need)} (budget 1 MB)"
    assert "peak_rss_bytes" not in second  # it never ran
    assert (second["vertices"], second["frames"]) == (n, 60)
    assert second["positions_bytes"] == 60 * n * 3 * 8
    line = format_scale_report(r).splitlines()[4]
    assert line.split()[:7] == ["3k", "x", "60", f"{n:,}", "60", *format_bytes(60 * n * 24).split()]
    assert line.endswith(f"  {second['note']}")


def test_case_past_the_free_disk_is_skipped(monkeypatch):
    monkeypatch.setattr(bench_scale, "DISK_FRACTION", 0.0)
    r = run_scale_bench(cases=((3_000, 20),))
    (row,) = r["cases"]
    assert row["note"].startswith(
        f"skipped: writes about {format_bytes(row['estimate']['disk_bytes'])} ("
    )
    assert "peak_rss_bytes" not in row


def test_running_case_is_stopped_at_the_budget(monkeypatch):
    """An estimate too low: the case's own memory passes the budget and it is killed."""
    monkeypatch.setattr(bench_scale, "BASELINE_BYTES", 0)
    monkeypatch.setattr(bench_scale, "PEAK_RATIO", 0.0)
    monkeypatch.setattr(bench_scale, "memory_limit", lambda: 5 * 10**6)
    r = run_scale_bench(cases=((3_000, 20),))
    (row,) = r["cases"]
    assert row["note"].startswith("stopped: its memory passed ")
    assert row["note"].endswith("(budget 5 MB)")
    assert "peak_rss_bytes" not in row


def test_cli_bench_scale_quick(tmp_path):
    js = tmp_path / "bench.json"
    r = CliRunner().invoke(
        main,
        ["bench", "--quick", "--scale", "--json", str(js), "--assets", str(tmp_path)],
        catch_exceptions=False,
    )
    assert r.exit_code == 0, r.output
    assert "scale: `smear bake` of the two-bone cylinder" in r.stdout
    scale = json.loads(js.read_text())["scale"]
    assert [(c["vertices_asked"], c["frames"]) for c in scale["cases"]] == [
        (3_000, 20),
        (3_000, 60),
    ]
    assert all(c["peak_rss_bytes"] > 0 for c in scale["cases"])


def test_scale_bench_with_chunks_bakes_in_chunks() -> None:
    from harness.workflows.bench_scale import format_scale_report, run_scale_bench

    r = run_scale_bench(cases=((3_000, 20),), chunk_frames=4)
    (row,) = r["cases"]
    # the child's own bake manifest says it baked 4 frames at a time
    assert r["chunk_frames"] == 4 and row["chunk_frames"] == 4
    assert row["ply_files"] == 20 and row["frames"] == 20
    assert "--chunk-frames 4" in format_scale_report(r).splitlines()[0]


@pytest.mark.slow
def test_scale_cases_with_workers_and_mapped_positions() -> None:
    """``--workers`` and ``--mapped``: the bake runs that way in the case's process, and
    the peak adds up the workers' peaks."""
    r = run_scale_bench(cases=((3_000, 20),), chunk_frames=4, workers=2)
    (row,) = r["cases"]
    assert "note" not in row and row["workers"] == 2 and row["chunk_frames"] == 4
    assert len(row["workers_peak_rss_bytes"]) == 2
    assert row["peak_rss_total_bytes"] == row["peak_rss_bytes"] + sum(row["workers_peak_rss_bytes"])
    assert row["ply_files"] == 20
    assert ", --workers 2" in format_scale_report(r).splitlines()[0]
    r = run_scale_bench(cases=((3_000, 20),), mapped=True)
    (row,) = r["cases"]
    assert "note" not in row and row["mapped"] and row["workers_peak_rss_bytes"] == []
    assert row["chunk_frames"] is None  # auto: the small clip fits whole
    assert "memory-mapped" in format_scale_report(r).splitlines()[0]
