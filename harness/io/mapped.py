"""Arrays backed by a memory-mapped file, and reading them without keeping them resident.

A read-only mapping (:class:`numpy.memmap` opened with ``mode="r"``, or what
:func:`harness.io.npzwrite.map_npz_array` returns) costs no memory until it is read: each
page touched is faulted in from the page cache and then counts in this process's resident
set (``VmRSS``, and its peak ``VmHWM``) until the process ends or the pages are released.
Reading a mapped array that is larger than memory once, start to end, therefore needs the
pages read so far to be dropped as it goes: :func:`row_blocks` hands out a block of rows
at a time and, for a mapped array, drops the block's pages (``madvise(MADV_DONTNEED)``)
before the next one; :func:`release_pages` drops every page of a mapping.

Dropping is only done for *read-only* mappings: their pages are clean copies of the file,
which stay in the page cache and are faulted in again (the same bytes) on the next access.
A writable or copy-on-write mapping is left alone (dropping its pages could lose writes),
as are ordinary arrays and platforms without ``madvise``/``MADV_DONTNEED``.
"""

from __future__ import annotations

import mmap
from collections.abc import Iterator
from typing import Any

import numpy as np
from numpy.typing import NDArray

__all__ = ["is_mapped", "mapping_of", "release_pages", "row_blocks"]

_DONTNEED: int | None = getattr(mmap, "MADV_DONTNEED", None)


def mapping_of(a: object) -> mmap.mmap | None:
    """The :class:`mmap.mmap` backing the numpy array ``a``, found through its ``.base``
    chain (a :class:`numpy.memmap`, a view or ``asarray`` of one, an array made with
    ``np.frombuffer`` of a mapping), else None."""
    seen = 0
    while a is not None and seen < 64:  # base chains are short; guard against cycles
        if isinstance(a, mmap.mmap):
            return a
        if isinstance(a, np.memmap):
            mm = getattr(a, "_mmap", None)
            if isinstance(mm, mmap.mmap):
                return mm
        if isinstance(a, memoryview):
            a = a.obj
        else:
            a = getattr(a, "base", None)
        seen += 1
    return None


def is_mapped(a: object) -> bool:
    """Whether the numpy array ``a`` is backed by a memory-mapped file."""
    return mapping_of(a) is not None


def _read_only(mm: mmap.mmap) -> bool:
    """Whether ``mm`` is an open read-only mapping (``ACCESS_READ``)."""
    if mm.closed:
        return False
    with memoryview(mm) as view:
        return view.readonly


def _releasable(a: object) -> mmap.mmap | None:
    """``a``'s mapping when its pages may be dropped (read-only, ``madvise`` exists)."""
    if _DONTNEED is None or not hasattr(mmap.mmap, "madvise"):
        return None
    mm = mapping_of(a)
    if mm is None or len(mm) == 0 or not _read_only(mm):
        return None
    return mm


def release_pages(*arrays: object) -> None:
    """Drop from this process's resident set every page of the read-only mappings backing
    ``arrays`` (``madvise(MADV_DONTNEED)`` over each whole mapping).

    The pages stay in the page cache; the next access faults them in again, with the same
    bytes. A no-op for ordinary arrays, writable or copy-on-write mappings, and where
    ``madvise`` or ``MADV_DONTNEED`` does not exist.
    """
    done: set[int] = set()
    for a in arrays:
        mm = _releasable(a)
        if mm is None or id(mm) in done:
            continue
        done.add(id(mm))
        assert _DONTNEED is not None
        try:
            mm.madvise(_DONTNEED)
        except (OSError, ValueError):  # pragma: no cover - a platform refusing the advice
            pass


def _byte_bounds(a: NDArray[Any]) -> tuple[int, int]:
    """First and one-past-last byte addresses of the (non-empty) array ``a``'s elements."""
    lo = hi = int(a.ctypes.data)
    for extent, stride in zip(a.shape, a.strides, strict=True):
        span = (extent - 1) * stride
        lo, hi = (lo + span, hi) if span < 0 else (lo, hi + span)
    return lo, hi + a.itemsize


def _address(mm: mmap.mmap) -> int:
    """Address of the first byte of the (non-empty) mapping ``mm``."""
    with memoryview(mm) as view:
        first = np.frombuffer(view, dtype=np.uint8, count=1)
        address = int(first.ctypes.data)
        del first  # release the export before the view is released
    return address


def _release_range(mm: mmap.mmap, base: int, block: NDArray[Any]) -> None:
    """Drop the pages of ``mm`` (whose first byte is at ``base``) that hold ``block`` (a
    view into it): only the block's range, so reading a long array a block at a time stays
    linear in its length."""
    if not block.size:
        return
    lo, hi = _byte_bounds(block)
    page = mmap.PAGESIZE
    start = max(0, (lo - base) // page * page)
    stop = min(len(mm), hi - base)
    if stop <= start:  # pragma: no cover - a block outside its mapping
        return
    assert _DONTNEED is not None
    try:
        mm.madvise(_DONTNEED, start, stop - start)
    except (OSError, ValueError):  # pragma: no cover - a platform refusing the advice
        pass


def row_blocks(a: NDArray[Any], rows: int) -> Iterator[NDArray[Any]]:
    """Consecutive blocks of ``rows`` rows (first axis) of ``a``, in order (the last one
    may be shorter); views, not copies.

    When ``a`` is backed by a read-only mapping, the pages of each block are dropped from
    the resident set once the caller asks for the next block (and after the last one), so
    reading the whole array keeps about one block resident. A block must not be used after
    the next one is requested (it stays valid, but reading it faults its pages in again).

    Raises
    ------
    ValueError
        When ``rows`` is not positive or ``a`` has no first axis.
    """
    if rows < 1:
        raise ValueError(f"rows must be at least 1, got {rows}")
    if a.ndim == 0:
        raise ValueError("a 0-d array has no rows")
    mm = _releasable(a)
    base = 0 if mm is None else _address(mm)
    for i in range(0, a.shape[0], rows):
        block = a[i : i + rows]
        yield block
        if mm is not None:
            _release_range(mm, base, block)
