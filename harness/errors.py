"""Errors raised on bad input: each names the file and the problem."""

from __future__ import annotations

import os
import tomllib
from pathlib import Path
from typing import Any


class InputError(ValueError):
    """Bad input file or option. ``str(err)`` is ``"<path>: <problem>"``."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")

    def __reduce__(self) -> tuple[Any, tuple[str, str]]:
        # rebuilt from its two parts when it crosses a process (a bake's worker)
        return (type(self), (self.path, self.problem))


def read_toml(path: str | os.PathLike[str], *, what: str) -> dict[str, Any]:
    """The table of a TOML file; a missing file or invalid TOML is an :class:`InputError`
    naming the file (``what`` says which kind of file, e.g. ``"style file"``)."""
    p = Path(path)
    if not p.is_file():
        raise InputError(p, f"{what} not found")
    try:
        return tomllib.loads(p.read_text(encoding="utf-8"))
    except (tomllib.TOMLDecodeError, UnicodeDecodeError) as err:
        raise InputError(p, f"invalid TOML: {err}") from None
