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
