"""A bake as a glTF 2.0 binary (``.glb``) whose morph targets play the smeared animation.

:func:`write_gltf` writes the parts of an :class:`~harness.io.export.source.ExportData`
as the input's meshes and nodes, with their names, node hierarchy (every transform the
identity: positions are world space), materials and textures; the animation is one morph
target per frame, switched on by a STEP ``weights`` animation.

Layout
------
* One node per mesh node of the input, named after the last element of the part's
  ``node_path``; its ancestors in ``node_path`` become plain nodes (the skeleton's joints
  of a character, now without skin). Consecutive parts of the same mesh node
  (``node/mesh/0``, ``node/mesh/1``...) stay primitives of one mesh; the loader's part
  order and part names are therefore those of the input.
* A primitive holds ``POSITION`` and ``NORMAL`` of frame 0 (area-weighted, unit; a vertex
  without faces gets +Y), ``TEXCOORD_0`` when the input has it, ``uint16``/``uint32``
  indices, its material, and ``T`` morph targets: target ``t`` holds ``X[t] - X[0]``
  (and, with ``normals``, ``N[t] - N[0]``), so target 0 is zero. Every target accessor
  of a primitive lies in one buffer view (``byteStride`` 12); the zero targets share one.
* ``mesh.extras.targetNames`` names the targets ``frame_0000``... after the input's frame
  numbers (Blender names its shape keys from it).
* One animation: every mesh node has a ``weights`` channel (STEP) with one key per frame,
  weight 1 for that frame's target and 0 for the others (the ``T x T`` identity, one
  accessor shared by every sampler).
* ``asset.extras``: ``fps``, ``source``, ``original`` / ``smeared``, ``frames`` (first and
  last input frame) and the number of frames.
* Materials: ``pbrMetallicRoughness`` base color factor (linear), base color texture (PNG
  in the binary chunk, sRGB), metallic and roughness factors, ``doubleSided``,
  ``alphaMode`` and ``alphaCutoff``; samplers from the material's wrap and filter. The
  texture is looked up with ``TEXCOORD_0`` (the only set exported).

Key times
---------
glTF stores key times as float32, and a reader that samples the clip at the bake's fps in
double precision (this project's loader: ``times = start + arange(T) / fps`` and
``T = floor((end - start) fps + 1e-9) + 1``) must land on every key and count ``T``
frames. Plain float32 times fail both for about a third of the frames: a time rounded up
is sampled just before its key (the previous frame's weights), and an end rounded down
loses the last frame. So the keys are placed as follows, with ``t = times - times[0]``
and ``L = t[-1]``: the last key ``e`` is the float32 at or above ``L``, the first key
``s`` the float32 at or above ``e - L`` (a shift of less than one float32 step of ``L``:
2.4e-7 s for a 2 s clip; a float32 that small is exact to about 1e-13 s), so that
``e - s`` equals ``L`` to within 1e-12 s, and every other key is ``s + t[k]`` rounded
down to float32, so each lies at or just before its frame time.
A sampler at ``s + k / fps`` then reads key ``k`` exactly.

The file is written in one pass (the JSON chunk, then the arrays straight from numpy),
through a temporary file beside ``out`` renamed over it (:func:`harness.io.atomic.atomic_path`).
"""

from __future__ import annotations

import importlib.metadata
import json
import logging
import struct
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.io.atomic import atomic_path
from harness.io.export.source import ExportData, ExportPart, texture_png
from smear import vertex_normals

__all__ = ["write_gltf"]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Json = dict[str, Any]

_GLB_MAGIC = 0x46546C67  # "glTF"
_CHUNK_JSON = 0x4E4F534A
_CHUNK_BIN = 0x004E4942
_ARRAY_BUFFER = 34962
_ELEMENT_ARRAY_BUFFER = 34963
_FLOAT, _UINT16, _UINT32 = 5126, 5123, 5125
_TRIANGLES, _POINTS = 4, 0
_WRAP = {"repeat": 10497, "mirror": 33648, "clamp": 33071}
# (magFilter, minFilter): the material keeps only the magnification filter.
_FILTER = {"bilinear": (9729, 9987), "nearest": (9728, 9728)}


def write_gltf(data: ExportData, out: Path, *, normals: bool = True) -> dict[str, Any]:
    """Write ``data`` as a glTF 2.0 binary file animated by morph targets.

    Parameters
    ----------
    data : ExportData
        From :func:`harness.io.export.source.collect_export`; ``positions`` (T,n,3)
        float64, world space, Y-up, metres.
    out : Path
        The ``.glb`` file (its folder is created; an existing file is replaced).
    normals : bool, default True
        Give every morph target its ``NORMAL`` deltas too, so viewers shade each frame
        with its own normals (without them, every frame is shaded with frame 0's
        normals); about doubles the file size.

    Returns
    -------
    dict
        ``path``, ``parts``, ``frames``, ``vertices``, ``seconds`` (time to write),
        ``bytes`` (file size).

    Examples
    --------
    >>> data = collect_export("bakes/knight")  # doctest: +SKIP
    >>> write_gltf(data, Path("knight.glb"))["frames"]  # doctest: +SKIP
    58
    """
    t0 = time.perf_counter()
    out = Path(out)
    P = np.asarray(data.positions, dtype=np.float64)
    T, n = P.shape[:2]
    if T < 1 or n < 1:
        raise ValueError(f"nothing to export: {T} frames of {n} vertices")
    N = _frame_normals(P, data.faces) if normals else _frame_normals(P[:1], data.faces)

    doc = _Doc()
    materials = _write_materials(doc, data)
    key_times = _key_times(np.asarray(data.times, dtype=np.float64))
    nodes, roots, mesh_nodes = _write_meshes(doc, data, P, N, materials)

    input_acc = doc.accessor(
        doc.view(key_times),
        T,
        "SCALAR",
        minmax=([float(key_times.min())], [float(key_times.max())]),
    )
    weights_acc = doc.accessor(doc.view(np.eye(T, dtype=np.float32)), T * T, "SCALAR")
    samplers = [
        {"input": input_acc, "output": weights_acc, "interpolation": "STEP"} for _ in mesh_nodes
    ]
    channels = [
        {"sampler": i, "target": {"node": node, "path": "weights"}}
        for i, node in enumerate(mesh_nodes)
    ]
    frames = np.asarray(data.frames, dtype=np.int64)
    gltf: Json = {
        "asset": {
            "version": "2.0",
            "generator": f"smear-frames {_version()}",
            "extras": {
                "fps": float(data.fps),
                "source": data.source,
                "original": bool(data.original),
                "smeared": not data.original,
                "frames": [int(frames[0]), int(frames[-1])],
                "n_frames": T,
            },
        },
        "scene": 0,
        "scenes": [{"name": data.name, "nodes": roots}],
        "nodes": nodes,
        "meshes": doc.meshes,
        "animations": [
            {
                "name": "original" if data.original else "smear",
                "samplers": samplers,
                "channels": channels,
            }
        ],
        "accessors": doc.accessors,
        "bufferViews": doc.views,
        "buffers": [{"byteLength": doc.size}],
    }
    for key in ("materials", "textures", "images", "samplers"):
        if materials.json[key]:
            gltf[key] = materials.json[key]
    doc.write(out, gltf)
    size = out.stat().st_size
    seconds = time.perf_counter() - t0
    logger.debug(
        "wrote %s: %d parts, %d frames, %d bytes in %.2f s", out, len(data.parts), T, size, seconds
    )
    return {
        "path": str(out),
        "parts": len(data.parts),
        "frames": T,
        "vertices": n,
        "seconds": seconds,
        "bytes": size,
    }


# --------------------------------------------------------------------------------------
# Binary buffer and JSON arrays
# --------------------------------------------------------------------------------------


class _Doc:
    """The growing binary chunk (numpy arrays, 4-byte aligned) and the JSON arrays that
    index it."""

    def __init__(self) -> None:
        self.blocks: list[tuple[int, NDArray[Any] | bytes]] = []  # (offset, data)
        self.size = 0
        self.views: list[Json] = []
        self.accessors: list[Json] = []
        self.meshes: list[Json] = []

    def view(
        self, a: NDArray[Any] | bytes, *, target: int | None = None, stride: int | None = None
    ) -> int:
        data = a if isinstance(a, bytes) else np.ascontiguousarray(a)
        length = len(data) if isinstance(data, bytes) else int(data.nbytes)
        self.blocks.append((self.size, data))
        view: Json = {"buffer": 0, "byteOffset": self.size, "byteLength": length}
        if target is not None:
            view["target"] = target
        if stride is not None:
            view["byteStride"] = stride
        self.views.append(view)
        self.size += -(-length // 4) * 4
        return len(self.views) - 1

    def accessor(
        self,
        view: int,
        count: int,
        kind: str,
        *,
        component: int = _FLOAT,
        offset: int = 0,
        minmax: tuple[list[float], list[float]] | None = None,
    ) -> int:
        acc: Json = {"bufferView": view, "componentType": component, "count": count, "type": kind}
        if offset:
            acc["byteOffset"] = offset
        if minmax is not None:
            acc["min"], acc["max"] = minmax
        self.accessors.append(acc)
        return len(self.accessors) - 1

    def write(self, out: Path, gltf: Json) -> None:
        text = json.dumps(gltf, separators=(",", ":"), allow_nan=False).encode("utf-8")
        text += b" " * (-len(text) % 4)
        total = 12 + 8 + len(text) + 8 + self.size
        out.parent.mkdir(parents=True, exist_ok=True)
        with atomic_path(out) as tmp, open(tmp, "wb") as fh:
            fh.write(struct.pack("<III", _GLB_MAGIC, 2, total))
            fh.write(struct.pack("<II", len(text), _CHUNK_JSON))
            fh.write(text)
            fh.write(struct.pack("<II", self.size, _CHUNK_BIN))
            at = 0
            for offset, block in self.blocks:
                fh.write(b"\0" * (offset - at))
                fh.write(block if isinstance(block, bytes) else block.data)
                at = offset + (len(block) if isinstance(block, bytes) else block.nbytes)
            fh.write(b"\0" * (self.size - at))


def _minmax(a: NDArray[np.float32]) -> tuple[list[float], list[float]]:
    return a.min(axis=0).astype(np.float64).tolist(), a.max(axis=0).astype(np.float64).tolist()


# --------------------------------------------------------------------------------------
# Geometry
# --------------------------------------------------------------------------------------


def _frame_normals(P: FloatArray, F: NDArray[np.int64]) -> NDArray[np.float32]:
    """(T,n,3) float32 unit vertex normals of every frame (+Y where a vertex has none)."""
    out = np.empty(P.shape, dtype=np.float32)
    for t in range(P.shape[0]):  # one frame at a time: the face temporaries stay small
        Nt = vertex_normals(P[t], F)
        Nt[~np.any(Nt != 0, axis=1)] = (0.0, 1.0, 0.0)
        out[t] = Nt
    return out


def _split_name(part: ExportPart) -> tuple[str, str, int | None]:
    """``(node, mesh, primitive index)`` of a loader part name ``node/mesh/k``."""
    node, mesh, prim = [*part.name.rsplit("/", 2), "", ""][:3]
    if prim.isdigit() and node and mesh:
        return node, mesh, int(prim)
    leaf = part.node_path[-1] if part.node_path else part.name
    return leaf, part.name, None


def _write_meshes(
    doc: _Doc, data: ExportData, P: FloatArray, N: NDArray[np.float32], materials: _Materials
) -> tuple[list[Json], list[int], list[int]]:
    """Nodes (the union of the parts' node paths, in part order), their meshes and
    primitives. Returns the nodes, the scene's root nodes and the mesh nodes."""
    T = P.shape[0]
    width = max(4, len(str(int(np.max(np.abs(data.frames))))))
    target_names = [f"frame_{int(f):0{width}d}" for f in data.frames]
    largest = max(p.vertices.size for p in data.parts)
    zeros = doc.view(np.zeros((largest, 3), np.float32), target=_ARRAY_BUFFER, stride=12)
    uv = None if data.uv is None else np.asarray(data.uv, dtype=np.float32)

    nodes: list[Json] = []
    roots: list[int] = []
    mesh_nodes: list[int] = []
    chain: list[tuple[str, int]] = []  # (name, node) from the root to the last mesh node
    last: tuple[str, int | None] | None = None  # (mesh name, primitive index) of that node
    for part in data.parts:
        nv = part.vertices.size
        if nv == 0:
            logger.warning("%s: part %r has no vertices; left out", data.source, part.name)
            continue
        path = part.node_path or (part.name,)
        _, mesh_name, prim_index = _split_name(part)
        same_mesh = (
            last is not None
            and prim_index is not None
            and last[1] is not None
            and [c[0] for c in chain] == list(path)
            and last[0] == mesh_name
            and prim_index > last[1]
        )
        if not same_mesh:
            k = 0  # ancestors shared with the previous part's path
            while k < len(path) - 1 and k < len(chain) and chain[k][0] == path[k]:
                k += 1
            chain = chain[:k]
            for name in path[k:]:
                nodes.append({"name": name})
                index = len(nodes) - 1
                if chain:
                    nodes[chain[-1][1]].setdefault("children", []).append(index)
                else:
                    roots.append(index)
                chain.append((name, index))
            doc.meshes.append(
                {"name": mesh_name, "primitives": [], "extras": {"targetNames": target_names}}
            )
            nodes[chain[-1][1]]["mesh"] = len(doc.meshes) - 1
            mesh_nodes.append(chain[-1][1])
        last = (mesh_name, prim_index)
        prim = _primitive(doc, part, P, N, uv, zeros, materials, T)
        doc.meshes[-1]["primitives"].append(prim)
    return nodes, roots, mesh_nodes


def _primitive(
    doc: _Doc,
    part: ExportPart,
    P: FloatArray,
    N: NDArray[np.float32],
    uv: NDArray[np.float32] | None,
    zeros: int,
    materials: _Materials,
    T: int,
) -> Json:
    """One primitive: base attributes of frame 0, indices, material and T targets."""
    v = part.vertices
    nv = v.size
    Pp = P[:, v]  # (T,nv,3) float64
    base = Pp[0].astype(np.float32)
    attrs: Json = {
        "POSITION": doc.accessor(
            doc.view(base, target=_ARRAY_BUFFER), nv, "VEC3", minmax=_minmax(base)
        ),
        "NORMAL": doc.accessor(doc.view(N[0, v], target=_ARRAY_BUFFER), nv, "VEC3"),
    }
    if uv is not None:
        attrs["TEXCOORD_0"] = doc.accessor(doc.view(uv[v], target=_ARRAY_BUFFER), nv, "VEC2")
    prim: Json = {"attributes": attrs, "mode": _TRIANGLES}
    if part.faces.size:
        small = nv < 65535
        idx = part.faces.astype(np.uint16 if small else np.uint32).ravel()
        view = doc.view(idx, target=_ELEMENT_ARRAY_BUFFER)
        prim["indices"] = doc.accessor(
            view, idx.size, "SCALAR", component=_UINT16 if small else _UINT32
        )
    else:
        prim["mode"] = _POINTS
    material = materials.index.get(part.material, -1)
    if material >= 0:
        prim["material"] = material

    # Targets: X[t] - X[0] in double precision, then float32 (the reader adds it to the
    # float32 base: the sum is X[t] to float32 precision of the displacement).
    Pp[1:] -= base  # Pp is a copy (fancy indexing)
    D = Pp[1:].astype(np.float32)  # (T-1,nv,3)
    zero_acc = doc.accessor(zeros, nv, "VEC3", minmax=([0.0] * 3, [0.0] * 3))
    targets: list[Json] = [{"POSITION": zero_acc}]
    if T > 1:
        lo, hi = D.min(axis=1).astype(np.float64), D.max(axis=1).astype(np.float64)
        pview = doc.view(D, target=_ARRAY_BUFFER, stride=12)
        targets += [
            {
                "POSITION": doc.accessor(
                    pview, nv, "VEC3", offset=t * nv * 12, minmax=(lo[t].tolist(), hi[t].tolist())
                )
            }
            for t in range(T - 1)
        ]
    if N.shape[0] == T:
        targets[0]["NORMAL"] = doc.accessor(zeros, nv, "VEC3")
        if T > 1:
            dN = N[1:, v] - N[0, v]
            nview = doc.view(dN, target=_ARRAY_BUFFER, stride=12)
            for t in range(T - 1):
                targets[t + 1]["NORMAL"] = doc.accessor(nview, nv, "VEC3", offset=t * nv * 12)
    prim["targets"] = targets
    return prim


# --------------------------------------------------------------------------------------
# Key times
# --------------------------------------------------------------------------------------


def _f32(x: NDArray[np.float64], *, up: bool) -> NDArray[np.float32]:
    """``x`` rounded to float32 towards +inf (``up``) or -inf."""
    f = np.asarray(x, dtype=np.float64).astype(np.float32)
    wrong = f.astype(np.float64) < x if up else f.astype(np.float64) > x
    f[wrong] = np.nextafter(f[wrong], np.float32(np.inf if up else -np.inf))
    return f


def _key_times(times: FloatArray) -> NDArray[np.float32]:
    """(T,) float32 key times for ``times`` (seconds): see *Key times* in the module
    docstring."""
    t = times - times[0]
    L = float(t[-1])
    # Margin covering the double-precision noise of ``times`` (a reader computing
    # start + k / fps differs from ``t`` by a few ulps).
    margin = 1e-13 * max(1.0, abs(float(times[0])) + abs(L))
    e = float(_f32(np.array([L]), up=True)[0])
    s = float(_f32(np.array([e - L + margin]), up=True)[0])
    keys = _f32(s + t - margin, up=False)
    keys[0], keys[-1] = s, e  # s + L >= e + margin: a reader at s + L lands on e
    if not (np.diff(keys) > 0).all():
        raise ValueError("frame times are not increasing in float32 (frames too close)")
    return keys


# --------------------------------------------------------------------------------------
# Materials
# --------------------------------------------------------------------------------------


class _Materials:
    """glTF materials, textures, images and samplers of the parts' materials (one per
    distinct :class:`Material` object, one image per distinct texture array)."""

    def __init__(self) -> None:
        self.index: dict[int, int] = {}  # ExportData material index -> glTF material
        self.json: dict[str, list[Json]] = {
            k: [] for k in ("materials", "textures", "images", "samplers")
        }


def _write_materials(doc: _Doc, data: ExportData) -> _Materials:
    out = _Materials()
    by_object: dict[int, int] = {}
    images: dict[int, int] = {}
    samplers: dict[tuple[int, int, int, int], int] = {}
    textures: dict[tuple[int, int], int] = {}
    used = sorted({p.material for p in data.parts if p.material >= 0})
    for k in used:
        if k >= len(data.materials):
            continue
        m = data.materials[k]
        if id(m) in by_object:
            out.index[k] = by_object[id(m)]
            continue
        pbr: Json = {
            "baseColorFactor": [float(c) for c in m.base_color],
            "metallicFactor": float(m.metallic),
            "roughnessFactor": float(m.roughness),
        }
        if m.texture is not None and data.uv is not None:
            if id(m.texture) not in images:
                png = texture_png(m)
                assert png is not None
                images[id(m.texture)] = len(out.json["images"])
                out.json["images"].append(
                    {"name": m.name, "mimeType": "image/png", "bufferView": doc.view(png)}
                )
            mag, mini = _FILTER[m.filter]
            skey = (_WRAP[m.wrap_s], _WRAP[m.wrap_t], mag, mini)
            if skey not in samplers:
                samplers[skey] = len(out.json["samplers"])
                out.json["samplers"].append(
                    {"wrapS": skey[0], "wrapT": skey[1], "magFilter": mag, "minFilter": mini}
                )
            tkey = (images[id(m.texture)], samplers[skey])
            if tkey not in textures:
                textures[tkey] = len(out.json["textures"])
                out.json["textures"].append({"source": tkey[0], "sampler": tkey[1]})
            pbr["baseColorTexture"] = {"index": textures[tkey], "texCoord": 0}
        mat: Json = {"name": m.name, "pbrMetallicRoughness": pbr}
        if m.double_sided:
            mat["doubleSided"] = True
        if m.alpha_mode != "OPAQUE":
            mat["alphaMode"] = m.alpha_mode
            if m.alpha_mode == "MASK":
                mat["alphaCutoff"] = float(m.alpha_cutoff)
        by_object[id(m)] = len(out.json["materials"])
        out.index[k] = by_object[id(m)]
        out.json["materials"].append(mat)
    return out


def _version() -> str:
    try:
        return importlib.metadata.version("smear-frames")
    except importlib.metadata.PackageNotFoundError:
        return "unknown"
