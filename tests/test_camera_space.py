"""Camera-space smears (smear/camera.py): the motion the camera sees."""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.procedural import load_builtin, two_bone_cylinder
from smear import Effects, Lines, Multiples, WeightOptions, smear_animation
from smear.camera import to_camera_space, transform_points


def _pan(T: int, step: np.ndarray, rot: float = 0.0) -> np.ndarray:
    """Camera-to-world matrices: translating by ``step`` per frame, turned ``rot`` radians
    about y (constant)."""
    c, s = np.cos(rot), np.sin(rot)
    R = np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    M = np.tile(np.eye(4), (T, 1, 1))
    M[:, :3, :3] = R
    M[:, :3, 3] = np.arange(T)[:, None] * step
    return M


@pytest.mark.parametrize("method", ["secant", "ribbon"])
def test_a_still_object_under_a_panning_camera_smears_like_one_moving_the_other_way(
    method: str,
) -> None:
    base = two_bone_cylinder(n_vertices=800, n_frames=10)
    T = base.n_frames
    step = np.array([0.15, 0.0, 0.05])
    # still: every frame is frame 0 (skeleton too)
    sk = base.skeleton
    assert sk is not None
    hold = lambda a: np.repeat(a[:1], T, axis=0)  # noqa: E731
    still = dataclasses.replace(
        base,
        X=hold(base.X),
        skeleton=dataclasses.replace(sk, heads=hold(sk.heads), tails=hold(sk.tails), world=None),
    )
    moving = dataclasses.replace(
        still,
        X=still.X - np.arange(T)[:, None, None] * step,
        skeleton=dataclasses.replace(
            still.skeleton,
            heads=still.skeleton.heads - np.arange(T)[:, None, None] * step,
            tails=still.skeleton.tails - np.arange(T)[:, None, None] * step,
        ),
    )
    opt = WeightOptions(method=method)
    fx = Effects(multiples=Multiples(copies=2), lines=Lines(count=30))
    panned = smear_animation(still, weights=opt, camera=_pan(T, step), effects=fx)
    world = smear_animation(moving, weights=opt, effects=fx)
    np.testing.assert_allclose(panned.delta_bar, world.delta_bar, atol=1e-12)
    assert np.abs(panned.delta_bar).max() > 0.1  # the still object does smear
    # outputs are mapped back: the panned result is the moving one, carried by the camera
    shift = np.arange(T)[:, None, None] * step
    np.testing.assert_allclose(panned.positions, world.positions + shift, atol=1e-9)
    np.testing.assert_allclose(
        panned.multiples.positions, world.multiples.positions + shift[:, None], atol=1e-9
    )
    assert panned.lines.points.shape == world.lines.points.shape


def test_a_fixed_camera_changes_nothing() -> None:
    anim = load_builtin("capsule_bend")
    M = _pan(anim.n_frames, np.zeros(3), rot=0.7)
    M[:, :3, 3] = [1.0, -2.0, 3.0]
    a = smear_animation(anim)
    b = smear_animation(anim, camera=M)
    np.testing.assert_allclose(b.delta_bar, a.delta_bar, atol=1e-10)
    np.testing.assert_allclose(b.positions, a.positions, atol=1e-9)


def test_to_camera_space_inverts_the_world_matrix() -> None:
    anim = load_builtin("capsule_bend")
    M = _pan(anim.n_frames, np.array([0.3, 0.1, 0.0]), rot=0.4)
    cam = to_camera_space(anim, M)
    np.testing.assert_allclose(transform_points(M, cam.X), anim.X, atol=1e-12)
    with pytest.raises(Exception, match="camera matrices"):
        to_camera_space(anim, M[:-1])
    bad = M.copy()
    bad[3, :3, :3] = 0.0
    with pytest.raises(Exception, match="invertible"):
        to_camera_space(anim, bad)


def test_bake_camera_space_uses_the_scene_camera(tmp_path) -> None:
    from click.testing import CliRunner

    from harness.cli import main

    (tmp_path / "follow.toml").write_text('[camera]\npath = "follow"\n')
    runs = {
        "world": [],
        "fixed": ["--camera-space"],
        "follow": ["--camera-space", "--scene", str(tmp_path / "follow.toml")],
    }
    beta = {}
    for name, extra in runs.items():
        out = tmp_path / name
        res = CliRunner().invoke(
            main, ["bake", "builtin:thrown", "--out", str(out), "--no-ply", *extra]
        )
        assert res.exit_code == 0, res.output
        with np.load(out / "smear.npz") as z:
            beta[name] = z["beta"]
            assert np.isfinite(z["positions"]).all()
    # a fixed camera is a rigid change of frame: the same weights
    np.testing.assert_allclose(beta["fixed"], beta["world"], atol=1e-9)
    # the follow camera tracks the subject: less motion seen, different weights
    assert not np.allclose(beta["follow"], beta["world"], atol=1e-3)
