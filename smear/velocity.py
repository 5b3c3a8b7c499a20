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
    chunk: int = 16,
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
    S = np.empty(X.shape[:2], dtype=np.float64)
    for t0 in range(0, T, chunk):
        t1 = min(T, t0 + chunk)
        f = np.arange(t0, t1)
        if method == "central":
            hi = np.minimum(f + 1, T - 1)
            lo = np.maximum(f - 1, 0)
        else:
            hi = np.minimum(f + 1, T - 1)
            lo = np.where(f + 1 > T - 1, T - 2, f)
        # hi - lo is 1 or 2 frames apart; the difference quotient divides by that gap.
        gap = (hi - lo).astype(np.float64)
        D = X[hi] - X[lo]
        S[t0:t1] = np.sqrt(np.einsum("tnc,tnc->tn", D, D)) * (fps / gap)[:, None]
    return S
