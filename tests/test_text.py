"""harness.render.text: labels measured and drawn with matplotlib (plain, Unicode, mathtext)."""

from __future__ import annotations

import logging

import numpy as np
import pytest

from harness.render.images import grid
from harness.render.text import MAX_LABEL_CHARS, MAX_MATH_DEPTH, text_extent, text_mask

BETA = r"(b) $\beta = \bar{\delta}$"


def _ink_box(mask: np.ndarray) -> tuple[int, int, int, int]:
    """Rows and columns ``(r0, r1, c0, c1)`` (inclusive) of the pixels with ink."""
    rows = np.flatnonzero((mask > 0.5).any(axis=1))
    cols = np.flatnonzero((mask > 0.5).any(axis=0))
    return int(rows[0]), int(rows[-1]), int(cols[0]), int(cols[-1])


def test_mask_puts_the_baseline_on_its_row_and_centres_the_line() -> None:
    m = text_mask("HHH", 120, 40, font_size=20, baseline=30)
    assert m.shape == (40, 120) and 0.0 <= m.min() and m.max() <= 1.0
    r0, r1, c0, c1 = _ink_box(m)
    assert r1 == 29  # capitals stand on the baseline (row 30 is the first below them)
    ext = text_extent("HHH", 20)
    assert abs((r1 - r0 + 1) - ext.ascent) <= 2  # "H" is about the ascent high
    assert abs((c0 + c1) / 2 - 60) <= 1.5  # centred
    assert abs((c1 - c0 + 1) - ext.width) <= 3


def test_extent_grows_with_the_text_and_the_size() -> None:
    a, b = text_extent("smear", 14), text_extent("smear frames", 14)
    assert 0 < a.width < b.width
    big = text_extent("smear", 28)
    assert 1.8 * a.width <= big.width <= 2.2 * a.width
    hg = text_extent("Hg", 20)
    assert hg.ascent > 10 and hg.descent > 2  # "g" goes below the baseline
    with pytest.raises(ValueError, match="font size"):
        text_extent("a", 0)
    with pytest.raises(ValueError, match="1x1"):
        text_mask("a", 0, 10, font_size=8, baseline=5)


def test_greek_and_symbols_draw_as_themselves() -> None:
    for text in ("β", "δ", "n · v"):
        m = text_mask(text, 60, 30, font_size=18, baseline=22)
        assert (m > 0.5).sum() > 10, text  # a glyph, not nothing
    # different letters, different ink
    assert not np.array_equal(
        text_mask("β", 60, 30, font_size=18, baseline=22),
        text_mask("δ", 60, 30, font_size=18, baseline=22),
    )


def test_mathtext_only_when_asked() -> None:
    plain = text_extent(BETA, 20)  # dollar signs and backslashes drawn as characters
    math = text_extent(BETA, 20, mathtext=True)
    assert math.width < 0.6 * plain.width
    mp = text_mask(BETA, 300, 40, font_size=20, baseline=30)
    mm = text_mask(BETA, 300, 40, font_size=20, baseline=30, mathtext=True)
    assert not np.array_equal(mp, mm)
    # the bar over the delta: the last glyph's ink starts higher than a bare delta's
    bare = text_mask(r"(b) $\beta = \delta$", 300, 40, font_size=20, baseline=30, mathtext=True)

    def last_glyph_top(m: np.ndarray) -> int:
        c1 = _ink_box(m)[3]
        return int(np.flatnonzero((m[:, c1 - 10 : c1 + 1] > 0.5).any(axis=1))[0])

    assert last_glyph_top(mm) <= last_glyph_top(bare) - 2
    # a text without an even number of dollar signs is plain in either mode
    np.testing.assert_array_equal(
        text_mask("cost $5", 200, 30, font_size=16, baseline=22),
        text_mask("cost $5", 200, 30, font_size=16, baseline=22, mathtext=True),
    )


def test_math_that_does_not_parse_is_drawn_as_plain_text(
    caplog: pytest.LogCaptureFixture,
) -> None:
    bad = r"bad $\frac{$ math"
    with caplog.at_level(logging.WARNING, logger="harness.render.text"):
        m = text_mask(bad, 300, 40, font_size=16, baseline=30, mathtext=True)
        text_extent(bad, 16, mathtext=True)
    np.testing.assert_array_equal(m, text_mask(bad, 300, 40, font_size=16, baseline=30))
    warned = [r for r in caplog.records if "does not parse" in r.getMessage()]
    assert len(warned) == 1 and "drawn as plain text" in warned[0].getMessage()


@pytest.mark.parametrize(
    "bad",
    [
        r"$\foo$",  # unknown command
        "$$$$",
        "$" + "{" * 98 + "x" + "}" * 98 + "$",  # deeper than the parser's recursion
        "$" + "x^{" * (MAX_MATH_DEPTH + 1) + "x" + "}" * (MAX_MATH_DEPTH + 1) + "$",
    ],
)
def test_hostile_math_is_plain_text(bad: str) -> None:
    m = text_mask(bad, 300, 40, font_size=16, baseline=30, mathtext=True)
    np.testing.assert_array_equal(m, text_mask(bad, 300, 40, font_size=16, baseline=30))


def test_math_nested_up_to_the_limit_is_math() -> None:
    deep = "$" + "x^{" * MAX_MATH_DEPTH + "x" + "}" * MAX_MATH_DEPTH + "$"
    assert text_extent(deep, 16, mathtext=True).width < text_extent(deep, 16).width


def test_long_and_multiline_labels_are_one_short_line() -> None:
    long = "x" * (MAX_LABEL_CHARS * 5)
    assert text_extent(long, 10).width == text_extent("x" * (MAX_LABEL_CHARS - 3) + "...", 10).width
    np.testing.assert_array_equal(
        text_mask("two\nlines", 200, 30, font_size=14, baseline=22),
        text_mask("two lines", 200, 30, font_size=14, baseline=22),
    )


def test_masks_are_read_only_and_repeat_exactly() -> None:
    a = text_mask("smear", 80, 24, font_size=14, baseline=18)
    b = text_mask("smear", 80, 24, font_size=14, baseline=18)
    np.testing.assert_array_equal(a, b)
    with pytest.raises(ValueError, match="read-only"):
        a[0, 0] = 1.0
    assert not text_mask("", 10, 10, font_size=8, baseline=8).any()


def test_grid_draws_figure_labels_as_math() -> None:
    imgs = [np.full((120, 200, 3), 0.5, np.float32)] * 2
    g_math = grid(imgs, labels=["(a) original", BETA], padding=2, mathtext=True)
    g_plain = grid(imgs, labels=["(a) original", BETA], padding=2)
    lh = 16
    np.testing.assert_array_equal(g_math[2 : 2 + lh, 2:202], g_plain[2 : 2 + lh, 2:202])
    band_m, band_p = g_math[2 : 2 + lh, 206:406], g_plain[2 : 2 + lh, 206:406]
    ink_m = np.flatnonzero((band_m.min(axis=2) < 0.5).any(axis=0))
    ink_p = np.flatnonzero((band_p.min(axis=2) < 0.5).any(axis=0))
    assert ink_m[-1] - ink_m[0] < 0.6 * (ink_p[-1] - ink_p[0])  # "β = δ̄", not the source
