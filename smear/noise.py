"""Worley (cellular) noise, the F1 basis of [Wor96] used by the noise style (Eq. 8)."""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

_TABLE_SIZE = 4096
_PRIMES = np.array([73856093, 19349663, 83492791], dtype=np.int64)


def worley_f1(P: FloatArray, *, scale: float, rng: np.random.Generator) -> FloatArray:
    """Distance from each point to the nearest feature point, in cell units (F1).

    Space is cut into cubic cells of side ``scale``; each cell holds one feature point at
    a pseudo-random position inside it, drawn from ``rng`` (a table of jitters indexed by
    a hash of the cell's integer coordinates, so the noise is defined everywhere and is
    identical for the same generator state). The 27 cells around each point are searched.

    Parameters
    ----------
    P : (n,3) float64 array
        Points (the paper evaluates the noise on the first frame's positions).
    scale : float
        Cell size in scene units ("size of the underlying implicit grid", Eq. 8).
    rng : numpy.random.Generator
        Source of the feature points; pass ``np.random.default_rng(seed)``.

    Returns
    -------
    F1 : (n,) float64 array
        Distance divided by ``scale``: in ``[0, sqrt(3)]``, almost always below 1.
    """
    if not (np.isfinite(scale) and scale > 0):
        raise ValueError(f"noise scale must be positive, got {scale}")
    P = np.asarray(P, dtype=np.float64) / scale
    jitter = rng.random((_TABLE_SIZE, 3))
    cell = np.floor(P).astype(np.int64)
    best = np.full(P.shape[0], np.inf)
    offsets = np.stack(np.meshgrid(*([np.arange(-1, 2)] * 3), indexing="ij"), -1).reshape(-1, 3)
    for off in offsets:
        c = cell + off
        h = np.bitwise_xor.reduce(c * _PRIMES, axis=1) % _TABLE_SIZE
        d = c + jitter[h] - P
        np.minimum(best, np.einsum("nc,nc->n", d, d), out=best)
    return np.sqrt(best)
