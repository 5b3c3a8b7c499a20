"""Shadow rays from inside the sweep, traced against the subject alone with the sweep's
part analytic (``render.split_shadows``, the default): the sweep's half-planes, its exit
test against the mesh, and images against tracing every ray in the whole scene."""

from __future__ import annotations

import numpy as np
import pytest

from harness.io.load import load_animation
from harness.render.mitsuba_backend import MitsubaRenderer, single_part
from harness.render.scene import SceneSpec, camera_path
from harness.render.studio import profile_half_planes, rig_frame, sweep_mesh, sweep_profile
from smear import smear_animation

SIZE = 48
# one uniform pass: the images of two tracings compare pixel by pixel
RAW = {"denoise": False, "width": SIZE, "height": SIZE, "seed": 0, "spp": 16, "adaptive_spp": 0}
SWEEP = {"back": 3.0, "curve": 2.0, "front": 12.0, "height": 12.0}


@pytest.fixture(scope="module")
def anim():
    a = load_animation("builtin:capsule_bend")
    return a, smear_animation(a).positions


def _renderer(V, F, spec, extent=None):
    """A renderer of ``V`` whose camera frames ``extent`` (default ``V``)."""
    E = V if extent is None else extent.reshape(-1, 3)
    r = MitsubaRenderer(
        spec=spec, parts=[single_part(F, V.shape[0], color=spec.material.color)], extent=E
    )
    r.set_positions(V)
    r.set_camera(camera_path(E[None], spec.camera, aspect=1.0)[0])
    return r


def _split_and_whole(V, F, spec, extent=None):
    out = {}
    for split in (True, False):
        # the default (split) is the spec as given
        s = spec if split else spec.replace(render={"split_shadows": False})
        r = _renderer(V, F, s, extent)
        out[split] = (r, r.render(frame=0))
    return out


def _assert_same_light(a, b):
    """The same image but for a few pixels where a grazing ray's answer differs (float32
    rounding of the mesh against the analytic profile)."""
    np.testing.assert_array_equal(a[..., 3], b[..., 3])
    d = np.abs(a - b).max(axis=-1)
    assert d.max() < 0.02, d.max()
    assert (d > 1e-4).mean() < 0.005, (d > 1e-4).mean()


def test_half_planes_of_a_sweep_and_of_a_floor():
    s, y = sweep_profile(**SWEEP)
    planes = profile_half_planes(s, y)
    # the floor, one row per arc segment (24), the wall: whatever the sweep's size
    assert planes.shape == (26, 3)
    big = profile_half_planes(*sweep_profile(**{k: 10 * v for k, v in SWEEP.items()}))
    assert big.shape == (26, 3)
    np.testing.assert_allclose(np.hypot(planes[:, 0], planes[:, 1]), 1.0)
    np.testing.assert_allclose(planes[0], [0.0, -1.0, 0.0], atol=1e-12)  # y >= 0
    np.testing.assert_allclose(planes[-1], [-1.0, 0.0, 3.0], atol=1e-12)  # s >= -3
    # every profile point lies on or inside every half-plane (the region is convex)
    q = np.stack([s, y], axis=1)
    assert np.all(q @ planes[:, :2].T <= planes[:, 2] + 1e-9)
    inside = lambda p: bool(np.all(planes[:, :2] @ p <= planes[:, 2]))  # noqa: E731
    assert inside(np.array([0.0, 1.0]))
    assert not inside(np.array([0.0, -0.1]))  # under the floor
    assert not inside(np.array([-3.1, 5.0]))  # behind the wall
    assert not inside(np.array([-2.9, 0.1]))  # behind the arc, in the corner
    assert inside(np.array([-1.0 + 0.1, 0.5]))  # in front of the arc
    plane = profile_half_planes(*sweep_profile(back=12.0, curve=0.0, front=12.0, height=12.0))
    np.testing.assert_allclose(plane, [[0.0, -1.0, 0.0], [-1.0, 0.0, 12.0]], atol=1e-12)


def test_the_exit_test_agrees_with_the_mesh():
    """Rays from points inside the sweep: blocked by the analytic sweep exactly where a
    scene holding only the sweep's mesh blocks them."""
    import drjit as dr

    from harness.render.integrator import SweepOcclusion
    from harness.render.variant import init_mitsuba

    mi, _ = init_mitsuba(None)
    up = np.array([0.0, 1.0, 0.0])
    rig = rig_frame(np.array([0.3, 0.0, -0.2]), -0.5, np.array([1.0, 0.4, 0.5]), up)
    size = SWEEP | {"half_width": 6.0}
    Vb, Fb = sweep_mesh(rig, **size)
    mesh = mi.Mesh("b", vertex_count=Vb.shape[0], face_count=Fb.shape[0])
    p = mi.traverse(mesh)
    p["vertex_positions"] = mi.Float(Vb.astype(np.float32).ravel())
    p["faces"] = mi.UInt32(Fb.astype(np.uint32).ravel())
    p.update()
    scene = mi.load_dict({"type": "scene", "b": mesh})
    planes = profile_half_planes(*sweep_profile(**SWEEP))
    sweep = SweepOcclusion(mi)
    sweep.set(
        origin=rig.origin,
        axes=(rig.h, rig.side, rig.up),
        half_planes=planes,
        half_width=6.0,
        height=12.0,
        front=12.0,
        tol=1e-4,
    )
    rng = np.random.default_rng(3)
    n = 200_000
    # origins inside, at least 0.05 from the sweep; directions over the upper hemisphere
    # and a little below it
    q = np.stack([rng.uniform(-3, 6, n), rng.uniform(-4, 4, n), rng.uniform(0, 8, n)], 1)
    q = q[np.all(planes[:, :2] @ q[:, [0, 2]].T <= planes[:, 2:3] - 0.05, axis=0)]
    o = rig.origin + q[:, :1] * rig.h + q[:, 1:2] * rig.side + q[:, 2:3] * rig.up
    d = rng.normal(size=o.shape)
    d[:, 1] = np.abs(d[:, 1]) - 0.1
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    ray = mi.Ray3f(mi.Point3f(*o.T.astype(np.float32)), mi.Vector3f(*d.T.astype(np.float32)))
    on = mi.Bool(np.ones(len(o), bool))
    inside = np.array(sweep.inside(ray.o, on))
    assert inside.all()
    ours = np.array(sweep.blocks(ray, on))
    mesh_says = np.array(scene.ray_test(ray, on))
    dr.eval()
    assert 0.2 < mesh_says.mean() < 0.9  # both kinds of rays are tested
    assert (ours != mesh_says).mean() < 1e-4, (ours != mesh_says).sum()
    # and a short ray stops before the wall
    ray.maxt = mi.Float(1e-3)
    assert not np.array(sweep.blocks(ray, on)).any()


@pytest.mark.parametrize("backdrop", ["sweep", "plane"])
def test_split_shadows_change_no_light(anim, backdrop):
    a, P = anim
    spec = SceneSpec().replace(render=RAW, ground={"backdrop": backdrop})
    out = _split_and_whole(P[20], a.F, spec, extent=P)
    r = out[True][0]
    assert r._sweep is not None and r._sweep.light_inside == [True, True, True]
    # the default renders split: its integrator traces in the subject's scene
    assert r._occluders is not None and r.scene.integrator().occluders is r._occluders
    assert r.scene.integrator().backdrop is r._sweep
    assert "split shadow rays" in r.integrator_note  # what the manifests record
    assert out[False][0]._occluders is None
    assert "split" not in out[False][0].integrator_note
    _assert_same_light(out[True][1], out[False][1])
    # the subject moves: the scene of the subject alone follows it
    for split in (True, False):
        out[split][0].set_positions(P[5])
        out[split] = (out[split][0], out[split][0].render(frame=0))
    _assert_same_light(out[True][1], out[False][1])
    fresh = _renderer(P[5], a.F, spec, extent=P)
    np.testing.assert_array_equal(fresh.render(frame=0), out[True][1])


def test_a_light_outside_the_sweep_is_traced_in_the_whole_scene(anim):
    """A rim light straight behind the subject, low and so large that it reaches through
    the wall: the wall hides part of it, so its rays are not split."""
    a, P = anim
    rim = {"rim_azimuth": 180.0, "rim_elevation": 0.0, "rim_size": 1.0}
    spec = SceneSpec().replace(render=RAW, light=rim)
    out = _split_and_whole(P[20], a.F, spec)
    r = out[True][0]
    assert r._sweep is not None and False in r._sweep.light_inside
    _assert_same_light(out[True][1], out[False][1])


def test_a_turned_rig_turns_the_analytic_sweep(anim):
    a, P = anim
    spec = SceneSpec().replace(render=RAW)
    V = P[20]
    turned = camera_path(V[None], spec.replace(camera={"azimuth": 120.0}).camera, aspect=1.0)[0]
    images = {}
    for split in (True, False):
        r = _renderer(V, a.F, spec.replace(render={"split_shadows": split}))
        r.render(frame=0)
        r.set_camera(turned)
        images[split] = r.render(frame=0)
    _assert_same_light(images[True], images[False])
    fresh = MitsubaRenderer(
        spec=spec, parts=[single_part(a.F, V.shape[0], color=spec.material.color)], extent=V
    )
    fresh.set_positions(V)
    fresh.set_camera(turned)
    np.testing.assert_array_equal(fresh.render(frame=0), images[True])


def test_camera_rays_through_cracks_of_the_backdrop_are_traced_again():
    """Embree's ray-triangle test is not watertight: in the demo's 12-view turntable of the
    thrown object at 320x320, 16 spp, four camera samples (views 6, 9 and 11) slip between
    two triangles of the sweep and see nothing (alpha 15/16 in their pixel). Traced again
    from a hair's breadth aside, every sample hits."""
    from harness.render.scene import turntable_cameras
    from harness.workflows.demo import SHOWCASE

    a = load_animation("builtin:thrown")
    V = smear_animation(a).positions[round(SHOWCASE["thrown"] * (a.n_frames - 1))]
    spec = SceneSpec().replace(
        render={"width": 320, "height": 320, "spp": 16, "adaptive_spp": 0, "denoise": False},
        camera={"azimuth": 20.0},
    )
    r = MitsubaRenderer(
        spec=spec, parts=[single_part(a.F, len(V), color=(0.8, 0.8, 0.8))], extent=V
    )
    r.set_positions(V)
    poses = turntable_cameras(V, spec.camera, 12, aspect=1.0)
    missed = {}
    for k in (6, 9, 11):
        r.set_camera(poses[k])
        alpha = r.render(frame=0)[..., 3]
        assert (alpha == 1.0).all(), (k, int((alpha < 1.0).sum()))
        without = r.studio_integrator(fill_cracks=False)
        raw = np.array(r.mi.render(r.scene, integrator=without, seed=0, spp=16))
        missed[k] = int((raw[..., 3] < 1.0).sum())
        # elsewhere the same samples: only those pixels change
        d = np.abs(raw - r.last.raw).max(axis=-1)
        assert (d > 0).sum() == missed[k]
    assert sum(missed.values()) >= 3, missed
