"""Shared pytest options and fixtures."""

from __future__ import annotations

from pathlib import Path

import pytest

GOLDEN_DIR = Path(__file__).resolve().parent / "golden"


def pytest_addoption(parser: pytest.Parser) -> None:
    parser.addoption(
        "--update-golden",
        action="store_true",
        default=False,
        help="Regenerate golden images/data instead of comparing against them.",
    )


@pytest.fixture
def update_golden(request: pytest.FixtureRequest) -> bool:
    return bool(request.config.getoption("--update-golden"))


@pytest.fixture(autouse=True)
def _no_memory_override(monkeypatch: pytest.MonkeyPatch):
    """Each test starts without ``--max-memory`` or ``SMEAR_MAX_MEMORY`` and leaves none
    behind (``smear --max-memory`` through the CLI runner sets the process's limit and the
    variable, for worker processes)."""
    from harness import budget

    monkeypatch.delenv(budget.ENV_VAR, raising=False)
    budget.set_memory_limit(None)
    yield
    budget.set_memory_limit(None)


@pytest.fixture(autouse=True)
def _metric_plots_only_where_looked_at(request: pytest.FixtureRequest, monkeypatch) -> None:
    """Batch runs draw a PNG per metric (about a second per run); a test that does not
    look at them (no ``plots`` marker) gets a stub that makes the folder and draws nothing."""
    if request.node.get_closest_marker("plots") is not None:
        return
    import harness.metrics

    def no_plots(df, out_dir, *, metrics=None):
        Path(out_dir).mkdir(parents=True, exist_ok=True)
        return []

    monkeypatch.setattr(harness.metrics, "plot_metrics", no_plots)


@pytest.fixture(scope="module")
def bakes(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    """Bakes of the two small built-ins (``smear bake --no-ply``), once per test module."""
    from export_helpers import bake_cli

    root = tmp_path_factory.mktemp("bakes")
    return {n: bake_cli(f"builtin:{n}", root / n) for n in ("capsule_bend", "thrown")}
