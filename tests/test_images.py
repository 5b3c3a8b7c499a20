"""harness.render.images: colour curves, EXR/PNG I/O, digests, comparisons, grids."""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import OpenImageIO as oiio
import pytest

from harness.errors import InputError
from harness.render.images import (
    compare_images,
    difference_image,
    grid,
    image_digest,
    linear_to_srgb,
    read_image,
    rows_sheet,
    srgb_to_linear,
    to_srgb8,
    write_exr,
    write_png,
)


def rgba_image(h: int = 12, w: int = 17, seed: int = 0) -> np.ndarray:
    """Premultiplied RGBA with alpha 0 and 1 pixels and HDR colour in some places."""
    rng = np.random.default_rng(seed)
    img = rng.random((h, w, 4)).astype(np.float32)
    img[0, :, 3] = 0.0
    img[1, :, 3] = 1.0
    img[..., :3] *= img[..., 3:]  # associate
    img[2, 0, :3] = 3.5  # HDR (alpha 1 not implied in EXR; fine for EXR tests)
    return img


def ramp(h: int = 8, w: int = 256) -> np.ndarray:
    x = np.linspace(0.0, 1.0, w, dtype=np.float32)
    return np.broadcast_to(np.stack([x, x**2, 1 - x], axis=1), (h, w, 3)).copy()


# --------------------------------------------------------------------------- sRGB curves


def test_srgb_known_values() -> None:
    # Values by hand from IEC 61966-2-1: 1.055 * 0.5^(1/2.4) - 0.055 = 0.7353569...
    # Inputs as float64: float32(0.0031308) lies just above the breakpoint.
    x = np.array([0.0, 1.0, 0.0031308, 0.5, 0.001, 0.18])
    want = np.array([0.0, 1.0, 0.040449936, 0.7353569, 0.01292, 0.46135613])
    got = linear_to_srgb(x)
    assert got.dtype == np.float32 and got.shape == x.shape
    np.testing.assert_allclose(got, want, rtol=1.2e-7, atol=1e-9)  # float32 rounding
    np.testing.assert_allclose(srgb_to_linear(want), x, rtol=1e-6, atol=1e-9)
    # The two pieces meet (to within the standard's rounding of the constants).
    eps = np.float32(1e-7)
    below, above = linear_to_srgb([0.0031308 - eps, 0.0031308 + eps])
    assert 0 < above - below < 1e-5
    assert srgb_to_linear([0.04045])[0] == pytest.approx(0.04045 / 12.92)


def test_srgb_round_trip_and_alpha_untouched() -> None:
    rng = np.random.default_rng(1)
    img = rng.random((9, 11, 4)).astype(np.float32)
    enc = linear_to_srgb(img)
    np.testing.assert_array_equal(enc[..., 3], img[..., 3])
    assert np.all(enc[..., :3] >= img[..., :3])  # the curve lies above the diagonal on [0,1]
    np.testing.assert_allclose(srgb_to_linear(enc), img, rtol=2e-6, atol=1e-7)
    # Without alpha every channel is encoded; values outside [0,1] are not clipped.
    rgb = linear_to_srgb(img[..., :3])
    np.testing.assert_array_equal(rgb, enc[..., :3])
    assert linear_to_srgb([-0.01])[0] == pytest.approx(-0.1292)
    assert linear_to_srgb([4.0])[0] > 1.0
    assert np.isnan(linear_to_srgb([np.nan])[0])


def test_to_srgb8_quantises_with_rounding() -> None:
    s = np.arange(256) / 255.0
    lin = srgb_to_linear(s)[None, :, None].repeat(3, axis=2)
    np.testing.assert_array_equal(to_srgb8(lin)[0, :, 0], np.arange(256))
    assert to_srgb8(np.full((1, 1, 3), 2.0, np.float32))[0, 0, 0] == 255
    assert to_srgb8(np.full((1, 1, 3), -1.0, np.float32))[0, 0, 0] == 0
    with pytest.raises(ValueError, match="non-finite"):
        to_srgb8(np.full((2, 2, 3), np.nan, np.float32))


# --------------------------------------------------------------------------- EXR


@pytest.mark.parametrize("channels", [1, 3, 4])
def test_exr_round_trip_exact(tmp_path: Path, channels: int) -> None:
    img = rgba_image()[..., :channels]
    path = tmp_path / "img.exr"
    write_exr(path, img)
    got = read_image(path)
    assert got.dtype == np.float32 and got.shape == img.shape
    np.testing.assert_array_equal(got, img)
    inp = oiio.ImageInput.open(str(path))
    spec = inp.spec()
    inp.close()
    assert spec.format == oiio.FLOAT
    assert spec.get_string_attribute("compression") == "zip"
    assert (
        tuple(spec.channelnames)
        == {1: ("Y",), 3: ("R", "G", "B"), 4: ("R", "G", "B", "A")}[channels]
    )
    assert spec.alpha_channel == (3 if channels == 4 else -1)


def test_exr_half_and_deterministic_bytes(tmp_path: Path) -> None:
    img = rgba_image()
    a, b = tmp_path / "a.exr", tmp_path / "b.exr"
    write_exr(a, img, pixel_type="half")
    write_exr(b, img, pixel_type="half")
    assert a.read_bytes() == b.read_bytes()  # no timestamp in the header
    got = read_image(a)
    np.testing.assert_array_equal(got, img.astype(np.float16).astype(np.float32))
    with pytest.raises(ValueError, match="pixel_type"):
        write_exr(a, img, pixel_type="double")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- PNG


def test_png_rgb_round_trip_within_quantisation(tmp_path: Path) -> None:
    img = ramp()
    path = tmp_path / "ramp.png"
    write_png(path, img)
    got = read_image(path)
    assert got.shape == img.shape and got.dtype == np.float32
    # 8-bit sRGB: within half a code value in sRGB (so within 1/255).
    err = np.abs(linear_to_srgb(got) - linear_to_srgb(img))
    assert err.max() <= 0.5 / 255 + 1e-6
    # The stored bytes are exactly floor(srgb*255+0.5) (read back with OIIO, no conversion).
    raw = oiio.ImageInput.open(str(path))
    codes = raw.read_image(oiio.UINT8)
    raw.close()
    np.testing.assert_array_equal(codes, np.floor(linear_to_srgb(img) * 255 + 0.5))


def test_png_rgba_straight_alpha(tmp_path: Path) -> None:
    img = rgba_image()
    img[2, 0, :3] = img[2, 0, 3]  # keep colour <= alpha so 8 bits can hold it
    path = tmp_path / "rgba.png"
    write_png(path, img)
    cfg = oiio.ImageSpec()
    cfg.attribute("oiio:UnassociatedAlpha", 1)
    raw = oiio.ImageInput.open(str(path), cfg)
    assert raw.spec().nchannels == 4
    codes = raw.read_image(oiio.UINT8).astype(np.float64)
    raw.close()
    a = img[..., 3:].astype(np.float64)
    straight = np.divide(img[..., :3], a, out=np.zeros((12, 17, 3)), where=a > 0)
    np.testing.assert_array_equal(codes[..., 3:], np.floor(a * 255 + 0.5))
    np.testing.assert_array_equal(codes[..., :3], np.floor(linear_to_srgb(straight) * 255 + 0.5))
    assert np.all(codes[0, :, :3] == 0)  # colour where alpha is 0
    # read_image gives premultiplied linear again.
    got = read_image(path)
    assert got.shape == img.shape
    np.testing.assert_allclose(got[..., 3], img[..., 3], atol=0.5 / 255 + 1e-7)
    opaque = img[1]
    err = np.abs(linear_to_srgb(got[1, :, :3]) - linear_to_srgb(opaque[:, :3]))
    assert err.max() <= 0.5 / 255 + 1e-6


def test_png_background_composite(tmp_path: Path) -> None:
    # Half-covered red edge pixel (premultiplied) over linear grey 0.2: 0.5*red + 0.5*0.2.
    img = np.zeros((2, 3, 4), np.float32)
    img[0, 0] = (0.5, 0.0, 0.0, 0.5)
    img[0, 1] = (0.8, 0.6, 0.4, 1.0)  # opaque: the colour itself
    # img[0,2] and row 1: fully transparent, so the background
    bg = (0.2, 0.2, 0.2)
    path = tmp_path / "over.png"
    write_png(path, img, background=bg)
    got = read_image(path)
    assert got.shape == (2, 3, 3)
    want = np.empty((2, 3, 3))
    want[...] = bg
    want[0, 0] = (0.6, 0.1, 0.1)
    want[0, 1] = (0.8, 0.6, 0.4)
    err = np.abs(linear_to_srgb(got) - linear_to_srgb(want))
    assert err.max() <= 0.5 / 255 + 1e-6
    with pytest.raises(ValueError, match="background"):
        write_png(path, img, background=(1.0, 1.0))


def test_png_grey(tmp_path: Path) -> None:
    img = ramp()[..., :1]
    path = tmp_path / "grey.png"
    write_png(path, img[..., 0])
    got = read_image(path)
    assert got.shape == (8, 256, 1)
    assert np.abs(linear_to_srgb(got) - linear_to_srgb(img)).max() <= 0.5 / 255 + 1e-6


# --------------------------------------------------------------------------- errors


def test_read_errors(tmp_path: Path) -> None:
    missing = tmp_path / "missing.exr"
    with pytest.raises(InputError, match=r"missing\.exr: no such file"):
        read_image(missing)
    junk = tmp_path / "junk.png"
    junk.write_bytes(b"not a png at all")
    with pytest.raises(InputError, match=r"junk\.png"):
        read_image(junk)
    other = tmp_path / "img.tif"
    buf = oiio.ImageBuf(oiio.ImageSpec(4, 4, 3, oiio.UINT8))
    assert buf.write(str(other))
    with pytest.raises(InputError, match="unsupported image format"):
        read_image(other)


def test_write_errors(tmp_path: Path) -> None:
    img = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(ValueError, match=r"got \(4, 4, 2\)"):
        write_exr(tmp_path / "a.exr", np.zeros((4, 4, 2), np.float32))
    with pytest.raises(ValueError, match="float"):
        write_png(tmp_path / "a.png", np.zeros((4, 4, 3), np.uint8))
    with pytest.raises(ValueError, match=r"a\.png: image has 1 non-finite"):
        bad = img.copy()
        bad[1, 1, 1] = np.inf
        write_png(tmp_path / "a.png", bad)
    with pytest.raises(OSError, match="nodir"):
        write_exr(tmp_path / "nodir" / "a.exr", img)


# --------------------------------------------------------------------------- digest, compare


def test_image_digest() -> None:
    img = rgba_image()
    d = image_digest(img)
    assert len(d) == 64 and d == image_digest(img.copy())
    assert d == image_digest(img.astype(np.float64))  # same float32 values
    assert d == image_digest(np.asfortranarray(img))  # layout does not matter
    changed = img.copy()
    changed[3, 4, 1] = np.nextafter(changed[3, 4, 1], np.float32(2))
    assert image_digest(changed) != d
    assert image_digest(img.reshape(17, 12, 4)) != d  # same bytes, other shape


def test_compare_identical_and_constant_offset() -> None:
    a = ramp()
    same = compare_images(a, a.copy())
    assert same.psnr == math.inf
    assert same.mean_abs == same.max_abs == same.rmse == same.fail_fraction == 0.0
    b = a + np.float32(0.01)
    d = compare_images(a, b)
    assert d.mean_abs == pytest.approx(0.01, rel=1e-4)
    assert d.max_abs == pytest.approx(0.01, rel=1e-4)
    assert d.rmse == pytest.approx(0.01, rel=1e-4)
    assert d.psnr == pytest.approx(40.0, abs=1e-3)  # 10 log10(1 / 1e-4)
    assert d.fail_fraction == 1.0
    assert compare_images(a, b, threshold=0.02).fail_fraction == 0.0


def test_compare_known_fail_fraction() -> None:
    a = np.zeros((4, 5, 3), np.float32)
    b = a.copy()
    b[0, 0, 2] = 0.5  # one pixel, one channel
    b[1, 1, :] = 0.001  # below the threshold
    d = compare_images(a, b, threshold=0.01)
    assert d.fail_fraction == pytest.approx(1 / 20)
    assert d.max_abs == 0.5
    assert d.mean_abs == pytest.approx((0.5 + 3 * 0.001) / 60, rel=1e-5)


def test_compare_matches_oiio() -> None:
    rng = np.random.default_rng(3)
    a = rng.random((20, 30, 3)).astype(np.float32)
    b = (a + rng.normal(0, 0.02, a.shape)).astype(np.float32)
    ours = compare_images(a, b, threshold=0.03)
    bufs = []
    for img in (a, b):
        buf = oiio.ImageBuf(oiio.ImageSpec(30, 20, 3, oiio.FLOAT))
        buf.set_pixels(oiio.ROI(), img)
        bufs.append(buf)
    ref = oiio.ImageBufAlgo.compare(bufs[0], bufs[1], 0.03, 0.03)
    assert ours.mean_abs == pytest.approx(ref.meanerror, rel=1e-6)
    assert ours.max_abs == pytest.approx(ref.maxerror, rel=1e-6)
    assert ours.rmse == pytest.approx(ref.rms_error, rel=1e-6)
    # OIIO's PSNR takes the largest pixel value of the two images as the peak, ours 1.0.
    peak = max(a.max(), b.max())
    assert ours.psnr == pytest.approx(ref.PSNR + 20 * math.log10(1.0 / peak), rel=1e-6)
    assert ours.fail_fraction == pytest.approx(ref.nfail / (20 * 30))


def test_compare_shape_mismatch() -> None:
    with pytest.raises(ValueError, match=r"\(4, 4, 3\) vs \(4, 4, 4\)"):
        compare_images(np.zeros((4, 4, 3)), np.zeros((4, 4, 4)))
    with pytest.raises(ValueError, match="shape"):
        difference_image(np.zeros((4, 4, 3)), np.zeros((5, 4, 3)))


def test_difference_image() -> None:
    a = np.zeros((3, 4, 3), np.float32)
    b = a.copy()
    b[0, 0] = 0.1  # saturates with gain 10
    b[0, 1, 1] = 0.02  # t = 0.2: dark red
    b[0, 2] = np.nan
    d = difference_image(a, b, gain=10.0)
    assert d.shape == (3, 4, 3) and d.dtype == np.float32
    np.testing.assert_allclose(d[0, 0], 1.0, rtol=1e-6)
    np.testing.assert_allclose(d[0, 1], srgb_to_linear([0.6, 0.0, 0.0]), rtol=1e-5)
    np.testing.assert_array_equal(d[0, 2], [1.0, 0.0, 1.0])
    np.testing.assert_array_equal(d[1:], 0.0)
    with pytest.raises(ValueError, match="gain"):
        difference_image(a, b, gain=0.0)


# --------------------------------------------------------------------------- grid


def test_grid_layout_and_centring() -> None:
    big = np.full((20, 30, 3), 0.5, np.float32)
    small = np.full((10, 10, 3), 0.25, np.float32)
    g = grid([big, small, big], columns=2, padding=4, background=(1.0, 0.0, 0.0))
    assert g.shape == (2 * 20 + 3 * 4, 2 * 30 + 3 * 4, 3) and g.dtype == np.float32
    np.testing.assert_array_equal(g[4:24, 4:34], 0.5)
    # small image centred in cell (0, 1): cell spans x 38..68, y 4..24
    np.testing.assert_array_equal(g[9:19, 48:58], 0.25)
    red = np.array([1.0, 0.0, 0.0], np.float32)
    assert np.all(g[4:9, 38:68] == red)
    assert np.all(g[0:4] == red) and np.all(g[:, 34:38] == red)  # padding
    assert np.all(g[28:48, 38:68] == red)  # the unused fourth cell is background
    assert grid([big, small]).shape == (20 + 16, 30 + 30 + 24, 3)  # default: one row


def test_grid_channels() -> None:
    grey = np.full((5, 6), 0.3, np.float32)
    rgba = np.zeros((5, 6, 4), np.float32)
    g = grid([grey, rgba], padding=0)
    assert g.shape == (5, 12, 4)
    assert np.all(g[:, :6] == np.array([0.3, 0.3, 0.3, 1.0], np.float32))  # opaque grey
    np.testing.assert_array_equal(g[:, 6:], 0.0)  # transparent image stays transparent


def test_grid_labels_draw_and_are_deterministic() -> None:
    imgs = [np.full((64, 96, 3), 0.5, np.float32), np.full((40, 40, 3), 0.2, np.float32)]
    g = grid(imgs, labels=["smear", "baseline"], padding=2)
    lh = 16  # max(16, 0.1 * 64)
    assert g.shape == (lh + 64 + 4, 2 * 96 + 6, 3)
    band0 = g[2 : 2 + lh, 2 : 2 + 96]
    band1 = g[2 : 2 + lh, 100 : 100 + 96]
    for band in (band0, band1):
        ink = band.min(axis=2) < 0.5
        assert 20 < ink.sum() < band.shape[0] * band.shape[1] // 2
        cols = np.flatnonzero(ink.any(axis=0))
        assert abs((cols[0] + cols[-1]) / 2 - 48) <= 3  # centred
    assert not np.array_equal(band0, band1)
    assert image_digest(grid(imgs, labels=["smear", "baseline"], padding=2)) == image_digest(g)
    # Text colour is blended in linear space between background and label_color.
    red = grid(imgs, labels=["smear", ""], padding=2, label_color=(1.0, 0.0, 0.0))
    assert red[2 : 2 + lh, 2:98, 0].min() == 1.0
    np.testing.assert_array_equal(red[2 : 2 + lh, 100:196], 1.0)  # empty label: nothing
    big = grid(imgs, labels=["a", "b"], label_height=30, font_size=24)
    assert big.shape[0] == 30 + 64 + 16


def test_grid_errors() -> None:
    img = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(ValueError, match="no images"):
        grid([])
    with pytest.raises(ValueError, match="1 labels for 2 images"):
        grid([img, img], labels=["a"])
    with pytest.raises(ValueError, match="image 1"):
        grid([img, np.zeros((4, 4, 2), np.float32)])
    with pytest.raises(ValueError, match="columns"):
        grid([img], columns=0)
    with pytest.raises(ValueError, match="padding"):
        grid([img], padding=-1)


def _solid(h: int, w: int, k: int) -> np.ndarray:
    """An (h, w) image of a color of its own (k-th), for finding it in a sheet."""
    img = np.zeros((h, w, 3), np.float32)
    img[..., k % 3] = 0.2 + 0.1 * (k // 3)
    return img


def _box_of(sheet: np.ndarray, img: np.ndarray) -> tuple[int, int, int, int]:
    """(top, left, height, width) of the pixels of the sheet that have img's color."""
    ys, xs = np.nonzero(np.abs(sheet[..., :3] - img[0, 0]).max(axis=2) < 0.02)
    return ys.min(), xs.min(), ys.max() - ys.min() + 1, xs.max() - xs.min() + 1


def test_rows_sheet_fills_each_row_with_images_of_one_height():
    # rows [strip], [square, square, tall] (a thin strip would leave them too low), [thin
    # strip], [small]
    sizes = [(100, 500), (200, 200), (200, 200), (300, 150), (50, 600), (90, 200)]
    imgs = [_solid(h, w, k) for k, (h, w) in enumerate(sizes)]
    sheet = rows_sheet(imgs, width=516, row_height=120, padding=8)
    assert sheet.shape[1] == 516 and sheet.shape[2] == 3
    boxes = [_box_of(sheet, im) for im in imgs]
    # the first strip alone fills the width at its own height (no scaling)
    assert boxes[0] == (8, 8, 100, 500)
    # squares and the tall one share a row: one height, widths in their aspect, to the edges
    (t1, l1, h1, w1), (t2, l2, h2, w2), (t3, l3, h3, w3) = boxes[1:4]
    assert t1 == t2 == t3 and h1 == h2 == h3
    assert l1 == 8 and l3 + w3 == 516 - 8 and l2 == l1 + w1 + 8 and l3 == l2 + w2 + 8
    for (_, _, h, w), (h0, w0) in zip(boxes[1:4], sizes[1:4], strict=True):
        assert abs(w - h * w0 / h0) <= 1
    assert h1 == 193  # (516 - 4 * 8) / 2.5, above the target: better than 33 px with the strip
    # the thin strip alone, scaled down to the width
    assert boxes[4] == (8 + 100 + 8 + 193 + 8, 8, 41, 500)
    # the last row, which does not fill the width: at the target height, centred
    _, left, h, w = boxes[5]
    assert (h, w) == (120, 267) and abs(left - (516 - 267) // 2) <= 1
    assert image_digest(rows_sheet(imgs, width=516, row_height=120)) == image_digest(sheet)


def test_rows_sheet_enlarges_at_most_max_scale_and_labels():
    small = _solid(20, 40, 0)
    sheet = rows_sheet([small], width=216, row_height=100, max_scale=1.5, padding=8)
    assert _box_of(sheet, small)[2:] == (30, 60)  # 1.5x, centred: not the 100 px asked
    labelled = rows_sheet([small, _solid(20, 40, 1)], labels=["a", ""], label_height=20)
    t, left, _, w = _box_of(labelled, small)
    band = labelled[t - 20 : t, left : left + w]
    assert band.min() < 0.5  # dark glyphs of "a" over the white band
    t2, l2, _, w2 = _box_of(labelled, _solid(20, 40, 1))
    assert labelled[t2 - 20 : t2, l2 : l2 + w2].min() == 1.0  # "" draws nothing


def test_rows_sheet_rejects_bad_input():
    img = np.zeros((4, 4, 3), np.float32)
    with pytest.raises(ValueError, match="no images"):
        rows_sheet([])
    with pytest.raises(ValueError, match="1 labels for 2 images"):
        rows_sheet([img, img], labels=["a"])
    with pytest.raises(ValueError, match="max_scale must be >= 1"):
        rows_sheet([img], max_scale=0.5)
    with pytest.raises(ValueError, match="leave no room"):
        rows_sheet([img], width=10, padding=8)
