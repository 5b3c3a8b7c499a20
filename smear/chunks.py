"""Weights and styles of a long clip, a chunk of frames at a time (bounded memory).

Every stage of the method is local in time. ``delta_hat(f)`` (Eqs. 1-3) needs the
positions and bones of frames ``f - 1 .. f + 1`` (the velocities), ``delta_bar(f)``
(Eq. 4) the ``delta_hat`` of ``f - k .. f + k``, and a frame-local style the same frame
(speeds: ``f - 1 .. f + 1``). So the weights of output frames ``[c0, c1)`` computed on the
window ``[c0 - k - 1, c1 + k + 1)`` of the clip (clipped to its ends, where the clip's own
end rules apply) are the clip's numbers, bit for bit, provided the window is given the
clip's *global* values, gathered by a cheap first pass (:func:`clip_stats`):

* the mesh size (bounding-box diagonal of the clip's first frame), which the zero
  tolerances of every weight method are relative to;
* the first frame's positions, on which :class:`~smear.stylize.Noise` is evaluated;
* the largest speed of the clip, for :class:`~smear.stylize.Speed` with ``normalize``
  (computed a block of frames at a time, never as a ``(T,n)`` array).

Styles made of frame-local operations are chunked (:func:`chunkable`): ``identity``,
``scale``, ``lengths``, ``clamp``, ``speed``, ``noise``, ``painted`` and ``stepped``.
Stepped timing scales ``beta`` frame by frame, and then has each output frame show an
earlier kept frame: its one global value is that map of frames (:func:`output_frames`,
from the clip's length alone), and an output frame looks back at most
:func:`lookback` frames, so :func:`output_chunks` serves each chunk of output frames from
the source rows computed so far (kept a few frames longer). Custom functions (which may
look at the whole clip) are not chunked; the caller then works on the whole clip.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Iterator
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

from smear.animation import AnimatedMesh, Skeleton
from smear.pipeline import WeightOptions, compute_weights
from smear.stylize import (
    Clamp,
    Identity,
    Lengths,
    Noise,
    Painted,
    Scale,
    Speed,
    Stepped,
    Style,
    StyleContext,
    stepped_frames,
    stylize,
)
from smear.velocity import speeds
from smear.weights import mesh_scale, temporal_smoothing

FloatArray = NDArray[np.float64]

#: Operations whose ``beta`` at a frame depends only on that frame (and its speed).
FRAME_LOCAL = (Identity, Scale, Lengths, Clamp, Speed, Noise, Painted, Stepped)
IntArray = NDArray[np.int64]


class ClipStats(NamedTuple):
    """The clip's global values a window needs (see the module notes)."""

    scale: float
    first_frame: FloatArray
    peak_speed: float | None


class Chunk(NamedTuple):
    """Rows ``[start, stop)`` of the clip's ``delta_hat``, ``delta_bar`` and ``beta``, one
    per source frame (with stepped timing, ``beta`` scaled but not yet held: see
    :func:`output_chunks`)."""

    start: int
    stop: int
    delta_hat: FloatArray
    delta_bar: FloatArray
    beta: FloatArray


def chunkable(style: Style) -> tuple[bool, str]:
    """``(ok, why not)``: whether ``style`` can be applied a window at a time."""
    for op in style.operations:
        if not isinstance(op, FRAME_LOCAL):
            return False, f"{type(op).__name__.lower()} is not frame-local"
    return True, ""


def _check(style: Style, options: WeightOptions) -> None:
    """Refuse what cannot be computed a window at a time."""
    ok, why = chunkable(style)
    if not ok:
        raise ValueError(f"style {style.name!r} cannot be computed in chunks: {why}")
    if options.camera_space:
        raise ValueError("camera-space weights: pass the clip in camera space")


def weights_halo(options: WeightOptions) -> int:
    """Frames a window needs on each side of its rows: ``k`` (Eq. 4) plus one (the
    velocities)."""
    return int(options.smoothing) + 1


def window_animation(anim: AnimatedMesh, start: int, stop: int) -> AnimatedMesh:
    """Frames ``[start, stop)`` of ``anim`` (at least 2), the same mesh and skin."""
    if not 0 <= start < stop <= anim.n_frames or stop - start < 2:
        raise ValueError(f"window [{start}, {stop}) of a {anim.n_frames}-frame clip")
    sk = anim.skeleton
    skeleton = None
    if sk is not None:
        skeleton = Skeleton(
            joint_names=sk.joint_names,
            parents=sk.parents,
            heads=sk.heads[start:stop],
            tails=sk.tails[start:stop],
            world=None if sk.world is None else sk.world[start:stop],
        )
    return dataclasses.replace(
        anim,
        X=anim.X[start:stop],
        times=anim.times[start:stop],
        skeleton=skeleton,
        cameras={},
    )


def clip_stats(
    anim: AnimatedMesh,
    options: WeightOptions,
    style: Style,
    *,
    block: int = 16,
    on_block: Callable[[], None] | None = None,
) -> ClipStats:
    """The first pass: mesh size and first frame, and the peak speed when a
    :class:`Speed` op normalizes (``block`` frames at a time, each with its neighbours;
    ``on_block`` is called after each, e.g. to let a memory-mapped clip's pages go)."""
    peak = None
    if any(isinstance(op, Speed) and op.normalize for op in style.operations):
        T = anim.n_frames
        peak = 0.0
        for f0 in range(0, T, block):
            f1 = min(T, f0 + block)
            a, b = max(0, f0 - 1), min(T, f1 + 1)
            s = speeds(anim.X[a:b], fps=anim.fps, method=options.velocity)[f0 - a : f1 - a]
            peak = max(peak, float(s.max()))
            if on_block is not None:
                on_block()
    first = np.asarray(anim.X[0], dtype=np.float64)
    return ClipStats(scale=mesh_scale(anim.X), first_frame=first, peak_speed=peak)


def iter_chunks(
    anim: AnimatedMesh,
    chunk: int,
    *,
    options: WeightOptions,
    style: Style,
    stats: ClipStats,
    start: int = 0,
    stop: int | None = None,
) -> Iterator[Chunk]:
    """:func:`smear_chunk` for ``[start, start + chunk), [start + chunk, start + 2 chunk),
    ...`` up to ``stop`` (default: the clip's frames ``[0, T)``; a range is how a bake
    shares one clip among workers), computing each frame's ``delta_hat`` once: the ``2k``
    frames of ``delta_hat`` that two consecutive chunks' smoothing windows share are
    carried over, so a chunk costs its own frames plus two (the velocities at the ends of
    the frames it adds), not ``2k + 2`` more. The first chunk of a range reads ``k + 1``
    frames before ``start`` (and the last ``k + 1`` after ``stop``), so any split of the
    clip gives the same numbers."""
    _check(style, options)
    if int(chunk) != chunk or chunk < 1:
        raise ValueError(f"chunk must be an integer >= 1, got {chunk!r}")
    T, k = anim.n_frames, int(options.smoothing)
    stop = T if stop is None else stop
    if not 0 <= start < stop <= T:
        raise ValueError(f"frames [{start}, {stop}) of a {T}-frame clip")
    raw = dataclasses.replace(options, smoothing=0)
    cache: dict[str, Any] = {}  # what the weights compute from the skin, once per clip
    have0, have = 0, np.empty((0, anim.n_vertices))  # delta_hat of frames [have0, ...)
    for c0 in range(start, stop, chunk):
        c1 = min(stop, c0 + chunk)
        lo, hi = max(0, c0 - k), min(T, c1 + k)  # the delta_hat the smoothing reads
        have = have[lo - have0 :]
        have0 = lo
        new0 = have0 + have.shape[0]
        if new0 < hi:  # the frames not computed yet, with one more on each side
            a, b = max(0, new0 - 1), min(T, hi + 1)
            if b - a < 2:
                a = max(0, b - 2)
            window = window_animation(anim, a, b)
            dh = compute_weights(window, raw, scale=stats.scale, cache=cache)
            have = np.concatenate([have, dh.delta_hat[new0 - a : hi - a]])
        delta_bar = temporal_smoothing(have, k=k, rows=(c0 - lo, c1 - lo))
        yield Chunk(
            c0,
            c1,
            have[c0 - lo : c1 - lo],
            delta_bar,
            _style_rows(anim, c0, c1, delta_bar, options=options, style=style, stats=stats),
        )


def _style_rows(
    anim: AnimatedMesh,
    start: int,
    stop: int,
    delta_bar: FloatArray,
    *,
    options: WeightOptions,
    style: Style,
    stats: ClipStats,
) -> FloatArray:
    """``beta`` of frames ``[start, stop)`` from their ``delta_bar`` (Eq. 5)."""
    T = anim.n_frames
    frame_speeds = None
    if any(isinstance(op, Speed) for op in style.operations):
        s0, s1 = max(0, start - 1), min(T, stop + 1)
        frame_speeds = speeds(anim.X[s0:s1], fps=anim.fps, method=options.velocity)
        frame_speeds = frame_speeds[start - s0 : stop - s0]
    # stepped timing's frame map is the caller's (output_chunks): here its scaling only
    rows_style = Style(
        tuple(_StepScale(op) if isinstance(op, Stepped) else op for op in style.operations),
        name=style.name,
    )
    ctx = StyleContext(
        delta_bar=delta_bar,
        X=anim.X[start:stop],
        fps=anim.fps,
        velocity=options.velocity,
        attributes=anim.attributes,
        first=stats.first_frame,
        peak_speed=stats.peak_speed,
        frame_speeds=frame_speeds,
    )
    return np.asarray(stylize(rows_style, ctx).beta, dtype=np.float64)


class _StepScale:
    """A :class:`~smear.stylize.Stepped` op's scaling of ``beta`` (the same operation),
    without its map of held frames."""

    def __init__(self, op: Stepped) -> None:
        self.op = op

    def apply(self, beta: FloatArray, ctx: StyleContext) -> FloatArray:
        return self.op.apply(beta, ctx)

    def __repr__(self) -> str:
        return repr(self.op)


def smear_chunk(
    anim: AnimatedMesh,
    start: int,
    stop: int,
    *,
    options: WeightOptions,
    style: Style,
    stats: ClipStats,
) -> Chunk:
    """Weights (Eqs. 1-4) and ``beta`` (Eq. 5) of the clip's frames ``[start, stop)``,
    computed on a window around them: the same numbers as the whole clip's (per source
    frame: with stepped timing, :func:`output_chunks` holds them).

    Raises
    ------
    ValueError
        The style is not frame-local (:func:`chunkable`), or the options smear in camera
        space (the caller maps the clip first).
    """
    _check(style, options)
    T = anim.n_frames
    h = weights_halo(options)
    a, b = max(0, start - h), min(T, stop + h)
    if b - a < 2:  # a one-frame clip cannot happen (T >= 2); keep the window valid
        a, b = max(0, b - 2), max(b, 2)
    w = compute_weights(window_animation(anim, a, b), options, scale=stats.scale)
    rows = slice(start - a, stop - a)
    delta_bar = w.delta_bar[rows]
    beta = _style_rows(anim, start, stop, delta_bar, options=options, style=style, stats=stats)
    return Chunk(start, stop, w.delta_hat[rows], delta_bar, beta)


class OutputChunk(NamedTuple):
    """Output frames ``[start, stop)``: the source frame each shows (``frames``; the
    output frame itself but with stepped timing) and that frame's ``delta_hat``,
    ``delta_bar`` and ``beta`` rows, as the whole clip's smear gives them per output
    frame; ``source`` is the chunk of source rows computed for it (each source frame is
    in exactly one, over the clip)."""

    start: int
    stop: int
    frames: IntArray
    delta_hat: FloatArray
    delta_bar: FloatArray
    beta: FloatArray
    source: Chunk


def output_frames(style: Style, n_frames: int) -> IntArray:
    """The source frame each output frame of an ``n_frames`` clip shows: itself, or, with
    stepped timing, the latest kept frame (composed over the style's ``stepped`` ops, as
    :func:`~smear.stylize.stylize` does)."""
    frames = np.arange(n_frames, dtype=np.int64)
    for op in style.operations:
        if isinstance(op, Stepped):
            frames = frames[stepped_frames(n_frames, every=op.every, offset=op.offset)]
    return frames


def lookback(style: Style) -> int:
    """At most how many frames before itself an output frame's source frame lies."""
    return sum(int(op.every) for op in style.operations if isinstance(op, Stepped))


def output_chunks(
    chunks: Iterator[Chunk], style: Style, n_frames: int, *, first: int | None = None
) -> Iterator[OutputChunk]:
    """The output frames of source chunks in order (:func:`iter_chunks`): each source
    chunk ``[c0, c1)`` gives output frames ``[max(c0, first), c1)``, whose source frames
    lie in it or at most :func:`lookback` frames before it, kept from the chunks before
    (``first``, default the first chunk's start, skips output frames a range before this
    one shows: a range that starts at ``first`` iterates from ``output_frames[first]``)."""
    out_frames = output_frames(style, n_frames)
    held = not np.array_equal(out_frames, np.arange(n_frames))
    b0 = 0  # rows of source frames [b0, b0 + len) are kept
    buf: tuple[FloatArray, FloatArray, FloatArray] | None = None
    for ch in chunks:
        start = ch.start if first is None else max(ch.start, first)
        if not held:
            yield OutputChunk(
                ch.start,
                ch.stop,
                out_frames[ch.start : ch.stop],
                ch.delta_hat,
                ch.delta_bar,
                ch.beta,
                ch,
            )
            continue
        rows = (ch.delta_hat, ch.delta_bar, ch.beta)
        if buf is None or b0 + buf[0].shape[0] != ch.start:
            buf, b0 = rows, ch.start
        else:
            buf = (
                np.concatenate([buf[0], rows[0]]),
                np.concatenate([buf[1], rows[1]]),
                np.concatenate([buf[2], rows[2]]),
            )
        if start < ch.stop:
            kept = out_frames[start : ch.stop]
            if kept.size and kept[0] < b0:
                raise ValueError(f"output frame {start} shows frame {kept[0]}, not kept")
            i = kept - b0
            yield OutputChunk(start, ch.stop, kept, buf[0][i], buf[1][i], buf[2][i], ch)
        # keep what the next output frames may show: from the next one's source frame on
        nxt = int(out_frames[ch.stop]) if ch.stop < n_frames else ch.stop
        drop = max(0, min(nxt, ch.stop) - b0)
        buf = (buf[0][drop:], buf[1][drop:], buf[2][drop:])
        b0 += drop
