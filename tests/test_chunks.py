"""smear.chunks: weights (Eqs. 1-4) and frame-local styles (Eq. 5) of a clip computed on
windows of frames are the whole clip's numbers, bit for bit."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from harness.io.load import load_animation
from harness.procedural import two_bone_cylinder
from smear import (
    Clamp,
    Custom,
    Lengths,
    Noise,
    Painted,
    Scale,
    Speed,
    Stepped,
    Style,
    WeightOptions,
    smear_animation,
    speeds,
)
from smear.chunks import (
    chunkable,
    clip_stats,
    iter_chunks,
    lookback,
    output_chunks,
    output_frames,
    smear_chunk,
    window_animation,
)

OPTIONS = {
    "plane": WeightOptions(),
    "ribbon": WeightOptions(method="ribbon"),
    "naive": WeightOptions(method="naive"),
    "no_smoothing": WeightOptions(smoothing=0),
    "forward_k3": WeightOptions(velocity="forward", smoothing=3),
    "wide_k": WeightOptions(smoothing=9),  # wider than a chunk, and than the thrown clip
}


def _styles(n: int) -> dict[str, Style]:
    return {
        "identity": Style(),
        "speed_noise_past": Style(
            (Speed(alpha=2.0, normalize=True), Noise(scale=0.1, weight=2.0), Clamp("past")),
            name="sp",
        ),
        "lengths_painted": Style(
            (Scale(1.5), Lengths(past=0.5, future=2.0), Painted(np.linspace(0, 1, n))),
            name="lp",
        ),
        "speed_raw": Style((Speed(alpha=0.3),), name="s"),
    }


@pytest.fixture(scope="module", params=["cylinder", "capsule_bend", "thrown"])
def anim(request):
    if request.param == "cylinder":
        return two_bone_cylinder(n_vertices=1_200, n_frames=19)
    return load_animation(f"builtin:{request.param}")


SLOW_OPTIONS = {"naive", "wide_k"}  # over 0.6 s on some inputs here


@pytest.mark.parametrize(
    "opt",
    [pytest.param(o, marks=pytest.mark.slow) if o in SLOW_OPTIONS else o for o in OPTIONS],
)
def test_chunks_are_the_whole_clips_numbers(anim, opt: str) -> None:
    o = OPTIONS[opt]
    for name, style in _styles(anim.n_vertices).items():
        ref = smear_animation(anim, weights=o, style=style, positions=False)
        stats = clip_stats(anim, o, style)
        T = anim.n_frames
        for size in (1, 4, T - 1, T + 3):  # one frame, uneven, all but one, more than all
            got = list(iter_chunks(anim, size, options=o, style=style, stats=stats))
            assert [c.start for c in got] == list(range(0, T, size))
            for arr, field in ((ref.delta_hat, "delta_hat"), (ref.delta_bar, "delta_bar")):
                np.testing.assert_array_equal(
                    np.concatenate([getattr(c, field) for c in got]), arr, err_msg=name
                )
            np.testing.assert_array_equal(np.concatenate([c.beta for c in got]), ref.beta)
        # the stand-alone chunk: a window in the middle and both ends
        for a, b in ((0, 1), (T // 2 - 1, T // 2 + 2), (T - 1, T)):
            c = smear_chunk(anim, a, b, options=o, style=style, stats=stats)
            np.testing.assert_array_equal(c.delta_hat, ref.delta_hat[a:b])
            np.testing.assert_array_equal(c.delta_bar, ref.delta_bar[a:b])
            np.testing.assert_array_equal(c.beta, ref.beta[a:b])


@pytest.mark.parametrize("opt", ["plane", "forward_k3", "no_smoothing"])
def test_ranges_of_the_clip_are_the_whole_clips_numbers(anim, opt: str) -> None:
    """A clip split into frame ranges (as workers share it), each range in chunks of its
    own, gives the whole clip's rows: the halo reaches across the ranges' ends."""
    o = OPTIONS[opt]
    style = _styles(anim.n_vertices)["speed_noise_past"]
    ref = smear_animation(anim, weights=o, style=style, positions=False)
    stats = clip_stats(anim, o, style)
    T = anim.n_frames
    for cuts in ((0, 1, T), (0, T // 3, T // 2 + 1, T), (0, T - 1, T)):
        rows: dict[str, list[np.ndarray]] = {"delta_hat": [], "delta_bar": [], "beta": []}
        for a, b in itertools.pairwise(cuts):
            for size in (1, 3):
                got = list(
                    iter_chunks(anim, size, options=o, style=style, stats=stats, start=a, stop=b)
                )
                assert [c.start for c in got] == list(range(a, b, size))
                assert got[-1].stop == b
            for field, out in rows.items():
                out.append(np.concatenate([getattr(c, field) for c in got]))
        np.testing.assert_array_equal(np.concatenate(rows["delta_hat"]), ref.delta_hat)
        np.testing.assert_array_equal(np.concatenate(rows["delta_bar"]), ref.delta_bar)
        np.testing.assert_array_equal(np.concatenate(rows["beta"]), ref.beta)
    for a, b in ((-1, 3), (3, 3), (0, T + 1)):
        with pytest.raises(ValueError, match="frames"):
            next(iter_chunks(anim, 2, options=o, style=style, stats=stats, start=a, stop=b))


def test_knight_ribbon_and_pruned_plane_chunks() -> None:
    from harness.io.assets import knight_path

    path = knight_path()
    if not path.is_file():
        pytest.skip(f"shared assets not found ({path})")
    anim = load_animation(path, clip="2H_Melee_Attack_Spin")
    bones = anim.skeleton.joint_names
    for o in (WeightOptions(method="ribbon"), WeightOptions(prune=(bones[-1],))):
        ref = smear_animation(anim, weights=o, positions=False)
        stats = clip_stats(anim, o, Style())
        got = list(iter_chunks(anim, 7, options=o, style=Style(), stats=stats))
        np.testing.assert_array_equal(np.concatenate([c.delta_bar for c in got]), ref.delta_bar)
        np.testing.assert_array_equal(np.concatenate([c.delta_hat for c in got]), ref.delta_hat)


def test_global_values_come_from_the_first_pass(anim) -> None:
    style = Style((Speed(alpha=1.0, normalize=True),))
    stats = clip_stats(anim, WeightOptions(), style, block=3)
    assert stats.peak_speed == float(speeds(anim.X, fps=anim.fps).max())
    np.testing.assert_array_equal(stats.first_frame, anim.X[0])
    assert clip_stats(anim, WeightOptions(), Style()).peak_speed is None  # not needed


def test_styles_that_are_not_frame_local_are_refused(anim) -> None:
    for op in (Custom(lambda beta, ctx: beta),):
        ok, why = chunkable(Style((Scale(2.0), op)))
        assert not ok and "not frame-local" in why
        with pytest.raises(ValueError, match="cannot be computed in chunks"):
            next(iter_chunks(anim, 4, options=WeightOptions(), style=Style((op,)), stats=None))
    with pytest.raises(ValueError, match="camera-space"):
        smear_chunk(anim, 0, 2, options=WeightOptions(camera_space=True), style=Style(), stats=None)
    with pytest.raises(ValueError, match="chunk must be"):
        next(iter_chunks(anim, 0, options=WeightOptions(), style=Style(), stats=None))


def test_window_animation(anim) -> None:
    w = window_animation(anim, 2, 6)
    assert w.n_frames == 4 and w.n_vertices == anim.n_vertices
    np.testing.assert_array_equal(w.X, anim.X[2:6])
    np.testing.assert_array_equal(w.times, anim.times[2:6])
    if anim.skeleton is not None:
        np.testing.assert_array_equal(w.skeleton.heads, anim.skeleton.heads[2:6])
    for a, b in ((3, 4), (-1, 3), (0, anim.n_frames + 1), (5, 2)):
        with pytest.raises(ValueError, match="window"):
            window_animation(anim, a, b)


STEPPED = {
    "twos": Style((Stepped(every=2),), name="twos"),
    "threes_offset_noise": Style(
        (Speed(alpha=1.0, normalize=True), Stepped(every=3, offset=1), Noise(scale=0.2)),
        name="t3",
    ),
    "composed": Style((Stepped(every=2), Scale(1.5), Stepped(every=3, offset=2)), name="c"),
}


@pytest.mark.parametrize("name", list(STEPPED))
def test_stepped_timing_in_chunks_is_the_whole_clips(anim, name: str) -> None:
    """Stepped timing chunks: each output frame shows the whole smear's source frame,
    with its rows, for chunks of any size and for ranges that start anywhere."""
    style = STEPPED[name]
    o = WeightOptions()
    ref = smear_animation(anim, weights=o, style=style, positions=False)
    T = anim.n_frames
    np.testing.assert_array_equal(output_frames(style, T), ref.frames)
    assert chunkable(style)[0]
    assert (np.arange(T) - ref.frames).max() <= lookback(style)
    stats = clip_stats(anim, o, style)

    def check(got, a: int, b: int) -> None:
        assert got[0].start == a and got[-1].stop == b
        assert [c.stop for c in got[:-1]] == [c.start for c in got[1:]]
        frames = np.concatenate([c.frames for c in got])
        np.testing.assert_array_equal(frames, ref.frames[a:b])
        np.testing.assert_array_equal(np.concatenate([c.beta for c in got]), ref.beta[a:b])
        for field, whole in (("delta_bar", ref.delta_bar), ("delta_hat", ref.delta_hat)):
            rows = np.concatenate([getattr(c, field) for c in got])
            np.testing.assert_array_equal(rows, whole[frames], err_msg=field)

    for size in (1, 2, 5, T + 1):
        chunks = iter_chunks(anim, size, options=o, style=style, stats=stats)
        check(list(output_chunks(chunks, style, T)), 0, T)
    for a, b in ((1, T), (T // 2, T - 1), (T - 1, T)):  # a range: from its first's source
        s0 = int(output_frames(style, T)[a])
        chunks = iter_chunks(anim, 2, options=o, style=style, stats=stats, start=s0, stop=b)
        check(list(output_chunks(chunks, style, T, first=a)), a, b)
