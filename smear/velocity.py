"""Finite-difference velocities of animated points."""

from __future__ import annotations

from typing import Literal

import numpy as np
from numpy.typing import NDArray

VelocityMethod = Literal["central", "forward"]
VELOCITY_METHODS: tuple[str, ...] = ("central", "forward")


def _check_method(method: str) -> None:
    if method not in VELOCITY_METHODS:
        raise ValueError(f"velocity method must be one of {VELOCITY_METHODS}, got {method!r}")


def velocities(
    X: NDArray[np.float64], *, fps: float = 1.0, method: VelocityMethod = "central"
) -> NDArray[np.float64]:
    """Velocity of every point at every frame, by finite differences.

    Parameters
    ----------
    X : (T,...,3) float64 array
        Positions over ``T >= 2`` frames (points may be vertices, centroids, bone heads).
    fps : float
        Frames per second; velocities are in scene units per second.
    method : {"central", "forward"}
        ``central``: ``(X[f+1] - X[f-1]) * fps / 2`` inside, one-sided at both ends.
        ``forward``: ``(X[f+1] - X[f]) * fps``, backward difference at the last frame.

    Returns
    -------
    V : float64 array of the shape of ``X``
    """
    _check_method(method)
    X = np.asarray(X, dtype=np.float64)
    if X.shape[0] < 2:
        raise ValueError(f"velocities need at least 2 frames, got {X.shape[0]}")
    V = np.empty_like(X)
    if method == "central":
        np.subtract(X[2:], X[:-2], out=V[1:-1])
        V[1:-1] *= 0.5 * fps
    else:
        np.subtract(X[2:], X[1:-1], out=V[1:-1])
        V[1:-1] *= fps
    np.subtract(X[1], X[0], out=V[0])
    V[0] *= fps
    np.subtract(X[-1], X[-2], out=V[-1])
    V[-1] *= fps
    return V


def speeds(
    X: NDArray[np.float64],
    *,
    fps: float = 1.0,
    method: VelocityMethod = "central",
    chunk: int = 4,
) -> NDArray[np.float64]:
    """Speed ``||v_i(f)||`` of every vertex at every frame, in scene units per second.

    Same differences as :func:`velocities`, evaluated a few frames at a time so the
    ``(T,n,3)`` velocity array is never held whole.

    Parameters
    ----------
    X : (T,n,3) float64 array
    fps : float
    method : {"central", "forward"}
    chunk : int
        Frames per block.

    Returns
    -------
    S : (T,n) float64 array
    """
    _check_method(method)
    X = np.asarray(X, dtype=np.float64)
    T = X.shape[0]
    if T < 2:
        raise ValueError(f"speeds need at least 2 frames, got {T}")
    n = X.shape[1]
    S = np.empty((T, n), dtype=np.float64)
    D = np.empty((chunk, n, 3))
    # Frame f's difference runs from frame lo(f) to hi(f), ``gap`` frames apart.
    f = np.arange(T)
    if method == "central":
        lo, hi = np.maximum(f - 1, 0), np.minimum(f + 1, T - 1)
    else:
        lo = np.where(f == T - 1, T - 2, f)
        hi = lo + 1
    scale = fps / (hi - lo).astype(np.float64)
    for t0 in range(0, T, chunk):
        t1 = min(T, t0 + chunk)
        d = D[: t1 - t0]
        # lo and hi advance by one per frame inside a chunk except at the ends: slices
        # where possible, a gather otherwise.
        if hi[t1 - 1] - hi[t0] == t1 - 1 - t0 and lo[t1 - 1] - lo[t0] == t1 - 1 - t0:
            np.subtract(X[hi[t0] : hi[t1 - 1] + 1], X[lo[t0] : lo[t1 - 1] + 1], out=d)
        else:
            np.subtract(X[hi[t0:t1]], X[lo[t0:t1]], out=d)
        np.multiply(d, d, out=d)
        o = S[t0:t1]
        np.add(d[..., 0], d[..., 1], out=o)
        o += d[..., 2]
        np.sqrt(o, out=o)
        o *= scale[t0:t1, None]
    return S
