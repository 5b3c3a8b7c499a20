"""Denoising with Intel Open Image Denoise (OIDN 2.x) through the ``pyoidn`` binding.

The RT filter runs in HDR mode on the linear beauty, guided by an albedo and a normal
buffer: the means over the beauty's own samples with adaptive sampling and
``studio_direct`` (:mod:`harness.render.adaptive`), else from a separate, cheap AOV pass
(:mod:`harness.render.mitsuba_backend`). With ``prefilter`` the two auxiliary buffers are
first denoised on their own (OIDN's recommended prefiltering, ``cleanAux``), which keeps
more detail: +0.9 dB on the 64-spp Knight frame of ``smear bench --quality``, for three
filter runs instead of one (about 2.4 s more per 512x512 frame on 2 cores), so no quality
preset does it.

With ``clean_aux`` (``render.aux_clean``) the filter is told that the guides are
noise-free as given. Guides averaged over the beauty's own samples nearly are: a clay or
textured surface's albedo and its interpolated normals hardly change within a pixel, and
where they do (edges) the beauty's samples see the same edge. Taken as noisy, they make
OIDN's ``fast`` network leave a fine grain on smooth lit clay (the capsule of Figs. 4
and 7: in a 25x25 window of Fig. 4's panel (a) near the terminator, the RMS of the 8-bit
values minus their 3x3 mean is 1.88 levels, against 0.33 taken as clean and 0.33 with
``high``; one-off script, 2026-12-24; tested at 256x256 in ``tests/test_look.py``). The
Knight frame of ``smear bench --quality`` scores 0.2 dB less with them taken as clean
(42.67 against 42.89 dB, default preset), for the same time. With ``high`` OIDN's clean
guide network costs 2.4x the time (1.03 s against 0.42 s at 512x512, for +0.5 dB), so
``final`` keeps them taken as noisy, and so does ``draft``, whose guides are one sample
of an AOV pass.

OIDN on the CPU is deterministic: the same inputs give bit-identical outputs, whatever the
number of threads (tested). When the binding is missing or its device cannot be created,
:func:`denoiser_status` says why and the renderer keeps the raw image (one warning, and the
reason in the manifest).
"""

from __future__ import annotations

import functools
import threading
from typing import Any

import numpy as np
from numpy.typing import NDArray

FloatImage = NDArray[np.float32]

_LOCK = threading.Lock()
_FILTERS: dict[tuple[Any, ...], Any] = {}


class DenoiseError(RuntimeError):
    """OIDN is unavailable or failed."""


@functools.lru_cache(maxsize=1)
def denoiser_status() -> tuple[bool, str]:
    """``(available, description)``: whether OIDN can run here, and its version or why not."""
    try:
        import pyoidn
    except Exception as err:  # ImportError, or a shared library that fails to load
        return False, f"pyoidn cannot be imported ({type(err).__name__}: {err})"
    try:
        _device()
    except Exception as err:
        return False, f"OIDN CPU device cannot be created ({err})"
    version = getattr(getattr(pyoidn, "version", None), "oidn_version", None)
    return True, f"OIDN {version or '(unknown version)'} via pyoidn, CPU device"


@functools.lru_cache(maxsize=1)
def _device() -> Any:
    import pyoidn

    dev = pyoidn.Device(pyoidn.OIDN_DEVICE_TYPE_CPU)
    dev.commit()
    err = dev.get_error()
    if err is not None:
        raise DenoiseError(f"OIDN device: {err}")
    return dev


def _run(
    images: dict[str, FloatImage], *, hdr: bool | None, clean_aux: bool, quality: str
) -> FloatImage:
    """One RT filter execution over ``images`` (``color``/``albedo``/``normal``)."""
    import pyoidn

    qualities = {
        "high": pyoidn.OIDN_QUALITY_HIGH,
        "balanced": pyoidn.OIDN_QUALITY_BALANCED,
        "fast": pyoidn.OIDN_QUALITY_FAST,
    }
    dev = _device()
    first = next(iter(images.values()))
    out = np.empty_like(first)
    key = (tuple(images), quality, bool(clean_aux))
    with _LOCK:
        # One filter per set of inputs, quality and cleanAux (each its own network), kept:
        # its weights are set up once.
        flt = _FILTERS.get(key)
        if flt is None:
            flt = _FILTERS[key] = pyoidn.Filter(dev, pyoidn.OIDN_FILTER_TYPE_RT)
            flt.set_quality(qualities[quality])
        for name, img in images.items():
            flt.set_image(name, img, pyoidn.OIDN_FORMAT_FLOAT3)
        flt.set_image(pyoidn.OIDN_IMAGE_OUTPUT, out, pyoidn.OIDN_FORMAT_FLOAT3)
        if hdr is not None:
            flt.set_bool("hdr", hdr)
        flt.set_bool("cleanAux", clean_aux)
        flt.commit()
        flt.execute()
        err = dev.get_error()
        if err is not None:
            flt.release()
            del _FILTERS[key]
    if err is not None:
        raise DenoiseError(f"OIDN filter: {err}")
    return out


def _rgb(img: NDArray[Any], what: str) -> FloatImage:
    a = np.asarray(img)
    if a.ndim != 3 or a.shape[2] < 3:
        raise ValueError(f"{what} must be (H,W,3+), got shape {a.shape}")
    return np.ascontiguousarray(a[..., :3], dtype=np.float32)


def denoise(
    color: NDArray[Any],
    *,
    albedo: NDArray[Any] | None = None,
    normal: NDArray[Any] | None = None,
    prefilter: bool = False,
    clean_aux: bool = False,
    quality: str = "high",
) -> FloatImage:
    """Denoise a linear HDR image with OIDN's RT filter.

    Parameters
    ----------
    color : (H,W,3|4) float array
        Linear beauty (alpha, if any, is ignored: the caller keeps its own).
    albedo : (H,W,3) float array, optional
        Surface albedo in [0, 1] (textures included); needed for ``normal``.
    normal : (H,W,3) float array, optional
        World-space shading normals in [-1, 1] (0 where nothing is hit).
    prefilter : bool
        Denoise ``albedo`` and ``normal`` first and tell the filter they are clean.
    clean_aux : bool
        Tell the filter that ``albedo`` and ``normal`` are noise-free as given (OIDN's
        ``cleanAux``, without prefiltering): right for guides averaged over the beauty's
        own samples, whose only noise is at edges the beauty shares (module notes).
    quality : {"high", "balanced", "fast"}
        OIDN's filter quality (``fast``: previews, about half the time of ``high``).

    Returns
    -------
    (H,W,3) float32 array

    Raises
    ------
    DenoiseError
        OIDN is unavailable or reports an error.
    """
    ok, why = denoiser_status()
    if not ok:
        raise DenoiseError(why)
    if normal is not None and albedo is None:
        raise ValueError("OIDN needs an albedo buffer to use a normal buffer")
    c = np.nan_to_num(_rgb(color, "color"), nan=0.0, posinf=0.0, neginf=0.0)
    images: dict[str, FloatImage] = {"color": np.maximum(c, 0.0)}
    if albedo is not None:
        a = np.clip(_rgb(albedo, "albedo"), 0.0, 1.0)
        images["albedo"] = a
        if normal is not None:
            images["normal"] = np.clip(_rgb(normal, "normal"), -1.0, 1.0)
    for name, img in images.items():
        if img.shape != images["color"].shape:
            raise ValueError(f"{name} is {img.shape}, color is {images['color'].shape}")
    clean = bool(clean_aux) and albedo is not None
    if prefilter and albedo is not None:
        images["albedo"] = _run(
            {"albedo": images["albedo"]}, hdr=None, clean_aux=False, quality=quality
        )
        if "normal" in images:
            images["normal"] = _run(
                {"normal": images["normal"]}, hdr=None, clean_aux=False, quality=quality
            )
        clean = True
    return _run(images, hdr=True, clean_aux=clean, quality=quality)
