"""Errors raised on bad input: each names the file and the problem."""

from __future__ import annotations

import os


class InputError(ValueError):
    """Bad input file or option. ``str(err)`` is ``"<path>: <problem>"``."""

    def __init__(self, path: str | os.PathLike[str], problem: str) -> None:
        self.path = os.fspath(path)
        self.problem = problem
        super().__init__(f"{self.path}: {problem}")
