"""Where the shared third-party test assets live (never copied into the project)."""

from __future__ import annotations

import os
from pathlib import Path

#: Environment variable that overrides the location of the shared assets.
ASSETS_ENV = "SMEAR_ASSETS"


def shared_assets_dir() -> Path:
    """``$SMEAR_ASSETS`` if set, else ``../shared/assets`` beside the repository."""
    env = os.environ.get(ASSETS_ENV)
    if env:
        return Path(env)
    return Path(__file__).resolve().parents[3] / "shared" / "assets"


def knight_path() -> Path:
    """The KayKit Knight (CC0), the benchmark character."""
    return shared_assets_dir() / "KayKit_Knight" / "Knight.glb"
