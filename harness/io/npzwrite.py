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


# ----------------------------------------------------------------------------- preallocated

#: CRC-32's polynomial, reflected (zlib's).
_CRC_POLY = 0xEDB88320


def _multmodp(a: int, b: int) -> int:
    """``a x b`` modulo the CRC-32 polynomial (bit-reflected, as zlib's ``multmodp``)."""
    m, p = 1 << 31, 0
    while True:
        if a & m:
            p ^= b
            if a & (m - 1) == 0:
                return p
        m >>= 1
        b = (b >> 1) ^ _CRC_POLY if b & 1 else b >> 1


_X2N = [1 << 30]  # x^(2^k) modulo the polynomial: x^1, x^2, x^4, ...
for _ in range(31):
    _X2N.append(_multmodp(_X2N[-1], _X2N[-1]))


def crc32_combine(crc1: int, crc2: int, len2: int) -> int:
    """The CRC-32 of ``A + B`` from ``crc32(A)``, ``crc32(B)`` and ``len(B)`` (zlib's
    ``crc32_combine``, which Python's :mod:`zlib` does not expose)."""
    if len2 <= 0:
        return crc1
    p, n, k = 1 << 31, int(len2), 3  # x^0, then x^(8 len2)
    while n:
        if n & 1:
            p = _multmodp(_X2N[k & 31], p)
        n >>= 1
        k += 1
    return _multmodp(p, crc1) ^ crc2


class PreallocatedNpz:
    """An uncompressed NPZ laid out before its arrays are known, whose rows are then
    written in place, in any order and from any process, and which :meth:`finish` makes
    an ordinary archive of: **the same bytes** as :class:`NpzWriter` writes for the same
    arrays in the same order (the ZIP headers are zipfile's own, built with the final
    sizes and CRC-32s).

    ``entries`` maps each name, in the file's order, to an array (written now) or to a
    ``(dtype, shape)`` whose bytes are left as a hole of the file (sparse until written).
    Rows of a hole are written with :func:`write_rows` (a function of the path and
    :meth:`spec`, so that a worker process can write without this object); each writer
    computes the CRC-32 of the rows it wrote, which :meth:`finish` combines
    (:func:`crc32_combine`) from ``{name: [(first row, crc, bytes), ...]}``; the pieces
    of each entry must cover its rows exactly.
    """

    def __init__(self, path: str | os.PathLike[str], entries: Mapping[str, Any]) -> None:
        import io
        import zlib

        self.path = os.fspath(path)
        self._infos: list[zipfile.ZipInfo] = []
        self._holes: dict[str, bool] = {}
        self._layout: dict[str, tuple[int, int, int, tuple[int, ...]]] = {}
        self._crc: dict[str, int] = {}
        with open(self.path, "wb") as fh:
            for name, value in entries.items():
                if isinstance(value, tuple):
                    dtype, shape = np.dtype(value[0]), tuple(int(x) for x in value[1])
                    array = None
                else:
                    array = np.asarray(value)  # (ascontiguousarray makes a 0-d array 1-d)
                    if not array.flags.c_contiguous:
                        array = array.copy(order="C")
                    dtype, shape = array.dtype, array.shape
                head = io.BytesIO()
                _header(dtype, shape, head)
                npy = head.getvalue()
                nbytes = int(np.prod(shape, dtype=np.int64)) * dtype.itemsize
                info = _info(name, False)
                info.flag_bits = 0
                info.header_offset = fh.tell()
                info.file_size = info.compress_size = len(npy) + nbytes
                info.CRC = 0  # filled in by finish()
                fh.write(info.FileHeader(True))
                fh.write(npy)
                start = fh.tell()
                crc = zlib.crc32(npy)
                if array is not None:
                    _put(fh, array)
                    if array.size:
                        crc = zlib.crc32(memoryview(array.reshape(-1)).cast("B"), crc)
                else:
                    fh.seek(start + nbytes)
                row = int(np.prod(shape[1:], dtype=np.int64)) * dtype.itemsize if shape else 0
                self._layout[name] = (start, nbytes, row, shape)
                self._crc[name] = crc
                self._infos.append(info)
                self._holes[name] = array is None
            fh.truncate()  # the last hole reaches the end of the file
            self._end = fh.tell()

    def spec(self, name: str) -> tuple[int, int, int]:
        """``(offset of the data, bytes, bytes per row)`` of entry ``name``."""
        start, nbytes, row, _ = self._layout[name]
        return start, nbytes, row

    def finish(self, pieces: Mapping[str, list[tuple[int, int, int]]]) -> None:
        """Write the CRC-32s and the central directory: ``pieces[name]`` lists, for each
        hole, the ``(first row, crc32, bytes)`` of every write, covering it in full."""
        for name, hole in self._holes.items():
            if not hole:
                continue
            _, nbytes, row, _ = self._layout[name]
            crc, at = self._crc[name], 0
            for r0, piece_crc, size in sorted(pieces.get(name, [])):
                if r0 * row != at:
                    raise ValueError(f"{name}: rows written from byte {r0 * row}, expected {at}")
                crc = crc32_combine(crc, piece_crc, size)
                at += size
            if at != nbytes:
                raise ValueError(f"{name}: {at} of {nbytes} bytes written")
            self._crc[name] = crc
        with open(self.path, "r+b") as fh:
            for info in self._infos:
                info.CRC = self._crc[info.filename.removesuffix(".npy")]
                fh.seek(info.header_offset)
                fh.write(info.FileHeader(True))
            fh.seek(self._end)
            with zipfile.ZipFile(fh, "w", allowZip64=True) as zf:
                zf.filelist.extend(self._infos)  # its central directory, then the end


def write_rows(
    path: str | os.PathLike[str],
    spec: tuple[int, int, int],
    first_row: int,
    block: NDArray[Any],
    crc: int = 0,
) -> int:
    """Write ``block`` (whole rows, C order) at row ``first_row`` of a hole of a
    :class:`PreallocatedNpz` (``spec`` from its :meth:`~PreallocatedNpz.spec`); returns
    the CRC-32 of the bytes, continued from ``crc`` (the rows written before, in order)."""
    import zlib

    start, nbytes, row = spec
    b = np.ascontiguousarray(block)
    raw = memoryview(b.reshape(-1)).cast("B")
    at = first_row * row
    if raw.nbytes % max(1, row) or at + raw.nbytes > nbytes:
        raise ValueError(f"rows [{first_row}, ...) of {raw.nbytes} bytes do not fit the entry")
    fd = os.open(path, os.O_WRONLY)
    try:
        done = 0
        while done < raw.nbytes:
            done += os.pwrite(fd, raw[done : done + (1 << 26)], start + at + done)
    finally:
        os.close(fd)
    return zlib.crc32(raw, crc)


class RowWriter:
    """Consecutive rows of a :class:`PreallocatedNpz`'s holes written from row ``first``
    on (a whole clip, or a worker's range), each entry's CRC-32 carried along:
    :meth:`put` the next rows of every entry, then :meth:`piece` gives what
    :meth:`PreallocatedNpz.finish` combines."""

    def __init__(
        self, path: str | os.PathLike[str], specs: Mapping[str, tuple[int, int, int]], first: int
    ) -> None:
        self.path, self.specs, self.first = os.fspath(path), dict(specs), int(first)
        self.crc = dict.fromkeys(self.specs, 0)
        self.rows = 0

    def put(self, blocks: Mapping[str, NDArray[Any]]) -> None:
        """Write the next rows of every entry (``blocks[name]``, the same count each)."""
        row = self.first + self.rows
        for name, spec in self.specs.items():
            self.crc[name] = write_rows(self.path, spec, row, blocks[name], self.crc[name])
        self.rows += int(next(iter(blocks.values())).shape[0])

    def piece(self, name: str) -> tuple[int, int, int]:
        """``(first row, crc32, bytes)`` of what was written of entry ``name``."""
        return self.first, self.crc[name], self.rows * self.specs[name][2]
