"""The shadow terminator offset of ``studio_direct`` (``render.shadow_terminator``).

Shadow rays leave from Hanika's point ``p' = p - sum_i b_i min(0, (p - p_i) . n_i) n_i``
(:func:`harness.render.integrator.shadow_origin`): tested on single triangles against that
formula, and on a coarse, smooth-shaded sphere lit by one light, where the flat triangles'
own shadows (jagged dark triangles on the lit side) must be gone with the offset and there
without it.
"""

from __future__ import annotations

import numpy as np
import pytest

from harness.render.integrator import shadow_origin
from harness.render.mitsuba_backend import MitsubaRenderer, single_part
from harness.render.scene import SceneSpec, camera_path
from harness.render.variant import init_mitsuba


@pytest.fixture(scope="module")
def mi():
    module, choice = init_mitsuba(None)
    if choice.variant.startswith("scalar"):
        pytest.skip(f"studio_direct runs on the JIT variants only ({choice.reason})")
    return module


def _soa(a):
    """``(N,3)`` rows as the ``(3,N)`` float32 array Dr.Jit's 3-vectors are built from."""
    return np.ascontiguousarray(np.asarray(a, dtype=np.float32).T)


def _triangle_scene(mi, normals):
    """One triangle in the plane z = 0 (geometric normal +z) with the given vertex
    normals."""
    import drjit as dr

    P = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]], dtype=np.float32)
    mesh = mi.Mesh("tri", 3, 1, has_vertex_normals=True)
    params = mi.traverse(mesh)
    params["vertex_positions"] = dr.ravel(mi.Point3f(_soa(P)))
    params["vertex_normals"] = dr.ravel(mi.Normal3f(_soa(np.asarray(normals))))
    params["faces"] = dr.ravel(mi.Vector3u(np.array([[0], [1], [2]], dtype=np.uint32)))
    params.update()
    return mi.load_dict({"type": "scene", "tri": mesh})


def _origins(mi, scene, points, from_above):
    """``(p, p')`` where rays along z (down from above, or up from below) hit ``points``."""
    pts = np.asarray(points, dtype=np.float64)
    z0 = 1.0 if from_above else -1.0
    o = pts.copy()
    o[:, 2] = z0
    d = np.zeros_like(o)
    d[:, 2] = -z0
    ray = mi.Ray3f(mi.Point3f(_soa(o)), mi.Vector3f(_soa(d)))
    si = scene.ray_intersect(ray)
    assert np.all(np.array(si.is_valid()))
    out = shadow_origin(mi, si, ray.d, si.is_valid())
    return np.array(si.p, dtype=np.float64).T, np.array(out, dtype=np.float64).T


def _expected(p, corners, normals):
    """The formula, in float64."""
    a, b, c = corners
    e1, e2, ep = b - a, c - a, p - a
    d11, d12, d22 = e1 @ e1, e1 @ e2, e2 @ e2
    b1 = (d22 * (ep @ e1) - d12 * (ep @ e2)) / (d11 * d22 - d12 * d12)
    b2 = (d11 * (ep @ e2) - d12 * (ep @ e1)) / (d11 * d22 - d12 * d12)
    bary = (1.0 - b1 - b2, b1, b2)
    out = p.copy()
    for bk, q, n in zip(bary, corners, normals, strict=True):
        out -= bk * min(0.0, float((p - q) @ n)) * n
    return out


POINTS = [[0.2, 0.2, 0.0], [0.6, 0.1, 0.0], [0.1, 0.7, 0.0], [0.33, 0.33, 0.0]]


def test_flat_normals_move_nothing(mi):
    scene = _triangle_scene(mi, [[0, 0, 1]] * 3)
    for above in (True, False):
        p, q = _origins(mi, scene, POINTS, above)
        np.testing.assert_array_equal(q, p)


def test_convex_normals_lift_the_point_as_the_formula_says(mi):
    """Vertex normals tilted outward (a bump: the triangle is a chord of a convex
    surface): the point moves up, by the barycentric mean of its lifts onto the vertices'
    tangent planes, and never by more than the triangle's size times the tilt."""
    tilt = 0.4
    normals = np.array([[-tilt, -tilt, 1.0], [tilt, -tilt * 0.5, 1.0], [-tilt * 0.5, tilt, 1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    scene = _triangle_scene(mi, normals)
    corners = np.array([[0.0, 0.0, 0.0], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0]])
    p, q = _origins(mi, scene, POINTS, True)
    for k in range(len(POINTS)):
        want = _expected(p[k], corners, normals)
        np.testing.assert_allclose(q[k], want, atol=2e-6)
        assert q[k, 2] > 1e-3  # lifted off the flat triangle, towards the camera
        assert np.linalg.norm(q[k] - p[k]) < 1.0 * tilt


def test_concave_normals_move_nothing(mi):
    """Normals tilted inward (a dent): the point is above every tangent plane."""
    tilt = 0.4
    normals = np.array([[tilt, tilt, 1.0], [-tilt, tilt * 0.5, 1.0], [tilt * 0.5, -tilt, 1.0]])
    normals /= np.linalg.norm(normals, axis=1, keepdims=True)
    scene = _triangle_scene(mi, normals)
    p, q = _origins(mi, scene, POINTS, True)
    np.testing.assert_array_equal(q, p)


def test_the_point_moves_to_the_side_the_ray_came_from(mi):
    """Seen from behind (a one-layer sheet, e.g. a cape), the same outward normals make
    the sheet concave from the camera's side: nothing moves; a sheet convex towards the
    back (inward normals) is lifted towards the back, never through to the front."""
    tilt = 0.4
    out = np.array([[-tilt, -tilt, 1.0], [tilt, -tilt * 0.5, 1.0], [-tilt * 0.5, tilt, 1.0]])
    out /= np.linalg.norm(out, axis=1, keepdims=True)
    p, q = _origins(mi, _triangle_scene(mi, out), POINTS, False)
    np.testing.assert_array_equal(q, p)
    inward = out * np.array([-1.0, -1.0, 1.0])  # tilted the other way
    p, q = _origins(mi, _triangle_scene(mi, inward), POINTS, False)
    assert np.all(q[:, 2] < -1e-3)  # below the sheet: on the camera's side


# ----------------------------------------------------------------------------- a sphere


def _uv_sphere(n_lon=14, n_lat=8):
    """A coarse unit sphere (smooth normals come from the renderer's vertex normals)."""
    lat = np.linspace(0.0, np.pi, n_lat + 1)[1:-1]
    lon = np.linspace(0.0, 2.0 * np.pi, n_lon, endpoint=False)
    ring = np.stack(
        [
            np.outer(np.sin(lat), np.cos(lon)),
            np.outer(np.cos(lat), np.ones_like(lon)),
            np.outer(np.sin(lat), np.sin(lon)),
        ],
        axis=-1,
    ).reshape(-1, 3)
    V = np.vstack([[0.0, 1.0, 0.0], ring, [0.0, -1.0, 0.0]])
    top, bottom = 0, len(V) - 1
    F = []
    for j in range(n_lon):
        k = (j + 1) % n_lon
        F.append([top, 1 + k, 1 + j])
        for i in range(n_lat - 2):
            a, b = 1 + i * n_lon + j, 1 + i * n_lon + k
            c, d = a + n_lon, b + n_lon
            F += [[a, b, d], [a, d, c]]
        base = 1 + (n_lat - 2) * n_lon
        F.append([bottom, base + j, base + k])
    return V, np.asarray(F, dtype=np.int64)


def _sphere_render(terminator: str):
    V, F = _uv_sphere()
    spec = SceneSpec().replace(
        render={
            "width": 96,
            "height": 96,
            "spp": 64,
            "adaptive_spp": 0,  # one uniform pass: the images compare pixel by pixel
            "denoise": False,
            "background": "transparent",
            "shadow_terminator": terminator,
        },
        light={"fill_intensity": 0.0, "rim_intensity": 0.0, "env_intensity": 0.0},
        ground={"enabled": False},
    )
    r = MitsubaRenderer(spec=spec, parts=[single_part(F, len(V), color=(0.8, 0.8, 0.8))], extent=V)
    assert r.integrator_note.startswith("studio_direct")
    r.set_positions(V)
    r.set_camera(camera_path(V[None], spec.camera, aspect=1.0)[0])
    img = r.render(frame=0)
    return img, r


def _normals_seen(r):
    """World shading normals per pixel (the AOV pass the denoiser would read)."""
    mi = r.mi
    aov = mi.load_dict({"type": "aov", "aovs": "nn:sh_normal"})
    return np.array(mi.render(r.scene, integrator=aov, spp=16, seed=0))[..., :3]


def test_a_coarse_sphere_has_no_jagged_self_shadows():
    """A 14x8 sphere, one light, nothing else in the scene: a convex object cannot shadow
    itself where its surface faces the light, so every pixel whose shading normal faces the
    key (cosine above 0.15: clear of the soft fall-off where the light's sphere sinks below
    the horizon) should get about its Lambert share of light. From the flat triangles
    (``none``), a staircase of triangles there is nearly black (their neighbours block the
    rays; 1.6% of those pixels under a fifth of their share); with the offset, none is."""
    dark = {}
    for terminator in ("none", "offset"):
        img, r = _sphere_render(terminator)
        n = _normals_seen(r)
        cos = n @ r.key_direction()
        covered = img[..., 3] > 0.999
        lit_side = covered & (cos > 0.15)
        # what each pixel gets against its shading normal's cosine, scaled by the pixels
        # that face the light squarely (never shadowed either way)
        ratio = img[..., :3].mean(axis=-1) / np.maximum(cos, 1e-6)
        full = np.median(ratio[covered & (cos > 0.8)])
        dark[terminator] = float(np.mean(ratio[lit_side] < 0.2 * full))
        assert lit_side.sum() > 300
    assert dark["none"] > 0.008, dark  # the artifact this option removes is there
    assert dark["offset"] == 0.0, dark


def test_the_offset_changes_only_the_terminators():
    """Away from the terminator (the pixels that face the key squarely, and those that
    face away from it, which get nothing either way) the two images are the same."""
    a, r = _sphere_render("none")
    b, _ = _sphere_render("offset")
    cos = _normals_seen(r) @ r.key_direction()
    covered = a[..., 3] > 0.999
    np.testing.assert_array_equal(a[..., 3], b[..., 3])
    away = covered & (cos < -0.3)
    np.testing.assert_array_equal(a[away], b[away])
    assert np.all(a[away][:, :3] == 0)
    square = covered & (cos > 0.9)
    assert square.sum() > 50
    np.testing.assert_allclose(a[square], b[square], rtol=0, atol=1e-6)


def test_skipped_rays_change_no_pixel_with_the_offset():
    """The rays ``studio_direct`` does not trace (lights that give nothing there) leave
    the image as it is with the offset too."""
    _, r = _sphere_render("offset")
    mi = r.mi
    images = {}
    for skip in (True, False):
        integrator = r.studio_integrator(skip_dark=skip)
        assert integrator.terminator_offset
        images[skip] = np.array(mi.render(r.scene, integrator=integrator, seed=0, spp=64))
    np.testing.assert_array_equal(images[True], images[False])
    np.testing.assert_array_equal(r.last.raw, images[True].astype(np.float32))


def test_the_backdrop_is_not_lifted_and_need_not_be():
    """The renderer skips the offset on the backdrop (to save its cost): lifting its
    points too gives the same image, bit for bit (its floor is flat and its sweep concave
    towards the camera)."""
    V, F = _uv_sphere()
    spec = SceneSpec().replace(
        render={"width": 64, "height": 64, "spp": 16, "adaptive_spp": 0, "denoise": False}
    )
    r = MitsubaRenderer(spec=spec, parts=[single_part(F, len(V), color=(0.8, 0.8, 0.8))], extent=V)
    r.set_positions(V)
    r.set_camera(camera_path(V[None], spec.camera, aspect=1.0)[0])
    r.render(frame=0)
    img = r.last.raw
    integrator = r.studio_integrator()
    assert [s.id() for s in integrator.unlifted] == ["backdrop"]
    integrator.unlifted = []
    every = np.array(r.mi.render(r.scene, integrator=integrator, seed=0, spp=16))
    np.testing.assert_array_equal(img, every.astype(np.float32))
    assert (img[..., 3] > 0).mean() > 0.99  # the backdrop fills what the sphere does not
