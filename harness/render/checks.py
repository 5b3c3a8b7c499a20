"""Checks on what is about to be rendered: a clear error instead of a blank image.

Mitsuba renders in float32 and does not normalise the scene, so geometry that is not finite
(a NaN bake), absurdly large (coordinates of 1e30 overflow float32 once squared) or absurdly
small (below the ray epsilon) renders as an empty picture without a word. These are refused
before a renderer is built, with the file and the reason; geometry whose size is tiny next
to its distance from the origin (float32 cannot resolve it) is rendered with a warning.

==================  =====================================================================
refused             any NaN or infinite coordinate; ``max |x| > MAX_COORDINATE`` (1e12);
                    bounding-box diagonal ``< MIN_EXTENT`` (1e-6; e.g. every vertex at one
                    point); face indices that are not integers in ``[0, n)``
warned              diagonal ``< PRECISION_RATIO * max |x|`` (1e-5: fewer than about 100
                    float32 steps across the subject)
==================  =====================================================================
"""

from __future__ import annotations

import logging
import os

import numpy as np
from numpy.typing import ArrayLike

from harness.errors import InputError

__all__ = ["MAX_COORDINATE", "MIN_EXTENT", "PRECISION_RATIO", "check_render_geometry"]

log = logging.getLogger(__name__)

#: Largest coordinate magnitude rendered (scene units).
MAX_COORDINATE = 1e12
#: Smallest bounding-box diagonal rendered (scene units).
MIN_EXTENT = 1e-6
#: Below ``diagonal / max |x|`` of this, float32 resolves the subject coarsely: a warning.
PRECISION_RATIO = 1e-5


def check_render_geometry(
    label: str | os.PathLike[str], positions: ArrayLike, faces: ArrayLike
) -> None:
    """Refuse geometry that would render as a blank or meaningless image.

    Parameters
    ----------
    label : str or PathLike
        The source (file or bake folder), named in the error.
    positions : (S,n,3) or (n,3) float array
        Every frame about to be rendered.
    faces : (m,3) int array

    Raises
    ------
    InputError
        Naming ``label`` and the problem (see the module docstring for the limits).
    """
    P = np.asarray(positions)
    if P.dtype.kind not in "fiu" or P.ndim not in (2, 3) or P.shape[-1] != 3:
        raise InputError(
            label,
            f"positions have shape {P.shape} and dtype {P.dtype}, expected (frames, "
            "vertices, 3) numbers",
        )
    P = P if P.ndim == 3 else P[None]
    n = P.shape[1]
    F = np.asarray(faces)
    if F.size == 0:
        raise InputError(label, "there are no faces to render")
    if F.ndim != 2 or F.shape[1] != 3 or F.dtype.kind not in "iu":
        raise InputError(
            label, f"faces have shape {F.shape} and dtype {F.dtype}, expected (m,3) integers"
        )
    lo, hi = int(F.min()), int(F.max())
    if lo < 0 or hi >= n:
        bad = int(np.flatnonzero(((F < 0) | (F >= n)).any(axis=1))[0])
        raise InputError(
            label,
            f"face indices in [{lo}, {hi}] are outside [0, {n}) (the mesh has {n} vertices; "
            f"first bad: face {bad}, {F[bad].tolist()})",
        )
    if n == 0:
        raise InputError(label, "there are no vertices to render")
    finite = np.isfinite(P).all(axis=2)
    if not finite.all():
        f, v = (int(i) for i in np.argwhere(~finite)[0])
        raise InputError(
            label,
            f"cannot render NaN or infinite positions ({int((~finite).sum())} vertex "
            f"positions, first: frame {f}, vertex {v})",
        )
    big = float(np.abs(P).max())
    if big > MAX_COORDINATE:
        raise InputError(
            label,
            f"cannot render coordinates up to {big:.3g}: beyond {MAX_COORDINATE:g} scene "
            "units the float32 renderer overflows (scale the input down)",
        )
    diagonal = float(np.linalg.norm(P.max(axis=(0, 1)) - P.min(axis=(0, 1))))
    if diagonal < MIN_EXTENT:
        raise InputError(
            label,
            f"cannot render a subject of size {diagonal:.3g} (bounding-box diagonal): below "
            f"{MIN_EXTENT:g} scene units it vanishes under the renderer's precision "
            "(scale the input up)",
        )
    if diagonal < PRECISION_RATIO * big:
        log.warning(
            "%s: the subject (size %.3g) lies %.3g from the origin; float32 rendering "
            "resolves it coarsely (recentre the input)",
            os.fspath(label),
            diagonal,
            big,
        )
