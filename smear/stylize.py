"""Stylization functions ``beta = S(delta_bar, args)`` (paper Sec. 2.2 and 3, Eqs. 5, 7, 8).

A style is a chain of operations applied in order to ``beta``, which starts as the
smoothed displacement weights ``delta_bar`` (the identity style, ``beta = delta_bar``,
of the paper's Fig. 5b). Each operation is a frozen dataclass with an ``apply(beta, ctx)``
method that returns the new ``beta``; it owns the ``beta`` it is given (a private copy made
by :func:`stylize`) and may modify it in place, which keeps the memory of long chains at one
``(T,n)`` array.

Custom functions
----------------
:class:`Custom` wraps any callable with the signature::

    def my_style(beta, ctx, **params) -> beta

``beta`` is the ``(T,n)`` float64 array so far, ``ctx`` a :class:`StyleContext`
(``delta_bar``, positions ``X``, ``fps``, lazily computed ``speeds``, vertex
``attributes``), ``params`` the keyword arguments from the style file. It must return a
finite ``(T,n)`` array and not modify its inputs.
"""

from __future__ import annotations

from collections.abc import Callable, Mapping
from dataclasses import dataclass, field
from functools import cached_property
from typing import Any, Literal, NamedTuple, Protocol

import numpy as np
from numpy.typing import NDArray

from smear.noise import worley_f1
from smear.velocity import VelocityMethod, speeds

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


class StyleError(ValueError):
    """A style operation got invalid parameters or produced invalid values."""


@dataclass(frozen=True, eq=False)
class StyleContext:
    """What a stylization function may use besides ``beta``.

    Attributes
    ----------
    delta_bar : (T,n) float64 array
        Smoothed displacement weights (Eq. 4).
    X : (T,n,3) float64 array
        Input positions.
    fps : float
    velocity : {"central", "forward"}
        Finite difference for :attr:`speeds`.
    attributes : mapping str -> (n,...) array
        Per-vertex data of the input (e.g. painted weights stored in the file).
    first, peak_speed, frame_speeds : optional
        For a window of a longer clip (:mod:`smear.chunks`): the clip's first frame
        ``(n,3)``, its largest speed, and the speeds of the window's frames ``(T,n)``
        (computed with the frames around it), used instead of what ``X`` alone gives.
    """

    delta_bar: FloatArray
    X: FloatArray
    fps: float = 24.0
    velocity: VelocityMethod = "central"
    attributes: Mapping[str, NDArray[Any]] = field(default_factory=dict)
    first: FloatArray | None = None
    peak_speed: float | None = None
    frame_speeds: FloatArray | None = None

    @cached_property
    def speeds(self) -> FloatArray:
        """``||v_i(f)||`` in scene units per second, ``(T,n)``."""
        if self.frame_speeds is not None:
            return self.frame_speeds
        return speeds(self.X, fps=self.fps, method=self.velocity)

    @property
    def first_frame(self) -> FloatArray:
        """Positions at the first frame ``p_i(f0)``, ``(n,3)``."""
        if self.first is not None:
            return np.asarray(self.first, dtype=np.float64)
        return np.asarray(self.X[0], dtype=np.float64)

    @property
    def largest_speed(self) -> float:
        """The largest speed of the animation (the clip's, for a window)."""
        if self.peak_speed is not None:
            return float(self.peak_speed)
        return float(self.speeds.max())


class Stylized(NamedTuple):
    """Result of a style.

    Attributes
    ----------
    beta : (T,n) float64 array
        Displacement along each vertex's trajectory, in frames, for every output frame.
    frames : (T,) int64 array
        Frame whose positions and trajectory each output frame starts from (``arange(T)``
        unless stepped timing holds frames).
    """

    beta: FloatArray
    frames: IntArray


class Operation(Protocol):
    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        """Return the new ``beta``; may modify ``beta`` (which it owns) in place."""
        ...


@dataclass(frozen=True)
class Identity:
    """``beta`` unchanged (``beta = delta_bar`` when alone, paper Fig. 5b)."""

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        return beta


@dataclass(frozen=True)
class Scale:
    """Global smear length: ``beta * length``."""

    length: float = 1.0

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        beta *= self.length
        return beta


@dataclass(frozen=True)
class Lengths:
    """Separate lengths toward the past (``beta < 0``) and the future (``beta > 0``)."""

    past: float = 1.0
    future: float = 1.0

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        past = beta < 0.0
        np.multiply(beta, self.past, out=beta, where=past)
        np.multiply(beta, self.future, out=beta, where=~past)
        return beta


@dataclass(frozen=True)
class Clamp:
    """Limit the smear to one side: ``past`` keeps ``min(beta, 0)`` (the paper's
    ``delta_bar^-``, Fig. 5d), ``future`` keeps ``max(beta, 0)``."""

    keep: Literal["past", "future"] = "past"

    def __post_init__(self) -> None:
        if self.keep not in ("past", "future"):
            raise StyleError(f"clamp keeps 'past' or 'future', got {self.keep!r}")

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        if self.keep == "past":
            return np.minimum(beta, 0.0, out=beta)
        return np.maximum(beta, 0.0, out=beta)


@dataclass(frozen=True)
class Speed:
    """Speed weighting, Eq. (7): ``S_speed = alpha_speed * ||v_i|| * beta``.

    Speeds are in scene units per second. With ``normalize=True`` they are divided by the
    largest speed of the animation first, so ``alpha`` is unitless (the fastest vertex
    gets ``alpha * beta``).
    """

    alpha: float = 1.0
    normalize: bool = False

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        s = ctx.speeds
        gain = self.alpha
        if self.normalize:
            peak = ctx.largest_speed
            gain = self.alpha / peak if peak > 0 else 0.0
        beta *= s
        beta *= gain
        return beta


@dataclass(frozen=True)
class Noise:
    """Noise, Eq. (8): ``S_noise = w * F1(p_i(f0), s) * beta``.

    Worley F1 noise on the first frame's positions, so the pattern sticks to the surface
    over time. ``scale`` is the cell size ``s`` in scene units, ``weight`` is ``w`` and
    ``seed`` seeds the feature points (0 is a valid seed).
    """

    scale: float = 0.1
    weight: float = 1.0
    seed: int = 0

    def __post_init__(self) -> None:
        if not (np.isfinite(self.scale) and self.scale > 0):
            raise StyleError(f"noise scale must be positive, got {self.scale}")

    def field(self, P: FloatArray) -> FloatArray:
        """``w * F1(P, s)`` for ``(n,3)`` points."""
        rng = np.random.default_rng(np.random.SeedSequence(self.seed))
        return self.weight * worley_f1(P, scale=self.scale, rng=rng)

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        beta *= self.field(ctx.first_frame)[None, :]
        return beta


@dataclass(frozen=True, eq=False)
class Painted:
    """Painted weights (paper Fig. 7): ``S_painted = beta * omega_i``.

    ``values`` holds one weight per vertex (loaded by the harness from a ``.npy``/CSV
    file or a vertex attribute of the input).
    """

    values: FloatArray

    def __post_init__(self) -> None:
        v = np.asarray(self.values, dtype=np.float64)
        if v.ndim != 1 or not np.isfinite(v).all():
            raise StyleError("painted weights must be a finite (n,) array")
        object.__setattr__(self, "values", v)

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        if self.values.shape[0] != beta.shape[1]:
            raise StyleError(
                f"painted weights have {self.values.shape[0]} values, "
                f"the mesh has {beta.shape[1]} vertices"
            )
        beta *= self.values[None, :]
        return beta


@dataclass(frozen=True)
class Stepped:
    """Stepped timing ("on twos", "on threes"): hold every ``every``-th frame.

    Output frame ``f`` shows the latest kept frame ``K <= f`` (kept frames are
    ``offset, offset + every, ...``; see :func:`stepped_frames`), stretched with the kept
    frame's ``beta`` multiplied by ``every`` so that its smear spans the dropped frames.
    """

    every: int = 2
    offset: int = 0

    def __post_init__(self) -> None:
        if int(self.every) != self.every or self.every < 1:
            raise StyleError(f"stepped 'every' must be an integer >= 1, got {self.every}")
        if int(self.offset) != self.offset or not 0 <= self.offset < self.every:
            raise StyleError(f"stepped 'offset' must be in [0, every), got {self.offset}")

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        beta *= float(self.every)
        return beta


def stepped_frames(n_frames: int, *, every: int, offset: int = 0) -> IntArray:
    """Kept frame shown at each output frame for stepped timing.

    Frames ``offset, offset + every, ...`` are kept; every output frame shows the latest
    kept frame at or before it (frames before ``offset`` show frame 0).
    """
    f = np.arange(n_frames, dtype=np.int64)
    kept = offset + every * np.floor_divide(f - offset, every)
    return np.where(kept < 0, 0, kept).astype(np.int64)


@dataclass(frozen=True, eq=False)
class Custom:
    """A user function ``func(beta, ctx, **params) -> beta`` (see the module notes)."""

    func: Callable[..., Any]
    params: Mapping[str, Any] = field(default_factory=dict)
    name: str = "custom"

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        """Call the function; anything that goes wrong is one :class:`StyleError` naming it.

        Raises
        ------
        StyleError
            When the function raises (any exception, ``TypeError`` for parameters it does
            not take included), calls ``sys.exit``, or returns something that is not a
            finite float array of ``beta``'s shape (a string, ``None``, another shape,
            NaN or infinite values).
        """
        try:
            result = self.func(beta.copy(), ctx, **dict(self.params))
        except StyleError:
            raise
        except SystemExit as err:  # a plug-in must not end the program
            raise StyleError(f"custom style {self.name} called sys.exit({err.code!r})") from None
        except Exception as err:  # a user's function may raise anything
            raise StyleError(
                f"custom style {self.name} raised {type(err).__name__}: {err}"
            ) from err
        if isinstance(result, str | bytes) or result is None:
            raise StyleError(
                f"custom style {self.name} returned {type(result).__name__}, "
                f"expected a {beta.shape} float array"
            )
        try:
            out = np.asarray(result, dtype=np.float64)
        except (TypeError, ValueError) as err:
            raise StyleError(
                f"custom style {self.name} returned {type(result).__name__}, not a float "
                f"array ({err})"
            ) from None
        if out.shape != beta.shape:
            raise StyleError(
                f"custom style {self.name} returned shape {out.shape}, expected {beta.shape}"
            )
        if not np.isfinite(out).all():
            raise StyleError(f"custom style {self.name} returned NaN or infinite values")
        return out


@dataclass(frozen=True)
class Style:
    """A named chain of operations, applied in order (Eq. 5)."""

    operations: tuple[Any, ...] = ()
    name: str = "identity"


def stylize(style: Style, ctx: StyleContext) -> Stylized:
    """Apply a style to the smoothed weights: ``beta = S(delta_bar, args)``, Eq. (5).

    Parameters
    ----------
    style : Style
    ctx : StyleContext

    Returns
    -------
    Stylized
        ``beta`` per output frame and the frame each output frame starts from. With a
        :class:`Stepped` operation, held frames repeat the kept frame's ``beta``. A style
        of no operations (or only :class:`Identity`) returns ``delta_bar`` itself as a
        read-only ``beta``, not a copy.

    Raises
    ------
    StyleError
        When an operation produces NaN or infinite values, naming the operation.
    """
    T = np.shape(ctx.delta_bar)[0]
    frames = np.arange(T, dtype=np.int64)
    if all(isinstance(op, Identity) for op in style.operations):
        # beta = delta_bar: the same numbers, shared (read-only) rather than copied, so a
        # long clip does not hold a third (T,n) array for nothing
        beta = np.asarray(ctx.delta_bar, dtype=np.float64).view()
        beta.flags.writeable = False
        if not np.isfinite(beta).all():
            raise StyleError(
                f"style {style.name!r}: the weights (delta_bar) hold NaN or infinite values"
            )
        return Stylized(beta=beta, frames=frames)
    beta = np.array(ctx.delta_bar, dtype=np.float64, copy=True)
    # An overflow is reported below as a StyleError naming the operation, not as a warning.
    with np.errstate(over="ignore", invalid="ignore"):
        for op in style.operations:
            beta = np.asarray(op.apply(beta, ctx), dtype=np.float64)
            if isinstance(op, Stepped):
                frames = frames[stepped_frames(T, every=op.every, offset=op.offset)]
    if not np.isfinite(beta).all():
        raise StyleError(
            f"style {style.name!r}: {_first_non_finite(style, ctx)!r} produced NaN or "
            "infinite values"
        )
    if not np.array_equal(frames, np.arange(T)):
        beta = beta[frames]
    return Stylized(beta=beta, frames=frames)


def _first_non_finite(style: Style, ctx: StyleContext) -> Any:
    """The first operation of ``style`` whose output is not finite (for error messages)."""
    beta = np.array(ctx.delta_bar, dtype=np.float64, copy=True)
    with np.errstate(over="ignore", invalid="ignore"):
        for op in style.operations:
            beta = np.asarray(op.apply(beta, ctx), dtype=np.float64)
            if not np.isfinite(beta).all():
                return op
    return style  # pragma: no cover (stylize checked the same chain)
