"""Smear-frame deformation core (pure numpy).

Implements Basset, Bénard, Barla, "Interactive Art-Directable Smear Frame Stylization"
(J.FIG 2023): displacement weights (Sec. 2.1, Eqs. 1-4) and elongated in-betweens
(Sec. 2.2, Eqs. 5-8).
"""

from smear.animation import AnimatedMesh, AnimationError, Skeleton, SkinWeights

__all__ = ["AnimatedMesh", "AnimationError", "Skeleton", "SkinWeights"]
