"""Text for contact sheets and colorbars: measured and drawn with matplotlib's Agg renderer.

Labels are drawn in DejaVu Sans, the font matplotlib bundles (so nothing has to be
installed), at a size in pixels: the em size, as a font size in points at 72 dpi. The font
covers Greek and the usual symbols, so ``"β"`` or ``"n · v"`` can be written as they are.

With ``mathtext=True`` a label may also hold TeX-like math between dollar signs, in
matplotlib's *mathtext* (``r"(b) $\\beta = \\bar{\\delta}$"`` draws the paper's
"β = δ̄", which no single font glyph gives); the figures' labels use it. A label whose
math does not parse (or nests braces deeper than :data:`MAX_MATH_DEPTH`) is drawn as plain
text, dollar signs included, with a warning: labels come from configs and file names, and a
typo must not stop a figure. Without ``mathtext`` (the
default, for labels made from names) dollar signs are plain characters.

Matplotlib is imported on the first label, not with this module.
"""

from __future__ import annotations

import functools
import logging
import threading
from typing import Any, NamedTuple

import numpy as np
from numpy.typing import NDArray

__all__ = [
    "FONT_FAMILY",
    "MAX_LABEL_CHARS",
    "MAX_MATH_DEPTH",
    "TextExtent",
    "text_extent",
    "text_mask",
]

log = logging.getLogger(__name__)

#: The font of every label (bundled with matplotlib).
FONT_FAMILY = "DejaVu Sans"
#: Longest label drawn; longer ones are cut, with an ellipsis (a label is one short line).
MAX_LABEL_CHARS = 200
#: Deepest nesting of braces drawn as math (matplotlib's parser recurses per level).
MAX_MATH_DEPTH = 12

_LOCK = threading.Lock()  # matplotlib's font cache and parsers are shared state
_WARNED: set[str] = set()  # labels whose math did not parse, warned about once


class TextExtent(NamedTuple):
    """A line of text's size in pixels: ``width``, ``ascent`` above the baseline and
    ``descent`` below it."""

    width: int
    ascent: int
    descent: int


@functools.lru_cache(maxsize=64)
def _prop(font_size: int) -> Any:
    from matplotlib.font_manager import FontProperties

    return FontProperties(family=FONT_FAMILY, size=font_size)


def _renderer(width: int, height: int) -> Any:
    from matplotlib.backends.backend_agg import RendererAgg

    return RendererAgg(width, height, 72)  # 72 dpi: one point is one pixel


def _clean(text: str) -> str:
    """One line of at most :data:`MAX_LABEL_CHARS` characters."""
    line = " ".join(str(text).split())
    return line if len(line) <= MAX_LABEL_CHARS else line[: MAX_LABEL_CHARS - 3] + "..."


def _is_math(text: str, mathtext: bool) -> bool:
    """Whether ``text`` is drawn as mathtext: ``mathtext`` asked and an even, non-zero number
    of unescaped dollar signs (matplotlib's own rule)."""
    if not mathtext:
        return False
    from matplotlib import cbook

    return bool(cbook.is_math_text(text))


def _measure(renderer: Any, text: str, font_size: int, ismath: bool) -> TextExtent:
    w, h, d = renderer.get_text_width_height_descent(text, _prop(font_size), ismath=ismath)
    return TextExtent(int(np.ceil(w)), int(np.ceil(h - d)), int(np.ceil(d)))


def _brace_depth(text: str) -> int:
    """Deepest nesting of ``{`` in ``text``."""
    depth = deepest = 0
    for ch in text:
        if ch == "{":
            depth += 1
            deepest = max(deepest, depth)
        elif ch == "}":
            depth = max(0, depth - 1)
    return deepest


def _warn_plain(text: str, why: str) -> None:
    if text not in _WARNED and len(_WARNED) < 1000:
        _WARNED.add(text)
        log.warning("label %r: its math does not parse (%s); drawn as plain text", text, why)


@functools.lru_cache(maxsize=1024)
def _layout(text: str, font_size: int, mathtext: bool) -> tuple[TextExtent, bool]:
    """The extent of ``text`` and whether it is mathtext (plain, with a warning, when its
    math does not parse or nests braces deeper than :data:`MAX_MATH_DEPTH`); kept, as a
    video's grids measure the same labels on every frame. Called under :data:`_LOCK`."""
    renderer = _renderer(1, 1)  # a measure does not depend on the canvas
    if _is_math(text, mathtext):
        if _brace_depth(text) > MAX_MATH_DEPTH:
            _warn_plain(text, f"braces nested deeper than {MAX_MATH_DEPTH}")
        else:
            try:
                return _measure(renderer, text, font_size, True), True
            except (ValueError, RecursionError) as exc:  # matplotlib's parse errors
                lines = str(exc).strip().splitlines()
                _warn_plain(text, lines[-1] if lines else type(exc).__name__)
    return _measure(renderer, text, font_size, False), False


def text_extent(text: str, font_size: int, *, mathtext: bool = False) -> TextExtent:
    """Size of ``text`` (one line) drawn at ``font_size`` pixels (see the module notes)."""
    if font_size < 1:
        raise ValueError(f"font size must be >= 1 pixel, got {font_size}")
    with _LOCK:
        return _layout(_clean(text), int(font_size), mathtext)[0]


def text_mask(
    text: str,
    width: int,
    height: int,
    *,
    font_size: int,
    baseline: int,
    mathtext: bool = False,
) -> NDArray[np.float64]:
    """Coverage (0..1, read-only) of ``text`` drawn centred in a ``(height, width)`` band,
    its baseline on row ``baseline`` (from the top), at ``font_size`` pixels; what does not
    fit is cut. The last masks drawn are kept: a video's labels are drawn once."""
    if width < 1 or height < 1:
        raise ValueError(f"text band must be at least 1x1 pixels, got {width}x{height}")
    if font_size < 1:
        raise ValueError(f"font size must be >= 1 pixel, got {font_size}")
    return _mask(_clean(text), int(width), int(height), int(font_size), int(baseline), mathtext)


@functools.lru_cache(maxsize=256)
def _mask(
    line: str, width: int, height: int, font_size: int, baseline: int, mathtext: bool
) -> NDArray[np.float64]:
    out = np.zeros((height, width))
    if line:
        with _LOCK:
            r = _renderer(width, height)
            ext, ismath = _layout(line, font_size, mathtext)
            gc = r.new_gc()
            gc.set_foreground((1.0, 1.0, 1.0))
            # the renderer's rows run from the top (flipy), the baseline on row ``baseline``
            x = (width - ext.width) / 2.0
            r.draw_text(gc, x, baseline, line, _prop(font_size), 0.0, ismath)
            gc.restore()
            out = np.asarray(r.buffer_rgba())[..., 3].astype(np.float64) / 255.0
    out.flags.writeable = False
    return out
