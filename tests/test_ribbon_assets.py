"""Both weight methods, with and without pruning, on every asset of ../shared/assets: finite
everywhere (the add-on gives NaN in several of these cases)."""

from __future__ import annotations

import numpy as np
import pytest

from harness.io.assets import shared_assets_dir
from smear import WeightOptions, compute_weights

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


def _load(rel: str):
    from harness.io.load import load_animation

    path = shared_assets_dir() / rel
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path}): clone ../shared beside the project")
    return load_animation(path, frames=(0, 60))


@pytest.mark.parametrize("rel", ASSETS)
@pytest.mark.parametrize("method", ["secant", "ribbon"])
def test_weights_are_finite_on_every_asset(rel: str, method: str) -> None:
    anim = _load(rel)
    w = compute_weights(anim, WeightOptions(method=method))
    assert np.isfinite(w.delta_hat).all() and np.isfinite(w.delta_bar).all()
    assert w.delta_hat.shape == (anim.n_frames, anim.n_vertices)
    if anim.skeleton is not None:
        # prune every bone that has a parent and no children (the leaves)
        sk = anim.skeleton
        has_child = np.zeros(sk.n_bones, dtype=bool)
        has_child[sk.parents[sk.parents >= 0]] = True
        leaves = [
            n for i, n in enumerate(sk.joint_names) if sk.parents[i] >= 0 and not has_child[i]
        ]
        if leaves:
            p = compute_weights(anim, WeightOptions(method=method, prune=tuple(leaves)))
            assert np.isfinite(p.delta_hat).all()


def test_knight_ribbon_weights_reach_the_add_ons_range() -> None:
    """The description: on the Knight spin attack the add-on's weights reach about +-4.5."""
    from harness.io.load import load_animation

    path = shared_assets_dir() / "KayKit_Knight/Knight.glb"
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path})")
    anim = load_animation(path, clip="2H_Melee_Attack_Spin")
    w = compute_weights(anim, WeightOptions(method="ribbon"))
    assert 4.0 < np.abs(w.delta_hat).max() < 5.0


def test_held_poses_smear_nothing_with_both_methods() -> None:
    """Frames outside the keyframes hold the pose: zero weights there, finite everywhere
    (the add-on leaves stale values outside its keyframe range)."""
    import dataclasses

    from harness.procedural import two_bone_cylinder

    anim = two_bone_cylinder(n_vertices=2_000, n_frames=12)
    hold = 4
    X = np.concatenate([np.repeat(anim.X[:1], hold, 0), anim.X, np.repeat(anim.X[-1:], hold, 0)])
    sk = anim.skeleton
    assert sk is not None
    pad = lambda a: np.concatenate([np.repeat(a[:1], hold, 0), a, np.repeat(a[-1:], hold, 0)])  # noqa: E731
    sk2 = dataclasses.replace(sk, heads=pad(sk.heads), tails=pad(sk.tails), world=None)
    T = X.shape[0]
    held = dataclasses.replace(anim, X=X, times=np.arange(T) / anim.fps, skeleton=sk2)
    for method in ("secant", "ribbon"):
        w = compute_weights(held, WeightOptions(method=method, smoothing=0))
        assert np.isfinite(w.delta_hat).all()
        # the held frames, except the last held-in frame whose forward difference moves
        np.testing.assert_array_equal(w.delta_hat[: hold - 1], 0.0)
        np.testing.assert_array_equal(w.delta_hat[-hold + 1 :], 0.0)
        assert np.abs(w.delta_hat[hold + 2 : -hold - 2]).max() > 0.1


def test_info_reports_the_knights_parts() -> None:
    from harness.io.load import load_animation
    from harness.io.parts import format_parts, part_structure

    path = shared_assets_dir() / "KayKit_Knight/Knight.glb"
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path})")
    parts = part_structure(load_animation(path, frames=(0, 3)))
    kinds = [p.kind for p in parts]
    # the assets' README: 6 skinned meshes and 9 rigid ones, children of joints
    assert len(parts) == 15 and kinds.count("skinned") == 6 and kinds.count("rigid") == 9
    swords = [p for p in parts if "Sword" in p.name]
    assert swords and all(p.kind == "rigid" and p.bones[0].startswith("handslot") for p in swords)
    # the head is skinned in the file, every vertex with weight 1 on `head`; the helmet
    # is a child node of that joint
    (head,) = [p for p in parts if p.name.startswith("Knight_Head")]
    (helmet,) = [p for p in parts if p.name.startswith("Knight_Helmet")]
    assert head.kind == "skinned" and head.bones == ("head",)
    assert helmet.kind == "rigid" and helmet.bones == ("head",)
    lines = format_parts(parts)
    assert any(
        "Knight_Head" in line and line.endswith("skinned, every vertex on bone head")
        for line in lines
    )
    assert any("Knight_Helmet" in line and line.endswith("rigid on bone head") for line in lines)


def test_info_reports_robotexpressives_parts() -> None:
    from harness.io.load import load_animation
    from harness.io.parts import part_structure

    path = shared_assets_dir() / "RobotExpressive/RobotExpressive.glb"
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path})")
    parts = part_structure(load_animation(path, frames=(0, 3)))
    # the assets' README: only the 4 hand meshes are skinned, the other 15 are rigid
    # children of joints
    skinned = sorted(p.name.split("/")[0] for p in parts if p.kind == "skinned")
    assert skinned == ["HandL_1", "HandL_2", "HandR_1", "HandR_2"]
    assert len(parts) == 19 and sum(p.kind == "rigid" for p in parts) == 15
