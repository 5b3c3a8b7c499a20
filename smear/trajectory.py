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
    T, n = X.shape[:2]
    flat = X.reshape(T * n, 3)
    e = np.clip(key, 0, T - 1)
    P: FloatArray = np.take(flat, e * n + vertex, axis=0)  # flat: faster than X[e, vertex]
    outside = np.flatnonzero(key != e)
    if outside.size:
        a = np.abs(key[outside] - e[outside]).astype(np.float64)[:, None]
        inner = np.where(e[outside] == 0, 1, T - 2)
        Pin = np.take(flat, inner * n + vertex[outside], axis=0)
        P[outside] = (1.0 + a) * P[outside] - a * Pin
    return P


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
    n = X.shape[1]
    out = np.empty((tau.size, 3), dtype=np.float64)
    # keys s-1..s+2 all real frames (nearly every point): flat gathers, one per key
    real = (s >= 1) & (s <= T - 3)
    ends = np.flatnonzero(~real)
    if ends.size:  # segments that need phantom keys
        e_s, e_v = s[ends], vertex[ends]
        e_out = basis[0][ends, None] * _key_positions(X, e_s - 1, e_v)
        for m in range(1, 4):
            e_out += basis[m][ends, None] * _key_positions(X, e_s - 1 + m, e_v)
        out[ends] = e_out
        if ends.size == s.size:
            return out
        sel: Any = np.flatnonzero(real)
        s, vertex, basis = s[sel], vertex[sel], tuple(b[sel] for b in basis)
    else:
        sel = slice(None)
    flat = X.reshape(T * n, 3)
    base = (s - 1) * n + vertex
    inner = basis[0][:, None] * np.take(flat, base, axis=0)
    for m in range(1, 4):
        base += n
        inner += basis[m][:, None] * np.take(flat, base, axis=0)
    out[sel] = inner
    return out


def stretch(
    X: FloatArray,
    beta: FloatArray,
    *,
    frames: IntArray | None = None,
    block: int = 8192,
    out: FloatArray | None = None,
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
    out : (S,n,3) float64 C-contiguous array, optional
        Where to write the result (e.g. a buffer reused across chunks of frames).

    Returns
    -------
    Xs : (S,n,3) float64 array
        ``out`` when given. ``beta = 0`` returns ``X[frames]`` exactly and ``beta = 1`` returns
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
    if out is None:
        out = np.empty((f_all.size, n, 3), dtype=np.float64)
    elif out.shape != (f_all.size, n, 3) or out.dtype != np.float64 or not out.flags.c_contiguous:
        raise ValueError(f"out must be a C-contiguous float64 array of shape ({f_all.size},{n},3)")
    flat = X.reshape(T, 3 * n)
    oflat = out.reshape(f_all.size, 3 * n)
    # Rows near the ends read phantom keys: build their five key frames once.
    ends = {
        int(f): np.stack([_phantom_frame(X, k).reshape(-1) for k in range(f - 2, f + 3)])
        for f in np.unique(f_all)
        if not 2 <= f <= T - 3
    }
    bs = min(block, n)
    basis = np.empty((6, bs))
    basis[0] = 1.0
    weights = np.empty((5, bs))
    # Blocks of vertices, all frames inside: a block's weights and key frames stay in cache
    # and consecutive frames share four of their five keys. The weights are per vertex;
    # each coordinate is one sum of products over the five keys (strided views).
    for v0 in range(0, n, bs):
        v1 = min(n, v0 + bs)
        cols = slice(3 * v0, 3 * v1)
        m = v1 - v0
        for r, f in enumerate(f_all):
            keys = ends[int(f)][:, cols] if int(f) in ends else flat[f - 2 : f + 3, cols]
            keys = keys.reshape(5, m, 3)
            _five_key_weights(beta[r, v0:v1], basis[:, :m], weights[:, :m])
            o = oflat[r, cols].reshape(m, 3)
            for c in range(3):
                np.einsum("mj,mj->j", weights[:, :m], keys[:, :, c], out=o[:, c])
    # Vertices moved by a frame or more leave the five-frame window: evaluate them exactly.
    r_far, v_far = _far_pairs(beta)
    _exact_far(X, out, f_all, r_far, v_far, beta[r_far, v_far])
    return out


def _far_pairs(beta: FloatArray) -> tuple[IntArray, IntArray]:
    """Rows and columns where ``|beta| >= 1``, found a row at a time in one buffer (no
    temporary the size of ``beta``: most rows have none)."""
    buf = np.empty(beta.shape[1])
    rows, cols = [], []
    for r in range(beta.shape[0]):  # a loop over frames, each row vectorized
        far = np.flatnonzero(np.abs(beta[r], out=buf) >= 1.0)
        if far.size:
            rows.append(np.full(far.size, r, dtype=np.int64))
            cols.append(far)
    if not rows:
        return np.empty(0, np.int64), np.empty(0, np.int64)
    return np.concatenate(rows), np.concatenate(cols)


def _exact_far(
    X: FloatArray,
    out: FloatArray,
    frames: IntArray,
    r: IntArray,
    v: IntArray,
    beta: FloatArray,
    *,
    row: int = 1,
    col: int = 0,
) -> None:
    """Set ``Q(v, frames[r], beta)`` (:func:`trajectory_points`) for offsets
    ``|beta| >= 1``, which leave the five-frame window of the polynomial forms. ``out``
    holds 3 floats per vertex and ``row`` copies per frame: a result goes to frame ``r``,
    copy ``col``."""
    if r.size:
        n = X.shape[1]
        idx = (r * row + col) * n + v
        out.reshape(-1, 3)[idx] = trajectory_points(X, frames[r] + beta, v)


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
    basis : (6, n) float64 buffer, row 0 all ones
        Filled with the basis functions.
    out : (5, n) float64 buffer
        Filled with the weights of the five frames (rows) for each vertex.
    """
    np.copyto(basis[1], beta)
    # A huge |beta| (overwritten by the caller) may overflow its powers: no warning for it.
    with np.errstate(over="ignore", invalid="ignore"):
        np.multiply(basis[1], basis[1], out=basis[2])  # beta^2
        np.abs(basis[1], out=basis[4])  # |beta|
        np.multiply(basis[4], basis[2], out=basis[3])  # |beta|^3
        basis[4] *= basis[1]  # beta |beta|
        np.multiply(basis[2], basis[1], out=basis[5])  # beta^3
        np.matmul(FIVE_KEY_MATRIX, basis, out=out)


def stretch_scaled(
    X: FloatArray,
    g: FloatArray,
    scales: FloatArray,
    *,
    frames: IntArray | None = None,
    block: int = 8192,
) -> FloatArray:
    """Several stretched copies at once: ``Q(i, f, a_k g_i(f))`` for ``k = 1..K`` (Eq. 6).

    Within the five-frame window of :func:`stretch` the stretched position is a cubic
    polynomial in the offset: ``Q(f, beta) = D0 + beta D1 + beta^2 D2 + beta^3 D3``, with
    ``beta^2`` and ``beta^3`` taken with the signs of :data:`FIVE_KEY_MATRIX` (the terms in
    ``|beta|``). For an offset ``a g`` with ``a >= 0`` every term scales by a power of
    ``a``: the ``D`` vectors of ``g`` are built once per frame and each copy is one Horner
    evaluation ``D0 + a (D1 + a (D2 + a D3))``, where :func:`stretch` would rebuild the
    weights for each copy. Vertices whose offset reaches a frame or more go through
    :func:`trajectory_points` (exact).

    Parameters
    ----------
    X : (T,n,3) float64 array
    g : (S,n) float64 array
        Base offsets, in frames.
    scales : (K,) or (K,S,n) float64 array, values >= 0
        Factor of each copy (per copy, or per copy, frame and vertex).
    frames : (S,) int64 array, optional
        Start frame of each row of ``g`` (default ``arange(T)``).
    block : int
        Vertices processed together (any value gives the same result).

    Returns
    -------
    (S,K,n,3) float64 array
        Equal to ``stretch(X, a_k g)`` up to rounding.
    """
    X = np.asarray(X, dtype=np.float64)
    T, n, _ = X.shape
    if T < 2:
        raise ValueError(f"stretch needs at least 2 frames, got {T}")
    g = np.asarray(g, dtype=np.float64)
    f_all = np.arange(T, dtype=np.int64) if frames is None else np.asarray(frames, np.int64)
    S = f_all.size
    if g.shape != (S, n):
        raise ValueError(f"g must have shape ({S},{n}), got {g.shape}")
    a = np.asarray(scales, dtype=np.float64)
    K = a.shape[0] if a.ndim else 0
    if a.ndim not in (1, 3) or (a.ndim == 3 and a.shape != (K, S, n)):
        raise ValueError(f"scales must be (K,) or (K,{S},{n}), got {a.shape}")
    if not (np.isfinite(g).all() and np.isfinite(a).all()) or (a < 0).any():
        raise ValueError("offsets must be finite and scales finite and >= 0")
    if S and (f_all.min() < 0 or f_all.max() >= T):
        raise ValueError(f"frames must lie in [0, {T})")
    out = np.empty((S, K, n, 3), dtype=np.float64)
    flat = X.reshape(T, 3 * n)
    oflat = out.reshape(S, K, 3 * n)
    ends = {
        int(f): np.stack([_phantom_frame(X, k).reshape(-1) for k in range(f - 2, f + 3)])
        for f in np.unique(f_all)
        if not 2 <= f <= T - 3
    }
    A = FIVE_KEY_MATRIX
    # copies with one factor each: all K at once, (K,4) powers of the factors times D
    powers = a[:, None] ** np.arange(4) if a.ndim == 1 else None
    bs = max(1, min(block, n))
    coef = np.empty((6, 3 * bs))
    D = np.empty((4, 3 * bs))
    gb = np.empty((3, 3 * bs))  # g, |g|, g|g| per column
    acc = np.empty(3 * bs)
    for v0 in range(0, n, bs):
        v1 = min(n, v0 + bs)
        cols = slice(3 * v0, 3 * v1)
        m = 3 * (v1 - v0)
        for r, f in enumerate(f_all):
            keys = ends[int(f)][:, cols] if int(f) in ends else flat[f - 2 : f + 3, cols]
            np.matmul(A.T, keys, out=coef[:, :m])  # (6, m): key combination of each term
            gv = gb[0, :m].reshape(-1, 3)
            for c in range(3):
                gv[:, c] = g[r, v0:v1]
            np.abs(gb[0, :m], out=gb[1, :m])
            np.multiply(gb[0, :m], gb[1, :m], out=gb[2, :m])  # g|g|
            # D0 + a D1 + a^2 D2 + a^3 D3 (columns: 1, b, b^2, |b|^3, b|b|, b^3)
            np.copyto(D[0, :m], coef[0, :m])
            np.multiply(coef[1, :m], gb[0, :m], out=D[1, :m])
            np.multiply(gb[0, :m], gb[0, :m], out=acc[:m])  # g^2
            np.multiply(coef[2, :m], acc[:m], out=D[2, :m])
            D[2, :m] += coef[4, :m] * gb[2, :m]
            acc[:m] *= gb[0, :m]  # g^3
            np.multiply(coef[5, :m], acc[:m], out=D[3, :m])
            np.multiply(gb[1, :m], gb[1, :m], out=acc[:m])
            acc[:m] *= gb[1, :m]  # |g|^3
            D[3, :m] += coef[3, :m] * acc[:m]
            if powers is not None:
                np.matmul(powers, D[:, :m], out=oflat[r, :, cols])
                continue
            for k in range(K):  # Horner with a factor per vertex
                ak = np.repeat(a[k, r, v0:v1], 3)
                o = oflat[r, k, cols]
                np.multiply(D[3, :m], ak, out=o)
                o += D[2, :m]
                o *= ak
                o += D[1, :m]
                o *= ak
                o += D[0, :m]
    # vertices a frame or more away: exact, all frames of a copy at once
    if a.ndim == 1:  # |a_k g| >= 1 only where |a_max g| >= 1: one full scan
        r_c, v_c = np.nonzero(np.abs(g) * a.max(initial=0.0) >= 1.0)
        g_c = g[r_c, v_c]
        for k in range(K):
            beta_c = a[k] * g_c
            far = np.flatnonzero(np.abs(beta_c) >= 1.0)
            _exact_far(X, oflat, f_all, r_c[far], v_c[far], beta_c[far], row=K, col=k)
    else:
        for k in range(K):
            beta = a[k] * g
            r_k, v_k = _far_pairs(beta)
            _exact_far(X, oflat, f_all, r_k, v_k, beta[r_k, v_k], row=K, col=k)
    return out
