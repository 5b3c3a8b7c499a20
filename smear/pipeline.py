"""The whole method on an :class:`~smear.animation.AnimatedMesh`: weights, style, stretch."""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any, Literal, NamedTuple

import numpy as np
from numpy.typing import NDArray

from smear.animation import AnimatedMesh, AnimationError
from smear.camera import from_camera_space, lines_from_camera_space, to_camera_space
from smear.effects import Effects, LinesResult, MultiplesResult, apply_effects
from smear.ribbon import object_weights, prune_skeleton, ribbon_weights
from smear.stylize import Style, StyleContext, stylize
from smear.trajectory import stretch
from smear.velocity import VELOCITY_METHODS, VelocityMethod
from smear.weights import displacement_weights, naive_weights, temporal_smoothing

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

WEIGHT_METHODS: tuple[str, ...] = ("secant", "ribbon", "naive")
#: Other names accepted for a method (``plane`` is the 2023 secant plane).
WEIGHT_METHOD_ALIASES = {"plane": "secant"}


@dataclass(frozen=True)
class WeightOptions:
    """How displacement weights are computed (paper Sec. 2.1).

    Attributes
    ----------
    smoothing : int
        Half window ``k`` of the temporal smoothing, Eq. (4) (paper: 2; 0 disables it).
    velocity : {"central", "forward"}
        Finite difference used for velocities.
    bone_axis : bool
        Secant planes contain the bone axis (Fig. 3c); off reproduces Fig. 3b.
    collinearity : bool
        Reweight by ``1 - (b . v_hat)^2`` (Fig. 4c); off reproduces Fig. 4b.
    use_skeleton : bool
        Use the skeleton and skinning weights when the input has them; off treats the
        mesh as an object without skeleton (``n_hat = v_hat``, ``c`` = centroid).
    per_part : bool
        Without a skeleton, one body part per mesh part instead of one for the whole mesh
        (useful for inputs made of several independently moving rigid parts).
    method : {"secant", "ribbon", "naive"}
        ``secant`` (also ``plane``): the 2023 paper's secant planes. ``ribbon``: the 2024
        follow-up's ribbons with normalization at joints (:mod:`smear.ribbon`; without a
        skeleton, the add-on's object path). ``naive``: ``delta = n_hat . v_hat`` ([JK05]).
    prune : tuple of str
        Bones to ignore (skeleton pruning): each uses the head and tail of its closest
        kept ancestor; with ``secant`` its vertices join that ancestor's body part.
    camera_space : bool
        Smear the motion seen by the render camera (the caller passes the camera matrices
        to :func:`smear_animation`; see :mod:`smear.camera`).
    """

    smoothing: int = 2
    velocity: VelocityMethod = "central"
    bone_axis: bool = True
    collinearity: bool = True
    use_skeleton: bool = True
    per_part: bool = False
    method: Literal["secant", "ribbon", "naive"] = "secant"
    prune: tuple[str, ...] = ()
    camera_space: bool = False

    def __post_init__(self) -> None:
        object.__setattr__(self, "method", WEIGHT_METHOD_ALIASES.get(self.method, self.method))
        object.__setattr__(self, "prune", tuple(self.prune))
        if int(self.smoothing) != self.smoothing or self.smoothing < 0:
            raise ValueError(f"smoothing must be an integer >= 0, got {self.smoothing!r}")
        if self.velocity not in VELOCITY_METHODS:
            raise ValueError(f"velocity must be one of {VELOCITY_METHODS}, got {self.velocity!r}")
        if self.method not in WEIGHT_METHODS:
            raise ValueError(f"method must be one of {WEIGHT_METHODS}, got {self.method!r}")


class Weights(NamedTuple):
    """Displacement weights before (Eqs. 1-3) and after (Eq. 4) temporal smoothing."""

    delta_hat: FloatArray
    delta_bar: FloatArray


class SmearResult(NamedTuple):
    """Output of :func:`smear_animation`.

    Attributes
    ----------
    positions : (T,n,3) float64 array
        Stretched positions ``p'_i(f)`` (Eq. 6), connectivity unchanged.
    delta_hat, delta_bar : (T,n) float64 arrays
        Weights before and after smoothing.
    beta : (T,n) float64 array
        Stylized displacement per output frame (Eq. 5).
    frames : (T,) int64 array
        Input frame each output frame starts from (stepped timing holds frames).
    multiples, lines : MultiplesResult or LinesResult or None
        The other smear effects (:mod:`smear.effects`), when the effects ask for them.
    """

    positions: FloatArray
    delta_hat: FloatArray
    delta_bar: FloatArray
    beta: FloatArray
    frames: IntArray
    multiples: MultiplesResult | None = None
    lines: LinesResult | None = None


def compute_weights(
    anim: AnimatedMesh,
    options: WeightOptions | None = None,
    *,
    scale: float | None = None,
    cache: dict[str, Any] | None = None,
) -> Weights:
    """Displacement weights of an animated mesh, Eqs. (1)-(4).

    Parameters
    ----------
    anim : AnimatedMesh
    options : WeightOptions, optional
    scale : float, optional
        The mesh's size for the zero tolerances (default: the bounding-box diagonal of
        the first frame; :mod:`smear.chunks` passes a clip's to each of its windows).
    cache : dict, optional
        For calls on windows of one clip with the same options: what the plane weights
        compute from the skin is kept there (see
        :func:`smear.weights.displacement_weights`).

    Returns
    -------
    Weights
    """
    opt = options or WeightOptions()
    skeletal = opt.use_skeleton and anim.skeleton is not None and anim.skin is not None
    if opt.prune and not skeletal:
        raise AnimationError(
            f"{anim.source}: prune needs a skeleton and skinning weights, the input has none"
        )
    if opt.method == "naive":
        delta_hat = naive_weights(anim.X, anim.F, velocity=opt.velocity, scale=scale)
    elif opt.method == "ribbon" and skeletal:
        assert anim.skeleton is not None and anim.skin is not None
        delta_hat = ribbon_weights(
            anim.X,
            skin_indices=anim.skin.indices,
            skin_weights=anim.skin.weights,
            heads=anim.skeleton.heads,
            tails=anim.skeleton.tails,
            parents=anim.skeleton.parents,
            pruned=_pruned(anim, opt.prune),
            scale=scale,
        )
    elif opt.method == "ribbon":
        delta_hat = object_weights(anim.X)
    elif skeletal:
        assert anim.skeleton is not None and anim.skin is not None
        heads, tails, indices = anim.skeleton.heads, anim.skeleton.tails, anim.skin.indices
        pruned = _pruned(anim, opt.prune)
        if pruned is not None:
            heads, tails, ancestor = prune_skeleton(heads, tails, anim.skeleton.parents, pruned)
            indices = ancestor[indices]  # a pruned bone's vertices join its ancestor's part
        delta_hat = displacement_weights(
            anim.X,
            skin_indices=indices,
            skin_weights=anim.skin.weights,
            heads=heads,
            tails=tails,
            velocity=opt.velocity,
            bone_axis=opt.bone_axis,
            collinearity=opt.collinearity,
            scale=scale,
            cache=cache,
        )
    elif opt.per_part:
        assert anim.part_ids is not None
        delta_hat = displacement_weights(
            anim.X,
            skin_indices=anim.part_ids[:, None],
            skin_weights=np.ones((anim.n_vertices, 1)),
            velocity=opt.velocity,
            scale=scale,
            cache=cache,
        )
    else:
        delta_hat = displacement_weights(anim.X, velocity=opt.velocity, scale=scale, cache=cache)
    return Weights(delta_hat=delta_hat, delta_bar=temporal_smoothing(delta_hat, k=opt.smoothing))


def _pruned(anim: AnimatedMesh, names: tuple[str, ...]) -> NDArray[np.bool_] | None:
    """The bones named in ``names`` as a mask (None for no pruning).

    Raises
    ------
    AnimationError
        An unknown name (the message lists the bones), or a pruned bone without a kept
        ancestor.
    """
    if not names:
        return None
    assert anim.skeleton is not None
    bones = list(anim.skeleton.joint_names)
    unknown = [b for b in names if b not in bones]
    if unknown:
        raise AnimationError(
            f"{anim.source}: unknown bones to prune: {', '.join(unknown)} "
            f"(the skeleton has: {', '.join(bones)})"
        )
    mask = np.isin(np.asarray(bones, dtype=object), list(names))
    sk = anim.skeleton
    try:  # only to check that every pruned bone has a kept ancestor
        prune_skeleton(sk.heads[:1], sk.tails[:1], sk.parents, mask)
    except ValueError:
        raise AnimationError(
            f"{anim.source}: cannot prune {', '.join(names)}: a pruned bone needs an "
            "ancestor that is kept (do not prune a root and all its descendants' ancestors)"
        ) from None
    return np.asarray(mask, dtype=bool)


def smear_animation(
    anim: AnimatedMesh,
    *,
    weights: WeightOptions | None = None,
    style: Style | None = None,
    precomputed: Weights | None = None,
    effects: Effects | None = None,
    camera: FloatArray | None = None,
    positions: bool = True,
) -> SmearResult:
    """Smear frames of an animated mesh: weights (Sec. 2.1), style and stretch (Sec. 2.2).

    Parameters
    ----------
    anim : AnimatedMesh
    weights : WeightOptions, optional
    style : Style, optional
        Defaults to the identity (``beta = delta_bar``).
    precomputed : Weights, optional
        Reuse weights computed earlier (the pre-process), e.g. to try several styles.
    effects : Effects, optional
        Elongation on or off, multiples and motion lines (default: elongation only).
    camera : (T,4,4) float array, optional
        Camera-to-world matrix per frame: weights and trajectories are computed in the
        camera's frame and the results mapped back (:mod:`smear.camera`); ``precomputed``
        weights must then come from the camera-space input.
    positions : bool
        False skips the stretch of Eq. (6): ``positions`` is then ``(0, n, 3)`` and the
        caller stretches chunks of frames with :func:`stretch_frames` (each frame is
        computed on its own, so the chunks hold the same numbers).

    Returns
    -------
    SmearResult
    """
    if camera is not None:
        if not positions:
            raise ValueError("camera-space smears map their positions back: positions=True")
        res = smear_animation(
            to_camera_space(anim, camera),
            weights=weights,
            style=style,
            precomputed=precomputed,
            effects=effects,
        )
        return result_to_world(res, camera)
    opt = weights or WeightOptions()
    w = precomputed if precomputed is not None else compute_weights(anim, opt)
    ctx = StyleContext(
        delta_bar=w.delta_bar,
        X=anim.X,
        fps=anim.fps,
        velocity=opt.velocity,
        attributes=anim.attributes,
    )
    styled = stylize(style or Style(), ctx)
    eff = effects or Effects()
    if not positions:
        P = np.empty((0, anim.n_vertices, 3), dtype=np.float64)
    elif eff.elongate:
        P = stretch_frames(anim.X, styled.beta, styled.frames)
    else:
        P = np.array(anim.X[styled.frames], dtype=np.float64)
    mult, lines = (
        apply_effects(anim.X, anim.F, styled.beta, styled.frames, eff, ctx=ctx)
        if eff.any
        else (None, None)
    )
    return SmearResult(
        positions=P,
        delta_hat=w.delta_hat,
        delta_bar=w.delta_bar,
        beta=styled.beta,
        frames=styled.frames,
        multiples=mult,
        lines=lines,
    )


def result_to_world(res: SmearResult, camera: FloatArray) -> SmearResult:
    """A result computed in camera space (:func:`smear.camera.to_camera_space`) with its
    smeared positions, ghosts and lines mapped back to world space, each output frame
    with the camera of the input frame it shows."""
    mult, lines = res.multiples, res.lines
    if mult is not None:
        mult = mult._replace(positions=from_camera_space(mult.positions, camera, res.frames))
    if lines is not None:
        lines = lines._replace(
            points=lines_from_camera_space(
                lines.points, lines.frame_offsets, lines.line_offsets, camera, res.frames
            )
        )
    return res._replace(
        positions=from_camera_space(res.positions, camera, res.frames),
        multiples=mult,
        lines=lines,
    )


def stretch_frames(
    X: FloatArray, beta: FloatArray, frames: IntArray, *, out: FloatArray | None = None
) -> FloatArray:
    """Stretched positions for output frames that start from ``frames`` (Eq. 6).

    Each distinct start frame is stretched once and repeated for the output frames that
    hold it (stepped timing).

    Parameters
    ----------
    X : (T,n,3) float64 array
    beta : (S,n) float64 array, one row per output frame
    frames : (S,) int64 array
    out : (S,n,3) float64 array, optional
        Where to write the result (a buffer reused across chunks of frames).

    Returns
    -------
    (S,n,3) float64 array
    """
    frames = np.asarray(frames, dtype=np.int64)
    kept, first = np.unique(frames, return_index=True)
    if kept.size == frames.size and np.array_equal(kept, frames):  # no frame held
        return stretch(X, beta, frames=None if kept.size == X.shape[0] else frames, out=out)
    stretched = stretch(X, beta[first], frames=kept)
    if out is None:
        return stretched[np.searchsorted(kept, frames)]
    np.take(stretched, np.searchsorted(kept, frames), axis=0, out=out)
    return out
