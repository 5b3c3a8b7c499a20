"""NPZ files written without copies, with fixed timestamps, and streamed by rows.

:func:`numpy.savez` writes an uncompressed archive through :mod:`zipfile` with
``numpy.lib.format.write_array``, which copies a C-contiguous array into 16 MiB ``bytes``
chunks before each write. Here the ``.npy`` header is written with :mod:`numpy.lib.format`'s
public header writer and the array's own memory is handed to the ZIP entry in 1 MiB
``memoryview`` slices: :mod:`zipfile` computes their CRC-32 and writes them with no copy
(both release the GIL, so a writer thread overlaps with numpy work on the main one).

The result is an ordinary ``.npz`` (ZIP64 entries, stored or deflated), read by
:func:`numpy.load` and checked by ``zipfile``'s CRC test. Entries carry a fixed timestamp
and mode, so the same arrays give the same bytes (:func:`numpy.savez` stamps the current
time).
"""

from __future__ import annotations

import os
import zipfile
from collections.abc import Mapping
from typing import IO, Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from harness.io.mapped import is_mapped, release_pages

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
#: Writes between two releases of a memory-mapped array's pages (64 MiB): writing a
#: mapped clip larger than memory keeps no more of it resident than that.
RELEASE_EVERY = 64


def _put(fh: IO[bytes], a: NDArray[Any]) -> None:
    """Write ``a``'s bytes in C order to ``fh`` in :data:`CHUNK` slices (no copy when it
    is C-contiguous)."""
    if not a.size:
        return
    if not a.flags.c_contiguous:
        a = a.copy(order="C")
    raw = memoryview(a.reshape(-1)).cast("B")
    mapped = is_mapped(a)  # a memory-mapped array: its pages let go as they are written
    for i in range(0, raw.nbytes, CHUNK):
        fh.write(raw[i : i + CHUNK])
        if mapped and (i // CHUNK) % RELEASE_EVERY == RELEASE_EVERY - 1:
            release_pages(a)
    if mapped:
        release_pages(a)


class NpzEntry:
    """An array being added to an archive a block of rows (first axis) at a time
    (:meth:`NpzWriter.begin`): :meth:`write` the blocks in order, then :meth:`close`."""

    def __init__(self, fh: IO[bytes], name: str, dtype: np.dtype[Any], shape: tuple[int, ...]):
        self._fh, self.name, self.dtype, self.shape = fh, name, dtype, shape
        self.rows = 0

    def write(self, block: ArrayLike) -> None:
        """Append the next rows (a ``(k, *shape[1:])`` block)."""
        b = np.asarray(block, dtype=self.dtype)
        if b.shape[1:] != self.shape[1:] or self.rows + b.shape[0] > self.shape[0]:
            raise ValueError(
                f"{self.name}: a block of shape {b.shape} does not continue an array of "
                f"shape {self.shape} after {self.rows} rows"
            )
        _put(self._fh, b)
        self.rows += b.shape[0]

    def close(self) -> None:
        """End the entry; an error if fewer rows than its shape were written."""
        self._fh.close()
        if self.rows != self.shape[0]:
            raise ValueError(f"{self.name}: {self.rows} of {self.shape[0]} rows were written")


class NpzWriter:
    """An NPZ archive open for writing at ``target`` (a path or a binary file object),
    deflated at ``compresslevel`` (zlib's default when None) with ``compress``:
    :meth:`write` adds an array, :meth:`begin` an array given in blocks of rows,
    :meth:`close` ends the file (also a context manager)."""

    def __init__(
        self,
        target: str | os.PathLike[str] | IO[bytes],
        *,
        compress: bool = False,
        compresslevel: int | None = None,
    ) -> None:
        mode = zipfile.ZIP_DEFLATED if compress else zipfile.ZIP_STORED
        self._zf = zipfile.ZipFile(
            target, "w", compression=mode, allowZip64=True, compresslevel=compresslevel
        )
        self._compress = compress

    def write(self, name: str, array: ArrayLike) -> None:
        """Add ``array`` as ``name``."""
        a = np.asarray(array)
        with self._zf.open(_info(name, self._compress), "w", force_zip64=True) as fh:
            _header(a.dtype, a.shape, fh)
            _put(fh, a)

    def begin(self, name: str, dtype: np.dtype[Any] | type, shape: tuple[int, ...]) -> NpzEntry:
        """Start the array ``name`` of ``shape``; no other entry may be written until the
        returned :class:`NpzEntry` is closed."""
        dt = np.dtype(dtype)
        fh = self._zf.open(_info(name, self._compress), "w", force_zip64=True)
        _header(dt, tuple(shape), fh)
        return NpzEntry(fh, name, dt, tuple(int(x) for x in shape))

    def close(self) -> None:
        """Write the archive's directory and close the file."""
        self._zf.close()

    def __enter__(self) -> NpzWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def npz_writer(
    target: str | os.PathLike[str] | IO[bytes],
    *,
    compress: bool = False,
    compresslevel: int | None = None,
) -> NpzWriter:
    """An NPZ archive open for writing at ``target`` (``with npz_writer(path) as w:``)."""
    return NpzWriter(target, compress=compress, compresslevel=compresslevel)


def save_npz(
    target: str | os.PathLike[str] | IO[bytes],
    arrays: Mapping[str, ArrayLike],
    *,
    compress: bool = False,
    compresslevel: int | None = None,
) -> None:
    """Write ``arrays`` (in their order) as an NPZ file, like :func:`numpy.savez` (or
    ``savez_compressed``) but without copies and with fixed entry timestamps."""
    with npz_writer(target, compress=compress, compresslevel=compresslevel) as w:
        for name, a in arrays.items():
            w.write(name, a)


def map_npz_array(path: str | os.PathLike[str], name: str) -> NDArray[Any]:
    """The array ``name`` of the uncompressed NPZ file ``path``, memory-mapped read-only
    (a stored entry's bytes lie contiguous in the file): nothing is read until used.

    Raises
    ------
    KeyError
        No such array.
    ValueError
        The entry is compressed, or not an ``.npy`` array numpy can map.
    """
    with zipfile.ZipFile(path) as zf:
        info = zf.getinfo(f"{name}.npy")
        if info.compress_type != zipfile.ZIP_STORED:
            raise ValueError(f"{path}: {name} is compressed; only stored arrays can be mapped")
        with open(path, "rb") as fh:
            fh.seek(info.header_offset)
            local = fh.read(30)
            if local[:4] != b"PK\x03\x04":
                raise ValueError(f"{path}: {name}: no local file header at its offset")
            name_len = int.from_bytes(local[26:28], "little")
            extra_len = int.from_bytes(local[28:30], "little")
            fh.seek(info.header_offset + 30 + name_len + extra_len)
            version = np.lib.format.read_magic(fh)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fh)
            else:
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fh)
            offset = fh.tell()
    if dtype.hasobject:
        raise ValueError(f"{path}: {name} holds Python objects")
    if not all(shape):  # an empty array: nothing to map
        return np.empty(shape, dtype=dtype)
    return np.memmap(
        path, dtype=dtype, mode="r", offset=offset, shape=shape, order="F" if fortran else "C"
    )
