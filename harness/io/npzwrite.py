"""NPZ files written the fast way: each array's buffer goes to the file in one write.

:func:`numpy.savez` writes an uncompressed archive through :mod:`zipfile` with
``numpy.lib.format.write_array``, which copies a C-contiguous array into 16 MiB ``bytes``
chunks before each write (fresh allocations that page-fault on this kind of machine). Here
the ``.npy`` header is written with :mod:`numpy.lib.format`'s public header writer and the
array's own memory is handed to the ZIP entry as one ``memoryview``: :mod:`zipfile` computes
its CRC-32 and writes it with no copy (both release the GIL, so a writer thread overlaps
with numpy work on the main one).

The result is an ordinary ``.npz`` (ZIP64 entries, stored or deflated), read by
:func:`numpy.load` and checked by ``zipfile``'s CRC test. Entries carry a fixed timestamp
and mode, so the same arrays give the same bytes (:func:`numpy.savez` stamps the current
time).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Iterator, Mapping
from contextlib import contextmanager
from typing import IO, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Timestamp of every entry (the ZIP epoch): files do not depend on when they were written.
FIXED_DATE = (1980, 1, 1, 0, 0, 0)


def _info(name: str, compress: bool) -> zipfile.ZipInfo:
    info = zipfile.ZipInfo(f"{name}.npy", date_time=FIXED_DATE)
    info.compress_type = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    info.external_attr = 0o644 << 16
    return info


def _header(dtype: np.dtype[Any], shape: tuple[int, ...], fh: IO[bytes]) -> None:
    if dtype.hasobject:
        raise ValueError("arrays of Python objects cannot be written to an NPZ file")
    d = {"descr": np.lib.format.dtype_to_descr(dtype), "fortran_order": False, "shape": shape}
    np.lib.format.write_array_header_1_0(fh, d)


#: Bytes per write: small enough that the CRC and the write find them in the cache.
CHUNK = 1 << 20


def _put(fh: IO[bytes], a: NDArray[Any]) -> None:
    """Write the C-contiguous ``a``'s bytes to ``fh`` in :data:`CHUNK` slices, no copy."""
    if not a.size:
        return
    raw = memoryview(a.reshape(-1)).cast("B")
    for i in range(0, raw.nbytes, CHUNK):
        fh.write(raw[i : i + CHUNK])


class NpzWriter:
    """An open archive (from :func:`npz_writer`): :meth:`write` adds an array."""

    def __init__(self, zf: zipfile.ZipFile, compress: bool) -> None:
        self._zf = zf
        self._compress = compress

    def write(self, name: str, array: ArrayLike) -> None:
        """Add ``array`` as ``name`` (its buffer in one write when it is C-contiguous)."""
        a = np.asarray(array)
        if not a.flags.c_contiguous:
            a = a.copy(order="C")
        with self._zf.open(_info(name, self._compress), "w", force_zip64=True) as fh:
            _header(a.dtype, a.shape, fh)
            _put(fh, a)


@contextmanager
def npz_writer(
    target: str | os.PathLike[str] | IO[bytes], *, compress: bool = False
) -> Iterator[NpzWriter]:
    """An NPZ archive open for writing at ``target`` (a path or a binary file object)."""
    mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
    with zipfile.ZipFile(target, "w", compression=mode, allowZip64=True) as zf:
        yield NpzWriter(zf, compress)


def save_npz(
    target: str | os.PathLike[str] | IO[bytes],
    arrays: Mapping[str, ArrayLike],
    *,
    compress: bool = False,
) -> None:
    """Write ``arrays`` (in their order) as an NPZ file, like :func:`numpy.savez` (or
    ``savez_compressed``) but with one write per array and fixed entry timestamps."""
    with npz_writer(target, compress=compress) as w:
        for name, a in arrays.items():
            w.write(name, a)
