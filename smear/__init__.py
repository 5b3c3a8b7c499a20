"""Smear-frame deformation core (pure numpy).

Implements Basset, Bénard, Barla, "Interactive Art-Directable Smear Frame Stylization"
(J.FIG 2023): displacement weights (Sec. 2.1, Eqs. 1-4) and elongated in-betweens
(Sec. 2.2, Eqs. 5-8), plus the other two smear effects, multiples and motion lines, from
the same offsets and trajectories (:mod:`smear.effects`). No file I/O, printing or
renderer imports here.
"""

from smear.animation import AnimatedMesh, AnimationError, Camera, Skeleton, SkinWeights
from smear.effects import (
    EffectError,
    Effects,
    Lines,
    LinesResult,
    Multiples,
    MultiplesResult,
    motion_lines,
    multiples,
)
from smear.noise import worley_f1
from smear.pipeline import (
    SmearResult,
    WeightOptions,
    Weights,
    compute_weights,
    smear_animation,
    stretch_frames,
)
from smear.stylize import (
    Clamp,
    Custom,
    Identity,
    Lengths,
    Noise,
    Painted,
    Scale,
    Speed,
    Stepped,
    Style,
    StyleContext,
    StyleError,
    Stylized,
    stepped_frames,
    stylize,
)
from smear.trajectory import catmull_rom, catmull_rom_basis, stretch, trajectory_points
from smear.velocity import speeds, velocities
from smear.weights import (
    displacement_weights,
    naive_weights,
    secant_planes,
    smoothing_kernel,
    temporal_smoothing,
    vertex_normals,
)

__all__ = [
    "AnimatedMesh",
    "AnimationError",
    "Camera",
    "Clamp",
    "Custom",
    "EffectError",
    "Effects",
    "Identity",
    "Lengths",
    "Lines",
    "LinesResult",
    "Multiples",
    "MultiplesResult",
    "Noise",
    "Painted",
    "Scale",
    "Skeleton",
    "SkinWeights",
    "SmearResult",
    "Speed",
    "Stepped",
    "Style",
    "StyleContext",
    "StyleError",
    "Stylized",
    "WeightOptions",
    "Weights",
    "catmull_rom",
    "catmull_rom_basis",
    "compute_weights",
    "displacement_weights",
    "motion_lines",
    "multiples",
    "naive_weights",
    "secant_planes",
    "smear_animation",
    "smoothing_kernel",
    "speeds",
    "stepped_frames",
    "stretch",
    "stretch_frames",
    "stylize",
    "temporal_smoothing",
    "trajectory_points",
    "velocities",
    "vertex_normals",
    "worley_f1",
]
