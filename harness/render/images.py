"""Image files, colour encoding, comparison and contact sheets.

Images in memory are ``(H,W,C)`` float32 arrays of **linear** values (``C`` = 1, 3 or 4;
a 2-D ``(H,W)`` array is read as one channel). Files follow their own format's conventions,
and this module converts at the boundary:

* **EXR** (:func:`write_exr`, :func:`read_image`): linear values stored as they are, float32
  (or half on request), ZIP compression, channels ``R,G,B[,A]`` (``Y`` for one channel).
* **PNG** (:func:`write_png`, :func:`read_image`): 8-bit sRGB, encoded with the exact
  IEC 61966-2-1 curve (:func:`linear_to_srgb`) and quantised with rounding,
  ``floor(clip(srgb, 0, 1) * 255 + 0.5)``.

Alpha convention
----------------
An RGBA image in memory has **associated (premultiplied) alpha**: the colour channels hold
the pixel colour over black, and alpha is the coverage. This is what Mitsuba 3's ``hdrfilm``
with ``pixel_format="rgba"`` produces (rays that miss contribute 0 colour and 0 alpha, an
edge pixel half covered holds half the surface colour) and what OpenEXR specifies, so EXR
files are written and read without any conversion. Compositing over a linear background
``bg`` is then ``rgb + bg * (1 - alpha)``.

PNG stores *straight* (unassociated) alpha, so :func:`write_png` without a background
divides the colour by alpha before encoding (colour where alpha is 0 is written as 0) and
:func:`read_image` multiplies it back after decoding. With a ``background``,
:func:`write_png` composites and writes an opaque RGB file.

Comparison (:func:`compare_images`, :func:`difference_image`) and layout (:func:`grid`, with
text labels drawn by OpenImageIO's bundled Droid fonts) work on the same linear arrays. All
pixel work is vectorised numpy; OpenImageIO is used only for file I/O and text rasterising.
"""

from __future__ import annotations

import hashlib
import logging
import math
import os
from collections.abc import Sequence
from typing import Literal, NamedTuple

import numpy as np
import OpenImageIO as oiio
from numpy.typing import ArrayLike, NDArray

from harness.errors import InputError
from harness.render.text import FONT_FAMILY, text_extent, text_mask

__all__ = [
    "ImageDiff",
    "compare_images",
    "difference_image",
    "grid",
    "image_digest",
    "label_band",
    "linear_to_srgb",
    "read_exr_layers",
    "read_image",
    "srgb_to_linear",
    "to_srgb8",
    "write_exr",
    "write_png",
]

log = logging.getLogger(__name__)

FloatImage = NDArray[np.float32]
PathLike = str | os.PathLike[str]

#: IEC 61966-2-1 constants: linear breakpoint, its encoded value, slope, offset, exponent.
_LIN_BREAK = 0.0031308
_SRGB_BREAK = 0.04045
_SLOPE = 12.92
_A = 0.055
_GAMMA = 2.4


# --------------------------------------------------------------------------- colour curves


def _colour_slice(x: NDArray[np.float64]) -> NDArray[np.float64]:
    """The part of ``x`` the sRGB curves apply to: all but alpha of an (H,W,4) image."""
    return x[..., :3] if x.ndim == 3 and x.shape[2] == 4 else x


def linear_to_srgb(x: ArrayLike) -> FloatImage:
    """Encode linear values with the IEC 61966-2-1 sRGB curve.

    ``12.92 x`` for ``x <= 0.0031308``, else ``1.055 x^(1/2.4) - 0.055``, evaluated in
    float64 and rounded once to float32. Values are not clipped: negatives follow the
    linear segment, values above 1 follow the power segment, NaN stays NaN.

    Parameters
    ----------
    x : array_like of float, any shape
        Linear values. For an ``(H,W,4)`` array the 4th (alpha) channel is copied unchanged.

    Returns
    -------
    array of float32, same shape as ``x``
        sRGB-encoded values (1.0 maps to 1.0, 0.5 to about 0.7353569).
    """
    out = np.array(x, dtype=np.float64)
    c = _colour_slice(out)
    lo = c <= _LIN_BREAK
    hi = (1.0 + _A) * np.power(np.maximum(c, _LIN_BREAK), 1.0 / _GAMMA) - _A
    c[...] = np.where(lo, _SLOPE * c, hi)
    return out.astype(np.float32)


def srgb_to_linear(x: ArrayLike) -> FloatImage:
    """Decode sRGB values with the IEC 61966-2-1 curve (inverse of :func:`linear_to_srgb`).

    ``s / 12.92`` for ``s <= 0.04045``, else ``((s + 0.055) / 1.055)^2.4``, evaluated in
    float64 and rounded once to float32; no clipping.

    Parameters
    ----------
    x : array_like of float, any shape
        sRGB-encoded values. For an ``(H,W,4)`` array the alpha channel is copied unchanged.

    Returns
    -------
    array of float32, same shape as ``x``
        Linear values.
    """
    out = np.array(x, dtype=np.float64)
    c = _colour_slice(out)
    lo = c <= _SRGB_BREAK
    hi = np.power((np.maximum(c, _SRGB_BREAK) + _A) / (1.0 + _A), _GAMMA)
    c[...] = np.where(lo, c / _SLOPE, hi)
    return out.astype(np.float32)


# --------------------------------------------------------------------------- validation


def _as_image(
    img: ArrayLike, *, what: str = "image", channels: Sequence[int] = (1, 3, 4)
) -> NDArray[np.float64]:
    """``img`` as a float64 (H,W,C) array, or a ValueError that says what is wrong."""
    a = np.asarray(img)
    if a.dtype.kind != "f":
        raise ValueError(f"{what}: expected a float array of linear values, got dtype {a.dtype}")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in channels:
        allowed = ", ".join(str(c) for c in channels)
        raise ValueError(
            f"{what}: expected shape (H,W) or (H,W,C) with C in {{{allowed}}}, got {a.shape}"
        )
    if a.shape[0] == 0 or a.shape[1] == 0:
        raise ValueError(f"{what}: image is empty, shape {a.shape}")
    return a.astype(np.float64, copy=False)


def _as_rgb(value: Sequence[float] | ArrayLike, name: str) -> NDArray[np.float64]:
    """A colour argument as a (3,) float64 array."""
    c = np.asarray(value, dtype=np.float64).reshape(-1)
    if c.shape != (3,) or not np.all(np.isfinite(c)):
        raise ValueError(f"{name} must be 3 finite linear RGB values, got {value!r}")
    return c


# --------------------------------------------------------------------------- 8-bit encoding


def to_srgb8(img: ArrayLike, *, background: Sequence[float] | None = None) -> NDArray[np.uint8]:
    """Quantise a linear image to 8-bit sRGB, as written to PNG and video.

    Parameters
    ----------
    img : (H,W) or (H,W,C) float array, C in {1,3,4}
        Linear image; RGBA has associated (premultiplied) alpha (see the module docstring).
    background : (3,) floats, optional
        Linear RGB background. When given and ``img`` has alpha, the image is composited,
        ``rgb + background * (1 - alpha)`` (alpha clipped to [0,1]), and RGB is returned.
        Ignored for images without alpha.

    Returns
    -------
    (H,W,C') uint8 array
        ``floor(clip(linear_to_srgb(rgb), 0, 1) * 255 + 0.5)``. Without a background an RGBA
        image stays RGBA with straight (un-premultiplied) colour, as PNG stores it, and alpha
        quantised linearly; ``C' = C`` except RGBA with a background gives 3.

    Raises
    ------
    ValueError
        Bad shape, or NaN/inf pixels (8-bit files cannot hold them).
    """
    a = _as_image(img)
    if not np.all(np.isfinite(a)):
        n = int(np.count_nonzero(~np.isfinite(a)))
        raise ValueError(f"image has {n} non-finite values (NaN or inf); cannot quantise")
    if a.shape[2] == 4:
        rgb, alpha = a[..., :3], np.clip(a[..., 3:], 0.0, 1.0)
        if background is not None:
            bg = _as_rgb(background, "background")
            a = rgb + bg * (1.0 - alpha)
        else:
            straight = np.divide(rgb, alpha, out=np.zeros_like(rgb), where=alpha > 0.0)
            a = np.concatenate([straight, alpha], axis=2)
    enc = linear_to_srgb(a).astype(np.float64)
    return np.floor(np.clip(enc, 0.0, 1.0) * 255.0 + 0.5).astype(np.uint8)


# --------------------------------------------------------------------------- file I/O


def _channel_names(c: int) -> list[str]:
    return {1: ["Y"], 3: ["R", "G", "B"], 4: ["R", "G", "B", "A"]}[c]


def _write(path: PathLike, pixels: NDArray[np.generic], spec: oiio.ImageSpec, kind: str) -> None:
    """Write one image with OpenImageIO, raising OSError that names the file on failure."""
    name = os.fspath(path)
    out = oiio.ImageOutput.create(name)
    if out is None:
        raise OSError(f"{name}: cannot create a {kind} writer: {oiio.geterror()}")
    try:
        ok = out.open(name, spec) and out.write_image(np.ascontiguousarray(pixels))
        if not ok:
            raise OSError(f"{name}: cannot write {kind}: {out.geterror() or oiio.geterror()}")
    finally:
        out.close()
    log.debug(
        "wrote %s %s (%dx%d, %d channels)", kind, name, spec.width, spec.height, spec.nchannels
    )


def write_exr(
    path: PathLike,
    img: ArrayLike,
    *,
    pixel_type: Literal["float", "half"] = "float",
    layers: dict[str, ArrayLike] | None = None,
) -> None:
    """Write a linear image to an OpenEXR file.

    Parameters
    ----------
    path : str or PathLike
        Output file (its folder must exist).
    img : (H,W) or (H,W,C) float array, C in {1,3,4}
        Linear values, written as they are; channels ``Y``, ``R,G,B`` or ``R,G,B,A``
        (premultiplied alpha, as OpenEXR specifies). This is the image viewers show.
    pixel_type : {"float", "half"}
        32-bit float (exact round trip) or 16-bit half (rounded to nearest).
    layers : dict of name -> (H,W,C) float array, optional
        Extra layers stored beside the main image as channels ``name.R``, ``name.G``, ...
        (``name.X,Y,Z`` for a layer called ``normal``); read back with
        :func:`read_exr_layers`. Used for the raw (not denoised) beauty and the albedo and
        normal buffers the denoiser saw.

    Raises
    ------
    ValueError
        Bad shape or pixel type.
    OSError
        The file cannot be written.
    """
    if pixel_type not in ("float", "half"):
        raise ValueError(f"pixel_type must be 'float' or 'half', got {pixel_type!r}")
    a = _as_image(img, what=f"{os.fspath(path)}").astype(np.float32)
    h, w, c = a.shape
    names = _channel_names(c)
    planes = [a]
    for layer, values in (layers or {}).items():
        if not layer.isidentifier():
            raise ValueError(f"EXR layer name must be an identifier, got {layer!r}")
        b = _as_image(values, what=f"{os.fspath(path)} layer {layer}").astype(np.float32)
        if b.shape[:2] != (h, w):
            raise ValueError(f"layer {layer!r} is {b.shape[:2]}, the image is {(h, w)}")
        suffixes = ["X", "Y", "Z"] if layer == "normal" and b.shape[2] == 3 else None
        names += [f"{layer}.{x}" for x in (suffixes or _channel_names(b.shape[2]))]
        planes.append(b)
    a = np.concatenate(planes, axis=2) if len(planes) > 1 else a
    spec = oiio.ImageSpec(w, h, a.shape[2], oiio.FLOAT if pixel_type == "float" else oiio.HALF)
    spec.channelnames = tuple(names)
    spec.alpha_channel = 3 if c == 4 else -1
    spec.attribute("compression", "zip")
    spec.attribute("DateTime", "")  # otherwise OIIO stamps capDate: same pixels, other bytes
    _write(path, a, spec, "EXR")


def write_png(path: PathLike, img: ArrayLike, *, background: Sequence[float] | None = None) -> None:
    """Write a linear image as an 8-bit sRGB PNG.

    Parameters
    ----------
    path : str or PathLike
        Output file (its folder must exist).
    img : (H,W) or (H,W,C) float array, C in {1,3,4}
        Linear image; RGBA has premultiplied alpha (see the module docstring).
    background : (3,) floats, optional
        Linear RGB to composite an RGBA image over; the PNG is then opaque RGB. Without it
        an RGBA image is written as RGBA with straight alpha (colour divided by alpha).

    Raises
    ------
    ValueError
        Bad shape, non-finite pixels or bad background.
    OSError
        The file cannot be written.

    Notes
    -----
    Quantisation is ``floor(clip(linear_to_srgb(x), 0, 1) * 255 + 0.5)`` (:func:`to_srgb8`),
    so :func:`read_image` recovers each colour value to within half an 8-bit step in sRGB.
    """
    name = os.fspath(path)
    try:
        q = to_srgb8(img, background=background)
    except ValueError as err:
        raise ValueError(f"{name}: {err}") from None
    h, w, c = q.shape
    spec = oiio.ImageSpec(w, h, c, oiio.UINT8)
    spec.channelnames = tuple(_channel_names(c))
    spec.alpha_channel = 3 if c == 4 else -1
    spec.attribute("oiio:UnassociatedAlpha", 1)  # our alpha is already straight: store as is
    spec.attribute("oiio:ColorSpace", "srgb_rec709_scene")
    _write(path, q, spec, "PNG")


def read_image(path: PathLike) -> FloatImage:
    """Read a PNG or EXR file into a linear float32 image.

    Parameters
    ----------
    path : str or PathLike
        A PNG (8- or 16-bit; decoded with :func:`srgb_to_linear`, straight alpha turned into
        premultiplied alpha) or OpenEXR file (values as stored, all channels in file order,
        first subimage/part only).

    Returns
    -------
    (H,W,C) float32 array
        Linear image.

    Raises
    ------
    InputError
        The file is missing, unreadable, or in another format.
    """
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise InputError(name, "no such file")
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)  # PNG: get straight alpha, convert here
    inp = oiio.ImageInput.open(name, config)
    if inp is None:
        raise InputError(name, f"cannot read image: {oiio.geterror() or 'unknown format'}")
    try:
        fmt = inp.format_name()
        spec = inp.spec()
        if fmt not in ("png", "openexr"):
            raise InputError(name, f"unsupported image format {fmt!r} (expected PNG or EXR)")
        if fmt == "png":
            native = oiio.UINT16 if spec.format == oiio.UINT16 else oiio.UINT8
            raw = inp.read_image(native)
        else:
            raw = inp.read_image(oiio.FLOAT)
        if raw is None:
            raise InputError(name, f"cannot read pixels: {inp.geterror() or oiio.geterror()}")
        alpha_channel = spec.alpha_channel
    finally:
        inp.close()
    pixels = np.asarray(raw)
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if fmt == "openexr":
        main = [i for i, n in enumerate(spec.channelnames) if "." not in n]
        if len(main) < pixels.shape[2]:  # extra layers: the main image only
            pixels = pixels[:, :, main or list(range(pixels.shape[2]))]
        return np.ascontiguousarray(pixels, dtype=np.float32)
    enc = pixels.astype(np.float64) / float(np.iinfo(pixels.dtype).max)
    c = enc.shape[2]
    alpha = alpha_channel if 0 <= alpha_channel < c else (c - 1 if c in (2, 4) else -1)
    colour = [i for i in range(c) if i != alpha]
    lin = enc.copy()
    lin[..., colour] = srgb_to_linear(enc[..., colour]).astype(np.float64)
    if alpha >= 0:
        lin[..., colour] *= enc[..., alpha : alpha + 1]
    return lin.astype(np.float32)


def read_exr_layers(path: PathLike) -> dict[str, FloatImage]:
    """Every layer of an OpenEXR file: ``""`` for the main image, then each named layer
    (``raw``, ``albedo``, ``normal``, ...) as an ``(H,W,C)`` float32 array, channels in
    the order they were written (``R,G,B,A``; ``X,Y,Z``)."""
    name = os.fspath(path)
    if not os.path.isfile(name):
        raise InputError(name, "no such file")
    inp = oiio.ImageInput.open(name)
    if inp is None or inp.format_name() != "openexr":
        raise InputError(name, "not an OpenEXR file")
    try:
        names = list(inp.spec().channelnames)
        raw = inp.read_image(oiio.FLOAT)
        if raw is None:
            raise InputError(name, f"cannot read pixels: {inp.geterror() or oiio.geterror()}")
    finally:
        inp.close()
    pixels = np.asarray(raw).reshape(raw.shape[0], raw.shape[1], -1)
    order = {x: i for i, x in enumerate("RGBAXYZ")}
    groups: dict[str, list[tuple[int, str]]] = {}
    for i, n in enumerate(names):
        layer, _, ch = n.rpartition(".")
        groups.setdefault(layer, []).append((i, ch))
    out = {}
    for layer, chans in groups.items():
        chans.sort(key=lambda t: order.get(t[1], 99))
        out[layer] = np.ascontiguousarray(pixels[:, :, [i for i, _ in chans]], dtype=np.float32)
    return out


# --------------------------------------------------------------------------- digests, diffs


def image_digest(img: ArrayLike) -> str:
    """SHA-256 of an image's float32 values and shape, for determinism checks.

    Parameters
    ----------
    img : array_like, any shape
        Converted to C-contiguous float32 first (so float64 inputs that round to the same
        float32 values give the same digest). ``-0.0`` and ``0.0`` differ, as do NaN payloads.

    Returns
    -------
    str
        64 hex digits.
    """
    a = np.ascontiguousarray(img, dtype=np.float32)
    h = hashlib.sha256()
    h.update(("float32" + repr(tuple(a.shape))).encode())
    h.update(a.tobytes())
    return h.hexdigest()


class ImageDiff(NamedTuple):
    """Error statistics of one image against another, over all pixels and channels.

    Attributes
    ----------
    mean_abs : float
        Mean of ``|a - b|``.
    max_abs : float
        Largest ``|a - b|``.
    rmse : float
        ``sqrt(mean((a - b)^2))``.
    psnr : float
        ``10 log10(1 / mse)`` in dB for a peak value of 1.0; ``inf`` when identical.
    fail_fraction : float
        Fraction of pixels where any channel differs by more than the threshold (the pixel
        count OpenImageIO's ``compare`` reports as ``nfail``, divided by H*W).
    """

    mean_abs: float
    max_abs: float
    rmse: float
    psnr: float
    fail_fraction: float


def _pair(a: ArrayLike, b: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    x = np.asarray(a, dtype=np.float64)
    y = np.asarray(b, dtype=np.float64)
    if x.shape != y.shape:
        raise ValueError(f"images differ in shape: {x.shape} vs {y.shape}")
    if x.ndim == 2:
        x, y = x[:, :, None], y[:, :, None]
    if x.ndim != 3 or x.size == 0:
        raise ValueError(f"expected non-empty (H,W) or (H,W,C) images, got shape {x.shape}")
    return x, y


def compare_images(a: ArrayLike, b: ArrayLike, *, threshold: float = 1.0 / 255.0) -> ImageDiff:
    """Compare two images of the same shape.

    Parameters
    ----------
    a, b : (H,W) or (H,W,C) float arrays
        Linear images; every channel (alpha included) counts. NaNs make the results NaN.
    threshold : float
        A pixel fails when any channel differs by strictly more than this (default one 8-bit
        step, 1/255).

    Returns
    -------
    ImageDiff
        ``mean_abs, max_abs, rmse, psnr, fail_fraction``.

    Raises
    ------
    ValueError
        The shapes differ, or are not images.
    """
    x, y = _pair(a, b)
    d = np.abs(x - y)
    mse = float(np.mean(d * d))
    if math.isnan(mse):
        psnr = math.nan
    else:
        psnr = math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)
    fails = np.any(d > threshold, axis=2)
    return ImageDiff(
        mean_abs=float(np.mean(d)),
        max_abs=float(np.max(d)),
        rmse=math.sqrt(mse),
        psnr=psnr,
        fail_fraction=float(np.mean(fails)),
    )


def difference_image(a: ArrayLike, b: ArrayLike, *, gain: float = 10.0) -> FloatImage:
    """Heat map of ``|a - b|`` for people to look at.

    The per-pixel error is the largest ``|a - b|`` over the channels (alpha included), times
    ``gain``, clipped to [0, 1], then coloured black → red → yellow → white (equal thirds of
    the range, ramps defined in sRGB display values). Pixels where either image is NaN or
    inf are magenta.

    Parameters
    ----------
    a, b : (H,W) or (H,W,C) float arrays of the same shape
    gain : float
        Error scale; with the default 10 an error of 0.1 saturates to white.

    Returns
    -------
    (H,W,3) float32 array
        Linear RGB (write it with :func:`write_png` to see the intended colours).
    """
    if not (gain > 0 and math.isfinite(gain)):
        raise ValueError(f"gain must be a positive finite number, got {gain!r}")
    x, y = _pair(a, b)
    d = np.abs(x - y)
    bad = ~np.all(np.isfinite(d), axis=2)
    t = np.clip(np.max(np.nan_to_num(d, nan=0.0, posinf=0.0), axis=2) * gain, 0.0, 1.0)
    ramps = np.clip(3.0 * t[..., None] - np.array([0.0, 1.0, 2.0]), 0.0, 1.0)
    ramps[bad] = (1.0, 0.0, 1.0)
    return srgb_to_linear(ramps)


# --------------------------------------------------------------------------- contact sheets


def _baseline(band: int, font_size: int) -> int:
    """Baseline row that centres a line of ``font_size`` text ("Hg": ascent and descent)
    vertically in a band of ``band`` rows."""
    ref = text_extent("Hg", font_size)
    return round((band - (ref.ascent + ref.descent)) / 2 + ref.ascent)


def _label_font(
    labels: Sequence[str],
    cell_w: int,
    label_height: int,
    font_size: int | None,
    mathtext: bool = False,
) -> tuple[int, int]:
    """Font size (shrunk so the widest label fits the cell) and baseline row in the band."""
    fs = font_size if font_size is not None else max(6, round(0.7 * label_height))
    if font_size is None:
        widest = max(text_extent(s, fs, mathtext=mathtext).width for s in labels if s)
        if widest > cell_w - 2:
            fs = max(6, math.floor(fs * (cell_w - 2) / widest))
    return fs, _baseline(label_height, fs)


def label_band(cell_height: int) -> int:
    """Rows of a :func:`grid`'s label band over cells ``cell_height`` rows high, by default:
    ``max(16, round(0.1 * cell_height))`` (the figures also size their colorbar's text by
    it, :func:`with_weight_colorbar`)."""
    return max(16, round(0.1 * cell_height))


def grid(
    images: Sequence[ArrayLike],
    *,
    labels: Sequence[str] | None = None,
    columns: int | None = None,
    padding: int = 8,
    background: Sequence[float] = (1.0, 1.0, 1.0),
    label_height: int | None = None,
    font_size: int | None = None,
    label_color: Sequence[float] = (0.0, 0.0, 0.0),
    mathtext: bool = False,
) -> FloatImage:
    """Lay images out in a grid (a contact sheet), with optional text labels above each.

    Every cell is as large as the largest image (max height × max width); each image is
    centred in its cell, cells fill rows left to right, and ``padding`` pixels of background
    surround and separate the cells. With labels, each cell gets a band of ``label_height``
    rows above it in which the label is drawn, centred, in matplotlib's bundled DejaVu Sans
    (:mod:`harness.render.text`).

    Parameters
    ----------
    images : sequence of (H_i,W_i) or (H_i,W_i,C_i) float arrays, C_i in {1,3,4}
        Linear images; sizes may differ. Grey images are repeated to RGB.
    labels : sequence of str, optional
        One per image (``""`` draws nothing).
    columns : int, optional
        Cells per row; default all images in one row.
    padding : int
        Background pixels around and between cells.
    background : (3,) floats
        Linear RGB of padding, label bands and the unused part of cells (opaque).
    label_height : int, optional
        Rows of each label band; default :func:`label_band` of the cell height,
        ``max(16, round(0.1 * cell height))``.
    font_size : int, optional
        Label size in pixels; default ``round(0.7 * label_height)``, shrunk (to no less than
        6) so the widest label fits the cell width. A size given here is used as is (long
        labels are then clipped at the cell edges).
    label_color : (3,) floats
        Linear RGB of the text; blended with the background by glyph coverage in linear
        space.
    mathtext : bool
        Draw math between dollar signs in the labels with matplotlib's mathtext
        (``r"$\\beta = \\bar{\\delta}$"``); a label whose math does not parse is drawn as
        plain text. Off by default: dollar signs are then plain characters.

    Returns
    -------
    (H,W,3) or (H,W,4) float32 array
        ``H = rows * (label_height + cell_h) + (rows + 1) * padding`` and
        ``W = columns * cell_w + (columns + 1) * padding``. Four channels when any input has
        alpha: background, labels and 3-channel images are opaque, RGBA images keep their
        (premultiplied) pixels.

    Raises
    ------
    ValueError
        No images, a bad image shape, a label count that differs from the image count, or a
        bad option.

    Examples
    --------
    >>> sheet = grid([render_a, render_b], labels=["before", "after"])  # doctest: +SKIP
    >>> write_png("sheet.png", sheet)  # doctest: +SKIP
    """
    imgs = _sheet_images("grid", images, labels)
    n = len(imgs)
    ncols = n if columns is None else columns
    if ncols < 1:
        raise ValueError(f"grid: columns must be >= 1, got {columns}")
    ncols = min(ncols, n)
    nrows = -(-n // ncols)
    if padding < 0:
        raise ValueError(f"grid: padding must be >= 0, got {padding}")
    bg = _as_rgb(background, "background")
    ink = _as_rgb(label_color, "label_color")
    nch = 4 if any(im.shape[2] == 4 for im in imgs) else 3

    cell_h = max(im.shape[0] for im in imgs)
    cell_w = max(im.shape[1] for im in imgs)
    draw_labels = labels is not None and any(labels)
    if label_height is None:
        lh = label_band(cell_h) if draw_labels else 0
    else:
        if label_height < 0:
            raise ValueError(f"grid: label_height must be >= 0, got {label_height}")
        lh = label_height
    if font_size is not None and font_size < 1:
        raise ValueError(f"grid: font_size must be >= 1, got {font_size}")

    step_y, step_x = lh + cell_h + padding, cell_w + padding
    out = _blank_sheet(nrows * step_y + padding, ncols * step_x + padding, nch, bg)

    text = list(labels) if labels is not None and draw_labels and lh > 0 else [""] * n
    if any(text):
        fs, baseline = _label_font(text, cell_w, lh, font_size, mathtext)
        log.debug("grid labels: band %d px, %s %d px, baseline %d", lh, FONT_FAMILY, fs, baseline)
    for i, im in enumerate(imgs):
        top, left = padding + (i // ncols) * step_y, padding + (i % ncols) * step_x
        if text[i]:
            _put_label(out, text[i], top, left, cell_w, lh, fs, baseline, ink, mathtext)
        h, w, _ = im.shape
        _put_image(out, im, top + lh + (cell_h - h) // 2, left + (cell_w - w) // 2)
    return out.astype(np.float32)


def _sheet_images(
    who: str, images: Sequence[ArrayLike], labels: Sequence[str] | None
) -> list[NDArray[np.float64]]:
    """The images of a sheet (:func:`grid`, :func:`rows_sheet`) as ``(H,W,C)`` arrays,
    checked, with ``labels`` one per image when given."""
    if len(images) == 0:
        raise ValueError(f"{who}: no images given")
    imgs = [_as_image(im, what=f"{who}: image {i}") for i, im in enumerate(images)]
    if labels is not None and len(labels) != len(imgs):
        raise ValueError(f"{who}: {len(labels)} labels for {len(imgs)} images")
    return imgs


def _blank_sheet(h: int, w: int, nch: int, bg: NDArray[np.float64]) -> NDArray[np.float64]:
    """An ``(h,w,nch)`` sheet of the background color (opaque)."""
    out = np.empty((h, w, nch), np.float64)
    out[..., :3] = bg
    if nch == 4:
        out[..., 3] = 1.0
    return out


def _put_label(
    out: NDArray[np.float64],
    text: str,
    top: int,
    left: int,
    width: int,
    height: int,
    font_size: int,
    baseline: int,
    ink: NDArray[np.float64],
    mathtext: bool = False,
) -> None:
    """Draw ``text`` centred in the band ``out[top:top+height, left:left+width]``, blended
    with what is there by glyph coverage (linear)."""
    m = text_mask(text, width, height, font_size=font_size, baseline=baseline, mathtext=mathtext)
    m = m[..., None]
    band = out[top : top + height, left : left + width, :3]
    band[...] = band * (1.0 - m) + ink * m


def _put_image(out: NDArray[np.float64], im: NDArray[np.float64], y0: int, x0: int) -> None:
    """Copy ``im`` into ``out`` at ``(y0, x0)`` (grey repeated to RGB)."""
    h, w, c = im.shape
    pix = np.repeat(im, 3, axis=2) if c == 1 else im
    out[y0 : y0 + h, x0 : x0 + w, : pix.shape[2]] = pix


def rows_sheet(
    images: Sequence[ArrayLike],
    *,
    labels: Sequence[str] | None = None,
    width: int | None = None,
    row_height: int | None = None,
    max_scale: float = 1.5,
    padding: int = 8,
    background: Sequence[float] = (1.0, 1.0, 1.0),
    label_height: int | None = None,
    label_color: Sequence[float] = (0.0, 0.0, 0.0),
) -> FloatImage:
    """Lay images out in rows as wide as the sheet (a justified contact sheet).

    Images of very different shapes (a wide strip of five panels next to a square figure)
    waste most of a :func:`grid`, whose cells are all as large as the largest image. Here
    each row holds consecutive images scaled to one height, the row's, so that they fill
    the sheet's width with ``padding`` between them. A row takes images while that keeps
    its height nearer ``row_height`` (:func:`_justified_rows`); an image is enlarged at
    most ``max_scale`` times, and a row that would need more (and the last row, which is
    not stretched past ``row_height``) is centred instead. Scaled in linear light
    (Lanczos-3, clipped at 0); labels above each image as in :func:`grid`, in one band
    height and font size for the whole sheet.

    Parameters
    ----------
    images : sequence of (H_i,W_i) or (H_i,W_i,C_i) float arrays, C_i in {1,3,4}
    labels : sequence of str, optional
        One per image (``""`` draws nothing).
    width : int, optional
        The sheet's width in pixels (default: the widest image's, with padding).
    row_height : int, optional
        The height rows aim for (default: the images' median height).
    max_scale : float
        Largest enlargement of an image (>= 1).
    padding, background, label_color
        As for :func:`grid`.
    label_height : int, optional
        Rows of each label band; default ``max(16, round(0.02 * width))``.

    Returns
    -------
    (H,W,3) or (H,W,4) float32 array
        ``W = width``; four channels when any input has alpha.

    Raises
    ------
    ValueError
        No images, a bad image shape, a label count that differs from the image count, or a
        bad option.
    """
    imgs = _sheet_images("rows_sheet", images, labels)
    if padding < 0:
        raise ValueError(f"rows_sheet: padding must be >= 0, got {padding}")
    if not max_scale >= 1.0:
        raise ValueError(f"rows_sheet: max_scale must be >= 1, got {max_scale}")
    heights = [im.shape[0] for im in imgs]
    W = max(im.shape[1] for im in imgs) + 2 * padding if width is None else int(width)
    target = int(np.median(heights)) if row_height is None else int(row_height)
    if W < 2 * padding + 1 or target < 1:
        raise ValueError(f"rows_sheet: width {W} and row height {target} leave no room")
    bg = _as_rgb(background, "background")
    ink = _as_rgb(label_color, "label_color")
    nch = 4 if any(im.shape[2] == 4 for im in imgs) else 3
    text = list(labels) if labels is not None else [""] * len(imgs)
    lh = (max(16, round(0.02 * W)) if any(text) else 0) if label_height is None else label_height
    if lh < 0:
        raise ValueError(f"rows_sheet: label_height must be >= 0, got {label_height}")
    aspect = [im.shape[1] / im.shape[0] for im in imgs]
    rows = _justified_rows(aspect, heights, W, padding, target, max_scale)

    out = _blank_sheet(padding + sum(lh + h + padding for _, h, _ in rows), W, nch, bg)
    layout = []
    for r, h, full in rows:
        room = W - (len(r) + 1) * padding
        a = np.array([aspect[j] for j in r])
        if full:  # the row's widths add up to the room exactly (each within a pixel)
            widths = np.diff(np.rint(np.cumsum(a) / a.sum() * room).astype(int), prepend=0)
        else:
            widths = np.maximum(1, np.rint(a * h)).astype(int)
        layout.append((r, h, [int(w) for w in widths]))
    fs = baseline = 0
    if any(text) and lh > 0:
        narrowest = min(w for _, _, ws in layout for w in ws)
        fs, baseline = _label_font([t for t in text if t], max(narrowest, 8), lh, None)
    top = padding
    for r, h, widths in layout:
        used = sum(widths) + padding * (len(r) - 1)
        left = padding + max(0, (W - 2 * padding - used) // 2)
        for j, w in zip(r, widths, strict=True):
            im = imgs[j]
            if im.shape[:2] != (h, w):
                src = oiio.ImageBuf(np.ascontiguousarray(im, dtype=np.float32))
                roi = oiio.ROI(0, w, 0, h, 0, 1, 0, im.shape[2])
                dst = oiio.ImageBufAlgo.resize(src, filtername="lanczos3", roi=roi)
                pixels = np.asarray(dst.get_pixels(oiio.FLOAT), np.float64)
                im = np.maximum(pixels.reshape(h, w, -1), 0.0)
            if text[j] and lh > 0:
                _put_label(out, text[j], top, left, w, lh, fs, baseline, ink)
            _put_image(out, im, top + lh, left)
            left += w + padding
        top += lh + h + padding
    return out.astype(np.float32)


def _justified_rows(
    aspect: Sequence[float],
    heights: Sequence[int],
    width: int,
    padding: int,
    target: int,
    max_scale: float,
) -> list[tuple[list[int], int, bool]]:
    """Rows ``(image indices, height, fills the width)`` of :func:`rows_sheet`.

    Images join the current row in order while it is narrower than the sheet at
    ``target``; the image that makes it wider stays in it when that puts the row's height
    (the one that fills the width) nearer ``target`` than without it, as a ratio, else it
    starts the next row. A row's height is at most ``max_scale`` times its smallest image's."""

    def fit(row: list[int]) -> float:
        return (width - (len(row) + 1) * padding) / sum(aspect[j] for j in row)

    def close(row: list[int], h: float) -> tuple[list[int], int, bool]:
        """The row at height ``h`` (at most the cap), and whether it fills the width."""
        cap = max_scale * min(heights[j] for j in row)
        return row, max(1, math.floor(min(h, cap))), h <= cap and h == fit(row)

    rows: list[tuple[list[int], int, bool]] = []
    row: list[int] = []
    for i in range(len(aspect)):
        grown = [*row, i]
        h = fit(grown)
        if row and h < target:  # i makes the row wider than the sheet
            if math.log(target / h) <= math.log(fit(row) / target):
                rows.append(close(grown, h))
                row = []
                continue
            rows.append(close(row, fit(row)))
            row = []
        row.append(i)
        if fit(row) < target:  # one image wider than the sheet at the target height
            rows.append(close(row, fit(row)))
            row = []
    if row:
        rows.append(close(row, min(float(target), fit(row))))
    return rows


#: Linear color of the frame around a colorbar (sRGB about 137 of 255: mid gray).
BAR_EDGE = (0.25, 0.25, 0.25)


def weight_colorbar(
    width: int,
    *,
    colormap: str = "gray",
    title: str = "displacement weight",
    background: Sequence[float] = (1.0, 1.0, 1.0),
    label_color: Sequence[float] = (0.0, 0.0, 0.0),
    text_height: int | None = None,
) -> FloatImage:
    """A horizontal colorbar of the weight views' map, -1 (past) to +1 (future), with tick
    labels, as an opaque linear ``(H, width, 3)`` image to stack under a figure.

    The bar's pixels are the exact display colors of :func:`harness.render.colors.
    weights_to_display` (linear here, so the PNG shows them: -1 is 0 and +1 is 255 in
    the gray map). The bar is half the width long. Its title and tick labels are drawn in
    bands of ``text_height`` rows (at least 14), the bar ``text_height / 1.6`` rows high (at
    least 8); by default both grow with the width (``text_height = 1.6 * 0.018 * width``),
    and a figure passes its panels' :func:`label_band` so that the colorbar's text is as
    large as the panels' labels, however many panels the figure has."""
    from harness.render.colors import weights_to_display

    if width < 64:
        raise ValueError(f"colorbar: width must be >= 64, got {width}")
    if text_height is not None and text_height < 1:
        raise ValueError(f"colorbar: text_height must be >= 1, got {text_height}")
    bar_w = max(32, round(width * 0.5))
    if text_height is None:
        bar_h = max(8, round(width * 0.018))
        text_h = max(14, round(bar_h * 1.6))
    else:
        text_h = max(14, int(text_height))
        bar_h = max(8, round(text_h / 1.6))
    h = text_h + bar_h + text_h + 8
    out = np.empty((h, width, 3), np.float64)
    out[...] = _as_rgb(background, "background")
    ink = _as_rgb(label_color, "label_color")
    x0 = (width - bar_w) // 2
    w = np.linspace(-1.0, 1.0, bar_w)
    colors = srgb_to_linear(weights_to_display(w, colormap=colormap)).astype(np.float64)
    out[text_h : text_h + bar_h, x0 : x0 + bar_w] = colors[None]
    # a one-pixel frame just outside the bar (BAR_EDGE), so that an end whose color is the
    # background's (+1 of the gray map on white) still shows where the bar stops
    edge = _as_rgb(BAR_EDGE, "BAR_EDGE")
    out[[text_h - 1, text_h + bar_h], x0 - 1 : x0 + bar_w + 1] = edge
    out[text_h - 1 : text_h + bar_h + 1, [x0 - 1, x0 + bar_w]] = edge
    fs = max(6, round(0.7 * text_h))
    baseline = _baseline(text_h, fs)
    m = text_mask(title, width, text_h, font_size=fs, baseline=baseline)[..., None]
    out[:text_h] = out[:text_h] * (1.0 - m) + ink * m
    band = slice(text_h + bar_h + 4, text_h + bar_h + 4 + text_h)
    for text, x in (("-1 past", x0), ("0", x0 + bar_w // 2), ("+1 future", x0 + bar_w)):
        cell = 2 * min(x, width - x, width // 4)
        if cell < 8:
            continue
        m = text_mask(text, cell, text_h, font_size=fs, baseline=baseline)[..., None]
        region = out[band, x - cell // 2 : x - cell // 2 + cell]
        region[...] = region * (1.0 - m) + ink * m
    return out.astype(np.float32)


def with_weight_colorbar(
    image: ArrayLike, *, colormap: str = "gray", text_height: int | None = None
) -> FloatImage:
    """``image`` (a grid of panels, linear) with :func:`weight_colorbar` stacked under it
    (its ``text_height``), when it is wide enough for one (at least 64 pixels; else as it
    is)."""
    img = np.asarray(image, dtype=np.float32)
    if img.shape[1] < 64:
        return img
    bar = weight_colorbar(img.shape[1], colormap=colormap, text_height=text_height)
    return stack_below(img, bar)


def stack_below(top: ArrayLike, bottom: ArrayLike) -> FloatImage:
    """``bottom`` centred under ``top`` (both linear; RGB or RGBA), on ``top``'s width."""
    a = _as_image(top, what="stack_below: top")
    b = _as_image(bottom, what="stack_below: bottom")
    c = max(a.shape[2], b.shape[2], 3)

    def fit(x: NDArray[np.float32]) -> NDArray[np.float32]:
        x = np.repeat(x, 3, axis=2) if x.shape[2] == 1 else x
        if x.shape[2] < c:
            x = np.concatenate([x, np.ones((*x.shape[:2], 1), np.float32)], axis=2)
        return x

    a, b = fit(a), fit(b)
    W = max(a.shape[1], b.shape[1])
    out = np.ones((a.shape[0] + b.shape[0], W, c), np.float32)
    out[: a.shape[0], (W - a.shape[1]) // 2 : (W - a.shape[1]) // 2 + a.shape[1]] = a
    out[a.shape[0] :, (W - b.shape[1]) // 2 : (W - b.shape[1]) // 2 + b.shape[1]] = b
    return out
