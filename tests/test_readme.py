"""The README documents every command and option that ``smear --help`` shows, and the
output files' real names, so the two cannot drift apart."""

from __future__ import annotations

import re
from pathlib import Path

import click
import pytest

from harness.cli import main

README = (Path(__file__).resolve().parents[1] / "README.md").read_text()


def _commands() -> list[tuple[str, click.Command]]:
    return sorted(main.commands.items())


def test_every_command_is_documented():
    for name, _ in _commands():
        assert f"smear {name}" in README, f"README does not show `smear {name}`"


def _reference_section(name: str) -> str:
    """The README's ``### `smear NAME ...``` subsection of the command reference."""
    ref = README[README.index("## Command reference") :]
    ref = ref[: ref.index("\n## ", 1)] if "\n## " in ref[1:] else ref
    m = re.search(
        r"^### `smear " + re.escape(name) + r"\b[^\n]*\n(.*?)(?=^### |\Z)", ref, re.S | re.M
    )
    assert m, f"the README's command reference has no section for `smear {name}`"
    return m.group(1)


@pytest.mark.parametrize("name", sorted(main.commands))
def test_every_option_is_documented(name):
    """Each option of each command appears in that command's reference section."""
    section = _reference_section(name)
    command = main.commands[name]
    missing = []
    for param in command.params:
        if not isinstance(param, click.Option) or param.hidden:
            continue
        flags = [f for f in param.opts + param.secondary_opts if f.startswith("--")]
        if flags and not any(re.search(re.escape(f) + r"(?![\w-])", section) for f in flags):
            missing.append("/".join(flags))
    assert not missing, f"`smear {name}` options missing from its README section: {missing}"


def test_no_documented_option_is_gone():
    """Every ``--flag`` a reference section names is an option of that command."""
    for name, command in _commands():
        section = _reference_section(name)
        known = {f for p in command.params if isinstance(p, click.Option) for f in p.opts}
        known |= {
            f for p in command.params if isinstance(p, click.Option) for f in p.secondary_opts
        }
        named = set(re.findall(r"(?<![\w-])(--[a-z][a-z-]*)", section))
        assert named <= known, f"`smear {name}`: README names {sorted(named - known)}"


def test_group_options_are_documented():
    ref = README[README.index("## Command reference") :]
    for param in main.params:
        if isinstance(param, click.Option):
            for f in param.opts:
                assert f in ref, f"the command reference does not mention {f}"


@pytest.mark.parametrize(
    "output",
    [
        "frames/frame_0000.exr",
        "sequence.mp4",
        "turntable.mp4",
        "turntable/view_0000.exr",
        "manifest.json",
        "smear.npz",
        "contact_sheet.png",
        "report.html",
        "summary.json",
        "metrics.parquet",
        "manifest.csv",
    ],
)
def test_output_names_are_documented(output):
    assert output in README
