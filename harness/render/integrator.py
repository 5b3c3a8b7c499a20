"""``studio_direct``: direct light of the studio rig, every light sampled at every hit.

Mitsuba's ``path`` and ``volpath`` integrators take one light sample per camera sample and
*choose* which light they sample (in proportion to the lights' sampling weights). In a
studio with a key, a fill, a rim and a sky, that choice is most of the noise: a pixel lit
by the key gets the key's light times 1/0.56 when the key is picked and nothing from it
otherwise. Measured on the Knight frame of ``smear bench --quality`` (512x512, 16 spp,
multijitter): the raw image's noise alone is 29 dB PSNR with the four emitters together,
against 37-48 dB for each of them alone.

This integrator computes the same direct illumination without that choice:

* at the first surface hit, **each** area light is sampled once (its own 2D sample, so the
  sampler stratifies every light's soft shadow over the pixel's samples) with a shadow ray;
* the **sky** (the environment emitter) is sampled through the BSDF (a cosine-weighted
  direction for the diffuse clay and glTF materials, the best match to a smooth sky) with a
  shadow ray toward it.

**The lights are not in the scene it traces.** Their spheres live in a scene of their own
(:attr:`StudioDirect.lights`, set by the renderer), so they are sampled but never hit: a
light casts no shadow of another light (with the spheres among the occluders, the rim's
sphere cast a soft shadow of the key over the backdrop behind the subject, 23% of the
key's samples there) and does not hide the sky behind it. This is what ``volpath`` computes
with the spheres in its scene, since their ``null`` BSDF lets its rays through; it is the
reference of the tests and of ``smear bench --quality``. Without the two Embree user
shapes in the traced scene, a 16-spp Knight frame also renders in 1.15 s against 1.41 s
(one-off timing, 2026-12-24).

Two things keep the rays to those that can change the pixel, without changing it:

* a light's shadow ray is traced only where its unshadowed contribution (BSDF x cosine x
  the light's weight) is not zero, and the sky's only where the sky is not black in the
  sampled direction (it is black below the horizon): elsewhere the ray's answer is
  multiplied by zero. The image is bit-identical to tracing every ray (tested with
  ``skip_dark = false``);
* camera rays are traced as *coherent* (Embree's mode for rays of neighbouring pixels, as
  Mitsuba's ``path`` does for its first bounce).

**The shadow terminator.** A mesh shaded with interpolated vertex normals is lit as the
smooth surface those normals describe, but its shadow rays leave the flat triangles: near
the terminator, where a triangle turns away from a light its shading normal still faces,
the neighbouring triangles block the ray, and dark, jagged triangles appear in light that
should fall off smoothly (on the Knight's low-poly helmet, on the dents of the thrown
object at 1024 px). With ``terminator_offset`` (the default, ``render.shadow_terminator =
"offset"``) the shadow rays start from the point the vertex normals imply instead:
Hanika's construction ("Hacking the shadow terminator", Ray Tracing Gems II, 2021), which
Cycles calls its geometry offset. With ``p_i``, ``n_i`` the hit triangle's vertices and
normals and ``b_i`` the hit's barycentric coordinates,

    p' = p - sum_i b_i min(0, (p - p_i) . n_i) n_i,

the barycentric mean of ``p`` lifted onto each vertex's tangent plane where it lies below
it. It moves nothing on flat or concave parts (``p`` above every tangent plane) and at
most a fraction of a triangle on convex ones, always towards the side the camera ray came
from (the normals are turned to that side first: on a thin, one-layer sheet such as a cape
seen from behind, lifting towards the other side would let the light through). Only the
shadow rays move, and only those that leave *below* the flat triangle (towards its back,
seen from the camera's side), which its own surface would block; a ray that leaves above
it can be blocked by nothing of a convex surface around it and starts from the triangle
itself (where the surface is not convex, as on a smeared, self-intersecting frame, that
keeps the lifted point from reaching into other geometry: on the regression suite's
noisy Knight frame, lifting every ray turned a lit strip of the shield black). The
shading point, its normals and the light samples stay. The image then differs from
``volpath``'s where a terminator crosses coarse triangles: 1.1% of the pixels of the
Knight frame of ``smear bench --quality`` (default preset) by more than 2 8-bit levels,
0.45% by more than 8 (one-off script, 2026-12-24); ``shadow_terminator = "none"`` gives
the exact integral. The backdrop (flat, and concave towards the camera), where the offset
moves nothing, is left out of it (:attr:`StudioDirect.unlifted`), and the lifted point is
computed only for the hits where some shadow ray needs it: lifting every hit cost 18-27%
of the Knight frame's render time, this nothing measurable (16 spp, min / median of five
renders alternated with the exact terminator's, twice: 1.22 / 1.36 s against 1.20 / 1.43
s, and 1.47 / 1.58 s against 1.37 / 1.69 s; then 1.24 / 1.36 s against 1.19 / 1.34 s,
and on the thrown object at 320x320 0.49 / 0.51 s against 0.50 / 0.62 s).

**The backdrop's shadows.** Most of the picture is backdrop, and a shadow ray that starts
on it, or the sky's ray that crosses the studio to the wall, spends most of its time in the
backdrop's own triangles. The sweep bounds a convex region (its floor and wall extended
without end; :func:`harness.render.studio.profile_half_planes`), so for a point inside it:

* a light's shadow ray, when the light's whole sphere is inside too, cannot meet the
  backdrop (a segment between two points of a convex region stays in it) and is traced in
  a scene of the subject alone (:attr:`StudioDirect.occluders`, whose meshes the renderer
  moves with the subject's);
* the sky's ray is traced there too, and leaves through the backdrop where the sweep's
  half-planes say so (:class:`SweepOcclusion`: the edge of the smallest exit distance,
  then the backdrop's width, height and front); the half-planes are the mesh's own
  profile, so this is the mesh's answer up to float rounding.

Points outside the sweep (within a tolerance: the backdrop's own points are inside) and
lights not wholly inside it keep the whole scene. On the Knight frame of ``smear bench
--quality`` the image differs from tracing every ray in the whole scene in 75 of
262,144 pixels by more than 1e-6 and in one by more than 1e-3 (linear), and renders in
1.02 s against 1.37 s (16 spp, min of five alternated renders, one-off script,
2026-12-24); ``render.split_shadows = false`` traces every ray in the whole scene.

**Cracks.** Embree's ray-triangle test is not watertight: now and then a camera ray
passes exactly through the edge shared by two of the backdrop's triangles and meets
nothing (in the demo's 12-view turntable of the thrown object at 320x320, 16 spp, four
samples in three views; one in the Knight frame of ``smear bench --quality``), which left
a pixel at 15/16 coverage, a speck of the background in the floor. With a backdrop, a
camera ray that meets nothing is traced again from a hair's breadth aside (``1e-4`` of
the subject's radius along the rig's side and up axes); a ray that really leaves the
studio leaves again. Only the hits are computed twice (Embree's preliminary
intersection; the surface interaction once), so the cost is not measurable (16 spp,
min / median of seven renders alternated with ``fill_cracks = false``: 1.03 / 1.18 s
against 1.03 / 1.24 s, one-off script, 2026-12-24).

With ``terminator_offset`` off, both estimators are unbiased for the same integral as
``volpath`` with ``max_depth = 2`` and hidden emitters, so converged renders agree
(tested; 52 dB between 512-spp ``studio_direct`` and 4096-spp ``volpath`` on a 128x128
Knight frame, one-off script).

It is chosen by :class:`harness.render.mitsuba_backend.MitsubaRenderer` for direct light
(``max_depth = 2``) on the JIT variants when every part is opaque; see
:func:`studio_integrator_reason`. Interreflections (``max_depth >= 3``), see-through parts
(``mask`` BSDFs) and ``scalar_rgb`` (where a Python integrator runs once per sample) use
Mitsuba's ``volpath``, with the light spheres in the scene.
"""

from __future__ import annotations

from typing import Any

NAME = "studio_direct"
#: Mitsuba's integrator for what ``studio_direct`` does not do (its rays pass through the
#: lights' ``null`` spheres, so the light is the same).
FALLBACK = "volpath"
_REGISTERED: set[str] = set()


def studio_integrator_reason(*, variant: str, max_depth: int, opaque: bool) -> tuple[bool, str]:
    """``(use studio_direct, why)`` for a scene."""
    if max_depth != 2:
        return False, f"{FALLBACK} (max_depth = {max_depth}: interreflections)"
    if not opaque:
        return False, f"{FALLBACK} (a see-through part needs its null interactions)"
    if variant.startswith("scalar"):
        return False, f"{FALLBACK} (scalar variant: a Python integrator would run once per sample)"
    return True, f"{NAME} (direct light, every light sampled at every hit)"


def register(mi: Any) -> None:
    """Register ``studio_direct`` with the current Mitsuba variant (once per variant)."""
    variant = str(mi.variant())
    if variant in _REGISTERED:
        return
    import drjit as dr

    class StudioDirect(mi.SamplingIntegrator):
        def __init__(self, props: Any) -> None:
            super().__init__(props)
            self.hide_emitters = bool(props.get("hide_emitters", True))
            self.skip_dark = bool(props.get("skip_dark", True))
            self.terminator_offset = bool(props.get("terminator_offset", True))
            self.fill_cracks = bool(props.get("fill_cracks", True))
            #: Shapes whose shadow rays the offset would not move, skipped (its cost is
            #: per hit): the backdrop, flat or concave towards the camera (set by the
            #: renderer; tested to change no pixel).
            self.unlifted: list[Any] = []
            #: The area lights to sample (emitters of another scene, whose shapes the
            #: traced scene does not hold); ``None``: the traced scene's own.
            self.lights: list[Any] | None = None
            #: The sweep the subject stands in (:class:`SweepOcclusion`; set by the
            #: renderer, ``None`` without one), and a scene of the subject alone, where
            #: shadow rays from inside the sweep are traced (``None``: every ray in the
            #: traced scene).
            self.backdrop: SweepOcclusion | None = None
            self.occluders: Any = None
            #: Return the first hit's albedo and shading normal as six AOVs (the
            #: denoiser's guides, for :func:`harness.render.adaptive.sample_pass`; never
            #: with :func:`mitsuba.render`, whose film has no channels for them).
            self.guides = False

        def sample(
            self, scene: Any, sampler: Any, ray: Any, medium: Any = None, active: Any = True
        ) -> tuple[Any, Any, list[Any]]:
            pi = scene.ray_intersect_preliminary(ray, coherent=mi.Bool(True), active=active)
            hit_ray = ray
            sweep = self.backdrop
            if sweep is not None and self.fill_cracks:
                # a camera ray that slipped between two of the backdrop's triangles (the
                # module notes: cracks) is traced again from a hair's breadth aside
                crack = active & ~pi.is_valid()
                aside = mi.Ray3f(ray)
                aside.o = ray.o + sweep.nudge
                again = scene.ray_intersect_preliminary(
                    aside, coherent=mi.Bool(False), active=crack
                )
                fill = crack & again.is_valid()
                pi = dr.select(fill, again, pi)
                hit_ray = mi.Ray3f(ray)
                hit_ray.o = dr.select(fill, aside.o, ray.o)
            si = pi.compute_surface_interaction(hit_ray, mi.RayFlags.All, active)
            valid = active & si.is_valid()
            bsdf = si.bsdf(ray)
            ctx = mi.BSDFContext()
            L = mi.Color3f(0.0)
            lights = self.lights
            if lights is None:
                lights = [em for em in scene.emitters() if not em.is_environment()]
            env = scene.environment()
            # every sample first, then the shadow rays: (contribution, rays to trace,
            # direction, the ray from the triangle's point)
            rays: list[tuple[Any, Any, Any, Any]] = []
            for em in lights:  # traced once per render: a few lights
                ds, weight = em.sample_direction(si, sampler.next_2d(valid), valid)
                ok = valid & (ds.pdf > 0.0)
                c = bsdf.eval(ctx, si, si.to_local(ds.d), ok) * weight  # BSDF x cosine
                if self.skip_dark:
                    ok &= dr.max(c) > 0.0
                rays.append((c, ok, ds.d, lambda it, p=ds.p: it.spawn_ray_to(p)))
            if env is not None:
                bs, bsdf_weight = bsdf.sample(
                    ctx, si, sampler.next_1d(valid), sampler.next_2d(valid), valid
                )
                d = si.to_world(bs.wo)
                ok = valid & (bs.pdf > 0.0)
                toward = dr.zeros(mi.SurfaceInteraction3f)
                toward.wi = -d
                c = bsdf_weight * env.eval(toward, ok)
                if self.skip_dark:
                    ok &= dr.max(c) > 0.0
                rays.append((c, ok, d, lambda it, d=d: it.spawn_ray(d)))
            # where the shadow rays start (the module notes: the shadow terminator): from
            # the lifted point where a ray leaves below the flat triangle, seen from the
            # camera's side (above it, nothing of a convex surface around it can block
            # the ray); the lifted point is computed only where some ray needs it
            below = [mi.Bool(False)] * len(rays)
            lifted = None
            if self.terminator_offset and rays:
                up = si.n * camera_side(si, ray.d)
                need = mi.Bool(valid)  # a copy: &= would change valid itself
                for shape in self.unlifted:  # a few shapes
                    need = need & (si.shape != mi.ShapePtr(shape))
                below = [need & ok & (dr.dot(up, d) < 0.0) for _, ok, d, _ in rays]
                any_below = below[0]
                for b in below[1:]:
                    any_below = any_below | b
                lifted = shadow_origin(mi, si, ray.d, any_below)  # a point
            # which scene a shadow ray is traced in (the module notes: the backdrop's
            # shadows): the subject's alone, with the backdrop's part analytic, for the
            # hits inside the sweep; the whole scene elsewhere
            split = sweep if self.occluders is not None else None
            inside = split.inside(si.p, valid) if split is not None else None
            for k, ((c, ok, _, spawn), lift) in enumerate(zip(rays, below, strict=True)):
                it = si if lifted is None else _interaction(mi, si, dr.select(lift, lifted, si.p))
                shadow = spawn(it)
                sky = k >= len(lights)
                if inside is not None and (sky or split.light_inside[k]):
                    near, far = ok & inside, ok & ~inside
                    blocked = self.occluders.ray_test(shadow, near) | scene.ray_test(shadow, far)
                    if sky:  # the sky's ray can leave through the backdrop
                        blocked |= split.blocks(shadow, near)
                else:
                    blocked = scene.ray_test(shadow, ok)
                L += dr.select(ok & ~blocked, c, 0.0)
            if env is not None and not self.hide_emitters:
                miss = active & ~si.is_valid()
                seen = dr.zeros(mi.SurfaceInteraction3f)
                seen.wi = -ray.d
                L += dr.select(miss, env.eval(seen, miss), 0.0)
                # the sky is seen: every pixel is covered (as with ``path``)
                valid = mi.Bool(active)
            aovs: list[Any] = []
            if self.guides:  # what Mitsuba's ``aov`` integrator gives as albedo, sh_normal
                hit = active & si.is_valid()
                albedo = dr.select(hit, bsdf.eval_diffuse_reflectance(si, hit), 0.0)
                normal = dr.select(hit, si.sh_frame.n, 0.0)
                aovs = [albedo[0], albedo[1], albedo[2], normal[0], normal[1], normal[2]]
            return L, valid, aovs

        def to_string(self) -> str:
            n = "scene" if self.lights is None else len(self.lights)
            return (
                f"StudioDirect[hide_emitters={self.hide_emitters}, "
                f"skip_dark={self.skip_dark}, terminator_offset={self.terminator_offset}, "
                f"fill_cracks={self.fill_cracks}, "
                f"lights={n}]"
            )

    mi.register_integrator(NAME, lambda props: StudioDirect(props))
    _REGISTERED.add(variant)


class SweepOcclusion:
    """The sweep as the studio integrator's shadow rays see it: half-planes of its profile
    in the rig frame (:func:`harness.render.studio.profile_half_planes`), its extent, and
    which lights lie inside it.

    The values are Dr.Jit *opaque* variables, parameters of the compiled kernel rather than
    constants in it: a turntable turns the rig at every view, and the kernel compiled for
    the first view serves them all. The renderer calls :meth:`set` whenever the rig turns;
    every integrator it wired holds this same object.
    """

    def __init__(self, mi: Any) -> None:
        self.mi = mi
        self.light_inside: list[bool] = []
        self._edges: list[tuple[Any, Any, Any]] = []

    def set(
        self,
        *,
        origin: Any,
        axes: tuple[Any, Any, Any],
        half_planes: Any,
        half_width: float,
        height: float,
        front: float,
        tol: float,
    ) -> None:
        """Rig ``origin`` and ``axes`` ``(h, side, up)`` (world), ``half_planes`` ``(m, 3)``
        rows ``(n_s, n_y, c)``, the sweep's lateral half width, height and front depth,
        and the distance ``tol`` within which a point counts as inside. (Which lights lie
        wholly inside, :attr:`light_inside`, the renderer sets on its own: they move
        without the sweep.)"""
        import drjit as dr
        import numpy as np

        mi = self.mi

        def scalar(v: float) -> Any:
            return dr.opaque(mi.Float, float(v))

        def vector(v: Any) -> Any:
            return mi.Vector3f(*(scalar(x) for x in v))

        self.origin = vector(origin)
        self.h, self.side, self.up = (vector(a) for a in axes)
        self._edges = [(scalar(a), scalar(b), scalar(c)) for a, b, c in half_planes]
        self.half_width, self.height, self.front = scalar(half_width), scalar(height), scalar(front)
        self.tol = scalar(tol)
        # where a camera ray that slipped through a crack starts again (tol along the
        # rig's side and up: off the edge it crossed, at the same point of the picture)
        self.nudge = vector(tol * (np.asarray(axes[1]) + np.asarray(axes[2])))

    def _rig(self, v: Any) -> tuple[Any, Any, Any]:
        import drjit as dr

        return dr.dot(v, self.h), dr.dot(v, self.side), dr.dot(v, self.up)

    def inside(self, p: Any, active: Any) -> Any:
        """Where the points ``p`` are inside the sweep (within ``tol``): a ``Bool``."""
        qs, _, qy = self._rig(p - self.origin)
        out = active
        for ns, ny, c in self._edges:  # a few dozen half-planes
            out = out & (ns * qs + ny * qy <= c + self.tol)  # not &=: active is not copied
        return out

    def blocks(self, ray: Any, active: Any) -> Any:
        """Where the rays, from points inside, leave the sweep through the backdrop before
        their ``maxt``: the edge of the smallest exit distance, if the exit point lies
        within the backdrop's width, height and front."""
        import drjit as dr

        qs, ql, qy = self._rig(ray.o - self.origin)
        ds, dl, dy = self._rig(ray.d)
        t = self.mi.Float(dr.inf)
        for ns, ny, c in self._edges:
            den = ns * ds + ny * dy
            t = dr.select(den > 0.0, dr.minimum(t, (c - ns * qs - ny * qy) / den), t)
        hit = active & (t < ray.maxt)
        hit &= dr.abs(ql + t * dl) <= self.half_width
        hit &= (qy + t * dy <= self.height) & (qs + t * ds <= self.front)
        return hit


def camera_side(si: Any, ray_d: Any) -> Any:
    """``+1`` where the camera rays ``ray_d`` hit the front of the geometric normal
    ``si.n``, ``-1`` where they hit its back: the sign that turns normals to the camera's
    side."""
    import drjit as dr

    return dr.select(dr.dot(si.n, ray_d) > 0.0, -1.0, 1.0)


def shadow_origin(mi: Any, si: Any, ray_d: Any, active: Any) -> Any:
    """Where the shadow rays of the hits ``si`` start: the point ``p'`` of the module notes
    (a ``Point3f``). ``ray_d``: the camera rays' directions. Hits of shapes that are not
    meshes with vertex normals, and inactive lanes, keep ``p``."""
    import drjit as dr

    mesh = mi.MeshPtr(si.shape)
    on = active & si.shape.is_mesh()
    on &= mesh.has_vertex_normals()
    f = mesh.face_indices(si.prim_index, on)
    q = [mesh.vertex_position(f[k], on) for k in range(3)]
    n = [mesh.vertex_normal(f[k], on) for k in range(3)]
    p = si.p
    # barycentric coordinates of p in the triangle (0 for a degenerate one: p stays)
    e1, e2, ep = q[1] - q[0], q[2] - q[0], p - q[0]
    d11, d12, d22 = dr.dot(e1, e1), dr.dot(e1, e2), dr.dot(e2, e2)
    dp1, dp2 = dr.dot(ep, e1), dr.dot(ep, e2)
    den = d11 * d22 - d12 * d12
    inv = dr.select(den > 0.0, dr.rcp(den), 0.0)
    b1 = (d22 * dp1 - d12 * dp2) * inv
    b2 = (d11 * dp2 - d12 * dp1) * inv
    b = [1.0 - b1 - b2, b1, b2]
    side = camera_side(si, ray_d)  # the normals turned to the camera's side
    lift = mi.Vector3f(0.0)
    for k in range(3):
        nk = n[k] * side
        lift -= b[k] * dr.minimum(dr.dot(p - q[k], nk), 0.0) * nk
    return dr.select(on & (den > 0.0), p + lift, p)


def _interaction(mi: Any, si: Any, p: Any) -> Any:
    """An ``Interaction3f`` at ``p`` with ``si``'s geometric normal, distance, time and
    wavelengths (what Mitsuba's ``spawn_ray`` and ``spawn_ray_to`` use)."""
    import drjit as dr

    out = dr.zeros(mi.Interaction3f)
    out.p = p
    out.n = si.n
    out.t = si.t
    out.time = si.time
    out.wavelengths = si.wavelengths
    return out
