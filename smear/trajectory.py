"""Catmull-Rom space-time trajectories and stretched positions (paper Sec. 2.2, Eq. 6).

Every vertex follows a uniform Catmull-Rom spline through its positions at the frames.
``Q(i, f, t)`` interpolates between frames ``f`` and ``f+1``; consecutive segments join
with C1 continuity. The stretched position of Eq. (6) is ``Q(i, f, beta)``, where a
``beta`` outside ``[0, 1]`` shifts the starting frame: ``Q(i, f, 1.4) = Q(i, f+1, 0.4)``
and ``Q(i, f, -0.3) = Q(i, f-1, 0.7)``. In other words the vertex moves to time
``f + beta`` on its trajectory.

End frames. The spline needs one key before and after each segment. Two phantom keys
extend the trajectory linearly past each end, ``P(-1) = 2 P(0) - P(1)`` (and
``P(-2) = 3 P(0) - 2 P(1)``), likewise after the last frame. So the first frame can be
smeared one frame into the past and the last frame one frame into the future along the
continued motion; times beyond ``[-1, T]`` are clamped there.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


def catmull_rom_basis(t: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray, FloatArray]:
    """Weights of the four keys of a uniform Catmull-Rom segment at ``t``.

    ``Q(t) = b0 P(f-1) + b1 P(f) + b2 P(f+1) + b3 P(f+2)``, with
    ``Q(0) = P(f)``, ``Q(1) = P(f+1)``, ``Q'(0) = (P(f+1) - P(f-1)) / 2`` (C1 joins).

    Parameters
    ----------
    t : float64 array, values in [0, 1]

    Returns
    -------
    b0, b1, b2, b3 : float64 arrays of the shape of ``t``
    """
    t = np.asarray(t, dtype=np.float64)
    t2 = t * t
    t3 = t2 * t
    b0 = 0.5 * (-t3 + 2.0 * t2 - t)
    b1 = 0.5 * (3.0 * t3 - 5.0 * t2 + 2.0)
    b2 = 0.5 * (-3.0 * t3 + 4.0 * t2 + t)
    b3 = 0.5 * (t3 - t2)
    return b0, b1, b2, b3


def catmull_rom(
    P0: FloatArray, P1: FloatArray, P2: FloatArray, P3: FloatArray, t: FloatArray
) -> FloatArray:
    """Uniform Catmull-Rom interpolation between ``P1`` (t=0) and ``P2`` (t=1).

    Parameters
    ----------
    P0, P1, P2, P3 : (...,3) float64 arrays
        Keys at frames ``f-1, f, f+1, f+2``.
    t : (...) float64 array in [0, 1]

    Returns
    -------
    Q : (...,3) float64 array
    """
    b0, b1, b2, b3 = catmull_rom_basis(np.asarray(t)[..., None])
    return np.asarray(b0 * P0 + b1 * P1 + b2 * P2 + b3 * P3, dtype=np.float64)


def _key_positions(X: FloatArray, key: IntArray, vertex: IntArray) -> FloatArray:
    """Positions of ``vertex`` at integer frames ``key``, phantom keys included.

    Keys outside ``[0, T-1]`` are extrapolated linearly from the two end frames.
    """
    T = X.shape[0]
    e = np.clip(key, 0, T - 1)
    a = np.abs(key - e).astype(np.float64)[:, None]
    inner = np.where(e == 0, 1, T - 2)
    P = X[e, vertex]
    outside = a[:, 0] > 0
    if outside.any():
        Pin = X[inner[outside], vertex[outside]]
        P[outside] = (1.0 + a[outside]) * P[outside] - a[outside] * Pin
    return np.asarray(P, dtype=np.float64)


def trajectory_points(X: FloatArray, tau: FloatArray, vertex: IntArray) -> FloatArray:
    """Positions of vertices at arbitrary times on their Catmull-Rom trajectories.

    Parameters
    ----------
    X : (T,n,3) float64 array
        Keys of the trajectories (positions at each frame).
    tau : (N,) float64 array
        Times in frames; clamped to ``[-1, T]`` (see the module notes on end frames).
    vertex : (N,) int64 array
        Which vertex each time refers to.

    Returns
    -------
    P : (N,3) float64 array
    """
    X = np.asarray(X, dtype=np.float64)
    T = X.shape[0]
    tau = np.clip(np.asarray(tau, dtype=np.float64), -1.0, float(T))
    vertex = np.asarray(vertex, dtype=np.int64)
    s = np.floor(tau).astype(np.int64)
    s = np.minimum(s, T - 1)  # tau == T is the end of the last phantom segment
    t = tau - s
    basis = catmull_rom_basis(t)
    out = np.zeros((tau.size, 3), dtype=np.float64)
    for m, b in enumerate(basis):
        out += b[:, None] * _key_positions(X, s - 1 + m, vertex)
    return out


def stretch(
    X: FloatArray,
    beta: FloatArray,
    *,
    frames: IntArray | None = None,
    block: int = 8192,
) -> FloatArray:
    """Stretched positions ``p'_i(f) = Q(i, f, beta_i(f))``, Eq. (6).

    Parameters
    ----------
    X : (T,n,3) float64 array
        Input animation (the keys of every vertex's trajectory).
    beta : (S,n) float64 array
        Displacement of each vertex along its trajectory, in frames (Eq. 5).
    frames : (S,) int64 array or None
        The frame each row of ``beta`` starts from (default ``arange(T)``, ``S = T``).
        Stepped timing passes the kept frames here.
    block : int
        Vertices processed together (a cache-size choice; any value gives the same result).

    Returns
    -------
    Xs : (S,n,3) float64 array
        ``beta = 0`` returns ``X[frames]`` exactly and ``beta = 1`` returns
        ``X[frames + 1]`` exactly.

    Notes
    -----
    Vertices with ``|beta| < 1`` (nearly all of them) are evaluated as weights on the five
    frames ``f-2..f+2`` (phantom frames at the ends), one polynomial in ``beta`` for both
    directions (see :func:`_five_key_weights`); the others go through
    :func:`trajectory_points`.
    """
    X = np.asarray(X, dtype=np.float64)
    T, n, _ = X.shape
    if T < 2:
        raise ValueError(f"stretch needs at least 2 frames, got {T}")
    beta = np.asarray(beta, dtype=np.float64)
    f_all = np.arange(T, dtype=np.int64) if frames is None else np.asarray(frames, np.int64)
    if beta.shape != (f_all.size, n):
        raise ValueError(f"beta must have shape ({f_all.size},{n}), got {beta.shape}")
    if not np.isfinite(beta).all():
        raise ValueError("beta contains NaN or infinite values")
    if f_all.size and (f_all.min() < 0 or f_all.max() >= T):
        raise ValueError(f"frames must lie in [0, {T})")
    out = np.empty((f_all.size, n, 3), dtype=np.float64)
    flat = X.reshape(T, 3 * n)
    oflat = out.reshape(f_all.size, 3 * n)
    # Rows near the ends read phantom keys: build their five key frames once.
    ends = {
        int(f): np.stack([_phantom_frame(X, k).reshape(-1) for k in range(f - 2, f + 3)])
        for f in np.unique(f_all)
        if not 2 <= f <= T - 3
    }
    bs = min(block, n)
    basis = np.empty((6, 3 * bs))
    basis[0] = 1.0
    weights = np.empty((5, 3 * bs))
    # Blocks of vertices, all frames inside: a block's weights and key frames stay in cache
    # and consecutive frames share four of their five keys.
    for v0 in range(0, n, bs):
        v1 = min(n, v0 + bs)
        cols = slice(3 * v0, 3 * v1)
        m = 3 * (v1 - v0)
        for r, f in enumerate(f_all):
            keys = ends[int(f)][:, cols] if int(f) in ends else flat[f - 2 : f + 3, cols]
            _five_key_weights(beta[r, v0:v1], basis[:, :m], weights[:, :m])
            np.einsum("mj,mj->j", weights[:, :m], keys, out=oflat[r, cols])
    # Vertices moved by a frame or more leave the five-frame window: evaluate them exactly.
    a = np.empty(n)
    for r, f in enumerate(f_all):
        far = np.flatnonzero(np.abs(beta[r], out=a) >= 1.0)
        if far.size:
            out[r, far] = trajectory_points(X, f + beta[r, far], far)
    return out


def _phantom_frame(X: FloatArray, key: int) -> FloatArray:
    """Positions at integer frame ``key``, extrapolated linearly outside ``[0, T-1]``."""
    T = X.shape[0]
    if 0 <= key < T:
        return np.asarray(X[key], dtype=np.float64)
    e, inner = (0, 1) if key < 0 else (T - 1, T - 2)
    a = float(abs(key - e))
    return np.asarray((1.0 + a) * X[e] - a * X[inner], dtype=np.float64)


#: Weights of frames ``f-2..f+2`` (rows) in ``Q(f, beta)`` for ``|beta| < 1``, as linear
#: combinations of ``1, beta, beta^2, |beta|^3, beta |beta|, beta^3`` (columns).
FIVE_KEY_MATRIX = np.array(
    [
        [0.0, 0.0, -0.25, 0.25, 0.25, -0.25],
        [0.0, -0.5, 1.5, -1.0, -0.5, 0.5],
        [1.0, 0.0, -2.5, 1.5, 0.0, 0.0],
        [0.0, 0.5, 1.5, -1.0, 0.5, -0.5],
        [0.0, 0.0, -0.25, 0.25, -0.25, 0.25],
    ]
)


def _five_key_weights(beta: FloatArray, basis: FloatArray, out: FloatArray) -> None:
    """Weights of the frames ``f-2..f+2`` in ``Q(f, beta)``, for ``|beta| < 1``.

    For ``beta >= 0`` the segment is ``[f, f+1]`` at ``t = beta``: weights
    ``(0, b0, b1, b2, b3)(t)`` with the Catmull-Rom basis ``b``. For ``beta < 0`` it is
    ``[f-1, f]`` at ``t = 1 + beta``, which by the symmetry of the uniform basis is
    ``(b3, b2, b1, b0, 0)(|beta|)``. Both branches are one polynomial in ``beta`` and
    ``|beta|``: with ``a = |beta|`` and ``s`` the sign of ``beta``, frame ``f`` gets
    ``1 - 5/2 a^2 + 3/2 a^3``, frames ``f +- 1`` get ``3/2 a^2 - a^3 +- s (a + a^2 - a^3)/2``
    and frames ``f +- 2`` get ``(a^3 - a^2)(1 +- s)/4`` (:data:`FIVE_KEY_MATRIX`). This
    needs no branch per vertex, and frame ``f`` gets exactly 1 (the others exactly 0) at
    ``beta = 0``. Entries with ``|beta| >= 1`` get meaningless values; the caller
    overwrites them.

    Parameters
    ----------
    beta : (n,) float64 array
    basis : (6, 3n) float64 buffer, row 0 all ones
        Filled with the basis functions, repeated for x, y, z.
    out : (5, 3n) float64 buffer
        Filled with the weights, repeated for x, y, z (aligned with flattened frames).
    """
    b = basis[1].reshape(-1, 3)
    for c in range(3):
        b[:, c] = beta
    np.multiply(basis[1], basis[1], out=basis[2])  # beta^2
    np.abs(basis[1], out=basis[4])  # |beta|
    np.multiply(basis[4], basis[2], out=basis[3])  # |beta|^3
    basis[4] *= basis[1]  # beta |beta|
    np.multiply(basis[2], basis[1], out=basis[5])  # beta^3
    np.matmul(FIVE_KEY_MATRIX, basis, out=out)
