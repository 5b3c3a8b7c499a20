"""NPZ cache of an animated mesh: save once, reload fast and exactly.

A cache is a plain ``numpy`` ``.npz`` archive (no pickled objects; it is read with
``allow_pickle=False``). :func:`save_npz` followed by :func:`load_npz` reproduces every field
of the :class:`~smear.animation.AnimatedMesh` bit for bit, except ``source``, which becomes the
cache's path.

========================  ============  =======  =========================================
key                       shape         dtype    meaning (default when absent)
========================  ============  =======  =========================================
``positions``             (T,n,3)       float64  vertex positions per frame (**required**)
``faces``                 (m,3)         int64    triangles (**required**)
``fps``                   ()            float64  frames per second (24)
``times``                 (T,)          float64  time of each frame in seconds
                                                 (``frames / fps``)
``frames``                (T,)          int64    frame numbers, written as
                                                 ``rint(times * fps)``; read only when
                                                 ``times`` is absent (``arange(T)``)
``rest``                  (n,3)         float64  rest pose (``positions[0]``)
``part_ids``              (n,)          int64    part of each vertex (all 0)
``part_names``            (P,)          str      one name per part (``part0``, ...)
``part_skinned``          (P,)          bool     whether a skin binds each part (unknown)
``clip``                  ()            str      sampled animation clip (none)
``clips``                 (C,)          str      all clips of the source (none)
``joint_names``           (B,)          str      skeleton joints †
``joint_parents``         (B,)          int64    parent joint, -1 for a root †
``bone_heads``            (T,B,3)       float64  bone heads per frame †
``bone_tails``            (T,B,3)       float64  bone tails per frame †
``skin_indices``          (n,k)         int64    bones influencing each vertex †
``skin_weights``          (n,k)         float64  their weights, rows sum to 1 or 0 †
``joint_world``           (T,B,4,4)     float64  joint world transforms (optional, needs †)
``attr_<NAME>``           (n,...)       any      vertex attribute ``NAME`` (e.g.
                                                 ``attr_TEXCOORD_0``)
``camera_names``          (C,)          str      names of the cameras ‡
``camera_projection``     (C,)          str      ``perspective`` or ``orthographic`` ‡
``camera_world``          (C,T,4,4)     float64  camera-to-world matrices per frame ‡
``camera_params``         (C,6)         float64  ``yfov`` (radians), ``znear``, ``zfar``
                                                 (0: infinite), ``aspect_ratio`` (0: none),
                                                 ``xmag``, ``ymag`` ‡
========================  ============  =======  =========================================

† The six skeleton keys come all together (a skinned mesh) or not at all; ‡ so do the four
camera keys (:class:`~smear.animation.Camera`, e.g. from a glTF file; none: no cameras).
Other numeric dtypes are accepted on load and converted (float kinds to float64, integer
kinds to int64).

Loading checks shapes, dtypes, index ranges and finiteness (frame times, from ``times`` or
``frames``, must be finite and strictly increasing; ``joint_parents`` must describe a
forest: ``-1`` for roots, no joint its own parent or ancestor) and raises
:class:`~harness.errors.InputError` naming the file and the problem; it also rejects a
one-frame animation, a corrupt or truncated archive, a zip whose members are not ``.npy``
arrays, and arrays whose headers declare more than the memory budget of
:mod:`harness.budget` allows (checked before anything is inflated; ``positions`` (T,n,3)
also by what a bake of ``T`` frames of ``n`` vertices needs). Unknown keys are ignored with a
logged warning. Skin-weight rows with a positive sum that is not 1 (to 1e-6) are
renormalised with a logged warning.

Memory-mapped positions
-----------------------
When the ``positions`` entry is stored (not deflated: :func:`save_npz` without
``compress``, :func:`numpy.savez`) and holds native (little-endian on x86/ARM) float64 in C
order, :func:`load_npz` maps it read-only (:func:`harness.io.npzwrite.map_npz_array`)
instead of reading it (``mmap=None``, the default; ``mmap=True`` requires it and
``mmap=False`` reads it as before). The animation's ``X`` is then a view of the file: it is
not an allocation, so it counts neither in the archive's budget total nor in the
``positions`` bake check above (loaders of a whole-clip bake, such as
:func:`harness.io.load.load_animation`, check what they still need), and the pages a
computation reads come from the page cache. Loading reads it once, a block of frames at a
time (:func:`harness.io.mapped.row_blocks`, each block's pages released after it): the
entry's size against the file and its ``.npy`` header, its zip CRC-32 and finiteness are
checked as for a read array, with the same messages, and nothing of ``(T,n,3)`` size is
allocated, so the peak resident memory of a load does not grow with the clip. The rest of
the archive (faces, skeleton, cameras, attributes) is read as usual.
"""

from __future__ import annotations

import logging
import os
import tempfile
import tokenize
import zipfile
import zlib
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.budget import check_allocation, check_frames
from harness.errors import InputError
from harness.io.mapped import row_blocks
from harness.io.npzwrite import map_npz_array
from harness.io.npzwrite import save_npz as write_arrays
from smear.animation import AnimatedMesh, AnimationError, Camera, Skeleton, SkinWeights

__all__ = ["DEFAULT_FPS", "load_npz", "read_npz_arrays", "save_npz"]

log = logging.getLogger(__name__)

DEFAULT_FPS = 24.0
WEIGHT_SUM_TOL = 1e-6
SKELETON_KEYS = (
    "joint_names",
    "joint_parents",
    "bone_heads",
    "bone_tails",
    "skin_indices",
    "skin_weights",
)
OPTIONAL_KEYS = (
    "fps",
    "times",
    "frames",
    "rest",
    "part_ids",
    "part_names",
    "part_skinned",
    "clip",
    "clips",
)
CAMERA_KEYS = ("camera_names", "camera_projection", "camera_world", "camera_params")
KNOWN_KEYS = frozenset(
    ("positions", "faces", *OPTIONAL_KEYS, *SKELETON_KEYS, "joint_world", *CAMERA_KEYS)
)
ATTR_PREFIX = "attr_"

_KIND_NAMES = {"f": "floats", "i": "integers", "U": "strings"}
#: What opening a damaged member and reading its ``.npy`` header can raise (numpy's header
#: filter lets the tokenizer's error through; zipfile raises NotImplementedError, a
#: RuntimeError, for flag bits it does not support and RuntimeError for encryption).
_HEADER_ERRORS = (
    ValueError,
    RuntimeError,
    OSError,
    EOFError,
    SyntaxError,
    tokenize.TokenError,
    zipfile.BadZipFile,
    zlib.error,
)
#: Bytes of ``positions`` checked at a time (a block of whole frames; at least one frame).
CHECK_BLOCK_BYTES = 1 << 23


def save_npz(anim: AnimatedMesh, path: str | os.PathLike[str], *, compress: bool = False) -> None:
    """Save an animated mesh as an NPZ cache (see the module docstring for the keys).

    The archive is written to a temporary file beside ``path`` and renamed into place, so an
    interrupted save never leaves a truncated cache. ``path`` is used as given (no ``.npz``
    suffix is appended).

    Parameters
    ----------
    anim : AnimatedMesh
    path : str or path-like
        Output file; its folder must exist.
    compress : bool, default False
        Deflate the arrays (smaller, slower to write and read).

    Raises
    ------
    ValueError
        If a vertex attribute holds Python objects (it could not be loaded without pickle).
    """
    arrays: dict[str, NDArray[Any]] = {
        "positions": anim.X,
        "faces": anim.F,
        "fps": np.array(anim.fps, dtype=np.float64),
        "times": anim.times,
        "frames": np.rint(anim.times * anim.fps).astype(np.int64),
        "rest": anim.rest,
        "part_ids": np.asarray(anim.part_ids, dtype=np.int64),
        "part_names": np.array(anim.part_names, dtype=str),
        "clips": np.array(anim.clips, dtype=str),
    }
    if anim.part_skinned:
        arrays["part_skinned"] = np.array(anim.part_skinned, dtype=bool)
    if anim.clip is not None:
        arrays["clip"] = np.array(anim.clip, dtype=str)
    if anim.skeleton is not None and anim.skin is not None:
        sk = anim.skeleton
        arrays |= {
            "joint_names": np.array(sk.joint_names, dtype=str),
            "joint_parents": sk.parents,
            "bone_heads": sk.heads,
            "bone_tails": sk.tails,
            "skin_indices": anim.skin.indices,
            "skin_weights": anim.skin.weights,
        }
        if sk.world is not None:
            arrays["joint_world"] = sk.world
    if anim.cameras:
        cams = list(anim.cameras.values())
        arrays |= {
            "camera_names": np.array(list(anim.cameras), dtype=str),
            "camera_projection": np.array([c.projection for c in cams], dtype=str),
            "camera_world": np.stack([c.world for c in cams]),
            "camera_params": np.array(
                [
                    [c.yfov, c.znear, c.zfar or 0.0, c.aspect_ratio or 0.0, c.xmag, c.ymag]
                    for c in cams
                ],
                dtype=np.float64,
            ),
        }
    for name, value in anim.attributes.items():
        a = np.asarray(value)
        if a.dtype.hasobject:
            raise ValueError(f"vertex attribute {name!r} holds Python objects; cannot cache it")
        arrays[ATTR_PREFIX + name] = a

    target = os.fspath(path)
    fd, tmp = tempfile.mkstemp(
        prefix=".tmp-", suffix=".npz", dir=os.path.dirname(os.path.abspath(target))
    )
    try:
        with os.fdopen(fd, "wb") as fh:
            write_arrays(fh, arrays, compress=compress)
        os.replace(tmp, target)
    except BaseException:
        os.unlink(tmp)
        raise
    log.info(
        "saved %s: %d frames, %d vertices, %d bones",
        target,
        anim.n_frames,
        anim.n_vertices,
        anim.n_bones,
    )


def load_npz(
    path: str | os.PathLike[str], *, mmap: bool | None = None, check_positions: bool = True
) -> AnimatedMesh:
    """Load an animated mesh from an NPZ cache written by :func:`save_npz` or by hand.

    Parameters
    ----------
    path : str or path-like
    mmap : bool or None, default None
        Memory-map ``positions`` (see the module docstring): None maps it when its entry
        can be mapped (stored, native float64, C order) and reads it otherwise; True maps
        it or raises; False always reads it.
    check_positions : bool, default True
        False skips reading mapped positions to check them (finite values, CRC-32): for a
        file this process or its parent has just checked or written (a bake's workers
        map the input the bake loaded). Read positions are always checked.

    Returns
    -------
    AnimatedMesh
        With ``source`` set to ``path``; when mapped, ``X`` is a read-only view of the file
        (:func:`harness.io.mapped.is_mapped`) and ``positions_checked`` is set. Keys and
        defaults: see the module docstring.

    Raises
    ------
    InputError
        If the file is missing, not an NPZ archive, corrupt or truncated, or holds pickled
        objects; if ``positions`` or ``faces`` is missing; on a wrong shape or dtype, NaN or
        infinite values, out-of-range indices, fewer than 2 frames, negative skin weights,
        or only some of the skeleton keys; with ``mmap=True``, when ``positions`` cannot be
        mapped (e.g. a compressed cache).
    """
    fname = os.fspath(path)
    z, mapped = _read_arrays(fname, map_positions=mmap)
    get = _Getter(fname, z)

    unknown = sorted(k for k in z if k not in KNOWN_KEYS and not k.startswith(ATTR_PREFIX))
    if unknown:
        log.warning("%s: ignoring unknown keys: %s", fname, ", ".join(unknown))
    for key in ("positions", "faces"):
        if key not in z:
            raise InputError(fname, f"missing required key {key!r}")

    X = get.array("positions", "f", (None, None, 3))
    T, n, _ = X.shape
    if T < 2:
        raise InputError(fname, f"'positions' has {T} frame(s); smear frames need at least 2")
    if n == 0:
        raise InputError(fname, "'positions' has no vertices")
    if check_positions or mapped is None:
        _check_positions(get, X, mapped)
    F = get.array("faces", "i", (None, 3))
    if F.shape[0] == 0:
        raise InputError(fname, "'faces' holds no triangles")
    get.index_range("faces", F, 0, n)

    fps = DEFAULT_FPS
    if "fps" in z:
        a = get.array("fps", "f", None)
        if a.size != 1 or not (np.isfinite(a).all() and a.ravel()[0] > 0):
            raise InputError(fname, f"'fps' must be one positive number, got {a.ravel()[:3]}")
        fps = float(a.ravel()[0])
    frames = get.array("frames", "i", (T,)) if "frames" in z else None
    if "times" in z:
        times = get.array("times", "f", (T,))
        get.finite("times", times)
    elif frames is not None:
        times = frames.astype(np.float64) / fps
    else:
        times = np.arange(T, dtype=np.float64) / fps
    # where the times come from, for the messages
    t_key = "times" if "times" in z else ("frames" if frames is not None else "times (frame / fps)")
    get.finite(t_key, times)
    get.increasing(t_key, times)
    if "rest" in z:
        rest = get.array("rest", "f", (n, 3))
        get.finite("rest", rest)
    else:
        rest = np.array(X[0])  # a copy: one frame, not a view into a mapped file

    part_names = tuple(get.strings("part_names", None)) if "part_names" in z else ()
    part_ids = None
    if "part_ids" in z:
        part_ids = get.array("part_ids", "i", (n,))
        n_parts = len(part_names) if part_names else int(part_ids.max()) + 1
        get.index_range("part_ids", part_ids, 0, n_parts)
    part_skinned: tuple[bool, ...] = ()
    if "part_skinned" in z:
        parts = len(part_names) if part_names else (1 if part_ids is None else n_parts)
        part_skinned = tuple(bool(b) for b in get.flags("part_skinned", (parts,)))
    clip = str(get.strings("clip", ())[()]) if "clip" in z else None
    clips = tuple(get.strings("clips", None)) if "clips" in z else ()

    skeleton, skin = _load_skeleton(get, T, n)
    cameras = _load_cameras(get, T)

    attributes: dict[str, NDArray[Any]] = {}
    for key in sorted(k for k in z if k.startswith(ATTR_PREFIX)):
        name = key[len(ATTR_PREFIX) :]
        a = z[key]
        if not name:
            raise InputError(fname, f"key {key!r} names no attribute")
        if a.shape[:1] != (n,):
            raise InputError(fname, f"{key!r} has shape {a.shape}, expected ({n},...)")
        attributes[name] = a

    try:
        anim = AnimatedMesh(
            X=X,
            F=F,
            fps=fps,
            times=times,
            rest=rest,
            skeleton=skeleton,
            skin=skin,
            part_ids=part_ids,
            part_names=part_names,
            part_skinned=part_skinned,
            attributes=attributes,
            source=fname,
            clip=clip,
            clips=clips,
            cameras=cameras,
            positions_checked=mapped is not None,  # checked (and released) blockwise above
        )
    except AnimationError as e:  # pragma: no cover - everything is checked above
        raise InputError(fname, str(e).removeprefix(f"{fname}: ")) from None
    log.info("loaded %s: %d frames, %d vertices, %d bones", fname, T, n, anim.n_bones)
    return anim


def read_npz_arrays(path: str | os.PathLike[str]) -> dict[str, NDArray[Any]]:
    """Every array of an ``.npz`` archive, read eagerly and safely.

    Before anything is read, every member's ``.npy`` header is checked: a member that is
    not a ``.npy`` array (a zip that is not an NPZ) is refused, and the sizes the headers
    declare are checked against the memory budget of :mod:`harness.budget` (a small,
    highly compressed archive declaring giant arrays is refused before it is inflated).

    Parameters
    ----------
    path : str or path-like

    Returns
    -------
    dict str -> ndarray
        Keyed by member name without ``.npy``.

    Raises
    ------
    InputError
        Missing file, not a zip / NPZ archive, a member that is not a ``.npy`` array, pickled
        objects, corrupt or truncated data, or arrays past the memory budget.
    """
    return _read_arrays(os.fspath(path))[0]


@dataclass(frozen=True)
class _MappedEntry:
    """A stored ``.npy`` entry mapped instead of read: what its zip CRC-32 must come to
    (``crc``) and the CRC-32 of its ``.npy`` header (``header_crc``), from which the CRC of
    the array's bytes continues."""

    key: str
    crc: int
    header_crc: int


def _check_positions(get: _Getter, X: NDArray[np.float64], mapped: _MappedEntry | None) -> None:
    """Refuse non-finite ``positions`` (and, when mapped, a CRC-32 that does not match the
    archive's), a block of frames at a time: no ``(T,n,3)`` temporary, and a mapped array's
    pages are released after each block (:func:`harness.io.mapped.row_blocks`)."""
    n = X.shape[1]
    rows = max(1, CHECK_BLOCK_BYTES // (n * 3 * 8))
    crc = 0 if mapped is None else mapped.header_crc
    count, t0 = 0, 0
    first: tuple[int, int, int] | None = None
    for block in row_blocks(X, rows):
        if mapped is not None:
            crc = zlib.crc32(block, crc)
        ok = np.isfinite(block)
        if not ok.all():
            bad = ~ok
            count += int(bad.sum())
            if first is None:
                i, j, k = (int(v) for v in np.argwhere(bad)[0])
                first = (t0 + i, j, k)
        t0 += block.shape[0]
    if mapped is not None and crc != mapped.crc:
        raise InputError(
            get.fname,
            f"corrupt or truncated archive (key {mapped.key!r}: Bad CRC-32 for file "
            f"'{mapped.key}.npy')",
        )
    if first is not None:
        raise InputError(get.fname, _nonfinite_message("positions", count, first))


def _nonfinite_message(key: str, count: int, first: tuple[int, ...]) -> str:
    return f"{key!r} holds {count} NaN or infinite values (first at index {first})"


def _plan_mapping(
    fname: str,
    zf: zipfile.ZipFile,
    key: str,
    require: bool,
) -> _MappedEntry | None:
    """Whether the entry ``key`` can be memory-mapped: its :class:`_MappedEntry` when it is
    stored, native float64, C order and non-empty, and lies whole inside the file (its
    sizes add up); else None, or, when ``require``, an :class:`InputError` saying why (for
    a stored entry whose sizes do not add up: corrupt or truncated)."""

    def refuse(why: str) -> None:
        if require:
            raise InputError(
                fname,
                f"cannot memory-map {key!r}: {why} (only a stored, uncompressed entry of "
                "native float64 in C order can be mapped; save the cache without "
                "compression, or load it without mmap=True)",
            )

    def corrupt(why: str) -> InputError:
        return InputError(fname, f"corrupt or truncated archive (key {key!r}: {why})")

    try:
        info = zf.getinfo(f"{key}.npy")
    except KeyError:
        refuse(f"it is not a .npy member ({key}.npy)")
        return None
    if info.compress_type != zipfile.ZIP_STORED:
        refuse("its entry is compressed")
        return None
    try:
        # the .npy header through zipfile (which checks the local header and bounds every
        # read by the entry's size), then its bytes, for the CRC, from the file itself
        with zf.open(info) as fp:
            version = np.lib.format.read_magic(fp)
            if version == (1, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_1_0(fp)
            elif version == (2, 0):
                shape, fortran, dtype = np.lib.format.read_array_header_2_0(fp)
            else:
                refuse(f"its .npy format version is {version[0]}.{version[1]}")
                return None
            header_len = fp.tell()
        with open(fname, "rb") as fh:
            fh.seek(info.header_offset)
            local = fh.read(30)
            if len(local) < 30 or local[:4] != b"PK\x03\x04":
                raise corrupt("no local file header at its offset")
            name_len = int.from_bytes(local[26:28], "little")
            extra_len = int.from_bytes(local[28:30], "little")
            start = info.header_offset + 30 + name_len + extra_len
            fh.seek(start)
            header = fh.read(header_len)
            offset = start + header_len
            file_size = os.fstat(fh.fileno()).st_size
    except InputError:
        raise
    except _HEADER_ERRORS as e:
        raise corrupt(str(e)) from None
    if not (dtype == np.dtype(np.float64) and dtype.isnative):
        refuse(f"its dtype is {dtype.str}, not native float64")
        return None
    if fortran and len(shape) > 1:
        refuse("it is stored in Fortran order")
        return None
    nbytes = int(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    if nbytes == 0:  # nothing to map (the shape checks of load_npz say what is wrong)
        return None
    # A corrupt or truncated entry is not mapped: read (mmap=None), it is refused as
    # before (by the budget its header declares, or as corrupt); mmap=True refuses it here.
    if info.file_size != header_len + nbytes or len(header) != header_len:
        if require:
            raise corrupt(
                f"its entry holds {info.file_size} bytes, but its .npy header declares "
                f"{header_len} + {nbytes}"
            )
        return None
    if offset + nbytes > file_size:
        if require:
            raise corrupt(
                f"the file ends at byte {file_size}, before the end of the array at byte "
                f"{offset + nbytes}"
            )
        return None
    return _MappedEntry(key=key, crc=info.CRC, header_crc=zlib.crc32(header))


def _map(fname: str, key: str) -> NDArray[Any]:
    try:
        return map_npz_array(fname, key)
    except (KeyError, ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
        raise InputError(fname, f"corrupt or truncated archive (key {key!r}: {e})") from None


def _member_headers(
    fname: str, zf: zipfile.ZipFile
) -> dict[str, tuple[tuple[int, ...], np.dtype[Any]]]:
    """Shape and dtype of every member, from its ``.npy`` header (nothing else is read)."""
    out: dict[str, tuple[tuple[int, ...], np.dtype[Any]]] = {}
    names = zf.namelist()
    if not names:
        raise InputError(fname, "the zip archive is empty: not an .npz archive of arrays")
    for member in names:
        key = member.removesuffix(".npy")
        try:
            with zf.open(member) as fp:
                if fp.read(6) != b"\x93NUMPY":
                    raise InputError(
                        fname,
                        f"member {member!r} is not a .npy array: this zip is not an .npz "
                        f"archive of numpy arrays (members: {', '.join(names[:5])}"
                        f"{', ...' if len(names) > 5 else ''})",
                    )
                major, _minor = fp.read(2)
                if major == 1:
                    shape, _fortran, dtype = np.lib.format.read_array_header_1_0(fp)
                elif major == 2:
                    shape, _fortran, dtype = np.lib.format.read_array_header_2_0(fp)
                else:  # version 3 (utf-8 field names) has no public reader; np.load checks it
                    continue
        except InputError:
            raise
        except _HEADER_ERRORS as e:
            raise InputError(fname, f"corrupt or truncated archive (key {key!r}: {e})") from None
        out[key] = (tuple(int(d) for d in shape), dtype)
    return out


def _check_budget(
    fname: str,
    headers: dict[str, tuple[tuple[int, ...], np.dtype[Any]]],
    mapped: tuple[str, ...] = (),
) -> None:
    """The memory budget against the sizes the headers declare, except the ``mapped``
    keys (memory-mapped, not allocated)."""
    total = 0.0
    read = {k: v for k, v in headers.items() if k not in mapped}
    for shape, dtype in read.values():
        total += float(np.prod(shape, dtype=np.float64)) * dtype.itemsize
    besides = "".join(f" besides the memory-mapped {k!r}" for k in mapped)
    check_allocation(
        fname,
        f"its {len(read)} arrays{besides}",
        total,
        detail="the sizes their .npy headers declare",
    )


def _read_arrays(
    fname: str, *, map_positions: bool | None = False
) -> tuple[dict[str, NDArray[Any]], _MappedEntry | None]:
    """Every array of the archive, read eagerly so that corruption surfaces here, except
    ``positions`` when ``map_positions`` (None: when possible, True: or raise) maps it;
    with the mapped entry's CRC to check (None when nothing is mapped)."""
    if not os.path.isfile(fname):
        raise InputError(fname, "no such file")
    arrays: dict[str, NDArray[Any]] = {}
    mapped: _MappedEntry | None = None
    # Open the file ourselves: np.load leaks its handle when the zip is unreadable.
    with open(fname, "rb") as fh:
        try:
            npz = np.load(fh, allow_pickle=False)
        except (ValueError, OSError, EOFError, zipfile.BadZipFile) as e:
            raise InputError(fname, f"not a readable .npz archive ({e})") from None
        if not isinstance(npz, np.lib.npyio.NpzFile):
            raise InputError(fname, "holds a single .npy array, not an .npz archive")
        with npz:
            if npz.zip is None:  # pragma: no cover - np.load just opened it
                raise InputError(fname, "not a readable .npz archive")
            headers = _member_headers(fname, npz.zip)
            if map_positions is not False and "positions" in headers:
                mapped = _plan_mapping(fname, npz.zip, "positions", map_positions is True)
            _check_budget(fname, headers, () if mapped is None else ("positions",))
            if mapped is None and "positions" in headers and len(headers["positions"][0]) == 3:
                T, n, _ = headers["positions"][0]
                check_frames(fname, "'positions'", T, n)
            for key in npz.files:
                if mapped is not None and key == mapped.key:
                    continue
                try:
                    arrays[key] = npz[key]
                except ValueError as e:
                    if "allow_pickle" in str(e):
                        problem = f"key {key!r} holds pickled Python objects; refusing to load it"
                    else:
                        problem = f"corrupt or truncated archive (key {key!r}: {e})"
                    raise InputError(fname, problem) from None
                except (OSError, EOFError, zipfile.BadZipFile, zlib.error) as e:
                    raise InputError(
                        fname, f"corrupt or truncated archive (key {key!r}: {e})"
                    ) from None
                if not isinstance(arrays[key], np.ndarray):  # pragma: no cover - headers
                    raise InputError(fname, f"member {key!r} is not a .npy array")
    if mapped is not None:
        arrays[mapped.key] = _map(fname, mapped.key)
    return arrays, mapped


class _Getter:
    """Typed, shape-checked access to the archive's arrays, raising InputError."""

    def __init__(self, fname: str, arrays: dict[str, NDArray[Any]]) -> None:
        self.fname = fname
        self.arrays = arrays

    def array(self, key: str, kind: str, shape: tuple[int | None, ...] | None) -> NDArray[Any]:
        """``arrays[key]`` as float64 (``kind="f"``) or int64 (``"i"``), shape-checked."""
        a = self.arrays[key]
        ok = a.dtype.kind in ("fiu" if kind == "f" else "iu")
        if not ok:
            raise InputError(
                self.fname, f"{key!r} has dtype {a.dtype}, expected {_KIND_NAMES[kind]}"
            )
        self.shape(key, a, shape)
        if kind == "i" and a.dtype.kind == "u" and a.size and a.max() > np.iinfo(np.int64).max:
            raise InputError(self.fname, f"{key!r} has indices too large for int64")
        return a.astype(np.float64 if kind == "f" else np.int64, copy=False)

    def flags(self, key: str, shape: tuple[int | None, ...] | None) -> NDArray[np.bool_]:
        """``arrays[key]`` as booleans (a bool array, or integers that are all 0 or 1),
        shape-checked."""
        a = self.arrays[key]
        if a.dtype.kind not in "biu" or (a.dtype.kind != "b" and not np.isin(a, (0, 1)).all()):
            raise InputError(self.fname, f"{key!r} must hold booleans, got dtype {a.dtype}")
        self.shape(key, a, shape)
        return a.astype(bool, copy=False)

    def strings(self, key: str, shape: tuple[int | None, ...] | None) -> NDArray[np.str_]:
        a = self.arrays[key]
        if a.dtype.kind != "U":
            raise InputError(self.fname, f"{key!r} has dtype {a.dtype}, expected strings")
        self.shape(key, a, (None,) if shape is None else shape)
        return a

    def shape(self, key: str, a: NDArray[Any], shape: tuple[int | None, ...] | None) -> None:
        if shape is None:
            return
        if a.ndim != len(shape) or any(
            s is not None and s != d for s, d in zip(shape, a.shape, strict=False)
        ):
            want = ",".join("?" if s is None else str(s) for s in shape)
            raise InputError(self.fname, f"{key!r} has shape {a.shape}, expected ({want})")

    def finite(self, key: str, a: NDArray[Any]) -> None:
        bad = ~np.isfinite(a)
        if bad.any():
            first = tuple(int(i) for i in np.argwhere(bad)[0])
            raise InputError(self.fname, _nonfinite_message(key, int(bad.sum()), first))

    def increasing(self, key: str, t: NDArray[np.float64]) -> None:
        """Refuse frame times that are not strictly increasing (decreasing or repeated)."""
        step = np.diff(t)
        bad = np.flatnonzero(~(step > 0))
        if bad.size:
            k = int(bad[0])
            what = "decrease" if step[k] < 0 else "repeat"
            raise InputError(
                self.fname,
                f"{key!r} must be strictly increasing (one time per frame, in order), but "
                f"they {what} at frame {k + 1}: {t[k]:.6g} then {t[k + 1]:.6g}",
            )

    def forest(self, key: str, parents: NDArray[np.int64]) -> None:
        """Refuse parent indices that do not describe a forest: every entry is ``-1`` (a
        root) or another joint's index, and following parents from any joint reaches a
        root (no joint is its own parent or ancestor).

        Vectorised by pointer doubling: with a sentinel ``B`` standing for "above a root"
        (its own parent), ``up = up[up]`` makes every joint jump ``2^k`` levels after ``k``
        steps, so ``ceil(log2(B)) + 1`` steps reach the sentinel from every joint of a
        forest (depth < ``B``); a joint on or above a cycle never does."""
        B = parents.size
        self.index_range(key, parents, -1, B)
        own = np.flatnonzero(parents == np.arange(B))
        if own.size:
            raise InputError(
                self.fname,
                f"{key!r}: joint {int(own[0])} is its own parent (roots have parent -1)",
            )
        up = np.append(np.where(parents < 0, B, parents), B)
        for _ in range(max(1, B).bit_length() + 1):
            up = up[up]
        if (up == B).all():
            return
        cycle = int(np.flatnonzero(up != B)[0])
        raise InputError(
            self.fname,
            f"{key!r} holds a cycle: the ancestors of joint {cycle} never reach a root "
            "(the joints must form a forest, roots with parent -1)",
        )

    def index_range(self, key: str, a: NDArray[np.int64], lo: int, hi: int) -> None:
        if a.size and (a.min() < lo or a.max() >= hi):
            raise InputError(
                self.fname,
                f"{key!r} has values in [{a.min()}, {a.max()}], expected within [{lo}, {hi})",
            )


def _load_skeleton(get: _Getter, T: int, n: int) -> tuple[Skeleton | None, SkinWeights | None]:
    fname, z = get.fname, get.arrays
    present = [k for k in SKELETON_KEYS if k in z]
    if not present:
        if "joint_world" in z:
            raise InputError(fname, "'joint_world' is present without the skeleton keys")
        return None, None
    if len(present) != len(SKELETON_KEYS):
        missing = [k for k in SKELETON_KEYS if k not in z]
        raise InputError(
            fname,
            f"incomplete skeleton: has {', '.join(present)} but lacks {', '.join(missing)} "
            "(the six skeleton keys come together or not at all)",
        )
    names = tuple(str(s) for s in get.strings("joint_names", None))
    B = len(names)
    if B == 0:
        raise InputError(fname, "'joint_names' is empty: a skeleton needs at least one joint")
    parents = get.array("joint_parents", "i", (B,))
    get.forest("joint_parents", parents)
    heads = get.array("bone_heads", "f", (T, B, 3))
    tails = get.array("bone_tails", "f", (T, B, 3))
    get.finite("bone_heads", heads)
    get.finite("bone_tails", tails)
    world = None
    if "joint_world" in z:
        world = get.array("joint_world", "f", (T, B, 4, 4))
        get.finite("joint_world", world)
    idx = get.array("skin_indices", "i", (n, None))
    k = idx.shape[1]
    W = get.array("skin_weights", "f", (n, k))
    get.index_range("skin_indices", idx, 0, B)
    get.finite("skin_weights", W)
    if (W < 0).any():
        raise InputError(
            fname, f"'skin_weights' has negative values ({int((W < 0).sum())} entries)"
        )
    sums = W.sum(axis=1)
    off = (sums > 0) & (np.abs(sums - 1.0) > WEIGHT_SUM_TOL)
    if off.any():
        log.warning(
            "%s: renormalised skin weights of %d vertices whose rows did not sum to 1 "
            "(sums in [%.6g, %.6g])",
            fname,
            int(off.sum()),
            sums[off].min(),
            sums[off].max(),
        )
        W = W.copy()
        W[off] /= sums[off, None]
    try:
        skeleton = Skeleton(
            joint_names=names, parents=parents, heads=heads, tails=tails, world=world
        )
        skin = SkinWeights(indices=idx, weights=W)
    except AnimationError as e:  # pragma: no cover - everything is checked above
        raise InputError(fname, str(e)) from None
    return skeleton, skin


def _load_cameras(get: _Getter, T: int) -> dict[str, Camera]:
    fname, z = get.fname, get.arrays
    present = [k for k in CAMERA_KEYS if k in z]
    if not present:
        return {}
    if len(present) != len(CAMERA_KEYS):
        missing = [k for k in CAMERA_KEYS if k not in z]
        raise InputError(
            fname,
            f"incomplete cameras: has {', '.join(present)} but lacks {', '.join(missing)} "
            "(the four camera keys come together or not at all)",
        )
    names = [str(s) for s in get.strings("camera_names", None)]
    C = len(names)
    if len(set(names)) != C or not all(names):
        raise InputError(fname, "'camera_names' must be distinct non-empty names")
    projection = [str(s) for s in get.strings("camera_projection", (C,))]
    world = get.array("camera_world", "f", (C, T, 4, 4))
    get.finite("camera_world", world)
    params = get.array("camera_params", "f", (C, 6))
    get.finite("camera_params", params)
    out: dict[str, Camera] = {}
    for i, name in enumerate(names):
        yfov, znear, zfar, aspect, xmag, ymag = (float(v) for v in params[i])
        try:
            out[name] = Camera(
                world=world[i],
                projection=projection[i],
                yfov=yfov,
                znear=znear,
                zfar=zfar or None,
                aspect_ratio=aspect or None,
                xmag=xmag,
                ymag=ymag,
            )
        except AnimationError as e:
            raise InputError(fname, f"camera {name!r}: {e}") from None
    return out
