"""smear bench --commands: whole commands timed in new processes."""

from __future__ import annotations

from harness.workflows.bench_e2e import format_e2e_report, run_e2e_bench


def test_quick_e2e_bench_times_startup_and_a_bake() -> None:
    r = run_e2e_bench(quick=True, repeat=1)
    assert set(r) == {"help", "info", "bake"}  # no batch pair when quick
    assert r["bake"]["case"] == "builtin:capsule_bend"
    for key in ("help", "info", "bake"):
        assert r[key]["runs"] == 1 and 0 < r[key]["min"] <= r[key]["median"]
    text = format_e2e_report(r)
    assert "smear --help" in text and "smear bake builtin:capsule_bend" in text
    # one row per command with its measured min and median, and the verdict of each target
    # worked out from those numbers
    lines = text.splitlines()
    assert len(lines) == 4 and lines[0].startswith("end to end")
    for line, key, label in (
        (lines[1], "help", "smear --help"),
        (lines[2], "info", "smear info builtin:capsule_bend"),
    ):
        verdict = "met" if r[key]["median"] <= 0.3 else "MISSED"
        assert line.split() == [
            *label.split(),
            f"{r[key]['min']:.2f}",
            f"{r[key]['median']:.2f}",
            "<=",
            "0.3",
            "s",
            verdict,
        ]
    bake = r["bake"]
    assert lines[3].split() == [
        *"smear bake builtin:capsule_bend (PLYs written)".split(),
        f"{bake['min']:.2f}",
        f"{bake['median']:.2f}",
    ]  # no target for the quick case
