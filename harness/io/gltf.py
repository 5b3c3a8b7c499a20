"""Load a glTF 2.0 animation clip (``.gltf`` or ``.glb``) as an :class:`AnimatedMesh`.

Public API
----------
``load_gltf(path, *, clip=None, fps=24.0) -> AnimatedMesh``
    Sample one animation clip of the file's default scene.
``list_clips(path) -> list[ClipInfo]``
    The animation clips a file offers, with their time ranges.

Every bad input raises :class:`harness.errors.InputError` (``"<path>: <problem>"``).

The container (GLB chunks, data URIs, external ``.bin`` files) and the accessors are read
here with ``json``, ``struct`` and numpy rather than through ``pygltflib``: ``pygltflib``
loads truncated GLB files silently and models primitive attributes as a fixed set of
fields, whereas this loader must report truncation and read ``JOINTS_1``, ``WEIGHTS_1``
and custom ``_NAME`` attributes. The document is kept as the plain JSON dictionary.

External files (trust boundary): a buffer or image ``uri`` is either a ``data:`` URI or a
relative, percent-encoded path that must resolve (after ``..`` and symbolic links) inside
the folder of the glTF file; an absolute path, a path climbing out of that folder, or any
other URL scheme (``file:``, ``http:``) is refused with an :class:`InputError` naming the
file and the uri (:meth:`_Document.external_file`).

Memory: before sampling, ``frames x vertices`` is checked against the memory budget of
:mod:`harness.budget` (a clip lasting 1e7 s, or ``fps = 1e7``, is refused with the estimate
and the limit instead of exhausting the machine). Before an accessor is decoded, its
``count`` is checked against the number of elements it must hold (the vertices of its
primitive for morph targets, ``JOINTS_n``/``WEIGHTS_n``, ``TEXCOORD_0``, ``COLOR_0`` and
custom attributes; the keys of its sampler for TRS values) and ``count x element size`` against
the budget, so a ``count`` of 1e9 without a ``bufferView`` (zeros) is refused, not allocated;
a sparse accessor replaces at most ``count`` elements.

Node transforms (``translation``, ``rotation``, ``scale``, ``matrix``) and default morph
``weights`` must be JSON arrays of finite numbers of the right length (strings such as
``["1", "2", "3"]`` are refused naming the node).

Scene and merge order
---------------------
The default scene is ``scene``, else ``scenes[0]``, else every root node. Its nodes are
walked depth-first in ``children`` order; every primitive of every mesh node becomes one
part, named ``"{node name or 'node{i}'}/{mesh name or 'mesh{j}'}/{primitive index}"``, and
the parts are concatenated in that order. Triangle strips and fans are triangulated as in
the glTF specification (triangles repeating a vertex, used to join strips, are dropped);
points and lines are skipped with a logged warning.

Time range
----------
For the chosen clip, ``start`` is the earliest first key time over its channels and
``end`` the latest last key time. The clip is sampled at ``times = start + arange(T)/fps``
with ``T = floor((end - start) * fps + 1e-9) + 1``, so the last frame is at or just before
``end``. A channel holds its first value before its first key and its last value after
its last key; a node without a channel keeps its rest TRS. ``T < 2`` is an error.

Interpolation: LINEAR (vectors lerp, rotations slerp along the shortest arc), STEP, and
CUBICSPLINE (Hermite, tangents scaled by the key interval, rotations renormalised).

Deformation
-----------
Morph targets (``POSITION`` deltas, weights from ``weights`` channels, else
``node.weights``, else ``mesh.weights``, else 0) are applied first. A skinned primitive is
then posed by linear blend skinning, ``x = sum_s w_s G_{j_s}(t) IBM_{j_s} v``, ignoring the
transform of the node holding the mesh (glTF rule); a vertex whose weights are all 0 falls
back to that node's world transform. Unskinned meshes follow their node's world transform.
``rest`` is the same evaluation with the rest TRS of every node and the default morph
weights: the bind pose (the inverse bind matrices) is never assumed to be the rest pose.

Skeleton and skin weights
-------------------------
Present when the file has at least one skin. The joints are the union of every skin's
joints, in order of first appearance; ``parents[b]`` is the nearest ancestor node of joint
``b`` that is itself a joint (``-1`` if none); ``heads[t, b]`` is the joint's world origin
and ``world[t, b]`` its world matrix.

Tail rule. Let ``scale`` be the diagonal of the bounding box of the rest heads (1 if that
is 0) and call *child joints* of ``b`` the joints ``c`` with ``parents[c] == b`` whose
rest head lies farther than ``1e-9 * scale`` from ``b``'s rest head.

* If ``b`` has child joints, ``tail(t)`` is the mean of their heads at ``t``.
* Otherwise (a leaf) with a parent ``p``: ``d_local = inv(R_rest(b)) @ (head_rest(b) -
  head_rest(p))``, where ``R`` is the 3x3 linear part of the joint's world matrix, and
  ``tail(t) = head(t) + R_t(b) @ d_local``: the leaf continues its parent's rest
  direction and length and turns with its own joint.
* A leaf without a parent gets ``tail = head`` (a zero-length bone).

Skin weights of the merged mesh: skinned primitives keep their ``JOINTS_n``/``WEIGHTS_n``
(``k`` = 4 or 8) mapped to merged joint indices; a rigid mesh whose node is a joint or has
a joint ancestor gets weight 1 on its nearest joint ancestor-or-self (weapons or helmets
parented to bones); any other mesh gets zero rows (no influence; logged once at INFO).
Rows are padded to a common ``k`` with index 0 and weight 0. Non-zero rows are rescaled to
sum to exactly 1 (for posing too); rows that were off by more than 1e-3 are counted in one
logged warning per file. Rows summing to 0 stay 0.

Cameras
-------
Every node of the default scene that has a ``camera`` becomes one entry of
``AnimatedMesh.cameras`` (scene order, keyed by the node's name, or ``node{i}``; a name
that repeats becomes ``"{name} (nodes[{i}])"``). Its ``world`` is the node's world matrix
at every frame with any scale (and shear) removed by the polar decomposition, so the
rotation is orthonormal: columns right, up, backward (glTF cameras look along their local
``-z`` with ``+y`` up) and the origin. A ``perspective`` camera needs ``yfov`` in
``(0, pi)`` and ``znear > 0`` (``zfar > znear`` and ``aspectRatio > 0`` when given); an
``orthographic`` one non-zero ``xmag`` and ``ymag``, ``znear >= 0`` and ``zfar > znear``.
A camera index that does not exist, another ``type``, a missing, non-numeric or
non-finite value, or a node transform that is degenerate or mirrored at some frame is an
:class:`InputError` naming the file and the node.

Vertex attributes
-----------------
``attributes`` holds ``TEXCOORD_0`` (n,2), ``COLOR_0`` (n,4) and every custom attribute
whose name starts with ``_`` ((n,) or (n,c)), all float64, each only when at least one
part has it. Parts without it are filled with 0 (``TEXCOORD_0``, custom) or 1
(``COLOR_0``); an RGB ``COLOR_0`` gets alpha 1.
"""

from __future__ import annotations

import base64
import binascii
import json
import logging
import math
import os
import re
import struct
import urllib.parse
from collections.abc import Iterator
from dataclasses import dataclass
from pathlib import Path
from typing import Any, TypeGuard

import numpy as np
from numpy.lib.stride_tricks import as_strided
from numpy.typing import NDArray

from harness.budget import check_allocation, check_frames
from harness.errors import InputError
from smear.animation import AnimatedMesh, AnimationError, Camera, Skeleton, SkinWeights

__all__ = ["ClipInfo", "list_clips", "load_gltf"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]
Json = dict[str, Any]

_GLB_MAGIC = b"glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942

# componentType -> (little-endian dtype, divisor used when ``normalized``)
_COMPONENTS: dict[int, tuple[str, float]] = {
    5120: ("<i1", 127.0),
    5121: ("<u1", 255.0),
    5122: ("<i2", 32767.0),
    5123: ("<u2", 65535.0),
    5125: ("<u4", 4294967295.0),
    5126: ("<f4", 1.0),
}
_TYPES: dict[str, tuple[int, ...]] = {
    "SCALAR": (1,),
    "VEC2": (2,),
    "VEC3": (3,),
    "VEC4": (4,),
    "MAT2": (2, 2),
    "MAT3": (3, 3),
    "MAT4": (4, 4),
}
_PATH_WIDTH = {"translation": 3, "rotation": 4, "scale": 3}
_INTERPOLATIONS = ("LINEAR", "STEP", "CUBICSPLINE")
# Required extensions that do not change geometry or animation (materials, textures,
# lights) or that this loader handles anyway (quantised attributes are just accessors).
_NEUTRAL_EXTENSION_PREFIXES = ("KHR_materials_", "KHR_texture_", "EXT_texture_", "KHR_lights_")
_HANDLED_EXTENSIONS = frozenset({"KHR_mesh_quantization"})
_MAX_CHUNK_ELEMENTS = 2_000_000  # frames x vertices blended at once while skinning
# A URI scheme (RFC 3986: a letter, then letters, digits, "+", "-", "."; then ":").
_URL_SCHEME = re.compile(r"^[A-Za-z][A-Za-z0-9+.-]*:")


def decode_data_uri(uri: str) -> tuple[bytes, str]:
    """Bytes and media type of a ``data:`` URI (base64 or percent-encoded).

    Raises
    ------
    ValueError
        On a malformed payload.
    """
    header, _, payload = uri.partition(",")
    media = header[5:].split(";")[0]
    try:
        if header.endswith(";base64"):
            return base64.b64decode(payload, validate=True), media
        return urllib.parse.unquote_to_bytes(payload), media
    except binascii.Error as exc:
        raise ValueError(str(exc)) from None


@dataclass(frozen=True)
class ClipInfo:
    """One animation clip of a glTF file.

    Attributes
    ----------
    index : int
        Position in the file's ``animations`` array.
    name : str
        The clip's name, ``animation{index}`` when it has none.
    start, end : float
        Earliest first key and latest last key over its node channels, in seconds
        (both 0 for a clip without node channels).
    n_channels : int
        Number of channels.
    """

    index: int
    name: str
    start: float
    end: float
    n_channels: int

    @property
    def duration(self) -> float:
        return self.end - self.start


# --------------------------------------------------------------------------------------
# Container and accessors
# --------------------------------------------------------------------------------------


class _Document:
    """A parsed glTF file: its JSON plus lazily loaded buffers and decoded accessors."""

    def __init__(self, source: str, gltf: Json, bin_chunk: bytes | None) -> None:
        self.source = source  # the path as given, for messages
        self.path = Path(source)
        self.json = gltf
        self.bin_chunk = bin_chunk
        self._buffers: dict[int, bytes] = {}
        self._accessors: dict[int, NDArray[Any]] = {}
        self._items: dict[str, list[Json]] = {}

    def fail(self, problem: str) -> InputError:
        return InputError(self.source, problem)

    def items(self, key: str) -> list[Json]:
        """The top-level array ``key`` (validated once: a list of objects)."""
        if key not in self._items:
            value = self.json.get(key, [])
            if not isinstance(value, list) or not all(isinstance(v, dict) for v in value):
                raise self.fail(f"malformed glTF: '{key}' is not an array of objects")
            self._items[key] = value
        return self._items[key]

    def item(self, key: str, index: Any, what: str) -> Json:
        items = self.items(key)
        if not _is_int(index) or not 0 <= index < len(items):
            raise self.fail(
                f"{what} refers to {key}[{index!r}], which does not exist "
                f"(the file has {len(items)} {key})"
            )
        return items[index]

    def external_file(self, uri: str, what: str) -> Path:
        """The file an external (not ``data:``) ``uri`` of ``what`` refers to.

        The trust boundary: a relative reference (percent-decoded) resolves inside the
        folder of the glTF file, after resolving ``..`` and symbolic links; an absolute
        path, a reference that climbs out of that folder, or any URL scheme (``file:``,
        ``http:``, ...) is refused, so a file from elsewhere never feeds the loader.

        Raises
        ------
        InputError
            Naming the glTF file, ``what`` and the uri.
        """
        refused = f"{what} has uri {uri!r}, which is refused: "
        only = "only data: URIs and relative paths inside the glTF file's folder are read"
        if _URL_SCHEME.match(uri):
            raise self.fail(refused + f"it has a URL scheme; {only}")
        rel = urllib.parse.unquote(uri)
        if "\x00" in rel:
            raise self.fail(refused + f"it holds a NUL character; {only}")
        if os.path.isabs(rel) or rel.startswith("\\"):
            raise self.fail(refused + f"it is an absolute path; {only}")
        try:
            folder = self.path.parent.resolve()
            target = (folder / rel).resolve()
        except (OSError, RuntimeError) as exc:  # a symbolic-link loop, a name too long
            raise self.fail(refused + f"it cannot be resolved ({exc}); {only}") from None
        if not target.is_relative_to(folder):
            raise self.fail(
                refused + f"it resolves to {target}, outside the glTF file's folder {folder}; "
                f"{only}"
            )
        return target

    def buffer(self, index: Any, what: str) -> bytes:
        buf = self.item("buffers", index, what)
        if index in self._buffers:
            return self._buffers[index]
        declared = buf.get("byteLength")
        if not _is_int(declared) or declared < 0:
            raise self.fail(f"buffers[{index}] has no valid byteLength")
        uri = buf.get("uri")
        if uri is None:
            if index != 0 or self.bin_chunk is None:
                raise self.fail(f"buffers[{index}] has no uri and the file has no GLB binary chunk")
            data = self.bin_chunk
            where = "the GLB binary chunk"
        elif not isinstance(uri, str):
            raise self.fail(f"buffers[{index}] has a uri that is not a string")
        elif uri.startswith("data:"):
            try:
                data, _ = decode_data_uri(uri)
            except ValueError as exc:
                raise self.fail(f"buffers[{index}] has a malformed data URI ({exc})") from exc
            where = "its data URI"
        else:
            file = self.external_file(uri, f"buffers[{index}]")
            if not file.is_file():
                raise self.fail(
                    f"external buffer file {uri!r} (buffers[{index}]) not found; "
                    f"expected it at {file}"
                )
            try:
                data = file.read_bytes()
            except OSError as exc:
                raise self.fail(f"cannot read external buffer file {file}: {exc}") from exc
            where = f"external file {uri!r}"
        if len(data) < declared:
            raise self.fail(
                f"buffers[{index}] is truncated: {where} holds {len(data)} bytes but the "
                f"buffer declares byteLength {declared}"
            )
        self._buffers[index] = data
        return data

    def _read_view(
        self,
        view_index: Any,
        byte_offset: Any,
        count: int,
        dtype: np.dtype[Any],
        shape: tuple[int, ...],
        what: str,
        *,
        strided: bool = True,
    ) -> NDArray[Any]:
        """Raw elements ``(count, prod(shape))`` of a buffer view, in the stored dtype."""
        view = self.item("bufferViews", view_index, what)
        data = self.buffer(view.get("buffer"), f"bufferViews[{view_index}]")
        view_offset = view.get("byteOffset", 0)
        view_length = view.get("byteLength")
        if not (_is_int(view_offset) and _is_int(view_length) and _is_int(byte_offset)):
            raise self.fail(f"bufferViews[{view_index}] ({what}) has invalid byte offsets")
        if view_offset < 0 or byte_offset < 0 or view_length < 0:
            raise self.fail(f"bufferViews[{view_index}] ({what}) has negative byte offsets")
        if view_offset + view_length > len(data):
            raise self.fail(
                f"bufferViews[{view_index}] ({what}) covers bytes {view_offset} to "
                f"{view_offset + view_length}, past the end of buffers[{view.get('buffer')}] "
                f"({len(data)} bytes): truncated or inconsistent buffer"
            )
        size = dtype.itemsize
        n_comp = math.prod(shape)
        if len(shape) == 2:  # matrix columns start on 4-byte boundaries
            col_bytes = shape[0] * size
            col_stride = (col_bytes + 3) // 4 * 4
            elem = shape[1] * col_stride
        else:
            col_bytes = col_stride = elem = n_comp * size
        stride = view.get("byteStride") if strided else None
        stride = elem if stride is None else stride
        if not _is_int(stride) or stride < elem:
            raise self.fail(
                f"bufferViews[{view_index}] ({what}) has byteStride {stride!r}, smaller than "
                f"one element ({elem} bytes)"
            )
        if count == 0:
            return np.zeros((0, n_comp), dtype=dtype)
        end = byte_offset + (count - 1) * stride + elem
        if end > view_length:
            raise self.fail(
                f"{what} reads {count} elements up to byte {end} of bufferViews[{view_index}], "
                f"which holds only {view_length} bytes: the accessor reads past its buffer "
                "(truncated or inconsistent file)"
            )
        base = np.frombuffer(
            data, dtype=np.uint8, count=end - byte_offset, offset=view_offset + byte_offset
        )
        rows = as_strided(base, shape=(count, elem), strides=(stride, 1), writeable=False)
        if col_stride != col_bytes:
            rows = np.concatenate(
                [rows[:, c * col_stride : c * col_stride + col_bytes] for c in range(shape[1])],
                axis=1,
            )
        return np.ascontiguousarray(rows).view(dtype).reshape(count, n_comp)

    def accessor(
        self,
        index: Any,
        what: str,
        *,
        finite: bool = False,
        count: int | None = None,
        count_of: str = "",
    ) -> NDArray[Any]:
        """Decoded accessor ``(count, n_components)``: float64 for float or normalised
        data, int64 for integers. Matrices are flattened column-major, as stored.
        ``finite=True`` rejects NaN and infinite values. ``count`` is the number of
        elements the accessor must hold (e.g. the vertices of its primitive, described by
        ``count_of``): another count is refused before anything is decoded or allocated."""
        if count is not None:
            declared = self.item("accessors", index, what).get("count")
            if _is_int(declared) and declared != count:
                raise self.fail(
                    f"accessors[{index}] ({what}) has count {declared}, expected {count}"
                    + (f" ({count_of})" if count_of else "")
                )
        out = self._decode(index, what)
        if finite and out.dtype.kind == "f" and not np.isfinite(out).all():
            raise self.fail(f"{what} (accessors[{index}]) contains NaN or infinite values")
        return out

    def _decode(self, index: Any, what: str) -> NDArray[Any]:
        if _is_int(index) and index in self._accessors:
            return self._accessors[index]
        acc = self.item("accessors", index, what)
        label = f"accessors[{index}] ({what})"
        ctype = acc.get("componentType")
        atype = acc.get("type")
        count = acc.get("count")
        if not _is_int(ctype) or ctype not in _COMPONENTS:
            raise self.fail(f"{label} has unknown componentType {ctype!r}")
        if not isinstance(atype, str) or atype not in _TYPES:
            raise self.fail(f"{label} has unknown type {atype!r}")
        if not _is_int(count) or count < 0:
            raise self.fail(f"{label} has invalid count {count!r}")
        code, divisor = _COMPONENTS[ctype]
        dtype = np.dtype(code)
        shape = _TYPES[atype]
        n_comp = math.prod(shape)
        # Before anything is allocated: the elements in their stored type and decoded to
        # 8-byte floats or integers must fit the memory budget (a count of 1e9 without a
        # bufferView would otherwise allocate zeros until the machine runs out of memory).
        check_allocation(
            self.source,
            label,
            float(count) * n_comp * (dtype.itemsize + 8),
            detail=f"{count} elements of {atype} x ({dtype.itemsize} + 8) bytes",
        )
        if acc.get("bufferView") is not None:
            raw = self._read_view(
                acc["bufferView"], acc.get("byteOffset", 0), count, dtype, shape, label
            )
        else:
            raw = np.zeros((count, n_comp), dtype=dtype)
        sparse = acc.get("sparse")
        if sparse is not None:
            raw = self._apply_sparse(raw, sparse, dtype, shape, label)
        if dtype.kind == "f":
            out: NDArray[Any] = raw.astype(np.float64)
        elif acc.get("normalized", False):
            out = raw.astype(np.float64) / divisor
            if dtype.kind == "i":
                out = np.maximum(out, -1.0)
        else:
            out = raw.astype(np.int64)
        out.setflags(write=False)
        self._accessors[index] = out
        return out

    def _apply_sparse(
        self,
        raw: NDArray[Any],
        sparse: Any,
        dtype: np.dtype[Any],
        shape: tuple[int, ...],
        label: str,
    ) -> NDArray[Any]:
        if not isinstance(sparse, dict):
            raise self.fail(f"{label} has a malformed sparse object")
        n = sparse.get("count")
        indices = sparse.get("indices")
        values = sparse.get("values")
        if not _is_int(n) or n < 1 or not isinstance(indices, dict):
            raise self.fail(f"{label} has a malformed sparse object")
        if n > raw.shape[0]:
            raise self.fail(
                f"{label} has a sparse count of {n}, more than its {raw.shape[0]} elements "
                "(sparse indices are distinct elements of the accessor)"
            )
        if not isinstance(values, dict):
            raise self.fail(f"{label} has a malformed sparse object")
        ictype = indices.get("componentType")
        if ictype not in (5121, 5123, 5125):
            raise self.fail(f"{label} has sparse indices of componentType {ictype!r}")
        idx = self._read_view(
            indices.get("bufferView"),
            indices.get("byteOffset", 0),
            n,
            np.dtype(_COMPONENTS[ictype][0]),
            (1,),
            f"sparse indices of {label}",
            strided=False,
        )[:, 0].astype(np.int64)
        vals = self._read_view(
            values.get("bufferView"),
            values.get("byteOffset", 0),
            n,
            dtype,
            shape,
            f"sparse values of {label}",
            strided=False,
        )
        if idx.max() >= raw.shape[0]:
            raise self.fail(
                f"{label} has sparse index {int(idx.max())} outside its {raw.shape[0]} elements"
            )
        raw = raw.copy()
        raw[idx] = vals
        return raw


def _is_int(value: Any) -> TypeGuard[int]:
    return isinstance(value, int) and not isinstance(value, bool)


def _split_glb(path: str, data: bytes) -> tuple[bytes, bytes | None]:
    """JSON and BIN chunks of a GLB file."""
    if len(data) < 12:
        raise InputError(path, f"truncated GLB: {len(data)} bytes, shorter than its header")
    _, version, length = struct.unpack_from("<4sII", data, 0)
    if version != 2:
        raise InputError(path, f"unsupported GLB container version {version} (expected 2)")
    if length > len(data):
        raise InputError(
            path, f"truncated GLB: the header declares {length} bytes but the file has {len(data)}"
        )
    pos = 12
    json_chunk: bytes | None = None
    bin_chunk: bytes | None = None
    while pos < length:
        if pos + 8 > length:
            raise InputError(path, f"truncated GLB: incomplete chunk header at byte {pos}")
        chunk_length, chunk_type = struct.unpack_from("<II", data, pos)
        pos += 8
        if pos + chunk_length > length:
            raise InputError(
                path,
                f"truncated GLB: a chunk at byte {pos - 8} declares {chunk_length} bytes, "
                f"past the end of the file ({length} bytes)",
            )
        chunk = data[pos : pos + chunk_length]
        pos += chunk_length
        if json_chunk is None:
            if chunk_type != _CHUNK_JSON:
                raise InputError(path, "malformed GLB: the first chunk is not JSON")
            json_chunk = chunk
        elif chunk_type == _CHUNK_BIN and bin_chunk is None:
            bin_chunk = chunk
    if json_chunk is None:
        raise InputError(path, "malformed GLB: no JSON chunk")
    return json_chunk, bin_chunk


def _open(path: str | os.PathLike[str]) -> _Document:
    """Read and validate the container of a glTF file (JSON, GLB, required extensions)."""
    p = os.fspath(path)
    if not os.path.exists(p):
        raise InputError(p, "file not found")
    if os.path.isdir(p):
        raise InputError(p, "is a directory, not a glTF file")
    try:
        data = Path(p).read_bytes()
    except OSError as exc:
        raise InputError(p, f"cannot read the file ({exc.strerror or exc})") from exc
    bin_chunk: bytes | None = None
    if data[:4] == _GLB_MAGIC:
        json_bytes, bin_chunk = _split_glb(p, data)
    else:
        json_bytes = data
    try:
        text = json_bytes.decode("utf-8-sig")
    except UnicodeDecodeError as exc:
        if bin_chunk is not None or data[:4] == _GLB_MAGIC:
            raise InputError(p, "malformed GLB: its JSON chunk is not UTF-8 text") from exc
        raise InputError(p, "not a glTF file: neither a GLB binary nor UTF-8 JSON text") from exc
    try:
        gltf = json.loads(text)
    except json.JSONDecodeError as exc:
        raise InputError(
            p,
            f"not a glTF file: malformed JSON ({exc.msg} at line {exc.lineno} column {exc.colno})",
        ) from exc
    except RecursionError as exc:
        raise InputError(p, "not a glTF file: JSON nested too deeply") from exc
    if not isinstance(gltf, dict) or not isinstance(gltf.get("asset"), dict):
        raise InputError(p, "not a glTF file: the JSON has no 'asset' object")
    version = gltf["asset"].get("version")
    if not isinstance(version, str) or not version.startswith("2."):
        raise InputError(p, f"unsupported glTF version {version!r} (this loader reads 2.x)")
    required = gltf.get("extensionsRequired", [])
    if not isinstance(required, list):
        raise InputError(p, "malformed glTF: 'extensionsRequired' is not an array")
    unsupported = [
        str(e)
        for e in required
        if not (
            e in _HANDLED_EXTENSIONS
            or (isinstance(e, str) and e.startswith(_NEUTRAL_EXTENSION_PREFIXES))
        )
    ]
    if unsupported:
        hint = ""
        if "KHR_draco_mesh_compression" in unsupported or "EXT_meshopt_compression" in unsupported:
            hint = " (compressed geometry: re-export the file without mesh compression)"
        raise InputError(
            p, f"requires unsupported glTF extension(s) {', '.join(unsupported)}{hint}"
        )
    return _Document(os.fspath(path), gltf, bin_chunk)


# --------------------------------------------------------------------------------------
# Rotations and transforms
# --------------------------------------------------------------------------------------


def _quat_to_matrix(q: FloatArray) -> FloatArray:
    """Rotation matrices ``(..., 3, 3)`` of unit quaternions ``(..., 4)`` stored ``xyzw``."""
    x, y, z, w = np.moveaxis(q, -1, 0)
    R = np.empty((*q.shape[:-1], 3, 3))
    R[..., 0, 0] = 1 - 2 * (y * y + z * z)
    R[..., 0, 1] = 2 * (x * y - z * w)
    R[..., 0, 2] = 2 * (x * z + y * w)
    R[..., 1, 0] = 2 * (x * y + z * w)
    R[..., 1, 1] = 1 - 2 * (x * x + z * z)
    R[..., 1, 2] = 2 * (y * z - x * w)
    R[..., 2, 0] = 2 * (x * z - y * w)
    R[..., 2, 1] = 2 * (y * z + x * w)
    R[..., 2, 2] = 1 - 2 * (x * x + y * y)
    return R


def _matrix_to_quat(R: FloatArray) -> FloatArray:
    """Unit quaternion ``(4,)`` ``xyzw`` of a rotation matrix ``(3,3)`` (Shepperd)."""
    tr = np.trace(R)
    if tr > 0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = [(R[2, 1] - R[1, 2]) / s, (R[0, 2] - R[2, 0]) / s, (R[1, 0] - R[0, 1]) / s, s / 4]
    elif R[0, 0] > R[1, 1] and R[0, 0] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[0, 0] - R[1, 1] - R[2, 2])
        q = [s / 4, (R[0, 1] + R[1, 0]) / s, (R[0, 2] + R[2, 0]) / s, (R[2, 1] - R[1, 2]) / s]
    elif R[1, 1] > R[2, 2]:
        s = 2.0 * math.sqrt(1.0 + R[1, 1] - R[0, 0] - R[2, 2])
        q = [(R[0, 1] + R[1, 0]) / s, s / 4, (R[1, 2] + R[2, 1]) / s, (R[0, 2] - R[2, 0]) / s]
    else:
        s = 2.0 * math.sqrt(1.0 + R[2, 2] - R[0, 0] - R[1, 1])
        q = [(R[0, 2] + R[2, 0]) / s, (R[1, 2] + R[2, 1]) / s, s / 4, (R[1, 0] - R[0, 1]) / s]
    out = np.asarray(q, dtype=np.float64)
    return out / np.linalg.norm(out)


def _compose(t: FloatArray, q: FloatArray, s: FloatArray) -> FloatArray:
    """Local matrices ``T R S``.

    Parameters
    ----------
    t : (T,3) float64 array
    q : (T,4) float64 array
        Unit quaternions ``xyzw``.
    s : (T,3) float64 array

    Returns
    -------
    M : (T,4,4) float64 array
    """
    n = max(len(t), len(q), len(s))
    M = np.zeros((n, 4, 4))
    M[:, :3, :3] = _quat_to_matrix(q) * s[:, None, :]
    M[:, :3, 3] = t
    M[:, 3, 3] = 1.0
    return M


def _normalize_quat(q: FloatArray) -> FloatArray:
    norm = np.linalg.norm(q, axis=-1, keepdims=True)
    return np.where(norm > 1e-12, q / np.where(norm > 1e-12, norm, 1.0), [0.0, 0.0, 0.0, 1.0])


def _slerp(q0: FloatArray, q1: FloatArray, u: FloatArray) -> FloatArray:
    """Spherical interpolation ``(T,4)`` along the shortest arc, ``u : (T,)`` in [0,1]."""
    d = np.sum(q0 * q1, axis=1)
    q1 = np.where(d[:, None] < 0, -q1, q1)
    d = np.clip(np.abs(d), 0.0, 1.0)
    theta = np.arccos(d)
    sin = np.sin(theta)
    small = sin < 1e-6
    safe = np.where(small, 1.0, sin)
    w0 = np.where(small, 1.0 - u, np.sin((1.0 - u) * theta) / safe)
    w1 = np.where(small, u, np.sin(u * theta) / safe)
    return _normalize_quat(w0[:, None] * q0 + w1[:, None] * q1)


def _interpolate(
    key_times: FloatArray,
    values: FloatArray,
    interpolation: str,
    times: FloatArray,
    *,
    rotation: bool,
) -> FloatArray:
    """Sample one animation sampler.

    Parameters
    ----------
    key_times : (K,) float64 array
        Non-decreasing key times, seconds.
    values : (K,c) float64 array, or (K,3,c) for CUBICSPLINE (in-tangent, value,
        out-tangent per key)
    interpolation : {"LINEAR", "STEP", "CUBICSPLINE"}
    times : (T,) float64 array
    rotation : bool
        Values are ``xyzw`` quaternions (slerp, renormalisation).

    Returns
    -------
    (T,c) float64 array
        The first value before the first key, the last after the last key.
    """
    cubic = interpolation == "CUBICSPLINE"
    v = values[:, 1] if cubic else values
    K = len(key_times)
    if K == 1:
        out = np.repeat(v[:1], len(times), axis=0)
        return _normalize_quat(out) if rotation else out
    i = np.clip(np.searchsorted(key_times, times, side="right") - 1, 0, K - 2)
    dt = key_times[i + 1] - key_times[i]
    u = np.where(dt > 0, (times - key_times[i]) / np.where(dt > 0, dt, 1.0), 0.0)
    u = np.clip(u, 0.0, 1.0)
    if interpolation == "STEP":
        out = np.where((times >= key_times[-1])[:, None], v[-1], v[i])
    elif interpolation == "LINEAR":
        if rotation:
            return _slerp(_normalize_quat(v[i]), _normalize_quat(v[i + 1]), u)
        out = v[i] + u[:, None] * (v[i + 1] - v[i])
    else:
        u2, u3 = u * u, u * u * u
        h00 = 2 * u3 - 3 * u2 + 1
        h10 = (u3 - 2 * u2 + u) * dt
        h01 = -2 * u3 + 3 * u2
        h11 = (u3 - u2) * dt
        out = (
            h00[:, None] * v[i]
            + h10[:, None] * values[i, 2]
            + h01[:, None] * v[i + 1]
            + h11[:, None] * values[i + 1, 0]
        )
    return _normalize_quat(out) if rotation else out


# --------------------------------------------------------------------------------------
# Nodes, scene and clips
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Nodes:
    """Node hierarchy with rest TRS (``N`` nodes)."""

    names: tuple[str, ...]
    parents: IntArray  # (N,) parent node, -1 for roots
    order: tuple[int, ...]  # parents before children
    t: FloatArray  # (N,3)
    q: FloatArray  # (N,4)
    s: FloatArray  # (N,3)
    matrices: dict[int, FloatArray]  # node -> (4,4) for nodes given by ``matrix``


def _numbers(doc: _Document, value: Any, key: str, what: str, length: int | None) -> FloatArray:
    """``value`` as float64 when it is a JSON array of ``length`` (any when None) finite
    numbers; strings (``["1", "2", "3"]``), booleans, nested arrays, NaN and infinities
    are refused naming the file, ``what`` (e.g. the node) and ``key``."""
    expected = f"{length} finite numbers" if length is not None else "an array of finite numbers"
    if not isinstance(value, list) or (length is not None and len(value) != length):
        raise doc.fail(f"{what} has an invalid '{key}': expected {expected}, got {_shown(value)}")
    for v in value:
        if isinstance(v, bool) or not isinstance(v, int | float):
            raise doc.fail(
                f"{what} has a non-numeric '{key}': expected {expected}, got {_shown(value)}"
            )
    try:
        out = np.asarray(value, dtype=np.float64)
    except OverflowError:  # a JSON integer past the float range
        out = np.full(len(value), np.inf)
    if not np.isfinite(out).all():
        raise doc.fail(f"{what} has an invalid '{key}': expected {expected}, got {_shown(value)}")
    return out


def _shown(value: Any) -> str:
    text = json.dumps(value, allow_nan=True, default=str)
    return text if len(text) <= 80 else text[:77] + "..."


def _vector(doc: _Document, node: Json, key: str, default: list[float], what: str) -> FloatArray:
    if key not in node:
        return np.asarray(default, dtype=np.float64)
    return _numbers(doc, node[key], key, what, len(default))


def _read_nodes(doc: _Document) -> _Nodes:
    nodes = doc.items("nodes")
    N = len(nodes)
    parents = np.full(N, -1, dtype=np.int64)
    for i, node in enumerate(nodes):
        children = node.get("children", [])
        if not isinstance(children, list):
            raise doc.fail(f"nodes[{i}] has malformed 'children'")
        for c in children:
            if not _is_int(c) or not 0 <= c < N:
                raise doc.fail(f"nodes[{i}] has child {c!r}, which does not exist")
            if parents[c] != -1 or c == i:
                raise doc.fail(f"nodes[{c}] has more than one parent (the hierarchy is not a tree)")
            parents[c] = i
    order: list[int] = []
    stack = [i for i in range(N) if parents[i] == -1][::-1]
    while stack:
        n = stack.pop()
        order.append(n)
        stack.extend(reversed(nodes[n].get("children", [])))
    if len(order) != N:
        raise doc.fail("the node hierarchy contains a cycle")
    t = np.zeros((N, 3))
    q = np.tile([0.0, 0.0, 0.0, 1.0], (N, 1))
    s = np.ones((N, 3))
    matrices: dict[int, FloatArray] = {}
    for i, node in enumerate(nodes):
        name = node.get("name")
        what = f"nodes[{i}]" + (f" ({_shown(name)})" if isinstance(name, str) and name else "")
        if "matrix" in node:
            matrices[i] = _vector(doc, node, "matrix", [0.0] * 16, what).reshape(4, 4).T
            continue
        t[i] = _vector(doc, node, "translation", [0.0, 0.0, 0.0], what)
        rot = _vector(doc, node, "rotation", [0.0, 0.0, 0.0, 1.0], what)
        if np.linalg.norm(rot) < 1e-12:
            raise doc.fail(f"{what} has a zero rotation quaternion")
        q[i] = rot / np.linalg.norm(rot)
        s[i] = _vector(doc, node, "scale", [1.0, 1.0, 1.0], what)
    names = tuple(
        node["name"] if isinstance(node.get("name"), str) and node["name"] else f"node{i}"
        for i, node in enumerate(nodes)
    )
    return _Nodes(names, parents, tuple(order), t, q, s, matrices)


def _scene_order(doc: _Document, nodes: _Nodes) -> list[int]:
    """Nodes of the default scene, depth-first in children order."""
    scenes = doc.items("scenes")
    if "scene" in doc.json:
        roots = doc.item("scenes", doc.json["scene"], "'scene'").get("nodes", [])
    elif scenes:
        roots = scenes[0].get("nodes", [])
    else:
        roots = [i for i in range(len(nodes.names)) if nodes.parents[i] == -1]
    if not isinstance(roots, list):
        raise doc.fail("the default scene has malformed 'nodes'")
    gltf_nodes = doc.items("nodes")
    out: list[int] = []
    for r in roots:
        doc.item("nodes", r, "the default scene")
        stack = [r]
        while stack:
            n = stack.pop()
            out.append(n)
            stack.extend(reversed(gltf_nodes[n].get("children", [])))
    return out


def _clip_names(doc: _Document) -> list[str]:
    return [
        a["name"] if isinstance(a.get("name"), str) and a["name"] else f"animation{i}"
        for i, a in enumerate(doc.items("animations"))
    ]


@dataclass(frozen=True)
class _Channel:
    node: int
    path: str
    key_times: FloatArray  # (K,)
    values: FloatArray  # (K,c) or (K,3,c) for CUBICSPLINE
    interpolation: str


def _read_channels(doc: _Document, anim_index: int, *, decode_values: bool) -> list[_Channel]:
    """Node channels of one animation (pointer-only and unknown paths are skipped)."""
    anim = doc.items("animations")[anim_index]
    label = f"animations[{anim_index}]"
    channels = anim.get("channels", [])
    samplers = anim.get("samplers", [])
    if not isinstance(channels, list) or not isinstance(samplers, list):
        raise doc.fail(f"{label} has malformed channels or samplers")
    n_nodes = len(doc.items("nodes"))
    out: list[_Channel] = []
    for c, channel in enumerate(channels):
        what = f"{label} channel {c}"
        if not isinstance(channel, dict) or not isinstance(channel.get("target"), dict):
            raise doc.fail(f"{what} is malformed")
        target = channel["target"]
        node, path = target.get("node"), target.get("path")
        if node is None:
            continue  # targets an extension (e.g. KHR_animation_pointer)
        if not _is_int(node) or not 0 <= node < n_nodes:
            raise doc.fail(f"{what} targets node {node!r}, which does not exist")
        if path not in ("translation", "rotation", "scale", "weights"):
            logger.warning("%s: %s has unsupported path %r; ignored", doc.source, what, path)
            continue
        s = channel.get("sampler")
        if not _is_int(s) or not 0 <= s < len(samplers) or not isinstance(samplers[s], dict):
            raise doc.fail(f"{what} refers to sampler {s!r}, which does not exist")
        sampler = samplers[s]
        interpolation = sampler.get("interpolation", "LINEAR")
        if interpolation not in _INTERPOLATIONS:
            raise doc.fail(f"{what} has unknown interpolation {interpolation!r}")
        key_times = doc.accessor(sampler.get("input"), f"key times of {what}", finite=True)
        if key_times.shape[1] != 1 or key_times.shape[0] == 0 or key_times.dtype.kind != "f":
            raise doc.fail(f"{what} has key times that are not a non-empty float SCALAR accessor")
        kt = key_times[:, 0]
        if np.any(np.diff(kt) < 0):
            raise doc.fail(f"{what} has key times that are not increasing")
        values = np.zeros((len(kt), 0))
        if decode_values:
            values = _channel_values(doc, sampler, path, len(kt), interpolation, what)
        out.append(_Channel(node, path, kt, values, interpolation))
    return out


def _channel_values(
    doc: _Document, sampler: Json, path: str, K: int, interpolation: str, what: str
) -> FloatArray:
    per_key = 3 if interpolation == "CUBICSPLINE" else 1
    values = doc.accessor(
        sampler.get("output"),
        f"values of {what}",
        finite=True,
        count=None if path == "weights" else K * per_key,
        count_of=f"{K} keys{' x 3' if per_key == 3 else ''}",
    )
    values = values.astype(np.float64)
    if path == "weights":
        if values.shape[1] != 1 or values.shape[0] % (K * per_key):
            raise doc.fail(
                f"{what} (morph weights) has {values.shape[0]} values, not a multiple of "
                f"its {K} keys{' x 3' if per_key == 3 else ''}"
            )
        width = values.shape[0] // (K * per_key)
    else:
        width = _PATH_WIDTH[path]
        if values.shape != (K * per_key, width):
            raise doc.fail(
                f"{what} ({path}) has {values.shape[0]} values of {values.shape[1]} "
                f"components, expected {K * per_key} of {width}"
            )
    return values.reshape(K, per_key, width) if per_key == 3 else values.reshape(K, width)


def _select_clip(doc: _Document, clip: str | int | None) -> tuple[int, str, list[str]]:
    names = _clip_names(doc)
    if not names:
        raise doc.fail(
            "the file has no animation; the smear pipeline needs an animated clip of at "
            "least 2 frames"
        )
    available = ", ".join(repr(n) for n in names)
    if clip is None:
        return 0, names[0], names
    if _is_int(clip):
        assert isinstance(clip, int)
        if not 0 <= clip < len(names):
            raise doc.fail(
                f"unknown clip index {clip}: the file has {len(names)} clip(s): {available}"
            )
        return clip, names[clip], names
    if isinstance(clip, str) and clip in names:
        i = names.index(clip)
        return i, clip, names
    raise doc.fail(f"unknown clip {clip!r}; available clips: {available}")


def _local_matrices(
    nodes: _Nodes, channels: list[_Channel], times: FloatArray | None, source: str
) -> list[FloatArray]:
    """Local matrix of every node, ``(T,4,4)`` if animated else ``(1,4,4)``.

    ``times=None`` gives the rest pose.
    """
    animated: dict[int, dict[str, FloatArray]] = {}
    if times is not None:
        for ch in channels:
            if ch.path == "weights":
                continue
            animated.setdefault(ch.node, {})[ch.path] = _interpolate(
                ch.key_times, ch.values, ch.interpolation, times, rotation=ch.path == "rotation"
            )
    out: list[FloatArray] = []
    for i in range(len(nodes.names)):
        trs = animated.get(i)
        if trs is None and i in nodes.matrices:
            out.append(nodes.matrices[i][None])
            continue
        t, q, s = nodes.t[i], nodes.q[i], nodes.s[i]
        if trs is not None and i in nodes.matrices:
            logger.warning(
                "%s: node %r is given by a matrix but animated; its matrix is decomposed "
                "into TRS (shear is lost)",
                source,
                nodes.names[i],
            )
            t, q, s = _decompose(nodes.matrices[i])
        trs = trs or {}
        out.append(
            _compose(
                trs.get("translation", t[None]),
                trs.get("rotation", q[None]),
                trs.get("scale", s[None]),
            )
        )
    return out


def _decompose(M: FloatArray) -> tuple[FloatArray, FloatArray, FloatArray]:
    L = M[:3, :3]
    s = np.linalg.norm(L, axis=0)
    if np.linalg.det(L) < 0:
        s[0] = -s[0]
    R = L / np.where(np.abs(s) > 1e-12, s, 1.0)
    return M[:3, 3].copy(), _matrix_to_quat(R), s


def _world_matrices(nodes: _Nodes, local: list[FloatArray], T: int) -> FloatArray:
    """World matrices ``(T,N,4,4)`` from local matrices (loop over nodes, vectorised in t)."""
    G: list[FloatArray] = [np.empty(0)] * len(local)
    for n in nodes.order:
        p = nodes.parents[n]
        G[n] = local[n] if p < 0 else G[p] @ local[n]
    if not G:
        return np.zeros((T, 0, 4, 4))
    return np.stack([np.broadcast_to(g, (T, 4, 4)) for g in G], axis=1)


def _morph_weights(
    doc: _Document, channels: list[_Channel], times: FloatArray | None
) -> dict[int, FloatArray]:
    """Animated morph weights ``node -> (T, n_targets)``."""
    out: dict[int, FloatArray] = {}
    if times is None:
        return out
    for ch in channels:
        if ch.path == "weights":
            out[ch.node] = _interpolate(
                ch.key_times, ch.values, ch.interpolation, times, rotation=False
            )
    return out


# --------------------------------------------------------------------------------------
# Cameras
# --------------------------------------------------------------------------------------


def _node_label(doc: _Document, i: int) -> str:
    name = doc.items("nodes")[i].get("name")
    return f"nodes[{i}]" + (f" ({_shown(name)})" if isinstance(name, str) and name else "")


def _number(doc: _Document, table: Json, key: str, what: str, *, required: bool) -> float | None:
    """``table[key]`` as a finite float (``None`` when absent and not ``required``)."""
    if key not in table:
        if required:
            raise doc.fail(f"{what} has no '{key}'")
        return None
    value = table[key]
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise doc.fail(f"{what} has a non-numeric '{key}': {_shown(value)}")
    try:
        x = float(value)
    except OverflowError:  # a JSON integer past the float range
        x = math.inf
    if not math.isfinite(x):
        raise doc.fail(f"{what} has a non-finite '{key}': {_shown(value)}")
    return x


def _camera_lens(doc: _Document, cam: Json, what: str) -> dict[str, Any]:
    """The projection of one glTF camera object as :class:`Camera` keywords."""
    kind = cam.get("type")
    if kind not in ("perspective", "orthographic"):
        raise doc.fail(f"{what} has type {_shown(kind)}; expected 'perspective' or 'orthographic'")
    params = cam.get(kind)
    if not isinstance(params, dict):
        raise doc.fail(f"{what} has no '{kind}' object")
    what = f"the {kind} camera of {what}"
    znear = _number(doc, params, "znear", what, required=True)
    assert znear is not None
    zfar = _number(doc, params, "zfar", what, required=kind == "orthographic")
    if zfar is not None and not zfar > znear:
        raise doc.fail(f"{what} has zfar {zfar:g} not greater than znear {znear:g}")
    if kind == "perspective":
        yfov = _number(doc, params, "yfov", what, required=True)
        assert yfov is not None
        if not 0.0 < yfov < math.pi:
            raise doc.fail(f"{what} has yfov {yfov:g}; expected radians in (0, pi)")
        if not znear > 0.0:
            raise doc.fail(f"{what} has znear {znear:g}; expected > 0")
        aspect = _number(doc, params, "aspectRatio", what, required=False)
        if aspect is not None and not aspect > 0.0:
            raise doc.fail(f"{what} has aspectRatio {aspect:g}; expected > 0")
        return {"yfov": yfov, "znear": znear, "zfar": zfar, "aspect_ratio": aspect}
    xmag = _number(doc, params, "xmag", what, required=True)
    ymag = _number(doc, params, "ymag", what, required=True)
    if xmag == 0.0 or ymag == 0.0:
        raise doc.fail(f"{what} has a zero xmag or ymag")
    if znear < 0.0:
        raise doc.fail(f"{what} has znear {znear:g}; expected >= 0")
    return {"projection": "orthographic", "xmag": xmag, "ymag": ymag, "znear": znear, "zfar": zfar}


def _rigid(doc: _Document, G: FloatArray, what: str) -> FloatArray:
    """World matrices ``G`` ``(T,4,4)`` of a camera node without scale or shear: the
    rotation of their polar decomposition, the translation kept."""
    U, sv, Vt = np.linalg.svd(G[:, :3, :3])
    degenerate = ~(sv[:, -1] > 1e-12 * np.maximum(sv[:, 0], 1e-300))
    if degenerate.any():
        k = int(np.flatnonzero(degenerate)[0])
        raise doc.fail(f"camera node {what} has a degenerate (zero-scale) transform at frame {k}")
    R = U @ Vt
    mirrored = np.linalg.det(R) < 0
    if mirrored.any():
        k = int(np.flatnonzero(mirrored)[0])
        raise doc.fail(f"camera node {what} has a mirrored (negative-scale) transform at frame {k}")
    M = np.tile(np.eye(4), (G.shape[0], 1, 1))
    M[:, :3, :3] = R
    M[:, :3, 3] = G[:, :3, 3]
    return M


def _read_cameras(
    doc: _Document, nodes: _Nodes, scene: list[int], G: FloatArray
) -> dict[str, Camera]:
    """The camera nodes of the default scene (``scene``, in order) with their world
    matrices at every frame (``G`` ``(T,N,4,4)``)."""
    gltf_nodes = doc.items("nodes")
    out: dict[str, Camera] = {}
    seen: set[int] = set()
    for n in scene:
        if "camera" not in gltf_nodes[n] or n in seen:
            continue
        seen.add(n)
        what = _node_label(doc, n)
        index = gltf_nodes[n]["camera"]
        cam = doc.item("cameras", index, what)
        lens = _camera_lens(doc, cam, f"cameras[{index}] (of {what})")
        if not np.isfinite(G[:, n]).all():
            raise doc.fail(f"camera node {what} has NaN or infinite world matrices")
        name = nodes.names[n]
        while name in out:  # glTF names need not be unique
            name = f"{name} (nodes[{n}])"
        out[name] = Camera(world=_rigid(doc, G[:, n], what), **lens)
    return out


# --------------------------------------------------------------------------------------
# Mesh parts
# --------------------------------------------------------------------------------------


@dataclass
class _Part:
    node: int
    name: str
    V: FloatArray  # (n,3) POSITION
    F: IntArray  # (m,3) local indices
    targets: FloatArray | None  # (n_targets, n, 3) POSITION deltas
    default_weights: FloatArray  # (n_targets,)
    skin: int | None
    joints: IntArray | None  # (n,k) skin-local joint indices
    weights: FloatArray | None  # (n,k), rows summing to 1 or 0
    attributes: dict[str, FloatArray]
    n_renormalized: int = 0  # rows whose weights did not sum to 1


def _faces(doc: _Document, prim: Json, n: int, what: str) -> IntArray | None:
    mode = prim.get("mode", 4)
    if mode in (0, 1, 2, 3):
        kind = "points" if mode == 0 else "lines"
        logger.warning(
            "%s: skipping %s (mode %d, %s are not triangles)", doc.source, what, mode, kind
        )
        return None
    if mode not in (4, 5, 6):
        logger.warning("%s: skipping %s (unknown primitive mode %r)", doc.source, what, mode)
        return None
    if prim.get("indices") is not None:
        idx = doc.accessor(prim["indices"], f"indices of {what}")
        if idx.shape[1] != 1 or idx.dtype.kind != "i":
            raise doc.fail(f"the indices of {what} are not an integer SCALAR accessor")
        idx = idx[:, 0]
        if idx.size and (idx.min() < 0 or idx.max() >= n):
            raise doc.fail(
                f"the indices of {what} refer to vertex {int(idx.max())}, but it has {n} vertices"
            )
    else:
        idx = np.arange(n, dtype=np.int64)
    if mode == 4:
        if len(idx) % 3:
            logger.warning(
                "%s: %s has %d indices, not a multiple of 3; the rest is dropped",
                doc.source,
                what,
                len(idx),
            )
        return idx[: len(idx) // 3 * 3].reshape(-1, 3)
    m = max(len(idx) - 2, 0)
    i = np.arange(m)
    if mode == 5:  # strip: p_i = (v_i, v_{i+1+i%2}, v_{i+2-i%2})
        F = np.stack([idx[i], idx[i + 1 + i % 2], idx[i + 2 - i % 2]], axis=1)
    else:  # fan: p_i = (v_{i+1}, v_{i+2}, v_0)
        F = np.stack([idx[i + 1], idx[i + 2], np.full(m, idx[0] if m else 0)], axis=1)
    keep = (F[:, 0] != F[:, 1]) & (F[:, 1] != F[:, 2]) & (F[:, 0] != F[:, 2])
    out: IntArray = F[keep]
    return out


def _scene_primitives(
    doc: _Document, nodes: _Nodes, scene: list[int]
) -> Iterator[tuple[int, Json, Json, Any, str]]:
    """Every primitive of every mesh node of the scene, in part order:
    ``(node index, node, mesh, primitive, part name)``. The one place that defines the
    order and names of parts (the materials reader walks the same)."""
    gltf_nodes = doc.items("nodes")
    for n in scene:
        node = gltf_nodes[n]
        if node.get("mesh") is None:
            continue
        mesh_index = node["mesh"]
        mesh = doc.item("meshes", mesh_index, f"node {nodes.names[n]!r}")
        mesh_name = mesh["name"] if isinstance(mesh.get("name"), str) and mesh["name"] else None
        prims = mesh.get("primitives", [])
        if not isinstance(prims, list):
            raise doc.fail(f"meshes[{mesh_index}] has malformed primitives")
        for p, prim in enumerate(prims):
            yield n, node, mesh, prim, f"{nodes.names[n]}/{mesh_name or f'mesh{mesh_index}'}/{p}"


def _read_parts(doc: _Document, nodes: _Nodes, scene: list[int], skins: list[_Skin]) -> list[_Part]:
    parts: list[_Part] = []
    for n, node, mesh, prim, name in _scene_primitives(doc, nodes, scene):
        skin = node.get("skin")
        if skin is not None:
            doc.item("skins", skin, f"node {nodes.names[n]!r}")
        part = _read_part(doc, n, name, prim, mesh, node, skin, skins)
        if part is not None:
            parts.append(part)
    return parts


def _read_part(
    doc: _Document,
    n: int,
    name: str,
    prim: Any,
    mesh: Json,
    node: Json,
    skin: Any,
    skins: list[_Skin],
) -> _Part | None:
    what = f"primitive {name!r}"
    if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
        raise doc.fail(f"{what} has no attributes object")
    attrs = prim["attributes"]
    if attrs.get("POSITION") is None:
        logger.warning("%s: skipping %s (no POSITION attribute)", doc.source, what)
        return None
    V = doc.accessor(attrs["POSITION"], f"POSITION of {what}", finite=True).astype(np.float64)
    if V.shape[1] != 3:
        raise doc.fail(f"POSITION of {what} is not VEC3")
    n_vertices = len(V)
    F = _faces(doc, prim, n_vertices, what)
    if F is None:
        return None
    # morph targets
    targets_json = prim.get("targets", [])
    if not isinstance(targets_json, list):
        raise doc.fail(f"{what} has malformed morph targets")
    targets: FloatArray | None = None
    per_vertex = f"the {n_vertices} vertices of its POSITION"
    if targets_json:
        check_allocation(
            doc.source,
            f"the morph targets of {what}",
            float(len(targets_json)) * n_vertices * 3 * 8,
            detail=f"{len(targets_json)} targets x {n_vertices} vertices x 24 bytes",
        )
        targets = np.zeros((len(targets_json), n_vertices, 3))
        for k, target in enumerate(targets_json):
            if isinstance(target, dict) and target.get("POSITION") is not None:
                D = doc.accessor(
                    target["POSITION"],
                    f"morph target {k} of {what}",
                    finite=True,
                    count=n_vertices,
                    count_of=per_vertex,
                )
                if D.shape != (n_vertices, 3):
                    raise doc.fail(f"morph target {k} of {what} has shape {D.shape}")
                targets[k] = D
    n_targets = len(targets_json)
    node_name = node.get("name")
    owner = f"nodes[{n}]" + (
        f" ({_shown(node_name)})" if isinstance(node_name, str) and node_name else ""
    )
    if node.get("weights") is None:
        owner = f"the mesh of {what}"
    default = node.get("weights", mesh.get("weights"))
    if default is None:
        default_weights = np.zeros(n_targets)
    else:
        default_weights = _numbers(doc, default, "weights", owner, None)
        if default_weights.shape != (n_targets,):
            raise doc.fail(
                f"{what} has {n_targets} morph targets but {default_weights.size} default weights"
            )
    # skinning
    joints = weights = None
    n_off = 0
    if skin is not None and attrs.get("JOINTS_0") is not None:
        n_joints = len(skins[skin].joints)
        joints, weights, n_off = _read_influences(doc, attrs, n_vertices, n_joints, what)
    part_skin = skin if joints is not None else None
    extra: dict[str, FloatArray] = {}
    for key, acc in attrs.items():
        if key in ("TEXCOORD_0", "COLOR_0") or key.startswith("_"):
            A = doc.accessor(acc, f"{key} of {what}", count=n_vertices, count_of=per_vertex).astype(
                np.float64
            )
            if A.shape[0] != n_vertices:
                raise doc.fail(f"{key} of {what} has {A.shape[0]} rows, POSITION {n_vertices}")
            if key == "COLOR_0" and A.shape[1] == 3:
                A = np.concatenate([A, np.ones((n_vertices, 1))], axis=1)
            extra[key] = A
    return _Part(n, name, V, F, targets, default_weights, part_skin, joints, weights, extra, n_off)


def _read_influences(
    doc: _Document, attrs: Json, n: int, n_joints: int, what: str
) -> tuple[IntArray, FloatArray, int]:
    """``JOINTS_n``/``WEIGHTS_n`` sets concatenated to ``(n,4s)`` skin-local indices and
    weights; non-zero rows rescaled to sum to 1, unused slots given index 0.

    Returns the indices, the weights and how many rows were off by more than 1e-3."""
    J: list[NDArray[Any]] = []
    W: list[NDArray[Any]] = []
    s = 0
    while attrs.get(f"JOINTS_{s}") is not None:
        if attrs.get(f"WEIGHTS_{s}") is None:
            raise doc.fail(f"{what} has JOINTS_{s} but no WEIGHTS_{s}")
        per_vertex = f"the {n} vertices of its POSITION"
        j = doc.accessor(
            attrs[f"JOINTS_{s}"], f"JOINTS_{s} of {what}", count=n, count_of=per_vertex
        )
        w = doc.accessor(
            attrs[f"WEIGHTS_{s}"],
            f"WEIGHTS_{s} of {what}",
            finite=True,
            count=n,
            count_of=per_vertex,
        )
        if j.dtype.kind != "i":
            raise doc.fail(f"JOINTS_{s} of {what} is not an integer accessor")
        if j.shape != (n, 4) or w.shape != (n, 4):
            raise doc.fail(f"JOINTS_{s}/WEIGHTS_{s} of {what} are not VEC4 with {n} rows")
        J.append(j)
        W.append(w.astype(np.float64))
        s += 1
    weights = np.concatenate(W, axis=1)
    if (weights < -1e-6).any():
        raise doc.fail(f"WEIGHTS of {what} contain negative values")
    weights = np.maximum(weights, 0.0)
    joints = np.where(weights > 0, np.concatenate(J, axis=1), 0)
    if joints.min(initial=0) < 0 or joints.max(initial=0) >= n_joints:
        raise doc.fail(
            f"JOINTS of {what} refer to joint {int(joints.max())}, but its skin has "
            f"{n_joints} joints"
        )
    sums = weights.sum(axis=1)
    nonzero = sums > 0
    n_off = int(np.count_nonzero(nonzero & (np.abs(sums - 1.0) > 1e-3)))
    weights[nonzero] /= sums[nonzero, None]
    return joints, weights, n_off


# --------------------------------------------------------------------------------------
# Posing
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class _Skin:
    joints: IntArray  # (J,) node indices
    inverse_bind: FloatArray  # (J,4,4)


def _read_skins(doc: _Document) -> list[_Skin]:
    out: list[_Skin] = []
    n_nodes = len(doc.items("nodes"))
    for i, skin in enumerate(doc.items("skins")):
        joints = skin.get("joints")
        if (
            not isinstance(joints, list)
            or not joints
            or not all(_is_int(j) and 0 <= j < n_nodes for j in joints)
        ):
            raise doc.fail(f"skins[{i}] has a missing or invalid joints list")
        J = len(joints)
        if skin.get("inverseBindMatrices") is None:
            ibm = np.tile(np.eye(4), (J, 1, 1))
        else:
            m = doc.accessor(
                skin["inverseBindMatrices"], f"inverse bind matrices of skins[{i}]", finite=True
            )
            if m.shape[1] != 16 or m.shape[0] < J:
                raise doc.fail(f"skins[{i}] needs {J} MAT4 inverse bind matrices, got {m.shape}")
            ibm = m[:J].reshape(J, 4, 4).transpose(0, 2, 1).astype(np.float64)
        out.append(_Skin(np.asarray(joints, dtype=np.int64), ibm))
    return out


def _frame_chunks(T: int, n: int) -> list[slice]:
    step = max(1, _MAX_CHUNK_ELEMENTS // max(n, 1))
    return [slice(a, min(a + step, T)) for a in range(0, T, step)]


def _pose_part(
    part: _Part,
    G: FloatArray,
    skins: list[_Skin],
    morph: dict[int, FloatArray],
) -> FloatArray:
    """Vertex positions ``(T,n,3)`` of one part for world matrices ``G : (T,N,4,4)``."""
    T = G.shape[0]
    V: FloatArray = part.V
    if part.targets is not None and len(part.targets):
        w = morph.get(part.node, part.default_weights[None])
        if np.any(w != 0):
            V = V + np.einsum("tk,knc->tnc", w, part.targets)
    node_G = G[:, part.node]
    if part.skin is None:
        R, t = node_G[:, :3, :3], node_G[:, None, :3, 3]
        sub = "tij,nj->tni" if V.ndim == 2 else "tij,tnj->tni"
        out: FloatArray = np.einsum(sub, R, V) + t
        return out
    assert part.joints is not None and part.weights is not None
    skin = skins[part.skin]
    joint_mats = G[:, skin.joints] @ skin.inverse_bind  # (T,J,4,4)
    weights, joints = part.weights, part.joints
    unweighted = (weights.sum(axis=1) == 0).astype(np.float64)
    n = len(part.V)
    X = np.empty((T, n, 3))
    for sl in _frame_chunks(T, n):
        A = np.einsum("n,tij->tnij", unweighted, node_G[sl, :3, :])  # (t,n,3,4)
        for s in range(joints.shape[1]):
            if np.any(weights[:, s]):
                A += weights[None, :, s, None, None] * joint_mats[sl][:, joints[:, s], :3, :]
        Vs = V if V.ndim == 2 else V[sl]
        sub = "tnij,nj->tni" if V.ndim == 2 else "tnij,tnj->tni"
        X[sl] = np.einsum(sub, A[..., :3], Vs) + A[..., 3]
    return X


def _pose(
    parts: list[_Part], G: FloatArray, skins: list[_Skin], morph: dict[int, FloatArray]
) -> FloatArray:
    return np.concatenate([_pose_part(p, G, skins, morph) for p in parts], axis=1)


# --------------------------------------------------------------------------------------
# Skeleton and weights
# --------------------------------------------------------------------------------------


def _joint_list(skins: list[_Skin]) -> list[int]:
    seen: dict[int, None] = {}
    for skin in skins:
        for j in skin.joints.tolist():
            seen.setdefault(j, None)
    return list(seen)


def _nearest_joint(node: int, nodes: _Nodes, index: dict[int, int], *, self_too: bool) -> int:
    n = node if self_too else int(nodes.parents[node])
    while n >= 0:
        if n in index:
            return index[n]
        n = int(nodes.parents[n])
    return -1


def _bone_tails(
    heads: FloatArray,
    world: FloatArray,
    rest_world: FloatArray,
    parents: IntArray,
) -> FloatArray:
    """Bone tails by the module's tail rule.

    Parameters
    ----------
    heads : (T,B,3) float64 array
    world : (T,B,4,4) float64 array
    rest_world : (B,4,4) float64 array
    parents : (B,) int64 array

    Returns
    -------
    tails : (T,B,3) float64 array
    """
    B = len(parents)
    rest_heads = rest_world[:, :3, 3]
    diag = float(np.linalg.norm(np.ptp(rest_heads, axis=0))) if B else 0.0
    eps = 1e-9 * (diag if diag > 0 else 1.0)
    tails = heads.copy()
    for b in range(B):
        kids = np.flatnonzero(parents == b)
        kids = kids[np.linalg.norm(rest_heads[kids] - rest_heads[b], axis=1) > eps]
        if len(kids):
            tails[:, b] = heads[:, kids].mean(axis=1)
        elif parents[b] >= 0:
            d_rest = rest_heads[b] - rest_heads[parents[b]]
            d_local = np.linalg.pinv(rest_world[b, :3, :3]) @ d_rest
            tails[:, b] = heads[:, b] + world[:, b, :3, :3] @ d_local
    return tails


def _skin_weights(
    doc: _Document,
    parts: list[_Part],
    nodes: _Nodes,
    skins: list[_Skin],
    joint_index: dict[int, int],
) -> SkinWeights:
    blocks: list[tuple[IntArray, FloatArray]] = []
    free: list[str] = []
    for part in parts:
        n = len(part.V)
        if part.skin is not None and part.joints is not None and part.weights is not None:
            skin = skins[part.skin]
            w = part.weights
            to_merged = np.asarray([joint_index[int(x)] for x in skin.joints], dtype=np.int64)
            blocks.append((np.where(w > 0, to_merged[part.joints], 0), w))
        else:
            b = _nearest_joint(part.node, nodes, joint_index, self_too=True)
            if b >= 0:
                blocks.append((np.full((n, 1), b, np.int64), np.ones((n, 1))))
            else:
                free.append(part.name)
                blocks.append((np.zeros((n, 1), np.int64), np.zeros((n, 1))))
    if free:
        logger.info(
            "%s: %d mesh part(s) have no joint ancestor and get no skin influence: %s",
            doc.source,
            len(free),
            ", ".join(free),
        )
    k = max(idx.shape[1] for idx, _ in blocks)
    indices = np.concatenate([np.pad(i, ((0, 0), (0, k - i.shape[1]))) for i, _ in blocks])
    weights = np.concatenate([np.pad(w, ((0, 0), (0, k - w.shape[1]))) for _, w in blocks])
    return SkinWeights(indices, weights)


def _attributes(source: str, parts: list[_Part]) -> dict[str, FloatArray]:
    out: dict[str, FloatArray] = {}
    keys: list[str] = []
    for part in parts:
        keys.extend(k for k in part.attributes if k not in keys)
    for key in keys:
        widths = {p.attributes[key].shape[1] for p in parts if key in p.attributes}
        if len(widths) > 1:
            logger.warning(
                "%s: attribute %s has %s components in different parts; dropped",
                source,
                key,
                sorted(widths),
            )
            continue
        c = widths.pop()
        if key == "TEXCOORD_0" and c != 2:
            logger.warning("%s: TEXCOORD_0 has %d components, not 2; dropped", source, c)
            continue
        fill = 1.0 if key == "COLOR_0" else 0.0
        A = np.concatenate(
            [p.attributes.get(key, np.full((len(p.V), c), fill)) for p in parts], axis=0
        )
        out[key] = A[:, 0] if c == 1 else A
    return out


# --------------------------------------------------------------------------------------
# Public API
# --------------------------------------------------------------------------------------


def list_clips(path: str | os.PathLike[str]) -> list[ClipInfo]:
    """Animation clips of a glTF file.

    Parameters
    ----------
    path : str or PathLike
        A ``.gltf`` or ``.glb`` file.

    Returns
    -------
    list of ClipInfo
        One entry per animation, in file order (empty for a file without animations).

    Raises
    ------
    InputError
        The file is missing, not glTF, or malformed.
    """
    doc = _open(path)
    try:
        out: list[ClipInfo] = []
        for i, name in enumerate(_clip_names(doc)):
            channels = _read_channels(doc, i, decode_values=False)
            starts = [float(c.key_times[0]) for c in channels]
            ends = [float(c.key_times[-1]) for c in channels]
            n_channels = len(doc.items("animations")[i].get("channels", []))
            out.append(
                ClipInfo(i, name, min(starts, default=0.0), max(ends, default=0.0), n_channels)
            )
        return out
    except InputError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        logger.debug("malformed glTF", exc_info=True)
        raise doc.fail(f"malformed glTF ({type(exc).__name__}: {exc})") from exc


def load_gltf(
    path: str | os.PathLike[str], *, clip: str | int | None = None, fps: float = 24.0
) -> AnimatedMesh:
    """Load one animation clip of a glTF 2.0 file as a sampled animated mesh.

    Parameters
    ----------
    path : str or PathLike
        A ``.gltf`` (embedded or external buffers) or ``.glb`` file.
    clip : str, int or None
        Clip name or index into ``animations``; ``None`` takes the first.
    fps : float
        Sampling rate, frames per second.

    Returns
    -------
    AnimatedMesh
        ``X : (T,n,3)`` sampled at ``times = start + arange(T)/fps`` over the clip's key
        range, ``F : (m,3)``, ``rest : (n,3)``, and, when the file has a skin, a
        ``Skeleton`` with ``world : (T,B,4,4)`` and ``SkinWeights`` ``(n,k)``, and
        ``cameras`` (one :class:`~smear.animation.Camera` per camera node, world matrices
        ``(T,4,4)``). See the module docstring for the merge order, the tail rule, cameras
        and attribute filling.

    Raises
    ------
    InputError
        Missing or malformed file, truncated buffers, unsupported required extensions,
        non-finite positions, no animation, unknown clip, a clip shorter than one frame, or
        a malformed camera (naming its node).

    Examples
    --------
    >>> mesh = load_gltf("Knight.glb", clip="2H_Melee_Attack_Spin")  # doctest: +SKIP
    >>> mesh.X.shape  # doctest: +SKIP
    (58, 7024, 3)
    """
    if isinstance(fps, bool) or not (
        isinstance(fps, int | float) and math.isfinite(fps) and fps > 0
    ):
        raise InputError(path, f"fps must be a positive number, got {fps!r}")
    doc = _open(path)
    try:
        return _load(doc, clip, float(fps))
    except InputError:
        raise
    except AnimationError as exc:
        raise doc.fail(f"invalid animated mesh ({exc})") from exc
    except (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        logger.debug("malformed glTF", exc_info=True)
        raise doc.fail(f"malformed glTF ({type(exc).__name__}: {exc})") from exc


def _load(doc: _Document, clip: str | int | None, fps: float) -> AnimatedMesh:
    clip_index, clip_name, names = _select_clip(doc, clip)
    channels = _read_channels(doc, clip_index, decode_values=True)
    if not channels:
        raise doc.fail(f"clip {clip_name!r} has no channel that animates a node")
    start = min(float(c.key_times[0]) for c in channels)
    end = max(float(c.key_times[-1]) for c in channels)
    span = (end - start) * fps
    if not math.isfinite(span):
        raise doc.fail(
            f"clip {clip_name!r} lasts {end - start:.6g} s; at {fps:g} fps that is not a "
            "finite number of frames"
        )
    T = math.floor(span + 1e-9) + 1
    if T < 2:
        raise doc.fail(
            f"clip {clip_name!r} lasts {end - start:.6g} s, shorter than one frame at "
            f"{fps:g} fps; the smear pipeline needs at least 2 frames"
        )

    nodes = _read_nodes(doc)
    scene = _scene_order(doc, nodes)
    skins = _read_skins(doc)
    parts = _read_parts(doc, nodes, scene, skins)
    if not parts:
        raise doc.fail("the default scene has no triangle mesh")
    # Before sampling: the per-frame arrays (positions and what a bake adds, plus the
    # local and world matrices of every node) must fit the memory budget.
    check_frames(
        doc.source,
        f"clip {clip_name!r} ({end - start:.6g} s at {fps:g} fps)",
        T,
        sum(len(p.V) for p in parts),
        extra_per_frame=2 * 128 * len(nodes.names),
        extra_what=f"the matrices of {len(nodes.names)} nodes",
    )
    times = start + np.arange(T) / fps
    if not (np.diff(times) > 0).all():
        raise doc.fail(
            f"clip {clip_name!r} starts at {start:.6g} s: at {fps:g} fps its frame times "
            "are not distinct in double precision (key times too large for the frame rate)"
        )
    n_renormalized = sum(p.n_renormalized for p in parts)
    if n_renormalized:
        logger.warning(
            "%s: skin weights of %d vertices do not sum to 1; renormalized",
            doc.source,
            n_renormalized,
        )
    for ch in channels:
        if ch.path == "weights":
            for part in parts:
                if part.node == ch.node and part.targets is not None:
                    if ch.values.shape[-1] != len(part.targets):
                        raise doc.fail(
                            f"the weights channel of node {nodes.names[ch.node]!r} has "
                            f"{ch.values.shape[-1]} weights per key, its mesh "
                            f"{len(part.targets)} morph targets"
                        )

    G_rest = _world_matrices(nodes, _local_matrices(nodes, channels, None, doc.source), 1)
    G = _world_matrices(nodes, _local_matrices(nodes, channels, times, doc.source), T)
    X = _pose(parts, G, skins, _morph_weights(doc, channels, times))
    rest = _pose(parts, G_rest, skins, {})[0]
    if not np.isfinite(X).all() or not np.isfinite(rest).all():
        raise doc.fail("posing produced NaN or infinite positions (degenerate transforms?)")

    offsets = np.cumsum([0] + [len(p.V) for p in parts])
    F = np.concatenate([p.F + offsets[i] for i, p in enumerate(parts)], axis=0)
    part_ids = np.repeat(np.arange(len(parts), dtype=np.int64), [len(p.V) for p in parts])

    skeleton = skin_weights = None
    if skins:
        joint_nodes = _joint_list(skins)
        joint_index = {n: b for b, n in enumerate(joint_nodes)}
        parents = np.asarray(
            [_nearest_joint(n, nodes, joint_index, self_too=False) for n in joint_nodes],
            dtype=np.int64,
        )
        world = G[:, joint_nodes]
        heads = world[:, :, :3, 3]
        tails = _bone_tails(heads, world, G_rest[0, joint_nodes], parents)
        skeleton = Skeleton(
            joint_names=tuple(nodes.names[n] for n in joint_nodes),
            parents=parents,
            heads=heads,
            tails=tails,
            world=world,
        )
        skin_weights = _skin_weights(doc, parts, nodes, skins, joint_index)

    return AnimatedMesh(
        X=X,
        F=F.astype(np.int64),
        fps=fps,
        times=times,
        rest=rest,
        skeleton=skeleton,
        skin=skin_weights,
        part_ids=part_ids,
        part_names=tuple(p.name for p in parts),
        part_skinned=tuple(p.skin is not None for p in parts),
        attributes=_attributes(doc.source, parts),
        source=doc.source,
        clip=clip_name,
        clips=tuple(names),
        cameras=_read_cameras(doc, nodes, scene, G),
    )
