"""Content checks on rendered images that tests share: the subject shows (the image is not
an empty backdrop), and the cells of a grid laid out by ``harness.render.images.grid``."""

from __future__ import annotations

import numpy as np

#: Rec. 709 luminance weights of linear RGB.
_LUMA = np.array([0.2126, 0.7152, 0.0722])


def subject_fraction(img: np.ndarray) -> float:
    """The fraction of the middle half of ``img`` (linear, ``(H,W,C)``) whose luminance is
    at least twice, or at most half, the median luminance of the image's border (the
    outer eighth on each side, backdrop for a framed subject).

    An empty render of the studio backdrop gives 0 (its shading varies by well under a
    factor of 2 over the frame); the framed built-ins, lit clay or painted weights, cover
    a third or more of the middle.
    """
    a = np.asarray(img, dtype=np.float64)
    lum = a[..., :3] @ _LUMA if a.ndim == 3 and a.shape[2] >= 3 else a.reshape(a.shape[:2])
    h, w = lum.shape
    bh, bw = max(1, h // 8), max(1, w // 8)
    border = np.concatenate(
        [lum[:bh].ravel(), lum[-bh:].ravel(), lum[:, :bw].ravel(), lum[:, -bw:].ravel()]
    )
    ref = float(np.median(border))
    mid = lum[h // 4 : h - h // 4, w // 4 : w - w // 4]
    return float(((mid >= 2.0 * ref) | (mid <= 0.5 * ref)).mean())


def assert_shows_subject(img: np.ndarray, what: str = "image", min_fraction: float = 0.1) -> None:
    """Fail unless the subject covers at least ``min_fraction`` of the middle of ``img``."""
    frac = subject_fraction(img)
    assert frac >= min_fraction, f"{what}: subject covers {frac:.3f} of the middle (blank?)"


def grid_cells(
    img: np.ndarray,
    n: int,
    cell: tuple[int, int],
    *,
    columns: int | None = None,
    padding: int = 8,
    labels: bool = True,
) -> list[np.ndarray]:
    """The ``n`` cells (``cell = (h, w)``, all images of that size) of a grid made by
    ``harness.render.images.grid`` with its default padding and label band; asserts the
    grid's size is the documented one."""
    ch, cw = cell
    ncols = min(n if columns is None else columns, n)
    nrows = -(-n // ncols)
    lh = max(16, round(0.1 * ch)) if labels else 0
    step_y, step_x = lh + ch + padding, cw + padding
    assert img.shape[:2] == (nrows * step_y + padding, ncols * step_x + padding), img.shape
    out = []
    for i in range(n):
        top = padding + (i // ncols) * step_y + lh
        left = padding + (i % ncols) * step_x
        out.append(img[top : top + ch, left : left + cw])
    return out
