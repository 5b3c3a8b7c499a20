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
    jx, jy, jz = (np.ascontiguousarray(jitter[:, c]) for c in range(3))
    cell = np.floor(P)
    frac = P - cell  # position inside the cell, in [0, 1)
    icell = cell.astype(np.int64)
    n = P.shape[0]
    # Per axis and neighbor offset k in {-1, 0, 1}: the hash term and the offset to the
    # cell's corner, so that each of the 27 cells costs a few array operations.
    hashes = [[(icell[:, a] + k) * _PRIMES[a] for k in (-1, 0, 1)] for a in range(3)]
    corner = [[k - frac[:, a] for k in (-1, 0, 1)] for a in range(3)]
    best = np.full(n, np.inf)
    h = np.empty(n, dtype=np.int64)
    d2 = np.empty(n)
    t = np.empty(n)
    for i in range(3):
        for j in range(3):
            hxy = np.bitwise_xor(hashes[0][i], hashes[1][j])
            for k in range(3):
                np.bitwise_xor(hxy, hashes[2][k], out=h)
                np.bitwise_and(h, _TABLE_SIZE - 1, out=h)
                np.add(corner[0][i], jx[h], out=t)
                np.multiply(t, t, out=d2)
                np.add(corner[1][j], jy[h], out=t)
                d2 += np.multiply(t, t, out=t)
                np.add(corner[2][k], jz[h], out=t)
                d2 += np.multiply(t, t, out=t)
                np.minimum(best, d2, out=best)
    np.sqrt(best, out=best)
    return best
