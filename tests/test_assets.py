"""Invariants of the whole method on every shared third-party asset (../shared/assets).

Equation-level identities that hold for any animation:

* rigidly moving and uniformly scaling the whole scene changes no weight (Eqs. 1-3 use
  only directions and normalized distances);
* playing the animation backward negates the weights (``v -> -v`` flips the plane);
* beta = 0 gives the input exactly, beta = 1 the next frame exactly (Eq. 6);
* the output keeps the input's connectivity and stays finite.
"""

from __future__ import annotations

import dataclasses

import numpy as np
import pytest

from harness.io.assets import shared_assets_dir
from harness.io.load import load_animation
from smear import (
    AnimatedMesh,
    Custom,
    Scale,
    Skeleton,
    Stepped,
    Style,
    WeightOptions,
    compute_weights,
    smear_animation,
)

ASSETS = shared_assets_dir()
FILES = sorted(ASSETS.glob("*/*.gl*")) if ASSETS.is_dir() else []
CASES = [(f, None) for f in FILES] + [
    (ASSETS / "KayKit_Knight" / "Knight.glb", clip)
    for clip in ("2H_Melee_Attack_Spin", "Running_A", "Jump_Full_Long")
]

pytestmark = [
    pytest.mark.assets,
    pytest.mark.skipif(
        not FILES, reason=f"shared assets not found at {ASSETS} (set SMEAR_ASSETS or add ../shared)"
    ),
]


def _case_id(case) -> str:
    f, clip = case
    return f"{f.parent.name}-{clip or 'first'}"


def _transform(anim: AnimatedMesh, R: np.ndarray, t: np.ndarray, s: float) -> AnimatedMesh:
    def move(P: np.ndarray) -> np.ndarray:
        return s * P @ R.T + t

    skel = anim.skeleton
    if skel is not None:
        skel = Skeleton(
            joint_names=skel.joint_names,
            parents=skel.parents,
            heads=move(skel.heads),
            tails=move(skel.tails),
        )
    return dataclasses.replace(anim, X=move(anim.X), rest=move(anim.rest), skeleton=skel)


def _reverse(anim: AnimatedMesh) -> AnimatedMesh:
    skel = anim.skeleton
    if skel is not None:
        skel = Skeleton(
            joint_names=skel.joint_names,
            parents=skel.parents,
            heads=skel.heads[::-1],
            tails=skel.tails[::-1],
        )
    return dataclasses.replace(anim, X=anim.X[::-1], skeleton=skel)


@pytest.fixture(scope="module", params=CASES, ids=[_case_id(c) for c in CASES])
def anim(request) -> AnimatedMesh:
    path, clip = request.param
    return load_animation(path, clip=clip)


def test_weights_in_range_and_finite(anim):
    for opt in (WeightOptions(), WeightOptions(use_skeleton=False), WeightOptions(method="naive")):
        w = compute_weights(anim, opt)
        for D in (w.delta_hat, w.delta_bar):
            assert D.shape == (anim.n_frames, anim.n_vertices)
            assert np.isfinite(D).all()
            assert np.abs(D).max() <= 1.0


def test_weights_invariant_under_similarity_transform(anim):
    rng = np.random.default_rng(0)
    Q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    moved = _transform(anim, Q, np.array([3.0, -1.0, 2.0]), 2.5)
    for opt in (WeightOptions(), WeightOptions(use_skeleton=False)):
        a = compute_weights(anim, opt).delta_bar
        b = compute_weights(moved, opt).delta_bar
        np.testing.assert_allclose(b, a, atol=1e-7)


def test_time_reversal_negates_weights(anim):
    for opt in (WeightOptions(), WeightOptions(use_skeleton=False)):
        a = compute_weights(anim, opt).delta_bar
        b = compute_weights(_reverse(anim), opt).delta_bar
        np.testing.assert_allclose(b[::-1], -a, atol=1e-7)


def test_stretch_identities_and_connectivity(anim):
    res = smear_animation(anim)
    assert res.positions.shape == anim.X.shape and np.isfinite(res.positions).all()
    zero = smear_animation(anim, style=Style((Scale(0.0),)))
    np.testing.assert_array_equal(zero.positions, anim.X)
    ones = smear_animation(anim, style=Style((Custom(lambda beta, ctx: np.ones_like(beta)),)))
    np.testing.assert_array_equal(ones.positions[:-1], anim.X[1:])
    stepped = smear_animation(anim, style=Style((Stepped(every=2),)))
    np.testing.assert_array_equal(
        stepped.positions[1::2], stepped.positions[0::2][: anim.n_frames // 2]
    )
