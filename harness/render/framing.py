"""Exact perspective framing of a point set (pure numpy).

A pinhole camera with vertical field of view ``fov`` on a film of aspect ``width/height``
has half-angles ``hy = fov/2`` and ``hx`` with ``tan(hx) = tan(hy) * aspect``. A point at
camera coordinates ``(x, y, z)`` (``z`` the depth along the view axis) is in the frame
when ``|x| <= tan(hx) z`` and ``|y| <= tan(hy) z``.

For a fixed orientation (right ``r``, up ``u``, forward ``f``) and a target fill
``fill`` (fraction of the half-frame), write ``tx = tan(hx) fill``, ``ty = tan(hy) fill``
and, for the points ``p`` with ``px = p·r``, ``py = p·u``, ``pz = p·f``::

    R = max(px - tx pz)     L = max(-px - tx pz)
    U = max(py - ty pz)     D = max(-py - ty pz)

These are the offsets of the four tightest planes of slope ``tx``/``ty`` that touch the
points. The camera at ``cx r + cy u + cz f`` with::

    cx = (R - L) / 2        cy = (U - D) / 2
    cz = min(-(R + L) / (2 tx), -(U + D) / (2 ty))

is the closest camera whose shrunken frustum (``fill``) contains every point, centered
between the touching planes on both axes. On the binding axis (the one giving the
``min``), the projected extent spans exactly ``[-fill, +fill]`` of the half-frame; on the
other axis the points fit with equal slack on both sides of the frame at the slope
``tx`` (``ty``), and the projected extent stays strictly inside ``fill``.

No iteration is needed: one pass of four max-reductions over the points.
"""

from __future__ import annotations

import math

import numpy as np
from numpy.typing import ArrayLike, NDArray

from harness.render.scene import CameraPose, CameraSpec, up_vector, view_direction

FloatArray = NDArray[np.float64]

__all__ = [
    "fit_camera",
    "fit_camera_spec",
    "follow_cameras",
    "orbit_cameras",
    "projected_fill",
]

#: Smallest camera-to-point depth, relative to the largest point magnitude (degenerate
#: inputs: a single point, all points identical, or points inside one point's view cone).
_NEAR_REL = 1e-9


# ----------------------------------------------------------------------------- helpers


def _as_points(points: ArrayLike, *, what: str = "points") -> FloatArray:
    """``points`` ``(..., 3)`` as a finite float64 array ``(N, 3)``, N >= 1."""
    P = np.asarray(points, dtype=np.float64)
    if P.ndim < 1 or P.shape[-1] != 3:
        raise ValueError(f"{what} must have shape (..., 3), got {P.shape}")
    P = P.reshape(-1, 3)
    if P.shape[0] == 0:
        raise ValueError(f"{what} is empty: nothing to frame")
    if not np.isfinite(P).all():
        bad = int(np.count_nonzero(~np.isfinite(P).all(axis=1)))
        raise ValueError(
            f"{what} contain non-finite values (NaN or inf): {bad} of {P.shape[0]} points"
        )
    return P


def _as_frames(frames: ArrayLike) -> FloatArray:
    """``frames`` as a finite float64 array ``(T, n, 3)``, T, n >= 1."""
    X = np.asarray(frames, dtype=np.float64)
    if X.ndim != 3 or X.shape[2] != 3:
        raise ValueError(f"frames must have shape (T, n, 3), got {X.shape}")
    _as_points(X, what="frames")  # emptiness and finiteness
    return X


def _check_optics(fov: float, aspect: float, fill: float) -> tuple[float, float]:
    """``(tx, ty)``: the tangents of the half-angles scaled by ``fill``."""
    if not (0.0 < fov < 180.0):
        raise ValueError(f"fov must be in (0, 180) degrees, got {fov}")
    if not (math.isfinite(aspect) and aspect > 0.0):
        raise ValueError(f"aspect must be a positive number, got {aspect}")
    if not (0.0 < fill <= 10.0):
        raise ValueError(f"fill must be in (0, 10] (> 1 crops into the subject), got {fill}")
    ty = math.tan(math.radians(fov) / 2.0)
    return ty * aspect * fill, ty * fill


def camera_basis(direction: ArrayLike, up: ArrayLike) -> FloatArray:
    """Rows ``(r, u, f)``: right, true up and forward of a camera looking along
    ``-direction``, shape ``(3, 3)``."""
    d = np.asarray(direction, dtype=np.float64).reshape(-1)
    w = np.asarray(up, dtype=np.float64).reshape(-1)
    if d.shape != (3,) or w.shape != (3,):
        raise ValueError(f"direction and up must be 3-vectors, got {d.shape} and {w.shape}")
    if not (np.isfinite(d).all() and np.isfinite(w).all()):
        raise ValueError("direction and up must be finite")
    nd = float(np.linalg.norm(d))
    if nd == 0.0:
        raise ValueError("direction must be non-zero")
    f = -d / nd
    r = np.cross(f, w)
    nr = float(np.linalg.norm(r))
    if nr <= 1e-12 * float(np.linalg.norm(w)):
        raise ValueError(
            f"up {tuple(w.tolist())} is parallel to the view direction {tuple(d.tolist())}"
        )
    r /= nr
    u = np.cross(r, f)
    return np.stack([r, u, f])


def _near(P: FloatArray) -> float:
    """Smallest allowed camera-to-point depth for the points ``P`` ``(N, 3)``."""
    mag = float(np.abs(P).max())
    return _NEAR_REL * (mag if mag > 0.0 else 1.0)


def _solve(
    Q: FloatArray, tx: float, ty: float, near: float
) -> tuple[FloatArray, FloatArray, FloatArray]:
    """Camera coordinates ``(cx, cy, cz)`` of the closest fitting camera.

    Parameters
    ----------
    Q : ndarray, shape (..., m, 3)
        Points in camera axes (``p·r``, ``p·u``, ``p·f``); the reductions run over
        axis ``-2``.
    tx, ty : float
        Half-frame tangents times the fill.
    near : float
        Smallest allowed depth of any point in front of the camera.

    Returns
    -------
    cx, cy, cz : ndarray, shape (...)
    """
    px, py, pz = Q[..., 0], Q[..., 1], Q[..., 2]
    R = (px - tx * pz).max(axis=-1)
    L = (-px - tx * pz).max(axis=-1)
    U = (py - ty * pz).max(axis=-1)
    D = (-py - ty * pz).max(axis=-1)
    cz = np.minimum(-(R + L) / (2.0 * tx), -(U + D) / (2.0 * ty))
    # Degenerate sets (one point, or all points inside one point's view cone) put the
    # camera on a point; backing off keeps every point inside and stays centered.
    cz = np.minimum(cz, pz.min(axis=-1) - near)
    return (R - L) / 2.0, (U - D) / 2.0, cz


def _pose(
    B: FloatArray, cx: float, cy: float, cz: float, distance: float, fov: float
) -> CameraPose:
    origin = cx * B[0] + cy * B[1] + cz * B[2]
    target = origin + distance * B[2]
    return CameraPose(
        origin=(float(origin[0]), float(origin[1]), float(origin[2])),
        target=(float(target[0]), float(target[1]), float(target[2])),
        up=(float(B[1, 0]), float(B[1, 1]), float(B[1, 2])),
        fov=float(fov),
    )


def _fill_of(spec: CameraSpec) -> float:
    """``1 / margin``: below 1 leaves room around the subject, above 1 crops into it."""
    if not spec.margin >= 0.1:
        raise ValueError(f"camera margin must be >= 0.1, got {spec.margin}")
    return 1.0 / spec.margin


# ----------------------------------------------------------------------------- public


def fit_camera(
    points: ArrayLike,
    *,
    direction: ArrayLike,
    up: ArrayLike,
    fov: float,
    aspect: float,
    fill: float,
) -> CameraPose:
    """The closest camera of a given orientation that frames ``points`` exactly.

    Parameters
    ----------
    points : array_like, shape (N, 3) or (T, n, 3)
        The points to frame (flattened); must be finite.
    direction : array_like, shape (3,)
        Vector from the subject to the camera (the camera looks along ``-direction``);
        normalized here.
    up : array_like, shape (3,)
        Up axis; orthonormalized against the view direction
        (``right = normalize(forward × up)``, ``true_up = right × forward``).
    fov : float
        Vertical field of view, degrees, in (0, 180).
    aspect : float
        Film aspect ``width / height``.
    fill : float
        In (0, 1]: the fraction of the half-frame the points reach on the binding axis.

    Returns
    -------
    CameraPose
        Every point lies inside the frustum; the projection is centered and spans
        ``[-fill, +fill]`` of the half-width or half-height, whichever binds.
        ``target`` lies on the optical axis at the depth of the points' mean;
        ``up`` is the orthonormalized true up.

    Raises
    ------
    ValueError
        Non-finite or empty points, ``up`` parallel to ``direction``, or ``fov``,
        ``aspect`` or ``fill`` out of range.

    Notes
    -----
    For degenerate inputs (a single point, all points identical) the camera backs off to
    a tiny positive depth, ``1e-9`` times the largest point coordinate.
    """
    P = _as_points(points)
    tx, ty = _check_optics(fov, aspect, fill)
    B = camera_basis(direction, up)
    Q = P @ B.T
    cx, cy, cz = _solve(Q, tx, ty, _near(P))
    distance = max(float(Q[:, 2].mean() - cz), _near(P))
    return _pose(B, float(cx), float(cy), float(cz), distance, fov)


def projected_fill(points: ArrayLike, pose: CameraPose, *, aspect: float) -> tuple[float, float]:
    """How much of the frame the projected ``points`` span, measured from its center.

    Parameters
    ----------
    points : array_like, shape (N, 3) or (T, n, 3)
        The points (flattened); must be finite.
    pose : CameraPose
        The camera (look-at ``origin -> target`` with ``up``, vertical fov).
    aspect : float
        Film aspect ``width / height``.

    Returns
    -------
    fill_x, fill_y : float
        ``max |x/z| / tan(hx)`` and ``max |y/z| / tan(hy)`` over the points: 1 means a
        point touches the frame edge, above 1 a point is outside. Both are ``inf`` when a
        point is at or behind the camera plane.
    """
    P = _as_points(points)
    _, ty = _check_optics(pose.fov, aspect, 1.0)
    tx = ty * aspect
    o = np.asarray(pose.origin, dtype=np.float64)
    B = camera_basis(o - np.asarray(pose.target, dtype=np.float64), pose.up)
    Q = (P - o) @ B.T
    z = Q[:, 2]
    if not (z > 0.0).all():
        return math.inf, math.inf
    fx = float(np.abs(Q[:, 0] / z).max()) / tx
    fy = float(np.abs(Q[:, 1] / z).max()) / ty
    return fx, fy


def fit_camera_spec(
    points: ArrayLike, spec: CameraSpec, *, aspect: float, azimuth: float | None = None
) -> CameraPose:
    """:func:`fit_camera` at the angles of ``spec``, filling ``1 / spec.margin``.

    Parameters
    ----------
    points : array_like, shape (N, 3) or (T, n, 3)
        The points to frame.
    spec : CameraSpec
        Azimuth, elevation, vertical fov, margin (>= 1) and up axis.
    aspect : float
        Film aspect ``width / height``.
    azimuth : float, optional
        Overrides ``spec.azimuth`` (degrees).

    Returns
    -------
    CameraPose
    """
    az = spec.azimuth if azimuth is None else azimuth
    return fit_camera(
        points,
        direction=view_direction(az, spec.elevation, spec.up),
        up=up_vector(spec.up),
        fov=spec.fov,
        aspect=aspect,
        fill=_fill_of(spec),
    )


def follow_cameras(frames: ArrayLike, spec: CameraSpec, *, aspect: float) -> list[CameraPose]:
    """One camera per frame, tracking the subject at a constant distance.

    All cameras share the orientation of ``spec``. Each frame is centered as in
    :func:`fit_camera` (``cx_t``, ``cy_t`` do not depend on the distance); the depth of
    each frame's vertex centroid is the same ``b`` for all frames, the largest any frame
    needs, so a rigidly moving subject keeps its on-screen size and the frame needing the
    most room fills ``1 / spec.margin``.

    Parameters
    ----------
    frames : array_like, shape (T, n, 3)
        Vertex positions per frame; must be finite.
    spec : CameraSpec
        Angles, fov, margin (>= 1) and up axis.
    aspect : float
        Film aspect ``width / height``.

    Returns
    -------
    list of CameraPose, length T
        ``target`` is on the optical axis at the depth of the frame's centroid.
    """
    X = _as_frames(frames)
    fill = _fill_of(spec)
    tx, ty = _check_optics(spec.fov, aspect, fill)
    B = camera_basis(view_direction(spec.azimuth, spec.elevation, spec.up), up_vector(spec.up))
    Q = X @ B.T  # (T, n, 3)
    cx, cy, cz = _solve(Q, tx, ty, _near(X.reshape(-1, 3)))
    depth = Q[..., 2].mean(axis=1)  # centroid · f, (T,)
    b = max(float((depth - cz).max()), _near(X.reshape(-1, 3)))
    cz = depth - b
    return [
        _pose(B, float(cx[t]), float(cy[t]), float(cz[t]), b, spec.fov) for t in range(X.shape[0])
    ]


def orbit_cameras(
    V: ArrayLike, spec: CameraSpec, n_views: int, *, aspect: float
) -> list[CameraPose]:
    """A turntable of ``n_views`` cameras at one common distance.

    View ``k`` is at azimuth ``spec.azimuth + 360 k / n_views`` (elevation, fov and up
    from ``spec``) and centered as in :func:`fit_camera`. The depth of the bounding-box
    center is the same ``b`` in every view, the largest any view needs, so the subject's
    scale does not pump while turning; the view needing the most room fills
    ``1 / spec.margin``.

    Views backed off beyond their own closest fit are centered between the planes of
    slope ``tan(h) / spec.margin`` touching the subject (equal slack on both sides), which
    is exact projected symmetry only for the view that fills; the same holds for
    :func:`follow_cameras`.

    Parameters
    ----------
    V : array_like, shape (n, 3)
        Vertex positions (one frame); must be finite.
    spec : CameraSpec
        Start azimuth, elevation, fov, margin (>= 1) and up axis.
    n_views : int
        Number of views, >= 1.
    aspect : float
        Film aspect ``width / height``.

    Returns
    -------
    list of CameraPose, length n_views
        ``target`` is on the optical axis at the depth of the bounding-box center.
    """
    if isinstance(n_views, bool) or int(n_views) != n_views or n_views < 1:
        raise ValueError(f"a turntable needs at least 1 view, got {n_views!r}")
    P = _as_points(V, what="V")
    fill = _fill_of(spec)
    tx, ty = _check_optics(spec.fov, aspect, fill)
    center = (P.min(axis=0) + P.max(axis=0)) / 2.0
    near = _near(P)
    bases: list[FloatArray] = []
    solved: list[tuple[float, float, float]] = []
    for k in range(int(n_views)):
        az = spec.azimuth + 360.0 * k / n_views
        B = camera_basis(view_direction(az, spec.elevation, spec.up), up_vector(spec.up))
        cx, cy, cz = _solve(P @ B.T, tx, ty, near)
        bases.append(B)
        solved.append((float(cx), float(cy), float(cz)))
    depths = [float(center @ B[2]) for B in bases]
    b = max(max(d - s[2] for d, s in zip(depths, solved, strict=True)), near)
    return [
        _pose(B, s[0], s[1], d - b, b, spec.fov)
        for B, s, d in zip(bases, solved, depths, strict=True)
    ]
