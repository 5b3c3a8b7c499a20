"""The other two smear effects: multiple in-betweens and motion lines.

Both are derived, like the elongated in-betweens of Eq. (6), from the stylized offset
``beta`` (Eq. 5, in frames, one row per output frame) and from every vertex's Catmull-Rom
space-time trajectory ``Q`` (:mod:`smear.trajectory`). A positive ``beta`` marks a leading
part (displaced toward its future positions), a negative one a trailing part.

``start`` is the offset of the surface that is shown: ``beta`` itself when the frame is
also elongated, zero otherwise. Ghosts and lines begin where that surface is, so the
effects compose with elongation.

Multiples (stroboscopic copies)
-------------------------------
With ``b`` the offset kept by ``direction`` (``past``: ``min(beta, 0)``, ``future``:
``max(beta, 0)``, ``both``: ``beta``), copy ``j = 1..K`` of output frame ``t`` (input frame
``f``) puts vertex ``i`` at time

    tau_ij = f + start_i + (j / K) * span * b_i

on its trajectory: leading parts ghost ahead, trailing parts ghost behind, still parts
stay in place. Its opacity falls off with that time distance and vanishes for parts that
barely move:

    opacity_ij = g(d_ij) * m(|b_i|),   d_ij = |tau_ij - f - start_i| / (span (K+1) / K)

where ``g`` is the ``falloff`` curve (``g(0) = 1``, decreasing, ``g(1) = 0`` except
``constant``) and ``m`` the visibility ramp of :func:`visibility`: 0 up to ``threshold``,
a smoothstep to 1 at twice ``threshold``.

Motion lines
------------
Seeds are drawn area-uniformly on the first frame's surface with blue-noise spacing
(:func:`line_seeds`: farthest-point selection among random candidates, a fixed seed)
and attached to faces by barycentric coordinates, so they move with the mesh and do not
flicker. Seed ``s`` on face ``(a, b, c)`` with coordinates ``w`` follows
``p_s(tau) = sum_k w_k Q(v_k, tau)`` (exactly, since ``Q`` is linear in the keys) and has
the offset ``beta_s = sum_k w_k beta_{v_k}``. At frame ``t`` it draws a line when it trails
(``beta_s < -threshold``) and moves fast (its speed at least ``min_speed`` times the
fastest seed speed of the clip). The line samples the trajectory back in time from the
shown surface,

    tau_m = f + start_s - u_m * length * min(|beta_s|, 1),   u_m = m / (M - 1),

with width ``w_head (1 - taper u_m)`` and opacity ``o_s (1 - u_m)``, where ``o_s`` is the
visibility ramp of ``|beta_s|`` times that of the speed.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from smear.trajectory import stretch_scaled, trajectory_points

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]

DIRECTIONS = ("past", "future", "both")
FALLOFFS = ("linear", "smooth", "quadratic", "constant")
#: Largest number of line seeds (the blue-noise selection is quadratic in it).
MAX_LINE_COUNT = 20_000
#: Largest number of copies and of samples per line.
MAX_COPIES = 64
MAX_LINE_SAMPLES = 256


class EffectError(ValueError):
    """An effect got invalid parameters or inputs."""


def _check(cond: bool, message: str) -> None:
    if not cond:
        raise EffectError(message)


def _finite_number(value: object) -> bool:
    return (
        isinstance(value, int | float | np.integer | np.floating)
        and not isinstance(value, bool)
        and bool(np.isfinite(value))
    )


def _integer(value: object) -> bool:
    return _finite_number(value) and float(value).is_integer()  # type: ignore[arg-type]


@dataclass(frozen=True)
class Multiples:
    """Parameters of the multiples effect (see the module notes for the equations).

    Attributes
    ----------
    copies : int
        Number of ghosts ``K`` per frame (1..64).
    span : float
        Frames covered by the last copy, per unit of offset (> 0).
    direction : {"past", "future", "both"}
        Which offsets ghost: trailing parts only, leading parts only, or both.
    falloff : {"linear", "smooth", "quadratic", "constant"}
        Opacity curve ``g(d)``: ``1 - d``, ``1 - smoothstep(d)``, ``(1 - d)^2``, ``1``.
    threshold : float
        Offsets up to this magnitude show no ghost (>= 0).
    """

    copies: int = 4
    span: float = 1.0
    direction: str = "both"
    falloff: str = "linear"
    threshold: float = 0.05

    def __post_init__(self) -> None:
        _check(
            _integer(self.copies) and 1 <= int(self.copies) <= MAX_COPIES,
            f"multiples: copies must be an integer in [1, {MAX_COPIES}], got {self.copies!r}",
        )
        _check(
            _finite_number(self.span) and float(self.span) > 0,
            f"multiples: span must be a finite number > 0, got {self.span!r}",
        )
        _check(
            self.direction in DIRECTIONS,
            f"multiples: direction must be one of {DIRECTIONS}, got {self.direction!r}",
        )
        _check(
            self.falloff in FALLOFFS,
            f"multiples: falloff must be one of {FALLOFFS}, got {self.falloff!r}",
        )
        _check(
            _finite_number(self.threshold) and float(self.threshold) >= 0,
            f"multiples: threshold must be a finite number >= 0, got {self.threshold!r}",
        )


@dataclass(frozen=True)
class Lines:
    """Parameters of the motion-lines effect (see the module notes for the equations).

    Attributes
    ----------
    count : int
        Number of seeds on the surface (1..20000).
    length : float
        Frames a line covers at full offset (> 0).
    threshold : float
        A seed draws a line only where ``beta_s < -threshold`` (>= 0).
    width : float
        Width at the head, as a fraction of the first frame's bounding-box diagonal (> 0).
    taper : float
        Width lost toward the tail, in [0, 1] (1: the tail is a point).
    seed : int
        Seed of the seed placement (>= 0).
    samples : int
        Points per line ``M`` (2..256).
    min_speed : float
        Slowest seed that draws, as a fraction of the fastest seed speed of the clip, in
        [0, 1].
    """

    count: int = 200
    length: float = 3.0
    threshold: float = 0.1
    width: float = 0.01
    taper: float = 1.0
    seed: int = 0
    samples: int = 8
    min_speed: float = 0.1

    def __post_init__(self) -> None:
        _check(
            _integer(self.count) and 1 <= int(self.count) <= MAX_LINE_COUNT,
            f"lines: count must be an integer in [1, {MAX_LINE_COUNT}], got {self.count!r}",
        )
        for name, lo in (("length", 0.0), ("width", 0.0)):
            v = getattr(self, name)
            _check(
                _finite_number(v) and float(v) > lo,
                f"lines: {name} must be a finite number > 0, got {v!r}",
            )
        _check(
            _finite_number(self.threshold) and float(self.threshold) >= 0,
            f"lines: threshold must be a finite number >= 0, got {self.threshold!r}",
        )
        for name in ("taper", "min_speed"):
            v = getattr(self, name)
            _check(
                _finite_number(v) and 0.0 <= float(v) <= 1.0,
                f"lines: {name} must be a number in [0, 1], got {v!r}",
            )
        _check(
            _integer(self.seed) and int(self.seed) >= 0,
            f"lines: seed must be an integer >= 0, got {self.seed!r}",
        )
        _check(
            _integer(self.samples) and 2 <= int(self.samples) <= MAX_LINE_SAMPLES,
            f"lines: samples must be an integer in [2, {MAX_LINE_SAMPLES}], got {self.samples!r}",
        )


class MultiplesResult(NamedTuple):
    """Ghost copies of every output frame.

    Attributes
    ----------
    positions : (T,K,n,3) float64 array
    opacity : (T,K,n) float64 array in [0, 1]
    times : (T,K,n) float64 array
        Sub-frame time of every ghost vertex on its trajectory (before the clamp of the
        trajectory to ``[-1, T_in]``).
    """

    positions: FloatArray
    opacity: FloatArray
    times: FloatArray


class LinesResult(NamedTuple):
    """Motion lines of every output frame, as polylines.

    Line ``l`` owns points ``line_offsets[l]:line_offsets[l+1]`` (head first); frame ``t``
    owns lines ``frame_offsets[t]:frame_offsets[t+1]``.

    Attributes
    ----------
    points : (N,3) float64 array
    width : (N,) float64 array
        Full width in scene units.
    opacity : (N,) float64 array in [0, 1]
    line_offsets : (L+1,) int64 array
    frame_offsets : (T+1,) int64 array
    seed_ids : (L,) int64 array
        Which seed drew each line (stable across frames).
    seed_faces : (S,) int64 array
        Face of each seed.
    seed_bary : (S,3) float64 array
        Barycentric coordinates of each seed in its face.
    """

    points: FloatArray
    width: FloatArray
    opacity: FloatArray
    line_offsets: IntArray
    frame_offsets: IntArray
    seed_ids: IntArray
    seed_faces: IntArray
    seed_bary: FloatArray


def visibility(magnitude: FloatArray, threshold: float) -> FloatArray:
    """Visibility ramp ``m(x)``: 0 for ``x <= threshold``, a smoothstep up to 1 at
    ``2 threshold`` (a step at 0 when ``threshold`` is 0, so that still parts stay
    invisible)."""
    x = np.asarray(magnitude, dtype=np.float64)
    if threshold <= 0:
        return (x > 0).astype(np.float64)
    u = np.clip((x - threshold) / threshold, 0.0, 1.0)
    return u * u * (3.0 - 2.0 * u)


def falloff_curve(d: FloatArray, kind: str, *, out: FloatArray | None = None) -> FloatArray:
    """Opacity curve ``g(d)`` on ``d`` in [0, 1] (``d`` is clipped there); computed in
    ``out`` (which may be ``d`` itself) when given."""
    if kind not in FALLOFFS:
        raise EffectError(f"falloff must be one of {FALLOFFS}, got {kind!r}")
    o = np.clip(np.asarray(d, dtype=np.float64), 0.0, 1.0, out=out)
    if kind == "constant":
        o.fill(1.0)
    elif kind == "smooth":  # 1 - d^2 (3 - 2d)
        o2 = o * o
        o *= -2.0
        o += 3.0
        o *= o2
        np.subtract(1.0, o, out=o)
    else:  # linear 1 - d, quadratic (1 - d)^2
        np.subtract(1.0, o, out=o)
        if kind == "quadratic":
            np.multiply(o, o, out=o)
    return o


def _check_inputs(X: FloatArray, beta: FloatArray, frames: IntArray) -> None:
    _check(X.ndim == 3 and X.shape[2] == 3, f"X must be (T,n,3), got {X.shape}")
    T, n, _ = X.shape
    _check(T >= 2, f"effects need at least 2 frames, got {T}")
    _check(
        beta.ndim == 2 and beta.shape[1] == n and frames.shape == (beta.shape[0],),
        f"beta must be (S,{n}) and frames (S,), got {beta.shape} and {frames.shape}",
    )
    _check(bool(np.isfinite(beta).all()), "beta contains NaN or infinite values")
    _check(bool(np.isfinite(X).all()), "positions contain NaN or infinite values")
    _check(
        frames.size == 0 or (int(frames.min()) >= 0 and int(frames.max()) < T),
        f"frames must lie in [0, {T})",
    )


def _directed(beta: FloatArray, direction: str) -> FloatArray:
    if direction == "past":
        return np.minimum(beta, 0.0)
    if direction == "future":
        return np.maximum(beta, 0.0)
    return beta


def multiples(
    X: FloatArray,
    beta: FloatArray,
    frames: IntArray | None = None,
    params: Multiples | None = None,
    *,
    start: FloatArray | None = None,
) -> MultiplesResult:
    """Ghost copies of each output frame along the space-time trajectories.

    Parameters
    ----------
    X : (T,n,3) float64 array
        Input positions (the trajectories' keys).
    beta : (S,n) float64 array
        Stylized offset of each output frame (Eq. 5), in frames.
    frames : (S,) int64 array, optional
        Input frame each output frame starts from (default ``arange(T)``).
    params : Multiples, optional
    start : (S,n) float64 array, optional
        Offset of the shown surface: the elongation's ``beta`` when the frame is also
        elongated; zeros (the default) otherwise.

    Returns
    -------
    MultiplesResult
        A vertex whose offset is within ``threshold`` gets opacity 0 in every copy, so a
        still input gives only transparent ghosts.

    Notes
    -----
    Without ``start``, or with ``start`` equal to ``beta``, every ghost offset
    ``start + (j/K) span b`` is a non-negative multiple of one base offset per vertex
    (``b``, or ``beta``), so all copies are evaluated in one pass by
    :func:`smear.trajectory.stretch_scaled`; another ``start`` takes one pass per copy.
    """
    p = params or Multiples()
    X = np.asarray(X, dtype=np.float64)
    beta = np.asarray(beta, dtype=np.float64)
    f = np.arange(X.shape[0], dtype=np.int64) if frames is None else np.asarray(frames, np.int64)
    _check_inputs(X, beta, f)
    S, n = beta.shape
    K = int(p.copies)
    b = _directed(beta, p.direction)
    c = float(p.span) * np.arange(1, K + 1, dtype=np.float64) / K  # (K,)
    s0 = None if start is None else np.asarray(start, dtype=np.float64)
    _check(s0 is None or s0.shape == beta.shape, f"start must have shape {beta.shape}")
    _check(s0 is None or bool(np.isfinite(s0).all()), "start contains NaN or infinite values")
    kept, first, inverse = np.unique(f, return_index=True, return_inverse=True)
    held = not (kept.size == S and np.array_equal(kept, f))
    if s0 is None or np.array_equal(s0, beta):
        if s0 is None:
            g, a = b, c
        elif p.direction == "both":
            g, a = beta, 1.0 + c
        else:  # the kept side ghosts on from the elongated surface, the other side stays
            g, a = beta, 1.0 + c[:, None, None] * (b != 0)[None]
        if not held:
            positions = stretch_scaled(X, g, a, frames=f)
        else:  # stepped timing: frames held several times are stretched once
            a_kept = a if a.ndim == 1 else a[:, first]
            positions = stretch_scaled(X, g[first], a_kept, frames=kept)[inverse]
    else:  # a start unrelated to the offsets: one stretch per copy
        positions = np.empty((S, K, n, 3), dtype=np.float64)
        one = np.ones(1)
        for j in range(K):
            total = s0 + c[j] * b
            if not held:
                positions[:, j] = stretch_scaled(X, total, one, frames=f)[:, 0]
            else:
                positions[:, j] = stretch_scaled(X, total[first], one, frames=kept)[inverse, 0]
    seen = visibility(np.abs(b), float(p.threshold))
    times = np.empty((S, K, n), dtype=np.float64)
    opacity = np.empty((S, K, n), dtype=np.float64)
    scale = float(p.span) * (K + 1) / K
    abs_b = np.abs(b)
    for j in range(K):  # a loop over the copies (at most 64), each vectorized in place
        np.multiply(b, c[j], out=times[:, j])
        if s0 is not None:
            times[:, j] += s0
        times[:, j] += f[:, None]
        o = np.multiply(abs_b, c[j] / scale, out=opacity[:, j])
        falloff_curve(o, p.falloff, out=o)
        o *= seen
    return MultiplesResult(positions=positions, opacity=opacity, times=times)


def face_areas(V: FloatArray, F: IntArray) -> FloatArray:
    """Areas of the triangles ``F`` on positions ``V``."""
    a, b, c = V[F[:, 0]], V[F[:, 1]], V[F[:, 2]]
    return np.asarray(0.5 * np.linalg.norm(np.cross(b - a, c - a), axis=1), dtype=np.float64)


def line_seeds(
    V: FloatArray, F: IntArray, count: int, *, seed: int = 0, oversample: int = 6
) -> tuple[IntArray, FloatArray]:
    """Blue-noise seed points on a triangle mesh, attached by barycentric coordinates.

    ``oversample * count`` candidates are drawn area-uniformly (faces with probability
    proportional to their area, uniform barycentric coordinates by the square-root
    mapping), then ``count`` of them are kept by farthest-point selection (each new seed is
    the candidate farthest from those kept), which spaces them like Poisson-disk samples.
    Deterministic for a given ``seed``.

    Parameters
    ----------
    V : (n,3) float64 array
    F : (m,3) int64 array
    count : int
    seed : int
    oversample : int

    Returns
    -------
    faces : (S,) int64 array
        ``S = count``, or 0 when the surface has no area.
    bary : (S,3) float64 array
    """
    V = np.asarray(V, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    area = face_areas(V, F) if F.size else np.zeros(0)
    total = float(area.sum())
    if F.shape[0] == 0 or not np.isfinite(total) or total <= 0:
        return np.zeros(0, np.int64), np.zeros((0, 3))
    rng = np.random.default_rng(int(seed))
    m = max(int(oversample) * int(count), int(count))
    cdf = np.cumsum(area) / total
    face = np.minimum(np.searchsorted(cdf, rng.random(m), side="right"), F.shape[0] - 1)
    r1 = np.sqrt(rng.random(m))
    r2 = rng.random(m)
    bary = np.stack([1.0 - r1, r1 * (1.0 - r2), r1 * r2], axis=1)
    P = np.einsum("mk,mkd->md", bary, V[F[face]])
    keep = np.empty(int(count), dtype=np.int64)
    keep[0] = 0
    d2 = np.sum((P - P[0]) ** 2, axis=1)
    for s in range(1, int(count)):  # farthest-point selection: count steps of O(m)
        i = int(np.argmax(d2))
        keep[s] = i
        np.minimum(d2, np.sum((P - P[i]) ** 2, axis=1), out=d2)
    return face[keep], bary[keep]


def _seed_points(X: FloatArray, tri: IntArray, bary: FloatArray, tau: FloatArray) -> FloatArray:
    """Positions of seeds (triangle ``tri`` ``(N,3)``, coordinates ``bary``) at times
    ``tau`` ``(N,)`` on the vertices' trajectories."""
    out = np.zeros((tau.size, 3), dtype=np.float64)
    for k in range(3):
        out += bary[:, k, None] * trajectory_points(X, tau, tri[:, k])
    return out


def motion_lines(
    X: FloatArray,
    F: IntArray,
    beta: FloatArray,
    frames: IntArray | None = None,
    params: Lines | None = None,
    *,
    start: FloatArray | None = None,
) -> LinesResult:
    """Motion lines of each output frame (see the module notes for the equations).

    Parameters
    ----------
    X : (T,n,3) float64 array
    F : (m,3) int64 array
    beta : (S,n) float64 array
    frames : (S,) int64 array, optional
    params : Lines, optional
    start : (S,n) float64 array, optional
        Offset of the shown surface (the elongation's ``beta``; default zeros): lines
        start from it.

    Returns
    -------
    LinesResult
        A still input draws no line.
    """
    p = params or Lines()
    X = np.asarray(X, dtype=np.float64)
    F = np.asarray(F, dtype=np.int64)
    beta = np.asarray(beta, dtype=np.float64)
    T = X.shape[0]
    f = np.arange(T, dtype=np.int64) if frames is None else np.asarray(frames, np.int64)
    _check_inputs(X, beta, f)
    _check(F.ndim == 2 and F.shape[1] == 3, f"faces must be (m,3), got {F.shape}")
    _check(
        F.size == 0 or (int(F.min()) >= 0 and int(F.max()) < X.shape[1]),
        "faces reference vertices that do not exist",
    )
    S = beta.shape[0]
    faces, bary = line_seeds(X[0], F, int(p.count), seed=int(p.seed))
    tri = F[faces]
    n_seeds = faces.size
    diag = float(np.linalg.norm(np.ptp(X[0], axis=0))) if X.shape[1] else 0.0
    head_width = float(p.width) * diag
    # seed offsets and speeds, (S, n_seeds)
    b_s = np.einsum("sk,tsk->ts", bary, beta[:, tri]) if n_seeds else np.zeros((S, 0))
    if start is None:
        st_s = np.zeros_like(b_s)
    else:
        s0 = np.asarray(start, dtype=np.float64)
        _check(s0.shape == beta.shape, f"start must have shape {beta.shape}, got {s0.shape}")
        _check(bool(np.isfinite(s0).all()), "start contains NaN or infinite values")
        st_s = np.einsum("sk,tsk->ts", bary, s0[:, tri]) if n_seeds else np.zeros((S, 0))
    P = np.einsum("sk,tskd->tsd", bary, X[:, tri]) if n_seeds else np.zeros((T, 0, 3))
    vel = np.gradient(P, axis=0) if T >= 2 else np.zeros_like(P)
    speed = np.linalg.norm(vel, axis=2)[f]  # per output frame, scene units per frame
    top = float(speed.max()) if speed.size else 0.0
    if top > 0:
        fast = visibility(speed / top, float(p.min_speed)) if p.min_speed > 0 else speed > 0
    else:
        fast = np.zeros_like(speed)
    strength = visibility(np.maximum(-b_s, 0.0), float(p.threshold)) * fast
    t_idx, s_idx = np.nonzero((b_s < -float(p.threshold)) & (strength > 0))
    M = int(p.samples)
    L = t_idx.size
    u = np.linspace(0.0, 1.0, M)
    reach = float(p.length) * np.minimum(np.abs(b_s[t_idx, s_idx]), 1.0)
    tau = (f[t_idx] + st_s[t_idx, s_idx])[:, None] - u[None, :] * reach[:, None]
    points = _seed_points(
        X, np.repeat(tri[s_idx], M, axis=0), np.repeat(bary[s_idx], M, axis=0), tau.ravel()
    )
    width = np.tile(head_width * (1.0 - float(p.taper) * u), L)
    opacity = (strength[t_idx, s_idx][:, None] * (1.0 - u)[None, :]).ravel()
    counts = np.bincount(t_idx, minlength=S)
    frame_offsets = np.concatenate([[0], np.cumsum(counts)]).astype(np.int64)
    line_offsets = (np.arange(L + 1, dtype=np.int64) * M).astype(np.int64)
    return LinesResult(
        points=points,
        width=width,
        opacity=np.clip(opacity, 0.0, 1.0),
        line_offsets=line_offsets,
        frame_offsets=frame_offsets,
        seed_ids=s_idx.astype(np.int64),
        seed_faces=faces,
        seed_bary=bary,
    )


#: ``offset(beta, ctx) -> offsets``: ``beta`` ``(S,n)`` and the style's context (a
#: :class:`smear.StyleContext`, or None), a finite ``(S,n)`` array back.
OffsetFunction = Callable[[FloatArray, Any], FloatArray]


@dataclass(frozen=True)
class Effects:
    """Which smear effects a style draws, and the offsets each one reads.

    Attributes
    ----------
    elongate : bool
        Stretch the shown mesh along the trajectories (Eq. 6); off shows the input pose,
        and the effects start from it.
    multiples, lines : Multiples or Lines, optional
    multiples_offset, lines_offset : callable, optional
        Replace the offset an effect reads (``beta`` by default): called as
        ``offset(beta, ctx)`` (see :data:`OffsetFunction`), e.g. a custom plug-in.
    """

    elongate: bool = True
    multiples: Multiples | None = None
    lines: Lines | None = None
    multiples_offset: OffsetFunction | None = None
    lines_offset: OffsetFunction | None = None

    @property
    def any(self) -> bool:
        """Whether the style draws multiples or lines."""
        return self.multiples is not None or self.lines is not None


def _offsets(fn: OffsetFunction | None, beta: FloatArray, ctx: Any, what: str) -> FloatArray:
    if fn is None:
        return beta
    out = fn(beta.copy(), ctx)
    arr = np.asarray(out, dtype=np.float64) if isinstance(out, np.ndarray) else None
    _check(
        arr is not None and arr.shape == beta.shape,
        f"{what} offset function must return a {beta.shape} array, got "
        f"{type(out).__name__}{'' if arr is None else ' of shape ' + str(arr.shape)}",
    )
    assert arr is not None
    _check(bool(np.isfinite(arr).all()), f"{what} offset function returned NaN or inf")
    return arr


def apply_effects(
    X: FloatArray,
    F: IntArray,
    beta: FloatArray,
    frames: IntArray,
    effects: Effects,
    *,
    ctx: Any = None,
) -> tuple[MultiplesResult | None, LinesResult | None]:
    """The multiples and lines of a style's ``beta`` (``None`` for an effect not drawn).

    Both start from the shown surface (``start = beta`` when ``effects.elongate``) and
    read ``beta``, or what their offset function makes of it (given ``ctx``).
    """
    start = beta if effects.elongate else None
    mult = lines = None
    if effects.multiples is not None:
        off = _offsets(effects.multiples_offset, beta, ctx, "multiples")
        mult = multiples(X, off, frames, effects.multiples, start=start)
    if effects.lines is not None:
        off = _offsets(effects.lines_offset, beta, ctx, "lines")
        lines = motion_lines(X, F, off, frames, effects.lines, start=start)
    return mult, lines
