"""Per-vertex colors for weight views (the paper's Figs. 3, 4 and 7).

``gray``: white for +1, black for -1 and mid gray for 0, interpolated linearly in display
(sRGB) space, so the gray steps look even in the picture, then converted to linear
reflectance for the renderer. ``diverging``: Moreland's cool-warm map (blue for -1, light
gray for 0, red for +1), also defined in display space.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]

#: Moreland's "cool to warm" diverging map, sRGB control points at -1 .. +1.
_COOLWARM = np.array(
    [
        [0.230, 0.299, 0.754],
        [0.436, 0.571, 0.952],
        [0.667, 0.779, 0.993],
        [0.865, 0.865, 0.865],
        [0.968, 0.721, 0.612],
        [0.897, 0.482, 0.372],
        [0.706, 0.016, 0.150],
    ]
)


def srgb_to_linear(c: FloatArray) -> FloatArray:
    """IEC 61966-2-1 sRGB decoding."""
    c = np.asarray(c, dtype=np.float64)
    return np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)


def weights_to_display(w: FloatArray, *, colormap: str = "gray") -> FloatArray:
    """Display (sRGB) colors in [0, 1] for weights; values outside [-1, 1] saturate.

    Parameters
    ----------
    w : (n,) float array
    colormap : {"gray", "diverging"}

    Returns
    -------
    (n,3) float64 array
    """
    w = np.clip(np.nan_to_num(np.asarray(w, dtype=np.float64)), -1.0, 1.0)
    if colormap == "gray":
        g = (w + 1.0) / 2.0
        return np.repeat(g[:, None], 3, axis=1)
    if colormap == "diverging":
        x = (w + 1.0) / 2.0 * (len(_COOLWARM) - 1)
        i = np.minimum(np.floor(x).astype(np.int64), len(_COOLWARM) - 2)
        t = (x - i)[:, None]
        return (1.0 - t) * _COOLWARM[i] + t * _COOLWARM[i + 1]
    raise ValueError(f"colormap must be 'gray' or 'diverging', got {colormap!r}")


def weight_colors(w: FloatArray, *, colormap: str = "gray") -> FloatArray:
    """Linear reflectance per vertex for a weight view: +1 white, -1 black (gray map).

    Returns
    -------
    (n,3) float64 array in [0, 1]
    """
    return srgb_to_linear(weights_to_display(w, colormap=colormap))
