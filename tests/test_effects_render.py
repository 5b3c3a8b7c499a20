"""Drawing multiples and motion lines (harness/render/effects.py): tubes, compositing, and
renders with the Mitsuba backend."""

from __future__ import annotations

import numpy as np
import pytest

from harness.render.effects import (
    EffectsFrame,
    Layer,
    attach_effects,
    composite,
    effect_frames,
    extent_with_effects,
    tube_mesh,
)


def test_tube_rings_have_the_radius_and_the_faces_of_each_line() -> None:
    pts = np.array([[0, 0, 0], [1, 0, 0], [2, 0.5, 0], [0, 3, 0], [0, 3, 1.0]], dtype=float)
    width = np.array([0.2, 0.1, 0.0, 0.4, 0.4])
    offsets = np.array([0, 3, 5])
    V, F, op = tube_mesh(pts, width, np.linspace(1, 0, 5), offsets, sides=6)
    assert V.shape == (30, 3) and op.shape == (30,)
    rings = V.reshape(5, 6, 3)
    np.testing.assert_allclose(
        np.linalg.norm(rings - pts[:, None], axis=2), np.repeat(width[:, None] / 2, 6, 1)
    )
    # 2 segments in line 0, 1 in line 1: 2 triangles per side each; none across lines
    assert F.shape == (2 * 6 * 3, 3)
    ring_of = F // 6
    assert set(map(tuple, np.unique(np.sort(ring_of, axis=1)[:, [0, 2]], axis=0))) == {
        (0, 1),
        (1, 2),
        (3, 4),
    }
    np.testing.assert_array_equal(op, np.repeat(np.linspace(1, 0, 5), 6))


def _layer(value: float, alpha: float, depth: float, shape=(2, 2)) -> Layer:
    a = np.full(shape, alpha, np.float32)
    return Layer(
        rgb=np.full((*shape, 3), value * alpha, np.float32),
        alpha=a,
        depth=np.full(shape, depth, np.float32),
    )


def test_composite_orders_layers_by_depth_and_hides_them_behind_the_frame() -> None:
    base = np.full((2, 2, 3), 0.2, np.float32)
    far = np.full((2, 2), 10.0, np.float32)
    near, back = _layer(1.0, 0.5, 2.0), _layer(0.0, 1.0, 5.0)
    # the opaque black layer at depth 5 is under the half-white layer at depth 2
    out = composite(base, far, [near, back])
    np.testing.assert_allclose(out, 0.5 * 1.0 + 0.5 * 0.0)
    assert np.array_equal(out, composite(base, far, [back, near]))  # order of the list
    # the frame's surface at depth 3 hides the layer at depth 5, not the one at depth 2
    out = composite(base, np.full((2, 2), 3.0, np.float32), [near, back])
    np.testing.assert_allclose(out, 0.5 + 0.5 * 0.2)
    assert np.array_equal(composite(base, far, []), base)


def test_effect_frames_slice_lines_per_frame_and_extend_the_extent() -> None:
    from smear.effects import LinesResult, MultiplesResult

    T, K, n = 3, 2, 4
    mult = MultiplesResult(
        positions=np.arange(T * K * n * 3, dtype=float).reshape(T, K, n, 3),
        opacity=np.zeros((T, K, n)),
        times=np.zeros((T, K, n)),
    )
    mult.opacity[1, 0, 2] = 0.5
    lines = LinesResult(
        points=np.arange(10 * 3, dtype=float).reshape(10, 3) + 100,
        width=np.ones(10),
        opacity=np.ones(10),
        line_offsets=np.array([0, 2, 6, 10]),
        frame_offsets=np.array([0, 0, 2, 3]),
        seed_ids=np.zeros(3, np.int64),
        seed_faces=np.zeros(0, np.int64),
        seed_bary=np.zeros((0, 3)),
    )
    fx = effect_frames(mult, lines, [0, 1, 2])
    assert fx is not None and len(fx) == 3
    assert fx[0].line_points.shape == (0, 3)
    np.testing.assert_array_equal(fx[1].line_offsets, [0, 2, 6])
    np.testing.assert_array_equal(fx[2].line_points, lines.points[6:10])
    assert effect_frames(mult, lines, [1], which=()) is None
    P = np.zeros((3, n, 3))
    E = extent_with_effects(P, fx)
    # frame 1: its visible ghost vertex and its 6 line points are in the extent
    assert E.shape[1] == n + 6 + 1
    assert any(np.array_equal(row, mult.positions[1, 0, 2]) for row in E[1])


@pytest.fixture(scope="module")
def quad_renderer():
    """A unit quad facing the camera, rendered unlit-free at 48x48 (clay, no denoise)."""
    from harness.render.mitsuba_backend import MitsubaRenderer, single_part
    from harness.render.scene import SceneSpec, camera_path

    V = np.array([[-1, -1, 0], [1, -1, 0], [1, 1, 0], [-1, 1, 0]], dtype=float) * 0.5
    F = np.array([[0, 1, 2], [0, 2, 3]])
    spec = SceneSpec().replace(
        render={"width": 48, "height": 48, "spp": 4, "aux_spp": 4, "denoise": False},
        camera={"azimuth": 0.0, "elevation": 0.0, "margin": 3.0},
        ground={"color": (0.8, 0.8, 0.8)},  # a light backdrop: dark ink stands out
    )
    ext = np.concatenate([V, V + np.array([1.0, 0.0, 0.0])])
    cam = camera_path(ext[None], spec.camera)[0]
    r = MitsubaRenderer(spec=spec, parts=[single_part(F, 4, color=(0.8, 0.8, 0.8))], extent=ext)
    fx = EffectsFrame(ghost_positions=np.zeros((1, 4, 3)), ghost_opacity=np.zeros((1, 4)))
    attach_effects(r, spec, [fx], painted=False)
    r.set_positions(V)
    r.set_camera(cam)
    return r, V, spec


def test_a_transparent_ghost_changes_nothing(quad_renderer) -> None:
    r, V, _ = quad_renderer
    plain = r.render().copy()
    fx = EffectsFrame(
        ghost_positions=(V + np.array([0.6, 0, 0]))[None], ghost_opacity=np.zeros((1, 4))
    )
    assert np.array_equal(r.render(effects=fx), plain)


def test_an_opaque_ghost_beside_the_subject_shows_in_its_color(quad_renderer) -> None:
    r, V, spec = quad_renderer
    plain = r.render().copy()
    fx = EffectsFrame(
        ghost_positions=(V + np.array([0.9, 0, 0]))[None], ghost_opacity=np.ones((1, 4))
    )
    shown = r.render(effects=fx)
    changed = np.abs(shown[..., :3] - plain[..., :3]).max(axis=2) > 1e-4
    assert changed.mean() > 0.02
    stats = r.last.effects
    assert stats["copies_drawn"] == 1 and stats["multiples_s"] > 0
    # coverage before occlusion: the ghost's whole silhouette (beside the subject: all seen)
    assert abs(stats["multiples_coverage"] - changed.mean()) < 0.02
    # facing the camera: ghost color times ambient + (1 - ambient) |n . l|, within [A, 1]
    g = np.asarray(spec.effects.ghost_color)
    px = shown[changed][:, :3]
    inner = np.all(np.abs(px / g - (px / g)[:, :1]) < 1e-3, axis=1)
    assert inner.mean() > 0.5  # gray (same factor on every channel) where fully covered
    assert (px <= g + 1e-5).all()


def test_a_ghost_behind_the_subject_is_hidden(quad_renderer) -> None:
    r, V, _ = quad_renderer
    plain = r.render().copy()
    behind = V * [0.8, 0.8, 1.0] - [0.0, 0.0, 0.5]  # smaller, farther from the camera
    fx = EffectsFrame(ghost_positions=behind[None], ghost_opacity=np.ones((1, 4)))
    shown = r.render(effects=fx)
    np.testing.assert_allclose(shown, plain, atol=1e-6)


def test_motion_lines_draw_ink(quad_renderer) -> None:
    from harness.render.mitsuba_backend import MitsubaRenderer

    r0, V, spec = quad_renderer
    pts = np.array([[0.6, -0.4, 0.2], [1.4, -0.4, 0.2], [0.6, 0.3, 0.2], [1.4, 0.3, 0.2]])
    fx = EffectsFrame(
        line_points=pts,
        line_width=np.full(4, 0.4),
        line_opacity=np.ones(4),
        line_offsets=np.array([0, 2, 4]),
    )
    r = MitsubaRenderer(spec=spec, parts=r0.parts, extent=r0.extent)
    attach_effects(r, spec, [fx], painted=False)
    r.set_positions(V)
    r.set_camera(_cam(spec, r0))
    plain = r.render().copy()
    shown = r.render(effects=fx)
    ink = np.asarray(spec.effects.line_color)
    dark = np.abs(shown[..., :3] - ink).max(axis=2) < 0.02
    assert dark.sum() >= 20 and not (np.abs(plain[..., :3] - ink).max(axis=2) < 0.02).any()
    empty = EffectsFrame(
        line_points=np.zeros((0, 3)),
        line_width=np.zeros(0),
        line_opacity=np.zeros(0),
        line_offsets=np.array([0]),
    )
    assert np.array_equal(r.render(effects=empty), plain)


def _cam(spec, r):
    from harness.render.scene import camera_path

    return camera_path(np.asarray(r.extent)[None], spec.camera)[0]


def test_the_effects_pass_does_not_keep_its_renderer_alive(quad_renderer) -> None:
    import weakref

    from harness.render.mitsuba_backend import MitsubaRenderer

    r0, V, spec = quad_renderer
    r = MitsubaRenderer(spec=spec, parts=r0.parts, extent=r0.extent)
    fx = EffectsFrame(ghost_positions=V[None], ghost_opacity=np.ones((1, 4)))
    attach_effects(r, spec, [fx], painted=False)
    assert r.effects_pass is not None
    ref = weakref.ref(r)
    del r
    assert ref() is None  # freed at once, without waiting for the garbage collector
