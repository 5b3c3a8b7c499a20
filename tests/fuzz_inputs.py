"""Deterministic generator of malformed and edge-case inputs for ``tests/test_fuzz.py``.

Every case is drawn from ``numpy.random.default_rng([SEED, kind, index])``: the same seed,
kind and index always give the same files, whatever the suite's size. A case is a realistic
valid base input (a skinned, two-clip glTF with a rigid prop, a morph target and a texture;
an NPZ cache of ``builtin:capsule_bend``; OBJ and PLY sequences of an icosphere; a bake
folder; style, scene and run-config TOML files) with one mutation, so that the input gets
past the first bytes and deep into the parsers.

Reproduce a case by hand::

    python tests/fuzz_inputs.py list                  # every case id and its mutation
    python tests/fuzz_inputs.py CASE_ID DIR           # write its files into DIR and print
                                                      # the smear commands the test runs

(``SMEAR_FUZZ_SEED`` changes the seed, ``SMEAR_FUZZ_N`` the number of cases.)

Expectations: ``reject`` (the input is invalid: exit status 2 is required), ``accept``
(a valid input: exit 0 is required) or ``any`` (0 or 2; e.g. degenerate but legal data, or
values past a budget).
"""

from __future__ import annotations

import base64
import copy
import datetime as _dt
import io
import json
import math
import os
import re
import struct
import sys
import zipfile
import zlib
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

SEED = int(os.environ.get("SMEAR_FUZZ_SEED", "20260917"))
#: Default number of generated inputs per kind (SMEAR_FUZZ_N scales the total).
DEFAULT_COUNTS: dict[str, int] = {
    "gltf": 200,
    "glb": 100,
    "npz": 100,
    "obj": 70,
    "ply": 90,
    "bakedir": 40,
    "style": 100,
    "scene": 70,
    "run": 60,
    "option": 0,  # a fixed list (OPTION_CASES), not scaled
}
KIND_CODES = {k: i for i, k in enumerate(DEFAULT_COUNTS)}

REJECT, ACCEPT, ANY = "reject", "accept", "any"
NAN, INF = float("nan"), float("inf")

# Render options that keep a render tiny (the test's --quality draft, 16 px, 1 spp).
TINY_RENDER = "--quality draft --res 16 --spp 1 --no-video".split()


def counts() -> dict[str, int]:
    """Cases per kind: the defaults, scaled so their total is ``SMEAR_FUZZ_N`` if set."""
    total = os.environ.get("SMEAR_FUZZ_N")
    if not total:
        return dict(DEFAULT_COUNTS)
    base = sum(DEFAULT_COUNTS.values())
    f = int(total) / base
    return {k: max(1, round(v * f)) if v else 0 for k, v in DEFAULT_COUNTS.items()}


# --------------------------------------------------------------------------------------
# cases
# --------------------------------------------------------------------------------------


@dataclass
class Command:
    """One ``smear`` invocation of a case. ``args`` may hold ``{placeholders}`` (paths the
    case's writer returns, plus ``{case}``, ``{out}`` and ``{out2}``)."""

    args: list[str]
    expect: str = ANY
    #: what ``--out`` gets: "bake", "render", "run", "file" (compare) or "" (no output)
    produces: str = ""
    out: str = "out"  # placeholder of the output path
    #: an error line must contain one of these (placeholders or literal strings)
    names: tuple[str, ...] = ("{in}",)
    #: run only when the previous command of the case succeeded
    after_ok: bool = False
    #: click usage errors ("Error: Invalid value for '--x'") are acceptable exit-2 output
    usage_ok: bool = False


@dataclass
class Case:
    case_id: str
    kind: str
    index: int
    mutation: str
    expect: str
    write: Callable[[Path], dict[str, str]]
    commands: list[Command]
    #: fill --out with a previous complete result before the first command
    preexisting: bool = False
    notes: list[str] = field(default_factory=list)

    def regenerate_hint(self) -> str:
        return f"regenerate: SMEAR_FUZZ_SEED={SEED} python tests/fuzz_inputs.py {self.case_id} DIR"


def _rng(kind: str, index: int) -> np.random.Generator:
    return np.random.default_rng([SEED, KIND_CODES[kind], index])


def _slug(text: str) -> str:
    s = re.sub(r"[^A-Za-z0-9]+", "_", text).strip("_")
    return s[:40] or "case"


# --------------------------------------------------------------------------------------
# small writers: TOML, PNG
# --------------------------------------------------------------------------------------


class Inline(dict):  # type: ignore[type-arg]
    """A TOML inline table (``{ a = 1 }``) rather than a ``[section]``."""


class RawToml(str):
    """A TOML value written verbatim (e.g. a date or an invalid token)."""


_BARE = re.compile(r"^[A-Za-z0-9_-]+$")


def _toml_key(k: str) -> str:
    return k if _BARE.match(k) else json.dumps(k)


def toml_value(v: Any) -> str:
    if isinstance(v, RawToml):
        return str(v)
    if isinstance(v, bool):
        return "true" if v else "false"
    if isinstance(v, int):
        return str(v)
    if isinstance(v, float):
        if math.isnan(v):
            return "nan"
        if math.isinf(v):
            return "inf" if v > 0 else "-inf"
        r = repr(v)
        return r if any(c in r for c in ".en") else r + ".0"
    if isinstance(v, str):
        return json.dumps(v)
    if isinstance(v, _dt.datetime | _dt.date):
        return v.isoformat()
    if isinstance(v, dict):
        return "{ " + ", ".join(f"{_toml_key(k)} = {toml_value(x)}" for k, x in v.items()) + " }"
    if isinstance(v, list | tuple):
        return "[" + ", ".join(toml_value(x) for x in v) + "]"
    raise TypeError(f"cannot write {v!r} as TOML")


def _is_table(v: Any) -> bool:
    return isinstance(v, dict) and not isinstance(v, Inline)


def _is_aot(v: Any) -> bool:
    return isinstance(v, list) and bool(v) and all(_is_table(x) for x in v)


def toml_dumps(doc: dict[str, Any]) -> str:
    lines: list[str] = []

    def emit(prefix: list[str], table: dict[str, Any], header: str | None) -> None:
        if header:
            lines.append("")
            lines.append(header)
        for k, v in table.items():
            if not _is_table(v) and not _is_aot(v):
                lines.append(f"{_toml_key(k)} = {toml_value(v)}")
        for k, v in table.items():
            path = [*prefix, k]
            dotted = ".".join(_toml_key(p) for p in path)
            if _is_table(v):
                emit(path, v, f"[{dotted}]")
            elif _is_aot(v):
                for item in v:
                    emit(path, item, f"[[{dotted}]]")

    emit([], doc, None)
    return "\n".join(lines).lstrip("\n") + "\n"


def png_bytes(rgba: np.ndarray) -> bytes:
    """A minimal RGBA8 PNG."""
    h, w, _ = rgba.shape
    raw = b"".join(b"\0" + rgba[y].astype(np.uint8).tobytes() for y in range(h))

    def chunk(tag: bytes, data: bytes) -> bytes:
        return (
            struct.pack(">I", len(data))
            + tag
            + data
            + struct.pack(">I", zlib.crc32(tag + data) & 0xFFFFFFFF)
        )

    return (
        b"\x89PNG\r\n\x1a\n"
        + chunk(b"IHDR", struct.pack(">IIBBBBB", w, h, 8, 6, 0, 0, 0))
        + chunk(b"IDAT", zlib.compress(raw))
        + chunk(b"IEND", b"")
    )


TEXTURE_PNG = png_bytes(
    np.array([[[255, 40, 40, 255], [40, 255, 40, 255]], [[40, 40, 255, 255], [250, 250, 250, 255]]])
)


# --------------------------------------------------------------------------------------
# glTF base: a skinned two-joint cylinder, a rigid prop on a joint, a morphing box
# --------------------------------------------------------------------------------------

FLOAT, BYTE, UBYTE, SHORT, USHORT, UINT = 5126, 5120, 5121, 5122, 5123, 5125
_DT = {FLOAT: "<f4", BYTE: "<i1", UBYTE: "<u1", SHORT: "<i2", USHORT: "<u2", UINT: "<u4"}
_WIDTH_TYPE = {1: "SCALAR", 2: "VEC2", 3: "VEC3", 4: "VEC4", 16: "MAT4"}


def _quat_z(deg: float) -> list[float]:
    h = math.radians(deg) / 2
    return [0.0, 0.0, math.sin(h), math.cos(h)]


def _cylinder(rings: int = 9, segments: int = 10) -> tuple[np.ndarray, np.ndarray]:
    ys = np.linspace(0.0, 2.0, rings)
    ang = np.linspace(0, 2 * np.pi, segments, endpoint=False)
    V = [[0.2 * math.cos(a), y, 0.2 * math.sin(a)] for y in ys for a in ang]
    V += [[0.0, 0.0, 0.0], [0.0, 2.0, 0.0]]
    F = []
    for r in range(rings - 1):
        for s in range(segments):
            a, b = r * segments + s, r * segments + (s + 1) % segments
            c, d = a + segments, b + segments
            F += [[a, c, b], [b, c, d]]
    bottom, top = len(V) - 2, len(V) - 1
    last = (rings - 1) * segments
    for s in range(segments):
        F.append([bottom, s, (s + 1) % segments])
        F.append([top, last + (s + 1) % segments, last + s])
    return np.asarray(V, dtype=np.float64), np.asarray(F, dtype=np.int64)


def _box(size: float = 0.3) -> tuple[np.ndarray, np.ndarray]:
    V = np.array([[x, y, z] for x in (0, 1) for y in (0, 1) for z in (0, 1)], dtype=float) - 0.5
    F = np.array(
        [
            [0, 1, 3],
            [0, 3, 2],
            [4, 6, 7],
            [4, 7, 5],
            [0, 4, 5],
            [0, 5, 1],
            [2, 3, 7],
            [2, 7, 6],
            [0, 2, 6],
            [0, 6, 4],
            [1, 5, 7],
            [1, 7, 3],
        ]
    )
    return V * size, F


@dataclass
class AccInfo:
    """Where an accessor's data lives in the blob (for in-place value mutations)."""

    index: int
    offset: int  # byte offset in the blob
    ctype: int
    count: int
    width: int


class GltfModel:
    """A glTF document and its single binary buffer, with accessors labelled by role."""

    def __init__(self) -> None:
        self.blob = bytearray()
        self.doc: dict[str, Any] = {
            "asset": {"version": "2.0", "generator": "smear fuzz"},
            "scene": 0,
            "scenes": [{"nodes": []}],
            "nodes": [],
            "meshes": [],
            "accessors": [],
            "bufferViews": [],
            "buffers": [],
        }
        self.roles: dict[str, AccInfo] = {}
        self.container = "embedded"  # "embedded", "external" or "glb"
        self.bin_uri = "model.bin"  # for "external"
        self.extra_files: dict[str, bytes] = {}  # relative to the input folder
        self.outside_files: dict[str, bytes] = {}  # relative to the case's outside/ folder
        self.text_edit: Callable[[str], str] | None = None  # on the JSON text
        self.glb_edit: Callable[[bytes], bytes] | None = None  # on the GLB bytes
        self.uri_subst: dict[str, str] = {}  # "{outside}" placeholders resolved at write

    # -- building ---------------------------------------------------------------------
    def view(self, data: bytes) -> int:
        while len(self.blob) % 4:
            self.blob.append(0)
        bv = {"buffer": 0, "byteOffset": len(self.blob), "byteLength": len(data)}
        self.blob += data
        self.doc["bufferViews"].append(bv)
        return len(self.doc["bufferViews"]) - 1

    def accessor(
        self, role: str, values: Any, ctype: int = FLOAT, atype: str | None = None, **extra: Any
    ) -> int:
        a = np.asarray(values)
        a2 = a.reshape(len(a), -1)
        atype = atype or _WIDTH_TYPE[a2.shape[1]]
        while len(self.blob) % 4:
            self.blob.append(0)
        offset = len(self.blob)
        bv = self.view(a2.astype(_DT[ctype]).tobytes())
        acc = {"bufferView": bv, "componentType": ctype, "count": len(a2), "type": atype}
        if ctype == FLOAT and atype in ("SCALAR", "VEC3") and role.endswith(("times", "pos")):
            acc["min"] = a2.min(axis=0).tolist()
            acc["max"] = a2.max(axis=0).tolist()
        acc.update(extra)
        self.doc["accessors"].append(acc)
        i = len(self.doc["accessors"]) - 1
        self.roles[role] = AccInfo(i, offset, ctype, len(a2), a2.shape[1])
        return i

    # -- writing ----------------------------------------------------------------------
    def json_text(self, doc: dict[str, Any]) -> str:
        text = json.dumps(doc)  # allow_nan: NaN/Infinity literals on purpose
        for k, v in self.uri_subst.items():
            text = text.replace(k, v)
        if self.text_edit is not None:
            text = self.text_edit(text)
        return text

    def write(self, folder: Path, outside: Path, stem: str = "model") -> Path:
        folder.mkdir(parents=True, exist_ok=True)
        outside.mkdir(parents=True, exist_ok=True)
        self.uri_subst.setdefault("{outside}", str(outside))
        for name, data in self.extra_files.items():
            (folder / name).parent.mkdir(parents=True, exist_ok=True)
            (folder / name).write_bytes(data)
        for name, data in self.outside_files.items():
            (outside / name).parent.mkdir(parents=True, exist_ok=True)
            (outside / name).write_bytes(data)
        doc = copy.deepcopy(self.doc)
        blob = bytes(self.blob) + b"\0" * (-len(self.blob) % 4)
        buffers = doc.get("buffers")
        first = buffers[0] if isinstance(buffers, list) and buffers else None
        if self.container == "glb":
            if isinstance(first, dict) and first.get("uri") == "{blob}":
                del first["uri"]
            js = self.json_text(doc).encode("utf-8", "surrogateescape")
            js += b" " * (-len(js) % 4)
            total = 12 + 8 + len(js) + 8 + len(blob)
            data = struct.pack("<4sII", b"glTF", 2, total)
            data += struct.pack("<II", len(js), 0x4E4F534A) + js
            data += struct.pack("<II", len(blob), 0x004E4942) + blob
            if self.glb_edit is not None:
                data = self.glb_edit(data)
            path = folder / f"{stem}.glb"
            path.write_bytes(data)
            return path
        if isinstance(first, dict) and first.get("uri") == "{blob}":
            if self.container == "external":
                (folder / self.bin_uri).parent.mkdir(parents=True, exist_ok=True)
                (folder / self.bin_uri).write_bytes(blob)
                first["uri"] = self.bin_uri
            else:
                first["uri"] = (
                    "data:application/octet-stream;base64," + base64.b64encode(blob).decode()
                )
        path = folder / f"{stem}.gltf"
        path.write_bytes(self.json_text(doc).encode("utf-8", "surrogateescape"))
        return path

    def padded_blob(self) -> bytes:
        return bytes(self.blob) + b"\0" * (-len(self.blob) % 4)

    # -- in-place value edits ---------------------------------------------------------
    def values(self, role: str) -> np.ndarray:
        info = self.roles[role]
        dt = np.dtype(_DT[info.ctype])
        n = info.count * info.width
        return np.frombuffer(bytes(self.blob), dtype=dt, count=n, offset=info.offset).reshape(
            info.count, info.width
        )

    def set_values(self, role: str, values: np.ndarray) -> None:
        info = self.roles[role]
        data = np.asarray(values).astype(_DT[info.ctype]).tobytes()
        self.blob[info.offset : info.offset + len(data)] = data


def base_gltf() -> GltfModel:
    g = GltfModel()
    V, F = _cylinder()
    n = len(V)
    w1 = np.clip((V[:, 1] - 0.75) / 0.5, 0.0, 1.0)
    w1 = w1 * w1 * (3 - 2 * w1)
    weights = np.stack([1 - w1, w1, np.zeros(n), np.zeros(n)], axis=1)
    joints = np.tile([0, 1, 0, 0], (n, 1))
    uv = np.stack([np.arctan2(V[:, 2], V[:, 0]) / (2 * np.pi) + 0.5, V[:, 1] / 2], axis=1)
    ibm0 = np.eye(4)
    ibm1 = np.eye(4)
    ibm1[1, 3] = -1.0
    attrs = {
        "POSITION": g.accessor("body_pos", V),
        "TEXCOORD_0": g.accessor("body_uv", uv),
        "JOINTS_0": g.accessor("body_joints", joints, UBYTE, "VEC4"),
        "WEIGHTS_0": g.accessor("body_weights", weights, FLOAT, "VEC4"),
        "_SMEAR": g.accessor("body_smear", np.clip(V[:, 1] / 2, 0, 1), FLOAT, "SCALAR"),
    }
    body_idx = g.accessor("body_indices", F.ravel(), USHORT, "SCALAR")
    pV, pF = _box(0.15)
    prop_pos = g.accessor("prop_pos", pV)
    prop_idx = g.accessor("prop_indices", pF.ravel(), UBYTE, "SCALAR")
    bV, bF = _box(0.4)
    box_pos = g.accessor("box_pos", bV)
    box_idx = g.accessor("box_indices", bF.ravel(), UINT, "SCALAR")
    morph = np.zeros_like(bV)
    morph[bV[:, 1] > 0, 1] = 0.3
    box_morph = g.accessor("box_morph", morph)
    ibm = g.accessor("ibm", np.stack([ibm0.T.ravel(), ibm1.T.ravel()]), FLOAT, "MAT4")
    g.doc["materials"] = [
        {
            "name": "skin",
            "pbrMetallicRoughness": {
                "baseColorFactor": [0.9, 0.7, 0.6, 1.0],
                "baseColorTexture": {"index": 0},
            },
        },
        {"name": "prop", "pbrMetallicRoughness": {"baseColorFactor": [0.3, 0.3, 0.8, 1.0]}},
    ]
    g.doc["textures"] = [{"source": 0, "sampler": 0}]
    g.doc["samplers"] = [{"magFilter": 9728, "minFilter": 9728, "wrapS": 10497, "wrapT": 10497}]
    g.doc["images"] = [{"uri": "tex.png"}]
    g.extra_files["tex.png"] = TEXTURE_PNG
    g.doc["meshes"] = [
        {"name": "body", "primitives": [{"attributes": attrs, "indices": body_idx, "material": 0}]},
        {
            "name": "prop",
            "primitives": [
                {"attributes": {"POSITION": prop_pos}, "indices": prop_idx, "material": 1}
            ],
        },
        {
            "name": "box",
            "primitives": [
                {
                    "attributes": {"POSITION": box_pos},
                    "indices": box_idx,
                    "targets": [{"POSITION": box_morph}],
                    "mode": 4,
                }
            ],
            "weights": [0.0],
        },
    ]
    g.doc["nodes"] = [
        {"name": "root", "children": [1]},  # 0: joint
        {"name": "elbow", "translation": [0.0, 1.0, 0.0], "children": [2]},  # 1: joint
        {"name": "prop", "mesh": 1, "translation": [0.3, 0.5, 0.0]},  # 2: rigid on a joint
        {"name": "body", "mesh": 0, "skin": 0},  # 3: skinned
        {"name": "box", "mesh": 2, "translation": [1.5, 0.0, 0.0], "scale": [1.0, 1.0, 1.0]},
    ]
    g.doc["scenes"] = [{"name": "scene", "nodes": [0, 3, 4]}]
    g.doc["skins"] = [{"joints": [0, 1], "inverseBindMatrices": ibm, "skeleton": 0}]
    # clip "bend": root slides, elbow bends, the box morphs (STEP)
    t = [0.0, 0.5, 1.0]
    a_t = g.accessor("bend_times", t, FLOAT, "SCALAR")
    a_tr = g.accessor("bend_translation", [[0, 0, 0], [0.5, 0.1, 0], [1.0, 0, 0]])
    a_rot = g.accessor("bend_rotation", [_quat_z(0), _quat_z(45), _quat_z(90)])
    a_w = g.accessor("bend_weights", [0.0, 1.0, 0.5], FLOAT, "SCALAR")
    # clip "wave": CUBICSPLINE elbow rotation, the box scales
    t2 = [0.0, 0.75]
    a_t2 = g.accessor("wave_times", t2, FLOAT, "SCALAR")
    zero = [0.0, 0.0, 0.0, 0.0]
    a_cs = g.accessor("wave_rotation", [zero, _quat_z(0), zero, zero, _quat_z(-60), zero])
    a_sc = g.accessor("wave_scale", [[1, 1, 1], [1.5, 1, 1]])
    g.doc["animations"] = [
        {
            "name": "bend",
            "samplers": [
                {"input": a_t, "output": a_tr, "interpolation": "LINEAR"},
                {"input": a_t, "output": a_rot, "interpolation": "LINEAR"},
                {"input": a_t, "output": a_w, "interpolation": "STEP"},
            ],
            "channels": [
                {"sampler": 0, "target": {"node": 0, "path": "translation"}},
                {"sampler": 1, "target": {"node": 1, "path": "rotation"}},
                {"sampler": 2, "target": {"node": 4, "path": "weights"}},
            ],
        },
        {
            "name": "wave",
            "samplers": [
                {"input": a_t2, "output": a_cs, "interpolation": "CUBICSPLINE"},
                {"input": a_t2, "output": a_sc, "interpolation": "LINEAR"},
            ],
            "channels": [
                {"sampler": 0, "target": {"node": 1, "path": "rotation"}},
                {"sampler": 1, "target": {"node": 4, "path": "scale"}},
            ],
        },
    ]
    g.doc["buffers"] = [{"uri": "{blob}", "byteLength": len(g.padded_blob())}]
    return g


# --------------------------------------------------------------------------------------
# glTF mutations: each takes (rng, model) and returns (description, expectation)
# --------------------------------------------------------------------------------------

Mut = tuple[str, str]


def _pick(rng: np.random.Generator, seq: Any) -> Any:
    seq = list(seq)
    return seq[int(rng.integers(len(seq)))]


def _acc(g: GltfModel, role: str) -> dict[str, Any]:
    return g.doc["accessors"][g.roles[role].index]


_ALL_ROLES = (
    "body_pos body_uv body_joints body_weights body_smear body_indices prop_pos "
    "prop_indices box_pos box_indices box_morph ibm bend_times bend_translation "
    "bend_rotation bend_weights"
).split()
# roles every command reads (clip "bend", the default); "wave" is read for --clip 1
_CORE_ROLES = [r for r in _ALL_ROLES if r not in ("body_uv", "body_smear")]


def m_acc_count(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, _CORE_ROLES)
    acc = _acc(g, role)
    c = acc["count"]
    choice = _pick(
        rng,
        "more double 2^31 2^32+3 neg float str bool none less zero".split(),
    )
    value: Any = {
        "more": c + 1,
        "double": 2 * c,
        "2^31": 2**31 - 1,
        "2^32+3": 2**32 + 3,
        "neg": -1,
        "float": c + 0.5,
        "str": str(c),
        "bool": True,
        "less": c - 1,
        "zero": 0,
    }.get(choice)
    if choice == "none":
        del acc["count"]
    else:
        acc["count"] = value
    expect = ANY if choice in ("less", "zero") else REJECT
    return f"accessors[{role}].count = {value!r} (was {c})", expect


def m_acc_ctype(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, _CORE_ROLES)
    acc = _acc(g, role)
    old = acc["componentType"]
    pool = [BYTE, UBYTE, SHORT, USHORT, UINT, FLOAT, 5124, 0, "5126", 5127, 5126.0]
    value = _pick(rng, [v for v in pool if not (v == old and type(v) is int)])
    acc["componentType"] = value
    valid = value in _DT and type(value) is int
    return f"accessors[{role}].componentType = {value!r} (was {old})", ANY if valid else REJECT


def m_acc_type(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, _CORE_ROLES)
    acc = _acc(g, role)
    old = acc["type"]
    pool = ["SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT4", "vec3", "MAT9", 3, None]
    value = _pick(rng, [v for v in pool if v != old])
    if value is None:
        del acc["type"]
    else:
        acc["type"] = value
    valid = value in ("SCALAR", "VEC2", "VEC3", "VEC4", "MAT2", "MAT4")
    return f"accessors[{role}].type = {value!r} (was {old})", ANY if valid else REJECT


def m_acc_offset(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, _CORE_ROLES)
    acc = _acc(g, role)
    view_len = g.doc["bufferViews"][acc["bufferView"]]["byteLength"]
    value = _pick(rng, [1, 2, 3, 4, -4, view_len, 2**40, "0", 1.0])
    acc["byteOffset"] = value
    # any positive offset makes an exact-size view too short
    return f"accessors[{role}].byteOffset = {value!r}", REJECT


def m_acc_view(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, _CORE_ROLES)
    acc = _acc(g, role)
    choice = _pick(rng, "-1 99 str float delete other".split())
    if choice == "delete":
        del acc["bufferView"]  # all zeros: legal glTF
        return f"accessors[{role}] without bufferView (zeros)", ANY
    if choice == "other":
        other = _pick(rng, [r for r in _CORE_ROLES if r != role])
        acc["bufferView"] = _acc(g, other)["bufferView"]
        return f"accessors[{role}].bufferView = that of {other}", ANY
    value = {"-1": -1, "99": 99, "str": "0", "float": 0.5}[choice]
    acc["bufferView"] = value
    return f"accessors[{role}].bufferView = {value!r}", REJECT


def m_view_fields(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, _CORE_ROLES)
    view = g.doc["bufferViews"][_acc(g, role)["bufferView"]]
    key = _pick(rng, "byteOffset byteLength byteStride buffer".split())
    if key == "byteOffset":
        value = _pick(rng, [-4, 1 << 30, len(g.blob), "0", view["byteOffset"] + 1])
        exp = REJECT if not isinstance(value, int) or value < 0 or value > len(g.blob) else ANY
    elif key == "byteLength":
        value = _pick(rng, [view["byteLength"] - 1, 0, -1, 1 << 40, None, "8"])
        exp = REJECT
    elif key == "byteStride":
        value = _pick(rng, [0, 1, 3, -4, 252, 256, 1.5])
        exp = REJECT if value in (0, 1, 3, -4, 1.5) or value > 4 * 16 else ANY
        if value in (252, 256):
            exp = REJECT  # past the end of an exact-size view
    else:
        value = _pick(rng, [1, -1, "0", None])
        exp = REJECT
    if value is None:
        view.pop(key, None)
    else:
        view[key] = value
    return f"bufferViews[of {role}].{key} = {value!r}", exp


def m_buffer_len(rng: np.random.Generator, g: GltfModel) -> Mut:
    buf = g.doc["buffers"][0]
    n = buf["byteLength"]
    value = _pick(rng, [n + 1, n + 4096, -1, None, "12", 2**62, n - 4, 0])
    if value is None:
        del buf["byteLength"]
    else:
        buf["byteLength"] = value
    exp = ANY if value in (n - 4, 0) else REJECT
    if value == 0 or value == n - 4:
        exp = ANY  # declared shorter than its views: spec violation the loader may catch
    return f"buffers[0].byteLength = {value!r} (was {n})", exp


def m_buffer_uri(rng: np.random.Generator, g: GltfModel) -> Mut:
    blob = g.padded_blob()
    if g.container != "glb":
        g.container = "external"
    choice = _pick(
        rng,
        (
            "missing dotdot absolute pct_dotdot sub_dotdot file_url etc_passwd b64_bad_chars "
            "b64_short b64_padding data_raw data_empty int empty subfolder_ok dot_ok "
            "pct_space_ok backslash_dotdot no_buffers two_buffers_missing"
        ).split(),
    )
    buf = g.doc["buffers"][0]
    exp = REJECT
    if choice == "missing":
        buf["uri"] = "nope.bin"
    elif choice == "dotdot":
        g.outside_files["model.bin"] = blob
        buf["uri"] = "../outside/model.bin"
    elif choice == "absolute":
        g.outside_files["model.bin"] = blob
        buf["uri"] = "{outside}/model.bin"
    elif choice == "pct_dotdot":
        g.outside_files["model.bin"] = blob
        buf["uri"] = "%2E%2E/outside/model.bin"
    elif choice == "sub_dotdot":
        g.outside_files["model.bin"] = blob
        g.extra_files["sub/keep"] = b""
        buf["uri"] = "sub/../../outside/model.bin"
    elif choice == "backslash_dotdot":
        g.outside_files["model.bin"] = blob
        buf["uri"] = "..\\outside\\model.bin"
        exp = REJECT
    elif choice == "file_url":
        buf["uri"] = "file:///etc/passwd"
    elif choice == "etc_passwd":
        buf["uri"] = "/etc/passwd"
        buf["byteLength"] = 16
    elif choice == "b64_bad_chars":
        buf["uri"] = "data:application/octet-stream;base64,@@@@" + base64.b64encode(blob).decode()
    elif choice == "b64_short":
        buf["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob[:40]).decode()
    elif choice == "b64_padding":
        buf["uri"] = "data:application/octet-stream;base64," + base64.b64encode(blob).decode()[:-3]
    elif choice == "data_raw":
        buf["uri"] = "data:application/octet-stream,not-base64-at-all"
    elif choice == "data_empty":
        buf["uri"] = "data:"
    elif choice == "int":
        buf["uri"] = 17
    elif choice == "no_buffers":
        g.doc["buffers"] = []
    elif choice == "two_buffers_missing":
        g.extra_files["model.bin"] = blob
        buf["uri"] = "model.bin"
        g.doc["buffers"].append({"uri": "missing2.bin", "byteLength": 8})
        g.doc["bufferViews"][0]["buffer"] = 1
    elif choice == "empty":
        buf["uri"] = ""
    elif choice == "subfolder_ok":
        g.extra_files["sub/model.bin"] = blob
        buf["uri"] = "sub/model.bin"
        exp = ACCEPT
    elif choice == "dot_ok":
        g.extra_files["model.bin"] = blob
        buf["uri"] = "./model.bin"
        exp = ACCEPT
    elif choice == "pct_space_ok":
        g.extra_files["my model.bin"] = blob
        buf["uri"] = "my%20model.bin"
        exp = ACCEPT
    return f"buffers[0].uri {choice}: {str(buf.get('uri'))[:60]!r}", exp


def m_nonfinite(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(
        rng,
        (
            "body_pos prop_pos box_pos box_morph ibm bend_times bend_translation "
            "bend_rotation bend_weights body_weights body_uv body_smear"
        ).split(),
    )
    value = _pick(rng, [NAN, INF, -INF, 3.0e38])
    vals = g.values(role).astype(np.float64).copy()
    i = int(rng.integers(vals.shape[0]))
    j = int(rng.integers(vals.shape[1]))
    vals[i, j] = value
    g.set_values(role, vals)
    if not math.isfinite(value):
        exp = ANY if role in ("body_uv", "body_smear") else REJECT
    else:
        exp = ANY
    return f"{role}[{i},{j}] = {value!r} in the buffer", exp


def m_indices(rng: np.random.Generator, g: GltfModel) -> Mut:
    role = _pick(rng, ["body_indices", "prop_indices", "box_indices"])
    info = g.roles[role]
    n_verts = {"body_indices": 92, "prop_indices": 8, "box_indices": 8}[role]
    vals = g.values(role).astype(np.int64).copy()
    i = int(rng.integers(vals.shape[0]))
    choice = _pick(rng, "n n+1000 max neg float_ctype".split())
    if choice == "neg":
        # reinterpret as signed with the value -1
        acc = _acc(g, role)
        acc["componentType"] = {UBYTE: BYTE, USHORT: SHORT, UINT: UINT}[info.ctype]
        if info.ctype == UINT:
            vals[i, 0] = 2**32 - 1
        else:
            vals[i, 0] = -1 % (256 if info.ctype == UBYTE else 65536)
        g.set_values(role, vals.astype(np.uint64))
        return f"{role}[{i}] = -1 (signed componentType or 2^32-1)", REJECT
    if choice == "float_ctype":
        _acc(g, role)["componentType"] = FLOAT
        return f"{role} componentType FLOAT", REJECT
    maxv = {UBYTE: 255, USHORT: 65535, UINT: 2**32 - 1}[info.ctype]
    value = {"n": n_verts, "n+1000": min(n_verts + 1000, maxv), "max": maxv}[choice]
    vals[i, 0] = value
    g.set_values(role, vals)
    return f"{role}[{i}] = {value} ({n_verts} vertices)", REJECT


def m_skin(rng: np.random.Generator, g: GltfModel) -> Mut:
    skin = g.doc["skins"][0]
    choice = _pick(
        rng,
        (
            "joints_empty joints_oob joints_dup joints_mesh_node joints_neg joints_str "
            "joints_float node_skin_oob skeleton_oob ibm_oob ibm_wrong_type ibm_few ibm_zero "
            "no_ibm skins_not_list"
        ).split(),
    )
    exp = REJECT
    if choice == "joints_empty":
        skin["joints"] = []
    elif choice == "joints_oob":
        skin["joints"] = [0, 99]
    elif choice == "joints_dup":
        skin["joints"] = [0, 0]
        exp = ANY
    elif choice == "joints_mesh_node":
        skin["joints"] = [0, 4]
        exp = ANY
    elif choice == "joints_neg":
        skin["joints"] = [-1, 0]
    elif choice == "joints_str":
        skin["joints"] = "0,1"
    elif choice == "joints_float":
        skin["joints"] = [0.5, 1]
    elif choice == "node_skin_oob":
        g.doc["nodes"][3]["skin"] = 5
    elif choice == "skeleton_oob":
        skin["skeleton"] = 99
        exp = ANY
    elif choice == "ibm_oob":
        skin["inverseBindMatrices"] = 99
    elif choice == "ibm_wrong_type":
        skin["inverseBindMatrices"] = g.roles["body_pos"].index
    elif choice == "ibm_few":
        _acc(g, "ibm")["count"] = 1
    elif choice == "ibm_zero":
        g.set_values("ibm", np.zeros((2, 16)))
        exp = ANY
    elif choice == "no_ibm":
        del skin["inverseBindMatrices"]
        exp = ANY
    elif choice == "skins_not_list":
        g.doc["skins"] = {"joints": [0, 1]}
    return f"skin {choice}: {json.dumps(g.doc['skins'])[:80]}", exp


def m_skin_attrs(rng: np.random.Generator, g: GltfModel) -> Mut:
    choice = _pick(
        rng,
        (
            "joint_oob joint_255 weights_neg weights_zero weights_big no_weights joints_float "
            "joints1_alone"
        ).split(),
    )
    prim = g.doc["meshes"][0]["primitives"][0]
    exp = ANY
    if choice in ("joint_oob", "joint_255"):
        vals = g.values("body_joints").copy()
        i = int(rng.integers(vals.shape[0]))
        vals[i, 1] = 2 if choice == "joint_oob" else 255
        g.set_values("body_joints", vals)
        exp = REJECT
        return f"JOINTS_0[{i}] = {vals[i].tolist()} (skin has 2 joints)", exp
    if choice in ("weights_neg", "weights_zero", "weights_big"):
        vals = g.values("body_weights").astype(np.float64).copy()
        i = int(rng.integers(vals.shape[0]))
        vals[i] = {
            "weights_neg": [-1, 2, 0, 0],
            "weights_zero": [0, 0, 0, 0],
            "weights_big": [1e30, 1e30, 0, 0],
        }[choice]
        g.set_values("body_weights", vals)
        return f"WEIGHTS_0[{i}] = {vals[i].tolist()}", ANY
    if choice == "no_weights":
        del prim["attributes"]["WEIGHTS_0"]
        return "JOINTS_0 without WEIGHTS_0", ANY
    if choice == "joints_float":
        _acc(g, "body_joints")["componentType"] = FLOAT
        return "JOINTS_0 componentType FLOAT", REJECT
    prim["attributes"]["JOINTS_1"] = prim["attributes"]["JOINTS_0"]
    return "JOINTS_1 without WEIGHTS_1", ANY


def m_nodes(rng: np.random.Generator, g: GltfModel) -> Mut:
    nodes = g.doc["nodes"]
    choice = _pick(
        rng,
        (
            "self_child cycle child_oob two_parents children_str scene_node_oob scene_oob "
            "no_scenes mesh_oob nodes_not_list node_not_object"
        ).split(),
    )
    exp = REJECT
    if choice == "self_child":
        nodes[1]["children"] = [2, 1]
    elif choice == "cycle":
        nodes[2]["children"] = [0]
    elif choice == "child_oob":
        nodes[0]["children"] = [1, 99]
    elif choice == "two_parents":
        nodes[4]["children"] = [2]
    elif choice == "children_str":
        nodes[0]["children"] = "1"
    elif choice == "scene_node_oob":
        g.doc["scenes"][0]["nodes"] = [0, 3, 4, 42]
    elif choice == "scene_oob":
        g.doc["scene"] = 3
    elif choice == "no_scenes":
        del g.doc["scenes"]
        del g.doc["scene"]
        exp = ANY  # every root node is the scene
    elif choice == "mesh_oob":
        nodes[3]["mesh"] = 7
    elif choice == "nodes_not_list":
        g.doc["nodes"] = {"0": nodes[0]}
    elif choice == "node_not_object":
        nodes.append(5)
    return f"nodes {choice}", exp


def m_trs(rng: np.random.Generator, g: GltfModel) -> Mut:
    node = _pick(rng, [0, 1, 2, 4])
    n = g.doc["nodes"][node]
    choice = _pick(
        rng,
        (
            "t_short t_nan t_inf t_str r_zero r_nonunit s_zero s_huge m_15 m_nan m_and_trs "
            "m_singular"
        ).split(),
    )
    exp = ANY
    if choice == "t_short":
        n["translation"], exp = [1.0, 2.0], REJECT
    elif choice == "t_nan":
        n["translation"], exp = [NAN, 0.0, 0.0], REJECT
    elif choice == "t_inf":
        n["translation"], exp = [0.0, INF, 0.0], REJECT
    elif choice == "t_str":
        n["translation"], exp = ["1", "2", "3"], REJECT
    elif choice == "r_zero":
        n["rotation"] = [0.0, 0.0, 0.0, 0.0]
    elif choice == "r_nonunit":
        n["rotation"] = [0.0, 0.0, 0.0, 5.0]
    elif choice == "s_zero":
        n["scale"] = [0.0, 0.0, 0.0]
    elif choice == "s_huge":
        n["scale"] = [1e300, 1.0, 1.0]
    elif choice == "m_15":
        n["matrix"], exp = [1.0] * 15, REJECT
    elif choice == "m_nan":
        n["matrix"], exp = [NAN] * 16, REJECT
    elif choice == "m_and_trs":
        n["matrix"] = [1, 0, 0, 0, 0, 1, 0, 0, 0, 0, 1, 0, 0.1, 0.2, 0.3, 1]
    elif choice == "m_singular":
        n["matrix"] = [0.0] * 16
    return f"nodes[{node}] {choice}: {json.dumps(n)[:80]}", exp


def _rewrite_times(g: GltfModel, role: str, values: list[float]) -> None:
    g.set_values(role, np.asarray(values, dtype=np.float64)[:, None])
    acc = _acc(g, role)
    acc["min"], acc["max"] = [min(values)], [max(values)]


def m_anim_times(rng: np.random.Generator, g: GltfModel) -> Mut:
    choice = _pick(
        rng,
        (
            "decreasing duplicate negative end_1e7 end_1e5 far_start tiny_span "
            "start_end_equal minmax_lie"
        ).split(),
    )
    exp = ANY
    if choice == "decreasing":
        vals, exp = [0.0, 1.0, 0.5], REJECT
    elif choice == "duplicate":
        vals = [0.0, 0.5, 0.5]
    elif choice == "negative":
        vals = [-2.0, -1.0, 1.0]
    elif choice == "end_1e7":
        vals = [0.0, 0.5, 1.0e7]  # a clip lasting 1e7 s: a budget must refuse it
    elif choice == "end_1e5":
        vals = [0.0, 0.5, 1.0e5]
    elif choice == "far_start":
        vals = [1.0e7, 1.0e7 + 0.5, 1.0e7 + 1.0]
    elif choice == "tiny_span":
        vals, exp = [0.0, 1e-9, 2e-9], REJECT  # shorter than one frame
    elif choice == "start_end_equal":
        vals, exp = [0.25, 0.25, 0.25], REJECT
    else:
        vals = [0.0, 0.5, 1.0]
        _acc(g, "bend_times")["max"] = [1e9]
        return "bend times max = [1e9] (min/max lie; data says 1 s)", ANY
    _rewrite_times(g, "bend_times", vals)
    return f"bend times = {vals}", exp


def m_anim_struct(rng: np.random.Generator, g: GltfModel) -> Mut:
    anim = g.doc["animations"][0]
    choice = _pick(
        rng,
        (
            "interp_bad interp_lower interp_int interp_missing step cubic_on_linear "
            "output_count input_vec3 sampler_oob target_node_oob path_bad "
            "path_weights_no_morph no_channels no_samplers channel_no_target target_no_node "
            "rotation_vec3"
        ).split(),
    )
    s0, c0 = anim["samplers"][0], anim["channels"][0]
    exp = REJECT
    if choice == "interp_bad":
        s0["interpolation"] = "CUBIC"
    elif choice == "interp_lower":
        s0["interpolation"] = "linear"
    elif choice == "interp_int":
        s0["interpolation"] = 1
    elif choice == "interp_missing":
        del s0["interpolation"]
        exp = ACCEPT  # LINEAR is the default
    elif choice == "step":
        s0["interpolation"] = "STEP"
        exp = ACCEPT
    elif choice == "cubic_on_linear":
        s0["interpolation"] = "CUBICSPLINE"
    elif choice == "output_count":
        s0["output"] = g.roles["wave_scale"].index  # 2 values for 3 keys
    elif choice == "input_vec3":
        s0["input"] = g.roles["bend_translation"].index
    elif choice == "sampler_oob":
        c0["sampler"] = 9
    elif choice == "target_node_oob":
        c0["target"]["node"] = 50
    elif choice == "path_bad":
        c0["target"]["path"] = _pick(rng, ["Translation", "pointer", "", 3])
    elif choice == "path_weights_no_morph":
        anim["channels"][2]["target"]["node"] = 0
        exp = ANY  # a weights channel on a node without morph targets: ignorable
    elif choice == "no_channels":
        anim["channels"] = []
        exp = ANY
    elif choice == "no_samplers":
        anim["samplers"] = []
    elif choice == "channel_no_target":
        del c0["target"]
    elif choice == "target_no_node":
        del c0["target"]["node"]
        exp = ANY  # allowed by the spec (an extension may define the target)
    elif choice == "rotation_vec3":
        anim["channels"][1]["sampler"] = 0  # translation values on a rotation
    return f"animations[0] {choice}", exp


def m_clips(rng: np.random.Generator, g: GltfModel) -> Mut:
    choice = _pick(rng, "none missing dup_names name_int many not_list".split())
    exp = ANY
    if choice == "none":
        g.doc["animations"], exp = [], REJECT
    elif choice == "missing":
        del g.doc["animations"]
        exp = REJECT
    elif choice == "dup_names":
        g.doc["animations"][1]["name"] = "bend"
    elif choice == "name_int":
        g.doc["animations"][0]["name"] = 5
    elif choice == "many":
        g.doc["animations"] = g.doc["animations"] * 150
    elif choice == "not_list":
        g.doc["animations"], exp = {"bend": g.doc["animations"][0]}, REJECT
    return f"animations {choice}", exp


def m_mesh(rng: np.random.Generator, g: GltfModel) -> Mut:
    choice = _pick(
        rng,
        (
            "mode_points mode_lines mode_strip mode_fan mode_bad mode_str no_position "
            "position_vec2 prims_empty target_count target_oob attributes_str all_points "
            "indices_oob_accessor"
        ).split(),
    )
    body = g.doc["meshes"][0]["primitives"][0]
    box = g.doc["meshes"][2]["primitives"][0]
    exp = ANY
    if choice == "mode_points":
        box["mode"] = 0
    elif choice == "mode_lines":
        box["mode"] = 1
    elif choice == "mode_strip":
        box["mode"] = 5
    elif choice == "mode_fan":
        box["mode"] = 6
    elif choice == "mode_bad":
        box["mode"] = 7  # skipped with a warning, or refused
    elif choice == "mode_str":
        box["mode"] = "TRIANGLES"
    elif choice == "no_position":
        del body["attributes"]["POSITION"]
        exp = ANY  # the spec lets a loader skip a primitive without positions
    elif choice == "position_vec2":
        body["attributes"]["POSITION"] = g.roles["body_uv"].index
        exp = REJECT
    elif choice == "prims_empty":
        g.doc["meshes"][1]["primitives"] = []
        exp = ANY
    elif choice == "target_count":
        box["targets"][0]["POSITION"] = g.roles["body_pos"].index
        exp = REJECT
    elif choice == "target_oob":
        box["targets"][0]["POSITION"] = 77
        exp = REJECT
    elif choice == "attributes_str":
        body["attributes"], exp = "POSITION", REJECT
    elif choice == "all_points":
        for m in g.doc["meshes"]:
            m["primitives"][0]["mode"] = 0
        exp = REJECT  # no triangles at all
    elif choice == "indices_oob_accessor":
        body["indices"], exp = 123, REJECT
    return f"meshes {choice}", exp


def m_attrs(rng: np.random.Generator, g: GltfModel) -> Mut:
    body = g.doc["meshes"][0]["primitives"][0]["attributes"]
    choice = _pick(rng, "smear_count uv_vec3 color_vec3 color_bad_count smear_oob".split())
    if choice == "smear_count":
        body["_SMEAR"] = g.roles["prop_pos"].index
        return "_SMEAR -> an accessor of another count", REJECT
    if choice == "uv_vec3":
        body["TEXCOORD_0"] = g.roles["body_pos"].index
        return "TEXCOORD_0 -> a VEC3 accessor", ANY
    if choice == "color_vec3":
        body["COLOR_0"] = g.roles["body_pos"].index
        return "COLOR_0 = the positions (RGB)", ANY
    if choice == "color_bad_count":
        body["COLOR_0"] = g.roles["box_pos"].index
        return "COLOR_0 -> an accessor of another count", REJECT
    body["_SMEAR"] = 404
    return "_SMEAR -> accessors[404]", REJECT


def m_top(rng: np.random.Generator, g: GltfModel) -> Mut:
    choice = _pick(
        rng,
        (
            "version1 no_asset version_num draco ext_str accessors_ints deep_extras bom utf16 "
            "trailing_garbage unknown_fields neutral_ext"
        ).split(),
    )
    exp = REJECT
    if choice == "version1":
        g.doc["asset"]["version"] = "1.0"
    elif choice == "no_asset":
        del g.doc["asset"]
    elif choice == "version_num":
        g.doc["asset"]["version"] = 2.0
    elif choice == "draco":
        g.doc["extensionsRequired"] = ["KHR_draco_mesh_compression"]
        g.doc["extensionsUsed"] = ["KHR_draco_mesh_compression"]
    elif choice == "ext_str":
        g.doc["extensionsRequired"] = "KHR_materials_unlit"
    elif choice == "accessors_ints":
        g.doc["accessors"] = [1, 2, 3]
    elif choice == "deep_extras":
        g.doc["extras"] = "@DEEP@"
        depth = 200_000
        g.text_edit = lambda t: t.replace('"@DEEP@"', "[" * depth + "]" * depth)
    elif choice == "bom":
        g.text_edit = lambda t: "\ufeff" + t
        exp = ACCEPT
    elif choice == "utf16":
        g.doc["extras"] = "@UTF16@"
        g.text_edit = lambda t: t.replace('"@UTF16@"', '"\udc80"')
    elif choice == "trailing_garbage":
        g.text_edit = lambda t: t + "\n}}} garbage"
    elif choice == "unknown_fields":
        g.doc["weird"] = {"x": [1, 2]}
        g.doc["nodes"][0]["extras"] = {"y": None}
        exp = ACCEPT
    elif choice == "neutral_ext":
        g.doc["extensionsRequired"] = ["KHR_materials_unlit"]
        exp = ACCEPT
    return f"top level {choice}", exp


def m_huge(rng: np.random.Generator, g: GltfModel) -> Mut:
    choice = _pick(
        rng, "zeros_1e9 sparse_1e9 positions_1e9 morph_zeros_1e8 times_zeros_1e8".split()
    )
    if choice == "zeros_1e9":
        acc = _acc(g, "body_smear")
        del acc["bufferView"]
        acc["count"] = 10**9
        return "_SMEAR accessor of 1e9 zeros (no bufferView)", REJECT  # count differs
    if choice == "sparse_1e9":
        acc = _acc(g, "box_morph")
        del acc["bufferView"]
        acc["count"] = 10**9
        idx_view = g.view(np.array([0], dtype="<u4").tobytes())
        val_view = g.view(np.array([[0, 1, 0]], dtype="<f4").tobytes())
        g.doc["buffers"][0]["byteLength"] = len(g.padded_blob())
        acc["sparse"] = {
            "count": 1,
            "indices": {"bufferView": idx_view, "componentType": UINT},
            "values": {"bufferView": val_view},
        }
        return "morph target: sparse accessor of count 1e9", REJECT
    if choice == "positions_1e9":
        _acc(g, "body_pos")["count"] = 10**9
        return "POSITION count 1e9 over a 1 kB view", REJECT
    if choice == "morph_zeros_1e8":
        acc = _acc(g, "box_morph")
        del acc["bufferView"]
        acc["count"] = 10**8
        return "morph target of 1e8 zeros (count differs from the mesh)", REJECT
    acc = _acc(g, "bend_times")
    acc["count"] = 10**8
    del acc["bufferView"]
    return "animation input of 1e8 zero times", REJECT


def m_sparse(rng: np.random.Generator, g: GltfModel) -> Mut:
    acc = _acc(g, "body_pos")
    choice = _pick(rng, "idx_oob count0 idx_float ok values_short".split())
    idx = {"idx_oob": [5000], "count0": [0], "idx_float": [1], "ok": [3], "values_short": [1, 2]}
    ix = np.array(idx[choice], dtype="<u2")
    iv = g.view(ix.tobytes())
    vals = np.array([[0.1, 0.2, 0.3]] * (1 if choice == "values_short" else len(ix)), "<f4")
    vv = g.view(vals.tobytes())
    g.doc["buffers"][0]["byteLength"] = len(g.padded_blob())
    acc["sparse"] = {
        "count": 0 if choice == "count0" else len(ix),
        "indices": {"bufferView": iv, "componentType": FLOAT if choice == "idx_float" else USHORT},
        "values": {"bufferView": vv},
    }
    exp = ACCEPT if choice == "ok" else REJECT
    return f"sparse POSITION {choice}", exp


def m_images(rng: np.random.Generator, g: GltfModel) -> Mut:
    """Image references (read by ``render --material gltf``; not by info/bake)."""
    img = g.doc["images"][0]
    choice = _pick(
        rng,
        (
            "dotdot absolute missing bad_b64 not_png source_oob view_oob pct_dotdot "
            "etc_passwd ok_sub"
        ).split(),
    )
    exp = REJECT
    if choice == "dotdot":
        g.outside_files["tex.png"] = TEXTURE_PNG
        img["uri"] = "../outside/tex.png"
    elif choice == "absolute":
        g.outside_files["tex.png"] = TEXTURE_PNG
        img["uri"] = "{outside}/tex.png"
    elif choice == "pct_dotdot":
        g.outside_files["tex.png"] = TEXTURE_PNG
        img["uri"] = "..%2Foutside%2Ftex.png"
    elif choice == "etc_passwd":
        img["uri"] = "/etc/passwd"
    elif choice == "missing":
        img["uri"] = "nope.png"
        exp = ANY  # a warning and a fallback color are fair too
    elif choice == "bad_b64":
        img["uri"] = "data:image/png;base64,!!!notbase64"
        exp = ANY
    elif choice == "not_png":
        g.extra_files["tex.png"] = b"this is not an image"
        exp = ANY
    elif choice == "source_oob":
        g.doc["textures"][0]["source"] = 9
        exp = ANY
    elif choice == "view_oob":
        del img["uri"]
        img["bufferView"] = 99
        img["mimeType"] = "image/png"
        exp = ANY
    elif choice == "ok_sub":
        g.extra_files["textures/tex.png"] = TEXTURE_PNG
        img["uri"] = "textures/tex.png"
        exp = ACCEPT
    return f"images[0] {choice}: {str(img.get('uri'))[:50]!r}", exp


def m_truncate_text(rng: np.random.Generator, g: GltfModel) -> Mut:
    frac = float(rng.uniform(0.05, 0.98))
    g.text_edit = lambda t: t[: int(len(t) * frac)]
    return f"JSON text truncated to {frac:.0%}", REJECT


def m_random_value(rng: np.random.Generator, g: GltfModel) -> Mut:
    """Replace a random scalar anywhere in the JSON with a hostile value."""
    paths: list[tuple[Any, ...]] = []

    def walk(x: Any, p: tuple[Any, ...]) -> None:
        if isinstance(x, dict):
            for k, v in x.items():
                walk(v, (*p, k))
        elif isinstance(x, list):
            for i, v in enumerate(x):
                walk(v, (*p, i))
        else:
            paths.append(p)

    walk(g.doc, ())
    p = paths[int(rng.integers(len(paths)))]
    value = _pick(rng, [None, -1, 0, 2**53, 1e308, NAN, INF, "x", True, [], {}, 0.5])
    target = g.doc
    for k in p[:-1]:
        target = target[k]
    old = target[p[-1]]
    target[p[-1]] = value
    if isinstance(old, str) and str(old).startswith("data:"):
        old = "data:..."
    where = "/".join(map(str, p))
    return f"{where} = {value!r} (was {str(old)[:30]!r})", ANY


def m_blob_flip(rng: np.random.Generator, g: GltfModel) -> Mut:
    k = int(rng.integers(1, 8))
    spots = sorted(int(x) for x in rng.integers(0, len(g.blob), k))
    for s in spots:
        g.blob[s] = int(rng.integers(256))
    return f"{k} random bytes of the buffer changed at {spots}", ANY


GLTF_MUTATIONS: list[Callable[[np.random.Generator, GltfModel], Mut]] = [
    m_acc_count,
    m_acc_ctype,
    m_acc_type,
    m_acc_offset,
    m_acc_view,
    m_view_fields,
    m_buffer_len,
    m_buffer_uri,
    m_nonfinite,
    m_indices,
    m_skin,
    m_skin_attrs,
    m_nodes,
    m_trs,
    m_anim_times,
    m_anim_struct,
    m_clips,
    m_mesh,
    m_attrs,
    m_top,
    m_huge,
    m_sparse,
    m_images,
    m_truncate_text,
    m_random_value,
    m_blob_flip,
]


def _glb_mutation(rng: np.random.Generator, g: GltfModel) -> Mut:
    """Container-level damage of a GLB."""
    choice = _pick(
        rng,
        (
            "truncate len_bigger len_smaller version1 json_len_minus json_len_plus bin_first "
            "no_bin two_bins json_not_utf8 bin_short header_only trailing bin_flip magic_only "
            "chunk_len_huge"
        ).split(),
    )
    exp = REJECT
    frac = float(rng.uniform(0.02, 0.99))

    def edit(data: bytes) -> bytes:
        total = len(data)
        (jlen,) = struct.unpack_from("<I", data, 12)
        bin_at = 20 + jlen
        b = bytearray(data)
        if choice == "truncate":
            return data[: max(1, int(total * frac))]
        if choice == "len_bigger":
            struct.pack_into("<I", b, 8, total + 100)
        elif choice == "len_smaller":
            struct.pack_into("<I", b, 8, total - 5)
        elif choice == "version1":
            struct.pack_into("<I", b, 4, 1)
        elif choice == "json_len_minus":
            struct.pack_into("<I", b, 12, jlen - 4)
        elif choice == "json_len_plus":
            struct.pack_into("<I", b, 12, jlen + 4)
        elif choice == "bin_first":
            js = data[12:bin_at]
            bn = data[bin_at:]
            b = bytearray(data[:12] + bn + js)
        elif choice == "no_bin":
            b = bytearray(data[:bin_at])
            struct.pack_into("<I", b, 8, len(b))
        elif choice == "two_bins":
            b = bytearray(data + data[bin_at:])
            struct.pack_into("<I", b, 8, len(b))
        elif choice == "json_not_utf8":
            b[20] = 0xFF
        elif choice == "bin_short":
            struct.pack_into("<I", b, bin_at, 16)
            b = b[: bin_at + 8 + 16]
            struct.pack_into("<I", b, 8, len(b))
        elif choice == "header_only":
            return data[:11]
        elif choice == "trailing":
            return data + b"garbage after the declared length"
        elif choice == "bin_flip":
            for s in rng.integers(bin_at + 8, total, 4):
                b[int(s)] ^= 0xFF
        elif choice == "magic_only":
            return b"glTF"
        elif choice == "chunk_len_huge":
            struct.pack_into("<I", b, bin_at, 2**32 - 4)
        return bytes(b)

    g.glb_edit = edit
    if choice in ("trailing", "two_bins", "bin_flip", "len_smaller"):
        exp = ANY
    if choice == "trailing":
        exp = ACCEPT
    return f"GLB container {choice}" + (f" at {frac:.0%}" if choice == "truncate" else ""), exp


def _gltf_commands(path_key: str, mutation_fn: Any, i: int, expect: str) -> list[Command]:
    if mutation_fn is m_images:
        # images are only read when rendering with the file's materials
        return [
            Command(["info", "{in}"], expect=ANY if expect == REJECT else expect),
            Command(
                [
                    "render",
                    "{in}",
                    "--out",
                    "{out}",
                    "--material",
                    "gltf",
                    "--frames",
                    "0:2",
                    *TINY_RENDER,
                ],
                expect=expect,
                produces="render",
            ),
        ]
    cmds = [
        Command(["info", "{in}"], expect=expect),
        Command(
            "bake {in} --out {out}".split() + (["--clip", "wave"] if i % 5 == 4 else []),
            expect=expect if i % 5 != 4 else ANY,
            produces="bake",
        ),
    ]
    if i % 3 == 0:
        cmds.append(
            Command(
                ["render", "{out}", "--out", "{out2}", "--frames", "0:2", *TINY_RENDER],
                produces="render",
                out="out2",
                names=("{out}",),
                after_ok=True,
            )
        )
    return cmds


def gltf_case(kind: str, i: int) -> Case:
    rng = _rng(kind, i)
    n_mut = len(GLTF_MUTATIONS)
    glb = kind == "glb"
    if glb and i % 3 == 0:
        mut: Any = _glb_mutation
    else:
        mut = GLTF_MUTATIONS[(i if not glb else i - i // 3 - 1) % n_mut]
    g = base_gltf()
    if glb:
        g.container = "glb"
    else:
        g.container = "external" if rng.random() < 0.4 else "embedded"
    desc, expect = mut(rng, g)
    if i >= n_mut and i % 4 == 3 and mut is not _glb_mutation:
        # a second mutation on top: expected to be refused only when both are invalid
        second = _pick(rng, [m for m in GLTF_MUTATIONS if m not in (m_images, m_truncate_text)])
        trial = copy.deepcopy(g)
        trial.text_edit, trial.glb_edit = g.text_edit, g.glb_edit
        try:
            desc2, expect2 = second(rng, trial)
        except (KeyError, IndexError, TypeError, AttributeError, ValueError):
            pass  # the first mutation removed what the second needs
        else:
            g = trial
            desc = f"{desc} + {desc2}"
            expect = REJECT if expect == expect2 == REJECT else ANY
            mut_name2 = second.__name__.removeprefix("m_")
            desc = f"{desc} [+{mut_name2}]"

    def write(case_dir: Path) -> dict[str, str]:
        model = copy.deepcopy(g)
        model.text_edit, model.glb_edit = g.text_edit, g.glb_edit
        p = model.write(case_dir / "in", case_dir / "outside")
        return {"in": str(p)}

    name = mut.__name__.removeprefix("m_").removeprefix("_")
    return Case(
        case_id=f"{kind}-{i:03d}-{_slug(name)}",
        kind=kind,
        index=i,
        mutation=f"[{g.container}] {desc}",
        expect=expect,
        write=write,
        commands=_gltf_commands("in", mut, i, expect),
        preexisting=i % 2 == 1,
    )


# --------------------------------------------------------------------------------------
# NPZ caches
# --------------------------------------------------------------------------------------

_NPZ_BASE: dict[str, np.ndarray] | None = None


def npz_base_arrays() -> dict[str, np.ndarray]:
    """The arrays of an NPZ cache of ``builtin:capsule_bend`` (8 frames, with skeleton)."""
    global _NPZ_BASE
    if _NPZ_BASE is None:
        import tempfile

        from harness.io.npzcache import save_npz
        from harness.procedural import load_builtin

        anim = load_builtin("capsule_bend", fps=24.0, n_frames=8)
        with tempfile.TemporaryDirectory() as d:
            p = Path(d) / "base.npz"
            save_npz(anim, p)
            with np.load(p, allow_pickle=False) as z:
                _NPZ_BASE = {k: z[k].copy() for k in z.files}
        uv = np.stack([_NPZ_BASE["rest"][:, 0], _NPZ_BASE["rest"][:, 1]], axis=1)
        _NPZ_BASE["attr_TEXCOORD_0"] = uv
    return {k: v.copy() for k, v in _NPZ_BASE.items()}


def _npz_bytes(arrays: dict[str, Any], compress: bool, allow_pickle: bool = False) -> bytes:
    buf = io.BytesIO()
    if allow_pickle:
        with zipfile.ZipFile(buf, "w") as zf:
            for k, v in arrays.items():
                b = io.BytesIO()
                np.save(b, v, allow_pickle=True)
                zf.writestr(k + ".npy", b.getvalue())
        return buf.getvalue()
    (np.savez_compressed if compress else np.savez)(buf, **arrays)
    return buf.getvalue()


def npz_mutation(rng: np.random.Generator, i: int) -> tuple[str, str, Callable[[], bytes]]:
    ops = (
        "not_zip truncated zip_not_npz zip_bad_npy pickled pos_dtype faces_dtype "
        "pos_shape faces_shape nonfinite faces_range skin_range parents part_ids times "
        "fps missing partial_skeleton weights attr unknown strings byte_flip few_frames "
        "joint_world"
    ).split()
    op = ops[i % len(ops)]
    compress = bool(rng.random() < 0.3)
    a = npz_base_arrays()
    T, n, _ = a["positions"].shape
    B = a["joint_names"].shape[0]
    exp = REJECT
    desc = op

    def arrays_bytes() -> bytes:
        return _npz_bytes(a, compress)

    make: Callable[[], bytes] = arrays_bytes
    if op == "not_zip":
        which = _pick(rng, "text random empty npy".split())
        if which == "npy":
            b = io.BytesIO()
            np.save(b, a["positions"])
            data = b.getvalue()
        else:
            data = {
                "text": b"positions,faces\n1,2\n",
                "empty": b"",
                "random": rng.bytes(int(rng.integers(1, 4000))),
            }[which]
        desc = f"not a zip ({which}, {len(data)} bytes)"
        return desc, REJECT, lambda: data
    if op == "truncated":
        full = _npz_bytes(a, compress)
        cut = int(rng.integers(1, len(full) - 1))
        return f"NPZ truncated to {cut} of {len(full)} bytes", REJECT, lambda: full[:cut]
    if op == "zip_not_npz":
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("readme.txt", "hello")
            zf.writestr("positions.csv", "1,2,3\n")
        data = buf.getvalue()
        return "a zip holding no .npy files", REJECT, lambda: data
    if op == "zip_bad_npy":
        buf = io.BytesIO()
        with zipfile.ZipFile(buf, "w") as zf:
            zf.writestr("positions.npy", b"\x93NUMPY\x01\x00garbage header")
            zf.writestr("faces.npy", rng.bytes(64))
        data = buf.getvalue()
        return "a zip whose .npy members are corrupt", REJECT, lambda: data
    if op == "pickled":
        a["positions"] = np.array([a["positions"][0], None], dtype=object)
        return "positions is a pickled object array", REJECT, lambda: _npz_bytes(a, False, True)
    if op == "pos_dtype":
        dt = _pick(rng, "int32 float16 complex128 bool U8 datetime64[s] float32".split())
        if dt == "U8":
            a["positions"] = a["positions"].astype(str).astype("U8")
        elif dt.startswith("datetime"):
            a["positions"] = a["positions"].astype(np.int64).astype(dt)
        else:
            a["positions"] = a["positions"].astype(dt)
        exp = ANY if dt in ("int32", "float16", "float32") else REJECT
        desc = f"positions dtype {dt}"
    elif op == "faces_dtype":
        dt = _pick(rng, "float64 uint64 int8 U4 bool uint16".split())
        if dt == "U4":
            a["faces"] = a["faces"].astype(str)
        else:
            a["faces"] = a["faces"].astype(dt)
        exp = {"uint64": ANY, "uint16": ANY, "float64": ANY}.get(dt, REJECT)
        desc = f"faces dtype {dt}"
    elif op == "pos_shape":
        shape = _pick(rng, "(T,n) (T,n,4) (T,n,2) (n,3) (0,n,3) (T,0,3) scalar".split())
        p = a["positions"]
        a["positions"] = {
            "(T,n)": p[..., 0],
            "(T,n,4)": np.concatenate([p, p[..., :1]], axis=2),
            "(T,n,2)": p[..., :2],
            "(n,3)": p[0],
            "(0,n,3)": p[:0],
            "(T,0,3)": p[:, :0],
            "scalar": np.float64(1.0),
        }[shape]
        desc = f"positions shape {shape}"
    elif op == "faces_shape":
        shape = _pick(rng, "(m,4) (m,) (0,3) (m,3,1) (m,2)".split())
        f = a["faces"]
        a["faces"] = {
            "(m,4)": np.concatenate([f, f[:, :1]], axis=1),
            "(m,)": f[:, 0],
            "(0,3)": f[:0],
            "(m,3,1)": f[..., None],
            "(m,2)": f[:, :2],
        }[shape]
        desc = f"faces shape {shape}"
    elif op == "nonfinite":
        key = _pick(
            rng,
            (
                "positions times rest bone_heads bone_tails skin_weights joint_world "
                "attr_TEXCOORD_0"
            ).split(),
        )
        if key not in a:
            key = "positions"
        arr = a[key].astype(np.float64)
        value = _pick(rng, [NAN, INF, -INF])
        flat = arr.reshape(-1)
        flat[int(rng.integers(flat.size))] = value
        a[key] = arr
        exp = ANY if key == "attr_TEXCOORD_0" else REJECT
        desc = f"{key} holds {value}"
    elif op == "faces_range":
        value = _pick(rng, [n, n + 5, -1, 2**40, -(2**62)])
        f = a["faces"].copy()
        f[int(rng.integers(f.shape[0])), int(rng.integers(3))] = value
        a["faces"] = f
        desc = f"a face index = {value} ({n} vertices)"
    elif op == "skin_range":
        value = _pick(rng, [B, 99, -1])
        s = a["skin_indices"].copy()
        s[int(rng.integers(s.shape[0])), 0] = value
        a["skin_indices"] = s
        desc = f"a skin index = {value} ({B} bones)"
    elif op == "parents":
        value = _pick(rng, "cycle oob self neg2".split())
        a["joint_parents"] = {
            "cycle": np.array([1, 0]),
            "oob": np.array([-1, 7]),
            "self": np.array([-1, 1]),
            "neg2": np.array([-2, 0]),
        }[value]
        desc = f"joint_parents {value}: {a['joint_parents'].tolist()}"
    elif op == "part_ids":
        value = _pick(rng, [10**9, -1, 5, 2**40])
        p = np.zeros(n, dtype=np.int64)
        p[int(rng.integers(n))] = value
        a["part_ids"] = p
        if value in (10**9, 2**40):
            a.pop("part_names", None)
            exp = ANY  # one part id of 1e9 must not build 1e9 names (budget)
        desc = f"part_ids with one id = {value}" + (" and no part_names" if exp == ANY else "")
    elif op == "times":
        value = _pick(rng, "decreasing duplicate huge negative wrong_len".split())
        t = a["times"].copy()
        if value == "decreasing":
            t = t[::-1].copy()
        elif value == "duplicate":
            t[2] = t[1]
            exp = ANY
        elif value == "huge":
            t = t * 1e300
            exp = ANY
        elif value == "negative":
            t = t - 100.0
            exp = ANY
        else:
            t = t[:-1]
        a["times"] = t
        desc = f"times {value}"
    elif op == "fps":
        value = _pick(rng, [0.0, -24.0, NAN, INF, 1e7, 1e-300, "24"])
        a["fps"] = np.array(value)
        exp = ANY if value in (1e7, 1e-300) else REJECT
        desc = f"fps = {value!r}"
    elif op == "missing":
        key = _pick(rng, "positions faces fps times rest part_ids clip frames".split())
        a.pop(key, None)
        if key == "times":
            a.pop("frames", None)
        exp = REJECT if key in ("positions", "faces") else ACCEPT
        desc = f"no {key!r}"
    elif op == "partial_skeleton":
        key = _pick(
            rng,
            "joint_names joint_parents bone_heads bone_tails skin_indices skin_weights".split(),
        )
        del a[key]
        desc = f"skeleton keys without {key!r}"
    elif op == "weights":
        value = _pick(rng, "negative sum2 zero_rows shape".split())
        w = a["skin_weights"].astype(np.float64).copy()
        if value == "negative":
            w[0] = -w[0]
        elif value == "sum2":
            w = w * 2
            exp = ANY
        elif value == "zero_rows":
            w[:10] = 0
            exp = ANY
        else:
            w = w[:, :1]
        a["skin_weights"] = w
        desc = f"skin_weights {value}"
    elif op == "attr":
        value = _pick(rng, "short empty_name object_like big".split())
        if value == "short":
            a["attr_COLOR_0"] = np.ones((n - 1, 4))
        elif value == "empty_name":
            a["attr_"] = np.ones(n)
        elif value == "object_like":
            a["attr_NAME"] = np.array(["x"] * n)
            exp = ANY
        else:
            a["attr_BIG"] = np.ones((n, 64))
            exp = ANY
        desc = f"attribute {value}"
    elif op == "unknown":
        a["surprise"] = np.arange(5)
        a["positions_backup"] = a["positions"]
        exp = ACCEPT
        desc = "unknown keys (ignored with a warning)"
    elif op == "strings":
        key = _pick(rng, "joint_names part_names clip clips".split())
        a[key] = np.arange(a[key].size).reshape(a[key].shape) if a[key].size else np.arange(2)
        exp = ANY
        desc = f"{key} holds integers"
    elif op == "byte_flip":
        full = _npz_bytes(a, compress)
        spots = sorted(int(x) for x in rng.integers(0, len(full), int(rng.integers(1, 6))))
        b = bytearray(full)
        for s in spots:
            b[s] ^= int(rng.integers(1, 256))
        data = bytes(b)
        return f"NPZ bytes flipped at {spots}", ANY, lambda: data
    elif op == "few_frames":
        k = _pick(rng, [1, 0])
        a["positions"] = a["positions"][:k]
        for key in ("times", "frames"):
            a[key] = a[key][:k]
        for key in ("bone_heads", "bone_tails", "joint_world"):
            if key in a:
                a[key] = a[key][:k]
        desc = f"{k} frame(s)"
    elif op == "joint_world":
        a["joint_world"] = np.ones((T, B, 3, 3)) if "joint_world" in a else np.ones((1, 1))
        desc = "joint_world of a wrong shape"
    return f"[{'compressed' if compress else 'stored'}] {desc}", exp, make


def npz_case(i: int) -> Case:
    rng = _rng("npz", i)
    desc, expect, make = npz_mutation(rng, i)

    def write(case_dir: Path) -> dict[str, str]:
        d = case_dir / "in"
        d.mkdir(parents=True, exist_ok=True)
        p = d / "anim.npz"
        p.write_bytes(make())
        return {"in": str(p)}

    cmds = [
        Command(["info", "{in}"], expect=expect),
        Command("bake {in} --out {out}".split(), expect=expect, produces="bake"),
    ]
    if i % 3 == 0:
        cmds.append(
            Command(
                ["render", "{out}", "--out", "{out2}", "--frames", "0:2", *TINY_RENDER],
                produces="render",
                out="out2",
                names=("{out}",),
                after_ok=True,
            )
        )
    return Case(
        f"npz-{i:03d}-{_slug(desc.split('] ')[-1])}",
        "npz",
        i,
        desc,
        expect,
        write,
        cmds,
        preexisting=i % 2 == 1,
    )


# --------------------------------------------------------------------------------------
# OBJ and PLY sequences
# --------------------------------------------------------------------------------------


def icosphere(level: int = 1) -> tuple[np.ndarray, np.ndarray]:
    t = (1 + 5**0.5) / 2
    V = [
        [-1, t, 0],
        [1, t, 0],
        [-1, -t, 0],
        [1, -t, 0],
        [0, -1, t],
        [0, 1, t],
        [0, -1, -t],
        [0, 1, -t],
        [t, 0, -1],
        [t, 0, 1],
        [-t, 0, -1],
        [-t, 0, 1],
    ]
    F = [
        [0, 11, 5],
        [0, 5, 1],
        [0, 1, 7],
        [0, 7, 10],
        [0, 10, 11],
        [1, 5, 9],
        [5, 11, 4],
        [11, 10, 2],
        [10, 7, 6],
        [7, 1, 8],
        [3, 9, 4],
        [3, 4, 2],
        [3, 2, 6],
        [3, 6, 8],
        [3, 8, 9],
        [4, 9, 5],
        [2, 4, 11],
        [6, 2, 10],
        [8, 6, 7],
        [9, 8, 1],
    ]
    verts = [np.asarray(v, dtype=float) / np.linalg.norm(v) for v in V]
    for _ in range(level):
        cache: dict[tuple[int, int], int] = {}

        def mid(a: int, b: int, cache: dict[tuple[int, int], int] = cache) -> int:
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]

        F2 = []
        for a, b, c in F:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            F2 += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        F = F2
    return np.asarray(verts), np.asarray(F, dtype=np.int64)


SEQ_FRAMES = 5


def seq_positions() -> tuple[np.ndarray, np.ndarray]:
    V, F = icosphere(1)
    X = np.stack([V * (1 + 0.1 * t) + [0.4 * t, 0.1 * t * t, 0.0] for t in range(SEQ_FRAMES)])
    return X, F


def obj_text(V: np.ndarray, F: np.ndarray) -> list[str]:
    lines = ["# smear fuzz frame", "o sphere"]
    lines += [f"v {x:.6f} {y:.6f} {z:.6f}" for x, y, z in V]
    lines += [f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F]
    return lines


def obj_mutation(rng: np.random.Generator, i: int) -> tuple[str, str, Callable[[Path], None]]:
    ops = (
        "idx_overflow idx_n1 idx_zero idx_neg_oob idx_neg_ok v_token f_token v_nan v_inf "
        "v_1e400 v_missing v_extra f_two f_slashes f_slash_oob empty garbage v_count "
        "f_differ long_line utf16 crlf mtllib one_frame quads hex v_huge_finite"
    ).split()
    op = ops[i % len(ops)]
    X, F = seq_positions()
    n = X.shape[1]
    frame = int(rng.integers(SEQ_FRAMES))
    line_f = int(rng.integers(len(F)))
    line_v = int(rng.integers(n))
    exp = REJECT
    frames_text = [obj_text(X[t], F) for t in range(SEQ_FRAMES)]
    L = frames_text[frame]
    vline, fline = 2 + line_v, 2 + n + line_f
    raw: dict[int, bytes] = {}
    count = SEQ_FRAMES
    if op == "idx_overflow":
        L[fline] = "f 1 2 99999999999999999999"
    elif op == "idx_n1":
        L[fline] = f"f 1 2 {n + 1}"
    elif op == "idx_zero":
        L[fline] = "f 0 1 2"
    elif op == "idx_neg_oob":
        L[fline] = f"f -1 -2 -{n + 7}"
    elif op == "idx_neg_ok":
        for t in range(SEQ_FRAMES):  # relative indices, in every frame: legal OBJ
            a, b, c = F[0]
            frames_text[t][2 + n] = f"f {a - n} {b - n} {c - n}"
        exp = ACCEPT
    elif op == "v_token":
        L[vline] = "v 1.0 abc 0.0"
    elif op == "f_token":
        L[fline] = "f 1 x 3"
    elif op == "v_nan":
        L[vline] = "v nan 0 0"
    elif op == "v_inf":
        L[vline] = "v 0 -inf 0"
    elif op == "v_1e400":
        L[vline] = "v 1e400 0 0"
    elif op == "v_missing":
        L[vline] = "v 1.0 2.0"
    elif op == "v_extra":
        for t in range(SEQ_FRAMES):
            frames_text[t] = [s + " 1.0" if s.startswith("v ") else s for s in frames_text[t]]
        exp = ACCEPT  # the optional w
    elif op == "f_two":
        L[fline] = "f 1 2"
        exp = ANY
    elif op == "f_slashes":
        for t in range(SEQ_FRAMES):
            T_ = frames_text[t]
            T_.insert(2, "vt 0.5 0.5")
            T_.insert(2, "vn 0 0 1")
            frames_text[t] = [
                " ".join(["f"] + [f"{x}/1/1" for x in s.split()[1:]]) if s.startswith("f ") else s
                for s in T_
            ]
        exp = ACCEPT
    elif op == "f_slash_oob":
        L[fline] = "f 1/999 2/999 3/999"
        exp = ANY
    elif op == "empty":
        raw[frame] = b""
    elif op == "garbage":
        raw[frame] = rng.bytes(int(rng.integers(10, 3000)))
    elif op == "v_count":
        del L[vline]
        L[:] = [s for s in L if not s.startswith("f ")] + [
            f"f {a + 1} {b + 1} {c + 1}" for a, b, c in F if max(a, b, c) < n - 1
        ]
    elif op == "f_differ":
        a, b, c = F[line_f]
        L[fline] = f"f {a + 1} {c + 1} {b + 1}"
    elif op == "long_line":
        L.insert(3, "# " + "x" * 1_000_000)
        exp = ACCEPT
    elif op == "utf16":
        raw[frame] = "\n".join(L).encode("utf-16")
    elif op == "crlf":
        raw[frame] = "\r\n".join(L).encode() + b"\r\n"
        exp = ACCEPT
    elif op == "mtllib":
        for t in range(SEQ_FRAMES):
            frames_text[t][1:1] = ["mtllib ../../../../../../etc/passwd", "usemtl root"]
        exp = ANY
    elif op == "one_frame":
        count = 1
    elif op == "quads":
        for t in range(SEQ_FRAMES):
            frames_text[t] = [s for s in frames_text[t] if not s.startswith("f ")] + [
                f"f {a + 1} {b + 1} {c + 1} {d + 1}"
                for a, b, c, d in [(0, 1, 2, 3), (4, 5, 6, 7), (8, 9, 10, 11)]
            ]
        exp = ANY
    elif op == "hex":
        L[vline] = "v 0x10 0 0"
        exp = ANY
    elif op == "v_huge_finite":
        L[vline] = "v 1e300 0 0"
        exp = ANY

    if op in (
        "idx_overflow",
        "idx_n1",
        "idx_zero",
        "idx_neg_oob",
        "f_token",
        "f_two",
        "f_slash_oob",
    ):
        # the same face line in every frame: the parser itself must catch it (one bad frame
        # could also be caught as a topology change)
        for t in range(SEQ_FRAMES):
            frames_text[t][fline] = L[fline]

    def write(d: Path) -> None:
        d.mkdir(parents=True, exist_ok=True)
        for t in range(count):
            p = d / f"frame_{t:03d}.obj"
            if t in raw:
                p.write_bytes(raw[t])
            else:
                p.write_text("\n".join(frames_text[t]) + "\n")

    desc = f"{op} in frame {frame}: " + (
        f"{L[fline][:40]!r}"
        if op.startswith(("idx", "f_"))
        else f"{L[vline][:40]!r}"
        if op.startswith("v_") and vline < len(L)
        else ""
    )
    return desc, exp, write


def _ply_header(fmt: str, n: int, m: int, vprops: list[str], flist: str, extra: str = "") -> str:
    h = ["ply", f"format {fmt} 1.0", "comment smear fuzz", f"element vertex {n}"]
    h += [f"property {p}" for p in vprops]
    h += [f"element face {m}", f"property list {flist} vertex_indices"]
    if extra:
        h.append(extra)
    h.append("end_header")
    return "\n".join(h) + "\n"


def ply_frame_bytes(V: np.ndarray, F: np.ndarray, binary: bool, mutate: dict[str, Any]) -> bytes:
    F = mutate.get("F", F)
    V = mutate.get("V", V)
    n, m = len(V), len(F)
    vtype = mutate.get("vtype", "float")
    vprops = mutate.get("vprops", [f"{vtype} x", f"{vtype} y", f"{vtype} z"])
    flist = mutate.get("flist", "uchar int")
    fmt = mutate.get("format", "binary_little_endian" if binary else "ascii")
    header = _ply_header(
        fmt, mutate.get("n", n), mutate.get("m", m), vprops, flist, mutate.get("extra", "")
    )
    if "header" in mutate:
        header = mutate["header"](header)
    if binary:
        write_vtype = mutate.get("data_vtype", vtype)
        vdt = {"float": "<f4", "double": "<f8"}[write_vtype]
        body = np.asarray(V, dtype=vdt).tobytes()
        cdt, idt = {
            "uchar int": ("<u1", "<i4"),
            "uchar uint": ("<u1", "<u4"),
            "int int": ("<i4", "<i4"),
        }.get(flist, ("<u1", "<i4"))
        counts = mutate.get("counts")
        parts = []
        for k, f in enumerate(F):
            c = len(f) if counts is None else counts[k]
            parts.append(np.array([c], dtype=cdt).tobytes() + np.asarray(f, dtype=idt).tobytes())
        body += b"".join(parts)
        data = header.encode() + body
    else:
        lines = mutate.get("vlines") or [" ".join(f"{x:.6f}" for x in v) for v in V]
        lines = list(lines)
        flines = [" ".join([str(len(f))] + [str(int(x)) for x in f]) for f in F]
        for k, s in mutate.get("vline_edit", {}).items():
            lines[k] = s
        for k, s in mutate.get("fline_edit", {}).items():
            flines[k] = s
        data = (header + "\n".join(lines + flines) + "\n").encode()
    if "cut" in mutate:
        data = data[: mutate["cut"](len(data), len(header))]
    if "bytes" in mutate:
        data = mutate["bytes"]
    return data


def ply_mutation(rng: np.random.Generator, i: int) -> tuple[str, str, Callable[[Path], None]]:
    ops = (
        "n_plus n_minus m_plus truncate idx_n idx_neg idx_uint_max count0 count2 count255 "
        "quads_all double_as_float big_endian ascii_nan ascii_inf ascii_token ascii_1e400 "
        "ascii_idx_overflow no_end_header bad_format bad_magic no_z vertex_index_name "
        "n_huge m_huge extra_element extra_props empty garbage one_frame trailing "
        "nonfinite_binary comments"
    ).split()
    op = ops[i % len(ops)]
    binary = bool(rng.random() < 0.6)
    if op.startswith("ascii_"):
        binary = False
    if op in (
        "double_as_float",
        "big_endian",
        "idx_uint_max",
        "truncate",
        "nonfinite_binary",
        "count255",
    ):
        binary = True
    X, F = seq_positions()
    n, m = X.shape[1], len(F)
    frame = int(rng.integers(SEQ_FRAMES))
    k_face = int(rng.integers(m))
    k_vert = int(rng.integers(n))
    mut: dict[str, Any] = {}
    everywhere: dict[str, Any] = {}
    exp = REJECT
    count = SEQ_FRAMES
    frac = float(rng.uniform(0.1, 0.97))
    if op == "n_plus":
        mut["n"] = n + 1
    elif op == "n_minus":
        mut["n"] = n - 1
    elif op == "m_plus":
        mut["m"] = m + 1
    elif op == "truncate":
        mut["cut"] = lambda total, hlen: hlen + int((total - hlen) * frac)
    elif op in ("idx_n", "idx_neg"):
        F2 = F.copy()
        F2[k_face, 1] = n if op == "idx_n" else -1
        mut["F"] = F2
    elif op == "idx_uint_max":
        F2 = F.astype(np.uint32)
        F2[k_face, 2] = 2**32 - 1
        mut["F"], mut["flist"] = F2, "uchar uint"
    elif op == "count0":
        F2 = [list(f) for f in F]
        F2[k_face] = []
        mut["F"] = F2
    elif op == "count2":
        F2 = [list(f) for f in F]
        F2[k_face] = F2[k_face][:2]
        mut["F"] = F2
    elif op == "count255":
        mut["counts"] = [3] * m
        mut["counts"][k_face] = 255
    elif op == "quads_all":
        quads = [[*F[j].tolist(), int(F[j + 1][2])] for j in range(0, m - 1, 2)]
        everywhere["F"] = quads
        exp = ANY
    elif op == "double_as_float":
        mut["vtype"], mut["data_vtype"] = "double", "float"
    elif op == "big_endian":
        mut["format"] = "binary_big_endian"
        exp = ANY  # the bytes decode to garbage: finite or not
    elif op == "ascii_nan":
        mut["vline_edit"] = {k_vert: "nan 0 0"}
    elif op == "ascii_inf":
        mut["vline_edit"] = {k_vert: "0 inf 0"}
    elif op == "ascii_token":
        mut["vline_edit"] = {k_vert: "0.5 abc 0"}
    elif op == "ascii_1e400":
        mut["vline_edit"] = {k_vert: "1e400 0 0"}
    elif op == "ascii_idx_overflow":
        mut["fline_edit"] = {k_face: "3 0 1 99999999999999999999"}
    elif op == "no_end_header":
        mut["header"] = lambda h: h.replace("end_header\n", "")
    elif op == "bad_format":
        mut["header"] = lambda h: h.replace("format binary_little_endian", "format binary_x")
        mut["header"] = lambda h: re.sub(r"format \S+", "format binary_middle_endian", h)
    elif op == "bad_magic":
        mut["header"] = lambda h: "plx" + h[3:]
    elif op == "no_z":
        mut["vprops"] = ["float x", "float y"]
        mut["V"] = X[frame][:, :2]
    elif op == "vertex_index_name":
        everywhere["header"] = lambda h: h.replace("vertex_indices", "vertex_index")
        exp = ACCEPT
    elif op == "n_huge":
        mut["n"] = 10**12
    elif op == "m_huge":
        mut["m"] = 4 * 10**9
    elif op == "extra_element":
        everywhere["extra"] = "element edge 0\nproperty int vertex1\nproperty int vertex2"
        exp = ACCEPT
    elif op == "extra_props":
        everywhere["vprops"] = ["float x", "float y", "float z", "float nx"]
        everywhere["V"] = "with_nx"
        exp = ACCEPT
    elif op == "empty":
        mut["bytes"] = b""
    elif op == "garbage":
        mut["bytes"] = b"ply\n" + rng.bytes(int(rng.integers(10, 2000)))
    elif op == "one_frame":
        count = 1
    elif op == "trailing":
        mut["cut"] = lambda total, hlen: total  # unchanged, then extra bytes appended below
        everywhere["trailing"] = True
        exp = ANY
    elif op == "nonfinite_binary":
        V2 = X[frame].copy()
        V2[k_vert, int(rng.integers(3))] = _pick(rng, [NAN, INF, -INF])
        mut["V"] = V2
    elif op == "comments":
        everywhere["header"] = lambda h: h.replace(
            "comment smear fuzz", "comment a\ncomment b\nobj_info generated"
        )
        exp = ACCEPT

    if op in ("idx_n", "idx_neg", "idx_uint_max", "count0", "count2", "ascii_idx_overflow"):
        everywhere.update(mut)  # the same bad face in every frame (see obj_mutation)
        mut = {}

    def write(d: Path) -> None:
        d.mkdir(parents=True, exist_ok=True)
        for t in range(count):
            mm = dict(everywhere)
            if t == frame:
                mm.update(mut)
            if isinstance(mm.get("V"), str):
                mm["V"] = np.concatenate([X[t], np.ones((n, 1))], axis=1)
            data = ply_frame_bytes(X[t], F, binary, mm)
            if mm.get("trailing"):
                data += b"\n\x00trailing bytes\n"
            (d / f"frame_{t:03d}.ply").write_bytes(data)

    return f"[{'binary' if binary else 'ascii'}] {op} in frame {frame}", exp, write


def seq_case(kind: str, i: int) -> Case:
    rng = _rng(kind, i)
    desc, expect, write_frames = (obj_mutation if kind == "obj" else ply_mutation)(rng, i)

    def write(case_dir: Path) -> dict[str, str]:
        d = case_dir / "in" / "seq"
        write_frames(d)
        return {"in": str(d)}

    cmds = [
        Command(["info", "{in}"], expect=expect),
        Command(
            "bake {in} --out {out}".split() + (["--ascii"] if i % 4 == 1 else []),
            expect=expect,
            produces="bake",
        ),
    ]
    if i % 3 == 0:
        cmds.append(
            Command(
                ["render", "{out}", "--out", "{out2}", "--frames", "0:2", *TINY_RENDER],
                produces="render",
                out="out2",
                names=("{out}",),
                after_ok=True,
            )
        )
    op = desc.split("] ")[-1].split(" in frame")[0].split(":")[0]
    return Case(
        f"{kind}-{i:03d}-{_slug(op)}", kind, i, desc, expect, write, cmds, preexisting=i % 2 == 1
    )


# --------------------------------------------------------------------------------------
# bake folders (render input)
# --------------------------------------------------------------------------------------


def bakedir_mutation(rng: np.random.Generator, i: int) -> tuple[str, str, Callable[[Path], None]]:
    ops = (
        "faces_oob faces_neg faces_huge pos_nan pos_inf pos_scale_1e30 pos_shape pos_2d "
        "zero_frames weights_shape weights_nan beta_missing npz_truncated npz_not_zip "
        "manifest_bad_json manifest_list manifest_source_missing manifest_no fps_nan "
        "fps_zero faces_float faces_missing manifest_frames_bad pos_scale_1e-30 "
        "single_vertex"
    ).split()
    op = ops[i % len(ops)]
    flag = _pick(rng, [[], ["--weights"], ["--beta"], ["--camera", "follow"]])
    exp = REJECT
    edits: dict[str, Any] = {}

    def arrays_edit(a: dict[str, np.ndarray]) -> None:
        n = a["positions"].shape[1]
        if op == "faces_oob":
            a["faces"] = a["faces"].copy()
            a["faces"][int(rng.integers(len(a["faces"]))), 0] = n
        elif op == "faces_neg":
            a["faces"] = a["faces"].copy()
            a["faces"][0, 1] = -1
        elif op == "faces_huge":
            a["faces"] = a["faces"].copy()
            a["faces"][0, 2] = 2**40
        elif op in ("pos_nan", "pos_inf"):
            a["positions"] = a["positions"].copy()
            a["positions"][0, int(rng.integers(n)), 1] = NAN if op == "pos_nan" else INF
        elif op == "pos_scale_1e30":
            a["positions"] = a["positions"] * 1e30
        elif op == "pos_scale_1e-30":
            a["positions"] = a["positions"] * 1e-30
        elif op == "pos_shape":
            a["positions"] = a["positions"][..., :2]
        elif op == "pos_2d":
            a["positions"] = a["positions"][0]
        elif op == "zero_frames":
            a["positions"] = a["positions"][:0]
        elif op == "weights_shape":
            a["weights"] = a["weights"][:, :-3]
            a["beta"] = a["beta"][:, :-3]
        elif op == "weights_nan":
            a["weights"] = a["weights"].copy()
            a["weights"][0, 0] = NAN
            a["beta"] = a["beta"].copy()
            a["beta"][0, 0] = NAN
        elif op == "beta_missing":
            del a["beta"]
            del a["weights"]
        elif op == "fps_nan":
            a["fps"] = np.float64(NAN)
        elif op == "fps_zero":
            a["fps"] = np.float64(0.0)
        elif op == "faces_float":
            a["faces"] = a["faces"].astype(np.float64) + 0.5
        elif op == "faces_missing":
            del a["faces"]
        elif op == "single_vertex":
            a["positions"] = a["positions"][:, :1]
            a["faces"] = np.zeros((1, 3), dtype=np.int64)

    if op == "beta_missing":
        flag = ["--beta"]
    if op == "single_vertex":
        exp = ANY  # one degenerate triangle: legal, if pointless
    if op in ("weights_shape", "weights_nan") and flag not in (["--weights"], ["--beta"]):
        flag = ["--weights"]
    if op in ("pos_scale_1e30", "pos_scale_1e-30"):
        exp = ANY  # refuse, or warn and render
    if op in ("fps_nan", "fps_zero"):
        exp = ANY if "--no-video" in TINY_RENDER else REJECT
    if op == "manifest_no":
        exp = ANY
    if op == "manifest_source_missing":
        flag = ["--original"]
    if op == "manifest_list":
        exp = ANY
    if op == "manifest_frames_bad":
        flag, exp = ["--original"], REJECT
    edits["arrays"] = arrays_edit

    def write(bake_dir: Path) -> None:
        npz = bake_dir / "smear.npz"
        man = bake_dir / "manifest.json"
        if op == "npz_truncated":
            data = npz.read_bytes()
            npz.write_bytes(data[: int(len(data) * float(rng.uniform(0.1, 0.9)))])
        elif op == "npz_not_zip":
            npz.write_bytes(b"not a zip at all")
        elif op == "manifest_bad_json":
            man.write_text(man.read_text()[:-20])
        elif op == "manifest_list":
            man.write_text("[1, 2, 3]")
        elif op == "manifest_source_missing":
            m = json.loads(man.read_text())
            m["input"]["source"] = str(bake_dir / "gone.glb")
            man.write_text(json.dumps(m))
        elif op == "manifest_frames_bad":
            m = json.loads(man.read_text())
            m.setdefault("options", {})["frames"] = 12
            man.write_text(json.dumps(m))
        elif op == "manifest_no":
            man.unlink()
        else:
            with np.load(npz, allow_pickle=False) as z:
                a = {k: z[k] for k in z.files}
            arrays_edit(a)
            with open(npz, "wb") as fh:
                np.savez(fh, **a)

    return f"{op} {' '.join(flag)}".strip(), exp, write


def bakedir_case(i: int) -> Case:
    rng = _rng("bakedir", i)
    desc, expect, edit = bakedir_mutation(rng, i)
    flags = desc.split(" ")[1:]

    def write(case_dir: Path) -> dict[str, str]:
        import shutil

        template = Path(os.environ["SMEAR_FUZZ_TEMPLATES"]) / "bake"
        d = case_dir / "in" / "bake"
        shutil.copytree(template, d)
        edit(d)
        return {"in": str(d)}

    cmds = [
        Command(
            ["render", "{in}", "--out", "{out}", "--frames", "0:2", *TINY_RENDER, *flags],
            expect=expect,
            produces="render",
        ),
    ]
    return Case(
        f"bakedir-{i:03d}-{_slug(desc)}",
        "bakedir",
        i,
        desc,
        expect,
        write,
        cmds,
        preexisting=i % 2 == 1,
    )


# --------------------------------------------------------------------------------------
# TOML: schemas, hostile values, mutations
# --------------------------------------------------------------------------------------


@dataclass(frozen=True)
class Key:
    """What a config key accepts: ``type`` int, float, bool, enum, str, path, color, frames,
    ilist (list of ints), table; ``lo``/``hi`` inclusive bounds (``lo_open``: lo excluded)."""

    type: str
    lo: float | None = None
    hi: float | None = None
    lo_open: bool = False
    choices: tuple[str, ...] = ()
    sweep: bool = False  # a list is a sweep (run-config styles)


def _k_int(lo: float | None = None, hi: float | None = None) -> Key:
    return Key("int", lo, hi)


def _k_float(lo: float | None = None, hi: float | None = None, lo_open: bool = False) -> Key:
    return Key("float", lo, hi, lo_open)


BOOL = Key("bool")

WEIGHTS_SCHEMA: dict[str, Key] = {
    "smoothing": _k_int(0),
    "velocity": Key("enum", choices=("central", "forward")),
    "bone_axis": BOOL,
    "collinearity": BOOL,
    "use_skeleton": BOOL,
    "per_part": BOOL,
    "method": Key("enum", choices=("secant", "naive")),
}
OP_SCHEMA: dict[str, dict[str, Key]] = {
    "identity": {},
    "scale": {"length": _k_float()},
    "lengths": {"past": _k_float(), "future": _k_float()},
    "clamp": {"keep": Key("enum", choices=("past", "future"))},
    "speed": {"alpha": _k_float(), "normalize": BOOL},
    "noise": {"scale": _k_float(), "weight": _k_float(), "seed": _k_int(0)},
    "painted": {"file": Key("path"), "attribute": Key("str"), "column": _k_int(0)},
    "stepped": {"every": _k_int(1), "offset": _k_int()},
    "custom": {"function": Key("str"), "params": Key("table")},
}
SCENE_SCHEMA: dict[str, dict[str, Key]] = {
    "camera": {
        "path": Key("enum", choices=("fixed", "follow", "orbit")),
        "azimuth": _k_float(),
        "elevation": _k_float(),
        "fov": Key("float", 0, 180, lo_open=True),
        "margin": Key("float", 0, None, lo_open=True),
        "up": Key("enum", choices=("y", "z")),
    },
    "light": {
        **{
            f"{w}_{p}": _k_float(0) if p in ("intensity", "size") else _k_float()
            for w in ("key", "fill", "rim")
            for p in ("intensity", "azimuth", "elevation", "size")
        },
        "env_intensity": _k_float(0),
        "environment": Key("enum", choices=("sky", "uniform")),
    },
    "ground": {
        "enabled": BOOL,
        "backdrop": Key("enum", choices=("sweep", "plane")),
        "color": Key("color"),
    },
    "material": {
        "mode": Key("enum", choices=("clay", "gltf", "weights", "beta")),
        "color": Key("color"),
        "colormap": Key("enum", choices=("gray", "diverging")),
        "unlit_weights": BOOL,
    },
    "render": {
        "width": _k_int(1, 16384),
        "height": _k_int(1, 16384),
        "spp": _k_int(1, 1 << 20),
        "seed": _k_int(0),
        "seed_policy": Key("enum", choices=("fixed", "frame")),
        "filter": Key("enum", choices=("box", "gaussian", "tent")),
        "sampler": Key(
            "enum", choices=("multijitter", "stratified", "ldsampler", "orthogonal", "independent")
        ),
        "max_depth": _k_int(1, 64),
        "background": Key("enum", choices=("environment", "transparent")),
        "denoise": BOOL,
        "aux_spp": _k_int(1, 1 << 16),
        "aux_prefilter": BOOL,
        "aux_clean": BOOL,
        "denoise_quality": Key("enum", choices=("high", "balanced", "fast")),
        "exposure": _k_float(-20, 20),
        "tone": Key("enum", choices=("filmic", "standard")),
    },
}
RUN_SCHEMA: dict[str, Any] = {
    "name": Key("str"),
    "seed": _k_int(0),
    "inputs": {
        "source": Key("source"),
        "frames": Key("frames"),
        "clip": Key("clip"),
        "fps": Key("float", 0, None, lo_open=True),
        "name": Key("str"),
    },
    "baselines": {"naive": BOOL, "ablations": BOOL},
    "swept": {
        "frames": Key("ilist", 0, 3),
        "grid_res": _k_int(1),
        "steps": _k_int(1),
        "method": Key("enum", choices=("sdf", "igl")),
    },
    "metrics": {"intersections": BOOL, "every": _k_int(1), "enabled": BOOL},
    "render": {
        "frames": Key("ilist", 0, 3),
        "width": _k_int(1, 16384),
        "height": _k_int(1, 16384),
        "spp": _k_int(1, 1 << 20),
        "enabled": BOOL,
        "weights": BOOL,
    },
}

_DATE = _dt.date(1979, 5, 27)


def _in_range(key: Key, v: float) -> bool:
    if not math.isfinite(v):
        return False
    if key.lo is not None and (v < key.lo or (key.lo_open and v == key.lo)):
        return False
    return not (key.hi is not None and v > key.hi)


def hostile(rng: np.random.Generator, key: Key) -> tuple[Any, str]:
    """A value for ``key`` and whether a validator must refuse it (REJECT) or may take it."""
    t = key.type
    if t == "int":
        v = _pick(
            rng,
            [
                True,
                False,
                2.0,
                2.5,
                "2",
                -1,
                0,
                100_000_000,
                2**63 - 1,
                NAN,
                INF,
                [],
                [1, 2],
                Inline(),
                _DATE,
                1e300,
            ],
        )
        if isinstance(v, bool) or isinstance(v, str | Inline | _dt.date):
            return v, REJECT
        if isinstance(v, list):
            if key.sweep and v:
                return v, ANY
            return v, REJECT
        if isinstance(v, float) and (not math.isfinite(v) or v != int(v)):
            return v, REJECT
        ok = _in_range(key, float(v))
        if isinstance(v, float):
            return v, ANY if ok else REJECT  # an integral float: may be accepted
        return v, ANY if ok else REJECT
    if t == "float":
        v = _pick(
            rng,
            [
                True,
                "1.0",
                NAN,
                INF,
                -INF,
                1e308,
                -1e308,
                0.0,
                -1.0,
                1e-320,
                7,
                [],
                _DATE,
                [0.5, 1.0],
            ],
        )
        if isinstance(v, bool | str | _dt.date):
            return v, REJECT
        if isinstance(v, list):
            return v, ANY if key.sweep and v else REJECT
        return v, ANY if _in_range(key, float(v)) else REJECT
    if t == "bool":
        v = _pick(rng, ["no", "yes", "true", "false", 0, 1, 2.0, "", NAN, [], Inline(), [True]])
        if key.sweep and v == [True]:
            return v, ANY
        return v, REJECT
    if t == "enum":
        v = _pick(
            rng,
            [
                "",
                "X",
                key.choices[0].upper(),
                1,
                True,
                [],
                "../../etc/passwd",
                key.choices[-1] + " ",
            ],
        )
        return v, REJECT
    if t == "color":
        v = _pick(
            rng,
            [
                [1, 2],
                [NAN, 0, 0],
                [-1, 0, 0],
                "red",
                [0.5, 0.5, 0.5, 0.5],
                [2, 0, 0],
                [True, 0, 0],
                [],
            ],
        )
        return v, REJECT
    if t == "frames":
        v = _pick(
            rng, [5, "a:b", "100:120", "3:3", "0:1", "-1:", ":", "0:2", "0:4:2", True, "2:1", ""]
        )
        if v in ("0:2", ":"):
            return v, ACCEPT
        return v, REJECT
    if t == "clip":
        return _pick(rng, ["Run", 0, -1, True, 1.5]), REJECT  # built-ins have no clips
    if t == "source":
        v = _pick(
            rng,
            [
                "builtin:nope",
                "missing.glb",
                "",
                5,
                "builtin:",
                "/etc/passwd",
                "builtin:capsule_translate",
            ],
        )
        return v, ACCEPT if v == "builtin:capsule_translate" else REJECT
    if t == "ilist":
        v = _pick(rng, [[], [999], [-1], [1.5], ["1"], [True], 1, [1, 1], [0, 3]])
        if v in ([1, 1], [0, 3]):
            return v, ANY
        return v, REJECT
    if t == "path":
        v = _pick(rng, ["nope.npy", "", 5, "/etc/passwd", "paint.csv"])
        return v, REJECT
    if t == "table":
        v = _pick(rng, ["x", 1, [1], Inline(unknown_param=1)])
        return v, REJECT
    # free strings
    v = _pick(rng, [1, True, [], "", "x" * 5000, "../../../../tmp/escape", "名前", "a\tb"])
    if isinstance(v, int | list) or v == "":
        return v, ANY
    return v, ANY


def _leaves(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[tuple[Any, ...], Any]]:
    out: list[tuple[tuple[Any, ...], Any]] = []
    if isinstance(doc, dict):
        for k, v in doc.items():
            if isinstance(v, dict | list) and not isinstance(v, Inline):
                out += _leaves(v, (*path, k))
            else:
                out.append(((*path, k), v))
    elif isinstance(doc, list):
        if doc and all(isinstance(x, dict) for x in doc):
            for i, v in enumerate(doc):
                out += _leaves(v, (*path, i))
        else:
            out.append((path, doc))
    return out


def _get(doc: Any, path: tuple[Any, ...]) -> Any:
    for k in path:
        doc = doc[k]
    return doc


def _set(doc: Any, path: tuple[Any, ...], value: Any) -> None:
    _get(doc, path[:-1])[path[-1]] = value


def _tables(doc: Any, path: tuple[Any, ...] = ()) -> list[tuple[Any, ...]]:
    out = [path] if isinstance(doc, dict) and not isinstance(doc, Inline) else []
    if isinstance(doc, dict):
        for k, v in doc.items():
            if isinstance(v, dict | list):
                out += _tables(v, (*path, k))
    elif isinstance(doc, list):
        for i, v in enumerate(doc):
            if isinstance(v, dict):
                out += _tables(v, (*path, i))
    return out


# ----------------------------------------------------------------- style files


def base_style() -> dict[str, Any]:
    return {
        "name": "fuzz-style",
        "weights": {
            "smoothing": 2,
            "velocity": "central",
            "bone_axis": True,
            "collinearity": True,
            "use_skeleton": True,
            "per_part": False,
            "method": "secant",
        },
        "ops": [
            {"op": "speed", "alpha": 1.0, "normalize": True},
            {"op": "noise", "scale": 0.15, "weight": 1.5, "seed": 0},
            {"op": "lengths", "past": 1.0, "future": 0.8},
            {"op": "painted", "file": "paint.npy"},
            {"op": "scale", "length": 1.2},
            {
                "op": "custom",
                "function": "plugin.py:pulse",
                "params": Inline(period=12.0, depth=0.5),
            },
            {"op": "clamp", "keep": "past"},
            {"op": "stepped", "every": 2, "offset": 0},
        ],
    }


PLUGIN_OK = """
import numpy as np


def pulse(beta, ctx, *, period=12.0, depth=0.5):
    t = np.arange(beta.shape[0])[:, None]
    return beta * (1.0 - depth + depth * np.cos(2 * np.pi * t / period) ** 2)
"""
PLUGINS_BAD = {
    "raises": "def pulse(beta, ctx, **kw):\n    raise RuntimeError('plug-in failed on purpose')\n",
    "returns_str": "def pulse(beta, ctx, **kw):\n    return 'not an array'\n",
    "returns_shape": "def pulse(beta, ctx, **kw):\n    return beta[:, :3]\n",
    "returns_nan": "def pulse(beta, ctx, **kw):\n    return beta * float('nan')\n",
    "returns_inf": "def pulse(beta, ctx, **kw):\n    return beta * 1e308 * 10\n",
    "returns_huge": "def pulse(beta, ctx, **kw):\n    return beta * 1e39\n",
    "sys_exit0": "import sys\n\ndef pulse(beta, ctx, **kw):\n    sys.exit(0)\n",
    "sys_exit3": "import sys\n\ndef pulse(beta, ctx, **kw):\n    sys.exit(3)\n",
    "import_error": "import no_such_module_xyz\n\ndef pulse(beta, ctx, **kw):\n    return beta\n",
    "syntax_error": "def pulse(beta, ctx, **kw)\n    return beta\n",
    "no_kwargs": "def pulse(beta, ctx):\n    return beta\n",
    "not_callable": "pulse = 5\n",
    "returns_none": "def pulse(beta, ctx, **kw):\n    return None\n",
    "returns_list": "def pulse(beta, ctx, **kw):\n    return beta.tolist()\n",
    "returns_int": "def pulse(beta, ctx, **kw):\n    return (beta * 0).astype(int)\n",
}


def _style_key_schema(path: tuple[Any, ...], doc: dict[str, Any]) -> Key | None:
    if path[:1] == ("weights",) and len(path) == 2:
        return WEIGHTS_SCHEMA.get(path[1])
    if path[:1] == ("ops",) and len(path) == 3:
        op = doc["ops"][path[1]].get("op")
        if path[2] == "op":
            return Key("enum", choices=tuple(OP_SCHEMA))
        return OP_SCHEMA.get(op, {}).get(path[2])
    if path == ("name",):
        return Key("str")
    return None


# the issue's listed cases first, then random ones
STYLE_FIXED: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    ("smoothing = 2.0", lambda d: d["weights"].__setitem__("smoothing", 2.0), ANY),
    ("smoothing = true", lambda d: d["weights"].__setitem__("smoothing", True), REJECT),
    ("smoothing = inf", lambda d: d["weights"].__setitem__("smoothing", INF), REJECT),
    ("smoothing = 100000000", lambda d: d["weights"].__setitem__("smoothing", 100_000_000), ANY),
    ("smoothing = 2.5", lambda d: d["weights"].__setitem__("smoothing", 2.5), REJECT),
    ("stepped every = 'x'", lambda d: d["ops"][7].__setitem__("every", "x"), REJECT),
    ("stepped every = nan", lambda d: d["ops"][7].__setitem__("every", NAN), REJECT),
    ("stepped every = inf", lambda d: d["ops"][7].__setitem__("every", INF), REJECT),
    ("stepped every = [2, 3]", lambda d: d["ops"][7].__setitem__("every", [2, 3]), REJECT),
    ("stepped every = 1000000000", lambda d: d["ops"][7].__setitem__("every", 10**9), ANY),
    ("bone_axis = 'no'", lambda d: d["weights"].__setitem__("bone_axis", "no"), REJECT),
    ("normalize = 'false'", lambda d: d["ops"][0].__setitem__("normalize", "false"), REJECT),
    ("noise seed = true", lambda d: d["ops"][1].__setitem__("seed", True), REJECT),
    (
        "scale length = 1e39 (float32 overflow in PLY)",
        lambda d: d["ops"][4].__setitem__("length", 1e39),
        ANY,
    ),
    ("lengths past = 1e308", lambda d: d["ops"][2].__setitem__("past", 1e308), ANY),
    ("ops = [] (identity)", lambda d: d.__setitem__("ops", []), ACCEPT),
    ("200 stepped ops", lambda d: d.__setitem__("ops", [dict(op="stepped", every=2)] * 200), ANY),
]


def style_case(i: int) -> Case:
    rng = _rng("style", i)
    doc = base_style()
    files: dict[str, bytes] = {}
    outside: dict[str, bytes] = {}
    raw_text: bytes | None = None
    n_fixed = len(STYLE_FIXED)
    plugin = PLUGIN_OK
    extra_cmd_args: list[str] = []
    if i < n_fixed:
        desc, fn, exp = STYLE_FIXED[i]
        fn(doc)
    elif i < n_fixed + len(PLUGINS_BAD):
        name = list(PLUGINS_BAD)[i - n_fixed]
        plugin = PLUGINS_BAD[name]
        desc = f"custom plug-in {name}"
        exp = ANY if name in ("returns_int", "returns_list") else REJECT
    else:
        op = _pick(
            rng,
            (
                "leaf leaf leaf leaf unknown_key delete table_scalar bad_toml not_utf8 empty "
                "plugin_path painted_data unknown_op op_missing dup_key"
            ).split(),
        )
        exp = ANY
        if op == "leaf":
            leaves = [(p, v) for p, v in _leaves(doc) if _style_key_schema(p, doc) is not None]
            path, old = leaves[int(rng.integers(len(leaves)))]
            key = _style_key_schema(path, doc)
            assert key is not None
            value, exp = hostile(rng, key)
            if path[-1] == "file" and value == "paint.csv":
                files["paint.csv"] = b"nope,nope\n1,2\n"
            _set(doc, path, value)
            desc = f"{'.'.join(map(str, path))} = {toml_value(value)[:40]} (was {old!r})"
        elif op == "unknown_key":
            tables = [p for p in _tables(doc) if not (len(p) >= 2 and p[-1] == "params")]
            t = tables[int(rng.integers(len(tables)))]
            _get(doc, t)["colour"] = 1
            desc, exp = f"unknown key 'colour' in {'.'.join(map(str, t)) or 'top'}", REJECT
        elif op == "delete":
            leaves = _leaves(doc)
            path, _ = leaves[int(rng.integers(len(leaves)))]
            del _get(doc, path[:-1])[path[-1]]
            exp = REJECT if path[-1] in ("op", "function", "file") else ANY
            desc = f"delete {'.'.join(map(str, path))}"
        elif op == "table_scalar":
            which = _pick(rng, ["weights", "ops", "ops0"])
            if which == "ops0":
                doc["ops"][0] = Inline()
                doc["ops"] = [5, *doc["ops"][1:]]
            else:
                doc[which] = 5
            desc, exp = f"{which} is a number", REJECT
        elif op == "bad_toml":
            text = toml_dumps(doc)
            cut = int(rng.integers(5, len(text) - 5))
            raw_text = (text[:cut] + _pick(rng, ["= =", "[[", '"', "]]x", ""])).encode()
            desc = f"TOML text cut at {cut} with junk"
        elif op == "not_utf8":
            raw_text = toml_dumps(doc).encode().replace(b"fuzz-style", b"fuzz-\xff\xfe")
            desc, exp = "non-UTF-8 bytes in a string", REJECT
        elif op == "empty":
            raw_text = b""
            desc, exp = "empty file (all defaults)", ACCEPT
        elif op == "plugin_path":
            which = _pick(
                rng,
                "dotdot absolute missing module_os no_colon module_missing subdir_ok".split(),
            )
            outside["plugin.py"] = PLUGIN_OK.encode()
            ref = {
                "dotdot": "../outside/plugin.py:pulse",
                "absolute": "{outside}/plugin.py:pulse",
                "missing": "nope.py:pulse",
                "module_os": "os:getcwd",
                "no_colon": "plugin.py",
                "module_missing": "no_such_module_xyz:f",
                "subdir_ok": "lib/plugin.py:pulse",
            }[which]
            if which == "subdir_ok":
                files["lib/plugin.py"] = PLUGIN_OK.encode()
            doc["ops"][5]["function"] = ref
            exp = ACCEPT if which == "subdir_ok" else REJECT
            desc = f"custom function {which}: {ref!r}"
        elif op == "painted_data":
            which = _pick(rng, "short nan 2d_nocol csv_text npy_pickle dotdot".split())
            desc = f"painted weights {which}"
            if which == "dotdot":
                outside["paint.npy"] = b""
                doc["ops"][3]["file"] = "../outside/paint.npy"
                extra_cmd_args.append("dotdot")
                exp = ANY
            else:
                extra_cmd_args.append(which)
                exp = REJECT
        elif op == "unknown_op":
            doc["ops"].insert(1, {"op": _pick(rng, ["blur", "SPEED", "", "custom "])})
            desc, exp = f"unknown op {doc['ops'][1]['op']!r}", REJECT
        elif op == "op_missing":
            del doc["ops"][int(rng.integers(len(doc["ops"])))]["op"]
            desc, exp = "an op without 'op'", REJECT
        else:
            raw_text = (toml_dumps(doc) + '\nname = "again"\n').encode()
            desc, exp = "duplicate key 'name'", REJECT

    painted_kind = extra_cmd_args[0] if extra_cmd_args else "ok"

    def write(case_dir: Path) -> dict[str, str]:
        from harness.procedural import load_builtin

        d = case_dir / "in"
        od = case_dir / "outside"
        d.mkdir(parents=True, exist_ok=True)
        od.mkdir(parents=True, exist_ok=True)
        n = load_builtin("capsule_bend", fps=24.0, n_frames=8).n_vertices
        paint = np.linspace(0.2, 1.0, n)
        if painted_kind == "short":
            paint = paint[:-5]
        elif painted_kind == "nan":
            paint = paint.copy()
            paint[3] = NAN
        elif painted_kind == "2d_nocol":
            paint = np.stack([paint, paint], axis=1)
        buf = io.BytesIO()
        np.save(buf, paint)
        (d / "paint.npy").write_bytes(buf.getvalue())
        if painted_kind == "csv_text":
            doc["ops"][3]["file"] = "paint.csv"
            (d / "paint.csv").write_text("weight\n0.5\nabc\n")
        if painted_kind == "npy_pickle":
            b2 = io.BytesIO()
            np.save(b2, np.array([None] * n, dtype=object), allow_pickle=True)
            (d / "paint.npy").write_bytes(b2.getvalue())
        (d / "plugin.py").write_text(plugin)
        for name, data in files.items():
            (d / name).parent.mkdir(parents=True, exist_ok=True)
            (d / name).write_bytes(data)
        for name, data in outside.items():
            if name == "paint.npy":
                data = buf.getvalue()
            (od / name).write_bytes(data)
        text = raw_text if raw_text is not None else toml_dumps(doc).encode()
        text = text.replace(b"{outside}", str(od).encode())
        p = d / "style.toml"
        p.write_bytes(text)
        return {"in": str(p), "indir": str(d)}

    frames = ["--frames", "0:6"] if i % 4 else []
    cmds = [
        Command(
            ["bake", "builtin:capsule_bend", "--style", "{in}", "--out", "{out}", *frames]
            + (["--ascii"] if i % 5 == 2 else []),
            expect=exp,
            produces="bake",
            names=("{indir}",),
        ),
    ]
    if i % 4 == 0:
        cmds.append(
            Command(
                ["render", "{out}", "--out", "{out2}", "--frames", "0:2", "--beta", *TINY_RENDER],
                produces="render",
                out="out2",
                names=("{out}",),
                after_ok=True,
            )
        )
    return Case(
        f"style-{i:03d}-{_slug(desc)}", "style", i, desc, exp, write, cmds, preexisting=i % 2 == 1
    )


# ----------------------------------------------------------------- scene files


def base_scene() -> dict[str, Any]:
    return {
        "camera": {
            "path": "fixed",
            "azimuth": 30.0,
            "elevation": 15.0,
            "fov": 35.0,
            "margin": 1.2,
            "up": "y",
        },
        "light": {
            "key_intensity": 3.0,
            "key_azimuth": -50.0,
            "key_elevation": 40.0,
            "key_size": 0.15,
            "fill_intensity": 0.5,
            "fill_azimuth": 70.0,
            "fill_elevation": 20.0,
            "fill_size": 0.3,
            "rim_intensity": 2.0,
            "rim_azimuth": 160.0,
            "rim_elevation": 35.0,
            "rim_size": 0.3,
            "env_intensity": 0.08,
            "environment": "sky",
        },
        "ground": {"enabled": True, "backdrop": "sweep", "color": [0.12, 0.12, 0.12]},
        "material": {
            "mode": "clay",
            "color": [0.8, 0.8, 0.8],
            "colormap": "gray",
            "unlit_weights": True,
        },
        "render": {
            "width": 16,
            "height": 16,
            "spp": 1,
            "seed": 0,
            "seed_policy": "fixed",
            "filter": "box",
            "sampler": "multijitter",
            "max_depth": 2,
            "background": "environment",
            "denoise": True,
            "aux_spp": 1,
            "aux_prefilter": False,
            "aux_clean": True,
            "denoise_quality": "fast",
            "exposure": 1.0,
            "tone": "filmic",
        },
    }


def scene_case(i: int) -> Case:
    rng = _rng("scene", i)
    doc = base_scene()
    raw_text: bytes | None = None
    op = (
        "leaf"
        if i % 6
        else _pick(rng, "unknown_section unknown_key section_scalar bad_toml empty dup".split())
    )
    if op == "leaf":
        leaves = [(p, v) for p, v in _leaves(doc)]
        path, old = leaves[int(rng.integers(len(leaves)))]
        key = SCENE_SCHEMA[path[0]][path[1]]
        value, exp = hostile(rng, key)
        _set(doc, path, value)
        desc = f"[{path[0]}] {path[1]} = {toml_value(value)[:40]} (was {old!r})"
    elif op == "unknown_section":
        doc["lights"] = {"key_intensity": 1.0}
        desc, exp = "unknown section [lights]", REJECT
    elif op == "unknown_key":
        sec = _pick(rng, list(doc))
        doc[sec]["brightness"] = 1.0
        desc, exp = f"unknown key in [{sec}]", REJECT
    elif op == "section_scalar":
        sec = _pick(rng, list(doc))
        doc[sec] = 1
        desc, exp = f"[{sec}] is a number", REJECT
    elif op == "bad_toml":
        text = toml_dumps(doc)
        cut = int(rng.integers(5, len(text) - 5))
        raw_text = (text[:cut] + "\n[[render]]\n= 1").encode()
        desc, exp = f"invalid TOML (cut at {cut})", REJECT
    elif op == "empty":
        raw_text = b"# nothing\n"
        desc, exp = "empty scene (defaults)", ACCEPT
    else:
        raw_text = (toml_dumps(doc) + "\n[camera]\nfov = 10.0\n").encode()
        desc, exp = "[camera] defined twice", REJECT

    def write(case_dir: Path) -> dict[str, str]:
        d = case_dir / "in"
        d.mkdir(parents=True, exist_ok=True)
        p = d / "scene.toml"
        p.write_bytes(raw_text if raw_text is not None else toml_dumps(doc).encode())
        return {"in": str(p), "bake": str(Path(os.environ["SMEAR_FUZZ_TEMPLATES"]) / "bake")}

    extra = _pick(rng, [[], ["--weights"], ["--turntable", "2"], ["--material", "gltf"]])
    cmds = [
        Command(
            [
                "render",
                "{bake}",
                "--scene",
                "{in}",
                "--out",
                "{out}",
                "--frames",
                "0:2",
                *TINY_RENDER,
                *extra,
            ],
            expect=exp,
            produces="render",
        ),
    ]
    if "--material" in extra and exp == ACCEPT:
        cmds[0].expect = ANY
    return Case(
        f"scene-{i:03d}-{_slug(desc)}", "scene", i, desc, exp, write, cmds, preexisting=i % 2 == 1
    )


# ----------------------------------------------------------------- run configs


def base_run() -> dict[str, Any]:
    return {
        "name": "fuzz-run",
        "seed": 0,
        "inputs": [
            {"source": "builtin:capsule_bend", "frames": "0:4", "fps": 24.0, "name": "capsule"}
        ],
        "styles": [
            {"name": "ours"},
            {"name": "speed", "ops": [{"op": "speed", "alpha": [0.5, 1.0], "normalize": True}]},
            {"file": "style.toml"},
        ],
        "baselines": {"naive": True, "ablations": False, "swept": Inline(frames=[1], grid_res=16)},
        "metrics": {"intersections": False, "every": 1, "enabled": True},
        "render": {
            "frames": [1],
            "width": 16,
            "height": 16,
            "spp": 1,
            "enabled": False,
            "weights": False,
        },
    }


RUN_STYLE_FILE = (
    'name = "steps"\n\n[weights]\nsmoothing = 1\n\n[[ops]]\nop = "stepped"\nevery = 2\n'
)


def _run_key_schema(path: tuple[Any, ...], doc: dict[str, Any]) -> Key | None:
    if path in (("name",), ("seed",)):
        return RUN_SCHEMA[path[0]]
    if path[0] == "inputs" and len(path) == 3:
        return RUN_SCHEMA["inputs"].get(path[2])
    if path[0] == "baselines" and len(path) == 2:
        if path[1] == "swept":
            return None
        return RUN_SCHEMA["baselines"].get(path[1])
    if path[0] in ("metrics", "render") and len(path) == 2:
        return RUN_SCHEMA[path[0]].get(path[1])
    if path[0] == "styles" and len(path) >= 3:
        style = doc["styles"][path[1]]
        if path[2] == "weights" and len(path) == 4:
            k = WEIGHTS_SCHEMA.get(path[3])
            return None if k is None else Key(k.type, k.lo, k.hi, k.lo_open, k.choices, True)
        if path[2] == "ops" and len(path) == 5:
            op = style["ops"][path[3]].get("op")
            if path[4] == "op":
                return None
            k = OP_SCHEMA.get(op, {}).get(path[4])
            return None if k is None else Key(k.type, k.lo, k.hi, k.lo_open, k.choices, True)
        if path[2] == "name" and len(path) == 3:
            return Key("str")
    return None


def _set_swept(key: str, value: Any) -> Callable[[dict[str, Any]], None]:
    def f(d: dict[str, Any]) -> None:
        d["baselines"]["swept"][key] = value

    return f


RUN_FIXED: list[tuple[str, Callable[[dict[str, Any]], None], str]] = [
    ("inputs fps = 0", lambda d: d["inputs"][0].__setitem__("fps", 0), REJECT),
    ("inputs frames = 5 (an int)", lambda d: d["inputs"][0].__setitem__("frames", 5), REJECT),
    ("inputs clip on a builtin", lambda d: d["inputs"][0].__setitem__("clip", "Run"), REJECT),
    ("unknown builtin", lambda d: d["inputs"][0].__setitem__("source", "builtin:nope"), REJECT),
    ("render width = 0", lambda d: d["render"].update(width=0, enabled=True), REJECT),
    ("swept grid_res = 0", _set_swept("grid_res", 0), REJECT),
    ("swept grid_res = 1000000", _set_swept("grid_res", 1_000_000), ANY),
    ("swept frames = [999]", _set_swept("frames", [999]), REJECT),
    ("swept method = 'fast'", _set_swept("method", "fast"), REJECT),
    (
        "inputs frames past the end",
        lambda d: d["inputs"][0].__setitem__("frames", "100:120"),
        REJECT,
    ),
    (
        "speed alpha = [] (empty sweep)",
        lambda d: d["styles"][1]["ops"][0].__setitem__("alpha", []),
        REJECT,
    ),
    ("inputs fps = 1e7", lambda d: d["inputs"][0].update(fps=1e7, frames="0:4"), ANY),
    (
        "inputs fps = 1e7, all frames",
        lambda d: d["inputs"][0].update(fps=1e7) or d["inputs"][0].pop("frames"),
        ANY,
    ),
    (
        "weights smoothing = 100000000",
        lambda d: d["styles"][0].__setitem__("weights", {"smoothing": 100_000_000}),
        ANY,
    ),
    ("metrics every = true", lambda d: d["metrics"].__setitem__("every", True), REJECT),
    (
        "metrics intersections = 'no'",
        lambda d: d["metrics"].__setitem__("intersections", "no"),
        REJECT,
    ),
    (
        "render enabled with 1 frame (valid)",
        lambda d: d["render"].__setitem__("enabled", True),
        ACCEPT,
    ),
    ("inputs = []", lambda d: d.__setitem__("inputs", []), REJECT),
    ("seed = -1", lambda d: d.__setitem__("seed", -1), REJECT),
    ("style file missing", lambda d: d["styles"][2].__setitem__("file", "nope.toml"), REJECT),
    (
        "style file outside folder",
        lambda d: d["styles"][2].__setitem__("file", "../outside/style.toml"),
        ANY,
    ),
    ("swept iso = -1", _set_swept("iso", -1.0), REJECT),
    ("swept iso = nan", _set_swept("iso", float("nan")), REJECT),
    ("swept iso = 'big'", _set_swept("iso", "big"), REJECT),
]


def run_case(i: int) -> Case:
    rng = _rng("run", i)
    doc = base_run()
    raw_text: bytes | None = None
    style_text = RUN_STYLE_FILE
    n_fixed = len(RUN_FIXED)
    if i < n_fixed:
        desc, fn, exp = RUN_FIXED[i]
        fn(doc)
    else:
        op = _pick(
            rng,
            "leaf leaf leaf leaf leaf unknown_key bad_toml style_file_bad input_file empty".split(),
        )
        exp = ANY
        if op == "leaf":
            leaves = [(p, v) for p, v in _leaves(doc) if _run_key_schema(p, doc) is not None]
            path, old = leaves[int(rng.integers(len(leaves)))]
            key = _run_key_schema(path, doc)
            assert key is not None
            value, exp = hostile(rng, key)
            _set(doc, path, value)
            if path[0] == "render" and path[1] != "enabled":
                doc["render"]["enabled"] = True
            desc = f"{'.'.join(map(str, path))} = {toml_value(value)[:40]} (was {old!r})"
        elif op == "unknown_key":
            tables = [p for p in _tables(doc)]
            t = tables[int(rng.integers(len(tables)))]
            _get(doc, t)["threads"] = 4
            desc, exp = f"unknown key 'threads' in {'.'.join(map(str, t)) or 'top'}", REJECT
        elif op == "bad_toml":
            text = toml_dumps(doc)
            cut = int(rng.integers(5, len(text) - 5))
            raw_text = (text[:cut] + "\n[[inputs]\n").encode()
            desc, exp = f"invalid TOML (cut at {cut})", REJECT
        elif op == "style_file_bad":
            which = _pick(rng, "smoothing_true every_nan unknown not_toml".split())
            style_text = {
                "smoothing_true": "[weights]\nsmoothing = true\n",
                "every_nan": '[[ops]]\nop = "stepped"\nevery = nan\n',
                "unknown": "[weights]\nsmooth = 2\n",
                "not_toml": "[weights\n",
            }[which]
            desc, exp = f"style file {which}", REJECT
        elif op == "input_file":
            which = _pick(rng, ["broken_glb", "missing", "dir_empty"])
            doc["inputs"][0] = {
                "source": {
                    "broken_glb": "broken.glb",
                    "missing": "gone.obj",
                    "dir_empty": "emptydir",
                }[which]
            }
            desc, exp = f"input file {which}", REJECT
        else:
            raw_text = b""
            desc, exp = "empty config (no inputs)", REJECT

    def write(case_dir: Path) -> dict[str, str]:
        d = case_dir / "in"
        od = case_dir / "outside"
        d.mkdir(parents=True, exist_ok=True)
        od.mkdir(parents=True, exist_ok=True)
        (d / "style.toml").write_text(style_text)
        (od / "style.toml").write_text(RUN_STYLE_FILE)
        (d / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00")
        (d / "emptydir").mkdir()
        p = d / "run.toml"
        p.write_bytes(raw_text if raw_text is not None else toml_dumps(doc).encode())
        return {"in": str(p), "indir": str(d)}

    cmds = [
        Command(
            "run {in} --out {out} --workers 0".split(),
            expect=exp,
            produces="run",
            names=("{indir}",),
        ),
    ]
    return Case(
        f"run-{i:03d}-{_slug(desc)}", "run", i, desc, exp, write, cmds, preexisting=i % 2 == 1
    )


# --------------------------------------------------------------------------------------
# command-line options (a fixed list)
# --------------------------------------------------------------------------------------

_B = "builtin:capsule_bend"
_OPT: list[tuple[str, list[str], str, str, tuple[str, ...]]] = [
    # (name, args, expect, produces, names)
    ("bake fps 1e7", ["bake", _B, "--fps", "1e7", "--out", "{out}"], ANY, "bake", ("--fps", _B)),
    (
        "bake fps 1e-300",
        ["bake", _B, "--fps", "1e-300", "--out", "{out}"],
        ANY,
        "bake",
        ("--fps", _B),
    ),
    ("bake fps nan", ["bake", _B, "--fps", "nan", "--out", "{out}"], REJECT, "bake", ("--fps", _B)),
    ("bake fps inf", ["bake", _B, "--fps", "inf", "--out", "{out}"], REJECT, "bake", ("--fps", _B)),
    ("bake fps -24", ["bake", _B, "--fps", "-24", "--out", "{out}"], REJECT, "bake", ("--fps", _B)),
    ("bake fps 0", ["bake", _B, "--fps", "0", "--out", "{out}"], REJECT, "bake", ("--fps", _B)),
    (
        "bake smoothing 1e8",
        ["bake", _B, "--smoothing", "100000000", "--out", "{out}"],
        ANY,
        "bake",
        ("--smoothing", _B),
    ),
    (
        "bake frames 5:5",
        ["bake", _B, "--frames", "5:5", "--out", "{out}"],
        REJECT,
        "bake",
        ("--frames", "frame range", _B),
    ),
    (
        "bake frames 0:1",
        ["bake", _B, "--frames", "0:1", "--out", "{out}"],
        REJECT,
        "bake",
        ("--frames", "frame range", _B),
    ),
    (
        "bake frames -1:",
        ["bake", _B, "--frames", "-1:", "--out", "{out}"],
        REJECT,
        "bake",
        ("--frames", "frame range", _B),
    ),
    (
        "bake frames a:b",
        ["bake", _B, "--frames", "a:b", "--out", "{out}"],
        REJECT,
        "bake",
        ("--frames", "frame range", _B),
    ),
    (
        "bake frames 99:100",
        ["bake", _B, "--frames", "99:100", "--out", "{out}"],
        REJECT,
        "bake",
        ("--frames", "frame range", _B),
    ),
    (
        "bake frames -3: (valid)",
        ["bake", _B, "--frames", "-3:", "--out", "{out}"],
        ACCEPT,
        "bake",
        (),
    ),
    (
        "bake frames 99999999999999999999:",
        ["bake", _B, "--frames", "99999999999999999999:", "--out", "{out}"],
        REJECT,
        "bake",
        ("--frames", "frame range", _B),
    ),
    (
        "bake clip on builtin",
        ["bake", _B, "--clip", "5", "--out", "{out}"],
        REJECT,
        "bake",
        ("--clip", _B),
    ),
    (
        "bake gltf clip 99",
        "bake {gltf} --clip 99 --out {out}".split(),
        REJECT,
        "bake",
        ("--clip", "{gltf}"),
    ),
    (
        "bake gltf clip nope",
        "bake {gltf} --clip nope --out {out}".split(),
        REJECT,
        "bake",
        ("--clip", "{gltf}"),
    ),
    (
        "bake gltf clip ''",
        ["bake", "{gltf}", "--clip", "", "--out", "{out}"],
        ANY,
        "bake",
        ("--clip", "{gltf}"),
    ),
    (
        "bake gltf fps 1e7",
        "bake {gltf} --fps 1e7 --out {out}".split(),
        ANY,
        "bake",
        ("--fps", "{gltf}"),
    ),
    ("info gltf fps 1e7", "info {gltf} --fps 1e7".split(), ANY, "", ("--fps", "{gltf}")),
    ("info gltf fps 1e5 (valid)", "info {gltf} --fps 1e5".split(), ANY, "", ("--fps", "{gltf}")),
    (
        "bake out under a file",
        ["bake", _B, "--frames", "0:4", "--out", "{plainfile}/sub"],
        REJECT,
        "",
        ("{plainfile}",),
    ),
    (
        "bake out is a file",
        ["bake", _B, "--frames", "0:4", "--out", "{plainfile}"],
        REJECT,
        "",
        ("{plainfile}",),
    ),
    (
        "bake out under /proc",
        ["bake", _B, "--frames", "0:4", "--out", "/proc/smear-fuzz/out"],
        REJECT,
        "",
        ("/proc/smear-fuzz",),
    ),
    (
        "bake style missing",
        ["bake", _B, "--style", "{case}/nope.toml", "--out", "{out}"],
        REJECT,
        "bake",
        ("{case}/nope.toml",),
    ),
    (
        "render res 0",
        "render {bake} --out {out} --res 0 --frames 0:2 --no-video".split(),
        REJECT,
        "render",
        ("--res", "resolution", "{bake}"),
    ),
    (
        "render res -16",
        "render {bake} --out {out} --res -16 --frames 0:2 --no-video".split(),
        REJECT,
        "render",
        ("--res", "resolution", "{bake}"),
    ),
    (
        "render res 16x0",
        "render {bake} --out {out} --res 16x0 --frames 0:2 --no-video".split(),
        REJECT,
        "render",
        ("--res", "resolution", "{bake}"),
    ),
    (
        "render res 16x16x16",
        "render {bake} --out {out} --res 16x16x16 --no-video".split(),
        REJECT,
        "render",
        ("--res", "resolution"),
    ),
    (
        "render res 99999999",
        "render {bake} --out {out} --res 99999999 --no-video".split(),
        REJECT,
        "render",
        ("--res", "resolution", "{bake}"),
    ),
    (
        "render res 1x1",
        "render {bake} --out {out} --res 1x1 --spp 1 --frames 0:2 --no-video".split(),
        ANY,
        "render",
        ("--res", "{bake}"),
    ),
    (
        "render frames 5:2",
        ["render", "{bake}", "--out", "{out}", "--frames", "5:2", *TINY_RENDER],
        REJECT,
        "render",
        ("--frames", "{bake}"),
    ),
    (
        "render frames 100:",
        ["render", "{bake}", "--out", "{out}", "--frames", "100:", *TINY_RENDER],
        REJECT,
        "render",
        ("--frames", "{bake}"),
    ),
    (
        "render turntable 0",
        ["render", "{bake}", "--out", "{out}", "--turntable", "0", *TINY_RENDER],
        REJECT,
        "render",
        ("--turntable",),
    ),
    (
        "render turntable frame 9999",
        ["render", "{bake}", "--out", "{out}", "--turntable", "2", "--frame", "9999", *TINY_RENDER],
        REJECT,
        "render",
        ("--frame", "{bake}"),
    ),
    (
        "render turntable frame -1",
        ["render", "{bake}", "--out", "{out}", "--turntable", "2", "--frame", "-1", *TINY_RENDER],
        ANY,
        "render",
        ("--frame", "{bake}"),
    ),
    (
        "render variant nope",
        ["render", "{bake}", "--out", "{out}", "--variant", "nope", *TINY_RENDER],
        REJECT,
        "render",
        ("--variant", "nope"),
    ),
    (
        "render weights and beta",
        ["render", "{bake}", "--out", "{out}", "--weights", "--beta", *TINY_RENDER],
        REJECT,
        "render",
        ("--weights", "--beta"),
    ),
    (
        "render with video",
        "render {bake} --out {out} --frames 0:3 --quality draft --res 16 --spp 1".split(),
        ACCEPT,
        "render",
        (),
    ),
    (
        "render original",
        ["render", "{bake}", "--out", "{out}", "--original", "--frames", "0:2", *TINY_RENDER],
        ACCEPT,
        "render",
        (),
    ),
    (
        "compare out .bmp",
        "compare {bake} {bake} --out {case}/grid.bmp --res 16 --spp 1 --quality draft".split(),
        REJECT,
        "",
        ("grid.bmp", "--out"),
    ),
    (
        "compare labels mismatch",
        "compare {bake} {bake} --labels a --out {case}/grid.png --res 16 --spp 1".split(),
        REJECT,
        "",
        ("--labels", "labels"),
    ),
    (
        "compare frame 9999",
        (
            "compare {bake} --frame 9999 --out {case}/grid.png --res 16 --spp 1 --quality draft"
        ).split(),
        REJECT,
        "",
        ("--frame", "{bake}"),
    ),
    (
        "compare ok",
        [
            "compare",
            "{bake}",
            _B,
            "--out",
            "{case}/grid.png",
            "--res",
            "16",
            "--spp",
            "1",
            "--quality",
            "draft",
        ],
        ACCEPT,
        "",
        (),
    ),
    (
        "run scheduler not-an-address",
        "run {runcfg} --out {out} --scheduler not-an-address".split(),
        REJECT,
        "run",
        ("--scheduler", "not-an-address"),
    ),
    (
        "run scheduler tcp://",
        "run {runcfg} --out {out} --scheduler tcp://".split(),
        REJECT,
        "run",
        ("--scheduler", "tcp://"),
    ),
    (
        "run workers -1",
        "run {runcfg} --out {out} --workers -1".split(),
        REJECT,
        "run",
        ("--workers",),
    ),
    (
        "run input missing",
        "run {runcfg} --out {out} --workers 0 --input {case}/gone.glb".split(),
        REJECT,
        "run",
        ("{case}/gone.glb",),
    ),
    (
        "run input broken glb",
        "run {runcfg} --out {out} --workers 0 --input {brokenglb}".split(),
        REJECT,
        "run",
        ("{brokenglb}",),
    ),
    (
        "run config missing",
        "run {case}/nope.toml --out {out}".split(),
        REJECT,
        "run",
        ("{case}/nope.toml",),
    ),
    ("info nonexistent", ["info", "{case}/nothing.glb"], REJECT, "", ("{case}/nothing.glb",)),
    ("info unknown suffix", ["info", "{plainfile}"], REJECT, "", ("{plainfile}",)),
    ("info empty glob", ["info", "{case}/*.obj"], REJECT, "", ("{case}/*.obj",)),
]


def option_case(i: int) -> Case:
    name, args, exp, produces, names = _OPT[i]

    def write(case_dir: Path) -> dict[str, str]:
        d = case_dir / "in"
        d.mkdir(parents=True, exist_ok=True)
        g = base_gltf()
        p = g.write(d, case_dir / "outside")
        (case_dir / "plainfile.txt").write_text("a plain file\n")
        (d / "broken.glb").write_bytes(b"glTF\x02\x00\x00\x00\xff\x00\x00\x00")
        run = base_run()
        run["baselines"] = {"naive": False}
        run["styles"] = [{"name": "ours"}]
        (d / "run.toml").write_text(toml_dumps(run))
        templates = Path(os.environ["SMEAR_FUZZ_TEMPLATES"])
        return {
            "gltf": str(p),
            "plainfile": str(case_dir / "plainfile.txt"),
            "bake": str(templates / "bake"),
            "runcfg": str(d / "run.toml"),
            "brokenglb": str(d / "broken.glb"),
            "in": str(d),
        }

    cmd = Command(args, expect=exp, produces=produces, names=names or ("{in}",), usage_ok=True)
    return Case(
        f"option-{i:03d}-{_slug(name)}",
        "option",
        i,
        name,
        exp,
        write,
        [cmd],
        preexisting=i % 2 == 1 and produces in ("bake", "render", "run"),
    )


OPTION_CASES = len(_OPT)


# --------------------------------------------------------------------------------------
# the suite
# --------------------------------------------------------------------------------------


def make_case(kind: str, i: int) -> Case:
    if kind in ("gltf", "glb"):
        return gltf_case(kind, i)
    if kind == "npz":
        return npz_case(i)
    if kind in ("obj", "ply"):
        return seq_case(kind, i)
    if kind == "bakedir":
        return bakedir_case(i)
    if kind == "style":
        return style_case(i)
    if kind == "scene":
        return scene_case(i)
    if kind == "run":
        return run_case(i)
    if kind == "option":
        return option_case(i)
    raise ValueError(kind)


def baseline_cases() -> list[Case]:
    """The unmutated bases: each must be accepted (checks the generator itself)."""
    out = []
    for kind in ("gltf", "glb"):

        def write(case_dir: Path, kind: str = kind) -> dict[str, str]:
            g = base_gltf()
            g.container = "glb" if kind == "glb" else "embedded"
            return {"in": str(g.write(case_dir / "in", case_dir / "outside"))}

        cmds = [
            Command(["info", "{in}"], expect=ACCEPT),
            Command("bake {in} --out {out}".split(), expect=ACCEPT, produces="bake"),
            Command(
                "bake {in} --clip wave --out {out2}".split(),
                expect=ACCEPT,
                produces="bake",
                out="out2",
            ),
            Command(
                [
                    "render",
                    "{in}",
                    "--out",
                    "{out3}",
                    "--material",
                    "gltf",
                    "--frames",
                    "0:2",
                    *TINY_RENDER,
                ],
                expect=ACCEPT,
                produces="render",
                out="out3",
            ),
        ]
        out.append(Case(f"base-{kind}", kind, -1, "unmutated base", ACCEPT, write, cmds))

    def write_npz(case_dir: Path) -> dict[str, str]:
        d = case_dir / "in"
        d.mkdir(parents=True)
        (d / "anim.npz").write_bytes(_npz_bytes(npz_base_arrays(), False))
        return {"in": str(d / "anim.npz")}

    out.append(
        Case(
            "base-npz",
            "npz",
            -1,
            "unmutated base",
            ACCEPT,
            write_npz,
            [
                Command(["info", "{in}"], expect=ACCEPT),
                Command("bake {in} --out {out}".split(), expect=ACCEPT, produces="bake"),
            ],
        )
    )
    for kind in ("obj", "ply"):

        def write_seq(case_dir: Path, kind: str = kind) -> dict[str, str]:
            d = case_dir / "in" / "seq"
            d.mkdir(parents=True)
            X, F = seq_positions()
            for t in range(SEQ_FRAMES):
                if kind == "obj":
                    (d / f"frame_{t:03d}.obj").write_text("\n".join(obj_text(X[t], F)) + "\n")
                else:
                    (d / f"frame_{t:03d}.ply").write_bytes(ply_frame_bytes(X[t], F, t % 2 == 0, {}))
            return {"in": str(d)}

        out.append(
            Case(
                f"base-{kind}",
                kind,
                -1,
                "unmutated base",
                ACCEPT,
                write_seq,
                [
                    Command(["info", "{in}"], expect=ACCEPT),
                    Command("bake {in} --out {out}".split(), expect=ACCEPT, produces="bake"),
                ],
            )
        )

    def write_style_base(case_dir: Path) -> dict[str, str]:
        from harness.procedural import load_builtin

        d = case_dir / "in"
        d.mkdir(parents=True)
        n = load_builtin("capsule_bend", fps=24.0, n_frames=8).n_vertices
        buf = io.BytesIO()
        np.save(buf, np.linspace(0.2, 1.0, n))
        (d / "paint.npy").write_bytes(buf.getvalue())
        (d / "plugin.py").write_text(PLUGIN_OK)
        (d / "style.toml").write_text(toml_dumps(base_style()))
        (d / "scene.toml").write_text(toml_dumps(base_scene()))
        run = base_run()
        run["render"]["enabled"] = True
        (d / "run.toml").write_text(toml_dumps(run))
        (d / "steps.toml").write_text(RUN_STYLE_FILE)
        return {
            "in": str(d / "style.toml"),
            "indir": str(d),
            "scene": str(d / "scene.toml"),
            "run": str(d / "run.toml"),
        }

    def write_run_base(case_dir: Path) -> dict[str, str]:
        paths = write_style_base(case_dir)
        d = Path(paths["indir"])
        (d / "style.toml").write_text(RUN_STYLE_FILE)
        return paths

    out.append(
        Case(
            "base-style-scene",
            "style",
            -1,
            "unmutated base style and scene",
            ACCEPT,
            write_style_base,
            [
                Command(
                    "bake builtin:capsule_bend --style {in} --out {out}".split(),
                    expect=ACCEPT,
                    produces="bake",
                    names=("{indir}",),
                ),
                Command(
                    [
                        "render",
                        "{out}",
                        "--scene",
                        "{scene}",
                        "--out",
                        "{out2}",
                        "--frames",
                        "0:2",
                        *TINY_RENDER,
                    ],
                    expect=ACCEPT,
                    produces="render",
                    out="out2",
                    names=("{scene}",),
                ),
            ],
        )
    )
    out.append(
        Case(
            "base-run",
            "run",
            -1,
            "unmutated base run config (with render)",
            ACCEPT,
            write_run_base,
            [
                Command(
                    "run {run} --out {out} --workers 0".split(),
                    expect=ACCEPT,
                    produces="run",
                    names=("{indir}",),
                ),
            ],
        )
    )
    return out


def all_cases() -> list[Case]:
    cases = baseline_cases()
    for kind, n in counts().items():
        if kind == "option":
            n = OPTION_CASES
        cases += [make_case(kind, i) for i in range(n)]
    return cases


def find_case(case_id: str) -> Case:
    for c in all_cases():
        if c.case_id == case_id or c.case_id.startswith(case_id + "-"):
            return c
    kind, _, rest = case_id.partition("-")
    if kind in KIND_CODES and rest[:3].isdigit():
        return make_case(kind, int(rest[:3]))
    raise SystemExit(f"no case {case_id!r}")


def _main(argv: list[str]) -> None:
    if not argv or argv[0] in ("-h", "--help"):
        print(__doc__)
        return
    if argv[0] == "list":
        for c in all_cases():
            print(f"{c.case_id:50s} {c.expect:7s} {c.mutation}")
        return
    case = find_case(argv[0])
    out = Path(argv[1] if len(argv) > 1 else f"fuzz-{case.case_id}").resolve()
    out.mkdir(parents=True, exist_ok=True)
    if "SMEAR_FUZZ_TEMPLATES" not in os.environ:
        os.environ["SMEAR_FUZZ_TEMPLATES"] = str(out / "templates")
    template = Path(os.environ["SMEAR_FUZZ_TEMPLATES"]) / "bake"
    if not template.is_dir():  # the bake that bakedir, scene and option cases start from
        from click.testing import CliRunner

        from harness.cli import main

        args = ["bake", "builtin:capsule_bend", "--frames", "0:4", "--out", str(template)]
        res = CliRunner().invoke(main, args)
        print(f"made the template bake: smear {' '.join(args)} (exit {res.exit_code})")
    paths = case.write(out)
    paths.update(
        case=str(out), out=str(out / "out"), out2=str(out / "out2"), out3=str(out / "out3")
    )
    print(f"{case.case_id}: {case.mutation} (expect {case.expect})")
    for cmd in case.commands:
        print("  smear " + " ".join(_quote(a.format(**paths)) for a in cmd.args))


def _quote(s: str) -> str:
    return s if re.match(r"^[\w@%+=:,./-]+$", s) else "'" + s.replace("'", "'\\''") + "'"


if __name__ == "__main__":
    sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
    _main(sys.argv[1:])
