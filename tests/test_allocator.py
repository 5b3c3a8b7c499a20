"""harness/allocator.py: glibc's malloc thresholds, for this process and its children."""

from __future__ import annotations

import ctypes
import os
import subprocess
import sys

import pytest
from click.testing import CliRunner

from harness import allocator
from harness.allocator import (
    MMAP_THRESHOLD,
    TRIM_THRESHOLD,
    malloc_choice,
    malloc_settings,
    tune_malloc,
)
from harness.cli import main

VARS = ("MALLOC_TRIM_THRESHOLD_", "MALLOC_MMAP_THRESHOLD_")


def _glibc() -> bool:
    try:
        ctypes.CDLL(None).gnu_get_libc_version  # noqa: B018
    except (OSError, AttributeError):
        return False
    return True


@pytest.fixture
def clean_env(monkeypatch):
    for k in (*VARS, allocator.ENV):
        monkeypatch.delenv(k, raising=False)
    return monkeypatch


@pytest.mark.skipif(not _glibc(), reason="the C library is not glibc")
def test_thresholds_are_set_and_passed_to_children(clean_env) -> None:
    assert tune_malloc() is True
    assert os.environ["MALLOC_TRIM_THRESHOLD_"] == str(TRIM_THRESHOLD)
    assert os.environ["MALLOC_MMAP_THRESHOLD_"] == str(MMAP_THRESHOLD)
    child = subprocess.run(
        [sys.executable, "-c", "import os; print(os.environ['MALLOC_MMAP_THRESHOLD_'])"],
        capture_output=True,
        text=True,
        check=True,
    )
    assert child.stdout.strip() == str(MMAP_THRESHOLD)


def test_system_and_the_users_own_variables_leave_malloc_alone(clean_env) -> None:
    clean_env.setenv(allocator.ENV, "system")
    assert malloc_choice() == "system"
    assert tune_malloc() is False
    assert not any(k in os.environ for k in VARS)
    clean_env.setenv(allocator.ENV, "tuned")
    clean_env.setenv("MALLOC_TRIM_THRESHOLD_", "4096")
    assert tune_malloc() is False
    assert os.environ["MALLOC_TRIM_THRESHOLD_"] == "4096"
    assert "MALLOC_MMAP_THRESHOLD_" not in os.environ


def test_a_bad_value_is_a_usage_error(clean_env) -> None:
    clean_env.setenv(allocator.ENV, "jemalloc")
    with pytest.raises(ValueError, match="SMEAR_MALLOC must be 'tuned' or 'system'"):
        malloc_choice()
    result = CliRunner().invoke(main, ["info", "builtin:cylinder"])
    assert result.exit_code == 2
    assert "SMEAR_MALLOC must be 'tuned' or 'system', got 'jemalloc'" in result.output


@pytest.mark.skipif(not _glibc(), reason="the C library is not glibc")
def test_every_command_tunes_malloc(clean_env) -> None:
    result = CliRunner().invoke(main, ["info", "builtin:cylinder"])
    assert result.exit_code == 0, result.output
    assert os.environ["MALLOC_MMAP_THRESHOLD_"] == str(MMAP_THRESHOLD)


@pytest.mark.skipif(not _glibc(), reason="the C library is not glibc")
def test_settings_say_what_is_in_effect(clean_env) -> None:
    assert malloc_settings() == {"choice": "tuned", "mmap_threshold": None, "trim_threshold": None}
    tune_malloc()
    assert malloc_settings() == {
        "choice": "tuned",
        "mmap_threshold": str(MMAP_THRESHOLD),
        "trim_threshold": str(TRIM_THRESHOLD),
    }
