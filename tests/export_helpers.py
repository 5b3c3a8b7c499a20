"""What the export round-trip tests share: the shared assets they read and a CLI bake."""

from __future__ import annotations

from pathlib import Path

from click.testing import CliRunner

from harness.cli import main

#: Every glTF asset of ../shared/assets (see its README).
ASSETS = [
    "KayKit_Knight/Knight.glb",
    "RobotExpressive/RobotExpressive.glb",
    "RiggedFigure/RiggedFigure.glb",
    "SimpleSkin/SimpleSkin.gltf",
    "BoxAnimated/BoxAnimated.gltf",
    "AnimatedTriangle/AnimatedTriangle.gltf",
    "BevyAnimations/animations.gltf",
    "AnimatedMorphCube/AnimatedMorphCube.gltf",
]


def bake_cli(src: str, out: Path, *extra: str) -> Path:
    """``smear bake SRC --out OUT --no-ply EXTRA...``, which must succeed; returns OUT."""
    r = CliRunner().invoke(
        main, ["bake", src, "--out", str(out), "--no-ply", *extra], catch_exceptions=False
    )
    assert r.exit_code == 0, r.output
    return out
