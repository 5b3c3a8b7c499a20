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

from typing import Any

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

    Returns
    -------
    Xs : (S,n,3) float64 array
        ``beta = 0`` returns ``X[frames]`` exactly and ``beta = 1`` returns
        ``X[frames + 1]`` exactly.

    Notes
    -----
    Vertices with ``|beta| < 1`` (nearly all of them) are evaluated as weights on the five
    frames ``f-2..f+2``, read as contiguous slices (phantom frames at the ends); the
    others go through :func:`trajectory_points`.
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
    if frames is None and T >= 5:
        _stretch_interior(X, beta, out)
        rows = [0, 1, T - 2, T - 1]
    else:
        rows = list(range(f_all.size))
    row_ws = _Workspace((1, n))
    for r in rows:
        f = int(f_all[r])
        keys = np.stack([_phantom_frame(X, k) for k in range(f - 2, f + 3)])[:, None]
        _combine(keys, beta[r : r + 1], out[r : r + 1], row_ws)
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
        return X[key]
    e, inner = (0, 1) if key < 0 else (T - 1, T - 2)
    a = float(abs(key - e))
    return np.asarray((1.0 + a) * X[e] - a * X[inner], dtype=np.float64)


def _stretch_interior(
    X: FloatArray, beta: FloatArray, out: FloatArray, *, frames: int = 2, block: int = 8192
) -> None:
    """:func:`stretch` for frames ``2..T-3``, tile by tile (a few frames x a block of
    vertices) so that the weights and the five key frames stay in cache."""
    T, n, _ = X.shape
    ws = _Workspace((frames, min(block, n)))
    for v0 in range(0, n, block):
        v1 = min(n, v0 + block)
        for t0 in range(2, T - 2, frames):
            t1 = min(T - 2, t0 + frames)
            keys = [X[t0 - 2 + m : t1 - 2 + m, v0:v1] for m in range(5)]
            _combine(keys, beta[t0:t1, v0:v1], out[t0:t1, v0:v1], ws)


class _Workspace:
    """Buffers reused from tile to tile.

    Chained numpy expressions on arrays of a few hundred kB allocate fresh temporaries
    that the allocator maps and unmaps each time; writing into these buffers instead is
    several times faster.
    """

    def __init__(self, shape: tuple[int, int]) -> None:
        self.shape = shape
        self.a, self.near, self.c1, self.c2, self.cn = (np.empty(shape) for _ in range(5))
        self.ahead = np.empty(shape, dtype=bool)
        self.W = np.empty((5, *shape))
        self.W3 = np.empty((5, *shape, 3))
        self.tmp = np.empty((*shape, 3))

    def view(self, shape: tuple[int, ...]) -> _Workspace:
        if shape == self.shape:
            return self
        sub = object.__new__(_Workspace)
        sl = (slice(0, shape[0]), slice(0, shape[1]))
        sub.shape = (shape[0], shape[1])
        for name in ("a", "near", "c1", "c2", "cn", "ahead", "tmp"):
            setattr(sub, name, getattr(self, name)[sl])
        sub.W = self.W[(slice(None), *sl)]
        sub.W3 = self.W3[(slice(None), *sl)]
        return sub


def _combine(keys: Any, beta: FloatArray, out: FloatArray, ws: _Workspace) -> None:
    """``out = sum_m W_m(beta) keys[m]``: Catmull-Rom from the five frames ``f-2..f+2``.

    For ``beta >= 0`` the segment is ``[f, f+1]`` with ``t = beta``; for ``beta < 0`` it
    is ``[f-1, f]`` with ``t = 1 + beta``, which by the symmetry of the uniform Catmull-Rom
    basis is the segment ``[f, f-1]`` traversed backward with ``t = |beta|``. So with
    ``a = |beta|`` the neighbor on the side of the motion gets ``(a + 4a^2 - 3a^3)/2``, the
    one opposite ``-(a - 2a^2 + a^3)/2``, the next one on the side of the motion
    ``(a^3 - a^2)/2`` and frame ``f`` the rest (the weights sum to 1; frame ``f`` gets
    exactly 1 and the others exactly 0 at ``beta = 0``). Entries with ``|beta| >= 1`` get
    meaningless values and are overwritten by the caller.

    Parameters
    ----------
    keys : sequence of five (t,b,3) arrays
    beta : (t,b) float64 array
    out : (t,b,3) float64 array, written
    ws : _Workspace
    """
    ws = ws.view(beta.shape)
    a, near, c1, c2, cn, W = ws.a, ws.near, ws.c1, ws.c2, ws.cn, ws.W
    np.abs(beta, out=a)
    np.subtract(a, 1.0, out=near)
    np.multiply(a, a, out=c2)
    c2 *= near
    c2 *= 0.5  # two frames ahead: (a^3 - a^2) / 2
    np.multiply(near, near, out=cn)
    cn *= a
    cn *= -0.5  # one frame behind: -(a - 2a^2 + a^3) / 2
    np.multiply(a, -3.0, out=c1)
    c1 += 4.0
    c1 *= a
    c1 += 1.0
    c1 *= a
    c1 *= 0.5  # one frame ahead: (a + 4a^2 - 3a^3) / 2
    ahead = np.greater_equal(beta, 0.0, out=ws.ahead)
    np.copyto(W[3], cn)
    np.copyto(W[3], c1, where=ahead)
    np.add(c1, cn, out=W[1])
    W[1] -= W[3]
    np.multiply(c2, ahead, out=W[4])
    np.subtract(c2, W[4], out=W[0])
    np.subtract(1.0, cn, out=W[2])
    W[2] -= c1
    W[2] -= c2
    W3 = ws.W3
    for c in range(3):
        W3[..., c] = W  # x, y, z get the same weights; contiguous operands below
    np.multiply(W3[2], keys[2], out=out)
    for m in (0, 1, 3, 4):
        np.multiply(W3[m], keys[m], out=ws.tmp)
        out += ws.tmp
