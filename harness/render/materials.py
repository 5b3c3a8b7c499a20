"""glTF 2.0 base-color materials, one per mesh part, plus a CPU reference texture lookup.

Public API
----------
``Material``
    Frozen description of one glTF material as the renderer needs it: base color factor,
    decoded base color texture (linear float32), sampler state, sidedness, alpha mode and
    the metallic / roughness factors.
``CLAY``, ``DEFAULT_MATERIAL``
    The neutral material for figures and the glTF default material.
``read_gltf_materials(path) -> tuple[Material, ...]``
    One material per part of :func:`harness.io.gltf.load_gltf`, in its part order.
``sample_texture(material, uv) -> (n,4)``
    Base color ``factor * texture(uv)``: glTF texture conventions, wrap modes, bilinear or
    nearest filtering. The reference the renderer's texture lookup is tested against.
``vertex_base_colors(anim, materials) -> (n,4)``
    ``sample_texture`` at every vertex's ``TEXCOORD_0`` (previews and tests).

Part order
----------
The file is opened with the loader's own container reader (``harness.io.gltf._open``), and the
parts are enumerated with its scene traversal (``_read_nodes``, ``_scene_order``) and its
skip rules: nodes of the default scene depth-first in ``children`` order, every primitive
of every mesh node, except primitives without ``POSITION`` or whose ``mode`` is not a
triangle mode (4, 5, 6). Entry ``k`` of :func:`read_gltf_materials` therefore belongs to
``part_ids == k`` of ``load_gltf(path)`` for every clip.

Images
------
An image may be stored in a buffer view (GLB), in a data URI, or in an external file
relative to the ``.gltf``. Embedded bytes are written to a temporary file (the Python API
of OpenImageIO 3.x has no in-memory reader) and decoded by OpenImageIO, with
``oiio:UnassociatedAlpha`` set so PNG alpha is not premultiplied (glTF stores straight
alpha). Pixels are read as float in [0, 1], expanded to RGBA (gray to RGB, missing alpha
1), the RGB channels decoded with the exact sRGB EOTF (IEC 61966-2-1,
:func:`harness.render.images.srgb_to_linear`) and the alpha kept as stored (it is linear
in glTF). Each image is decoded once per call and the same read-only array is shared by
every material that uses it; parts with the same material share one :class:`Material`
object (so grouping parts by ``id(material)`` groups them by glTF material).

Only ``pbrMetallicRoughness.baseColorFactor`` / ``baseColorTexture``, the metallic and
roughness factors, ``doubleSided``, ``alphaMode`` and ``alphaCutoff`` are read. Texture
extensions (``KHR_texture_transform``, ``EXT_texture_webp``, ...) are not applied: each
is reported by one logged warning and the texture is used as if the extension were
absent. The sampler's ``minFilter`` is ignored (there are no mipmaps); ``magFilter`` picks
bilinear or nearest. ``COLOR_0`` is not multiplied in.
"""

from __future__ import annotations

import logging
import math
import os
import tempfile
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any, Literal

import numpy as np
import OpenImageIO as oiio
from numpy.typing import ArrayLike, NDArray

from harness.errors import InputError
from harness.io.gltf import (
    _Document,
    _is_int,
    _open,
    _read_nodes,
    _scene_order,
    _scene_primitives,
    decode_data_uri,
)
from harness.render.images import srgb_to_linear
from smear.animation import AnimatedMesh

__all__ = [
    "CLAY",
    "DEFAULT_MATERIAL",
    "Material",
    "read_gltf_materials",
    "sample_texture",
    "vertex_base_colors",
]

logger = logging.getLogger(__name__)

FloatArray = NDArray[np.float64]
Texture = NDArray[np.float32]
Json = dict[str, Any]
WrapMode = Literal["repeat", "mirror", "clamp"]
FilterMode = Literal["bilinear", "nearest"]

_WRAP_MODES: dict[int, WrapMode] = {10497: "repeat", 33648: "mirror", 33071: "clamp"}
_MAG_FILTERS: dict[int, FilterMode] = {9729: "bilinear", 9728: "nearest"}
_ALPHA_MODES = ("OPAQUE", "MASK", "BLEND")
_TRIANGLE_MODES = (4, 5, 6)
_MIME_SUFFIX = {"image/png": ".png", "image/jpeg": ".jpg", "image/webp": ".webp"}


def _readonly(a: NDArray[Any]) -> NDArray[Any]:
    if a.flags.writeable:
        a = a.copy()
        a.setflags(write=False)
    return a


@dataclass(frozen=True, eq=False)
class Material:
    """Base color material of one mesh part (glTF metallic-roughness subset).

    Compared by identity (``eq=False``): the arrays make value equality ambiguous.

    Attributes
    ----------
    name : str
        The glTF material name (``material{i}`` when unnamed).
    base_color : (4,) float64 array
        Linear RGBA base color factor, glTF default ``(1, 1, 1, 1)``. Read-only.
    texture : (H,W,4) float32 array or None
        Base color texture, linear RGBA in [0,1] (RGB decoded from sRGB, alpha as stored,
        not premultiplied). Row 0 is the top of the image, i.e. ``v = 0``. Read-only and
        shared between materials that use the same image.
    texcoord : int
        Index ``n`` of the ``TEXCOORD_n`` set the texture is looked up with.
    wrap_s, wrap_t : {"repeat", "mirror", "clamp"}
        Sampler wrap modes along u (columns) and v (rows).
    filter : {"bilinear", "nearest"}
        From the sampler's ``magFilter`` (bilinear when unspecified).
    double_sided : bool
    alpha_mode : {"OPAQUE", "MASK", "BLEND"}
    alpha_cutoff : float
        Alpha threshold for ``"MASK"`` (glTF default 0.5).
    metallic, roughness : float
        ``metallicFactor`` and ``roughnessFactor`` (glTF defaults 1).
    """

    name: str
    base_color: FloatArray = field(default_factory=lambda: np.ones(4))
    texture: Texture | None = None
    texcoord: int = 0
    wrap_s: WrapMode = "repeat"
    wrap_t: WrapMode = "repeat"
    filter: FilterMode = "bilinear"
    double_sided: bool = False
    alpha_mode: str = "OPAQUE"
    alpha_cutoff: float = 0.5
    metallic: float = 1.0
    roughness: float = 1.0

    def __post_init__(self) -> None:
        color = np.array(self.base_color, dtype=np.float64)
        if color.shape != (4,) or not np.isfinite(color).all():
            raise ValueError(
                f"material {self.name!r}: base_color must be 4 finite numbers, got {color!r}"
            )
        color.setflags(write=False)
        object.__setattr__(self, "base_color", color)
        if self.texture is not None:
            tex = self.texture
            if not (
                isinstance(tex, np.ndarray)
                and tex.dtype == np.float32
                and tex.ndim == 3
                and tex.shape[2] == 4
                and tex.shape[0] > 0
                and tex.shape[1] > 0
            ):
                raise ValueError(
                    f"material {self.name!r}: texture must be a (H,W,4) float32 array, got "
                    f"{getattr(tex, 'shape', None)} {getattr(tex, 'dtype', type(tex).__name__)}"
                )
            object.__setattr__(self, "texture", _readonly(tex))
        for key, allowed in (
            ("wrap_s", ("repeat", "mirror", "clamp")),
            ("wrap_t", ("repeat", "mirror", "clamp")),
            ("filter", ("bilinear", "nearest")),
            ("alpha_mode", _ALPHA_MODES),
        ):
            if getattr(self, key) not in allowed:
                raise ValueError(
                    f"material {self.name!r}: {key} must be one of {allowed}, "
                    f"got {getattr(self, key)!r}"
                )
        if not _is_int(self.texcoord) or self.texcoord < 0:
            raise ValueError(
                f"material {self.name!r}: texcoord must be an int >= 0, got {self.texcoord!r}"
            )
        for key in ("alpha_cutoff", "metallic", "roughness"):
            if not math.isfinite(getattr(self, key)):
                raise ValueError(f"material {self.name!r}: {key} must be finite")


#: Neutral matte material for figures: light gray, dielectric, rough, double-sided (open
#: meshes such as capes must not render black from behind).
CLAY = Material(
    name="clay",
    base_color=np.array([0.8, 0.8, 0.8, 1.0]),
    metallic=0.0,
    roughness=0.8,
    double_sided=True,
)

#: The glTF default material, for primitives without ``material``: white factor, no
#: texture, metallic 1, roughness 1, single-sided, opaque.
DEFAULT_MATERIAL = Material(name="default")


# --------------------------------------------------------------------------------------
# Reading
# --------------------------------------------------------------------------------------


def read_gltf_materials(path: str | os.PathLike[str]) -> tuple[Material, ...]:
    """Materials of a glTF 2.0 file, one per part, in the part order of ``load_gltf``.

    Parameters
    ----------
    path : str or PathLike
        A ``.gltf`` (embedded or external buffers and images) or ``.glb`` file.

    Returns
    -------
    tuple of P Material
        Entry ``k`` is the material of part ``k`` (``anim.part_names[k]``, vertices with
        ``anim.part_ids == k``). A primitive without ``material`` gets
        :data:`DEFAULT_MATERIAL`. Parts with the same glTF material share one object, and
        materials with the same image share one texture array.

    Raises
    ------
    InputError
        Missing or malformed file, malformed material / texture / sampler / image entries,
        or an image that is missing or cannot be decoded (the message names the image
        index and, for external images, the image file).

    Examples
    --------
    >>> mats = read_gltf_materials("Knight.glb")  # doctest: +SKIP
    >>> mats[0].name, mats[0].texture.shape  # doctest: +SKIP
    ('knight_texture', (1024, 1024, 4))
    """
    doc = _open(path)
    try:
        return tuple(material for _, material in _part_materials(doc))
    except InputError:
        raise
    except (KeyError, IndexError, TypeError, ValueError, AttributeError, OverflowError) as exc:
        logger.debug("malformed glTF material", exc_info=True)
        raise doc.fail(f"malformed glTF material ({type(exc).__name__}: {exc})") from exc


class _Reader:
    """Per-file caches: one Material per material index, one array per image index."""

    def __init__(self, doc: _Document) -> None:
        self.doc = doc
        self.materials: dict[int, Material] = {}
        self.images: dict[int, Texture] = {}
        self.warned: set[tuple[str, str]] = set()

    def warn_once(self, where: str, extension: str) -> None:
        if (where, extension) not in self.warned:
            self.warned.add((where, extension))
            logger.warning(
                "%s: %s uses the unsupported extension %s; the texture is used without it",
                self.doc.source,
                where,
                extension,
            )


def _part_materials(doc: _Document) -> list[tuple[str, Material]]:
    """``(part name, material)`` for every part, in the loader's part order.

    Mirrors ``harness.io.gltf._read_parts`` / ``_read_part``: same traversal, same names,
    same skipped primitives (no ``POSITION``, or a non-triangle ``mode``).
    """
    nodes = _read_nodes(doc)
    scene = _scene_order(doc, nodes)
    reader = _Reader(doc)
    out: list[tuple[str, Material]] = []
    for _, _, _, prim, name in _scene_primitives(doc, nodes, scene):
        # the loader's skip rules (harness.io.gltf._read_part), in the same order
        if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
            raise doc.fail(f"primitive {name!r} has no attributes object")
        if prim["attributes"].get("POSITION") is None:
            continue
        if prim.get("mode", 4) not in _TRIANGLE_MODES:
            continue
        index = prim.get("material")
        if index is None:
            out.append((name, DEFAULT_MATERIAL))
            continue
        if index not in reader.materials:
            doc.item("materials", index, f"primitive {name!r}")
            reader.materials[index] = _read_material(reader, index)
        out.append((name, reader.materials[index]))
    return out


def _number(doc: _Document, obj: Json, key: str, default: float, what: str) -> float:
    value = obj.get(key, default)
    if isinstance(value, bool) or not isinstance(value, int | float) or not math.isfinite(value):
        raise doc.fail(f"{what} has an invalid {key!r} ({value!r}, expected a finite number)")
    return float(value)


def _object(doc: _Document, obj: Json, key: str, what: str) -> Json:
    value = obj.get(key, {})
    if not isinstance(value, dict):
        raise doc.fail(f"{what} has a malformed {key!r} (not an object)")
    return value


def _read_material(reader: _Reader, index: int) -> Material:
    doc = reader.doc
    what = f"materials[{index}]"
    mat = doc.items("materials")[index]
    name = mat["name"] if isinstance(mat.get("name"), str) and mat["name"] else f"material{index}"
    pbr = _object(doc, mat, "pbrMetallicRoughness", what)
    pbr_what = f"{what}.pbrMetallicRoughness"
    factor = pbr.get("baseColorFactor", [1.0, 1.0, 1.0, 1.0])
    if (
        not isinstance(factor, list)
        or len(factor) != 4
        or not all(isinstance(c, int | float) and not isinstance(c, bool) for c in factor)
        or not all(math.isfinite(c) for c in factor)
    ):
        raise doc.fail(f"{pbr_what} has an invalid baseColorFactor {factor!r}")
    alpha_mode = mat.get("alphaMode", "OPAQUE")
    if alpha_mode not in _ALPHA_MODES:
        raise doc.fail(f"{what} has an unknown alphaMode {alpha_mode!r}")
    double_sided = mat.get("doubleSided", False)
    if not isinstance(double_sided, bool):
        raise doc.fail(f"{what} has a non-boolean doubleSided {double_sided!r}")
    if mat.get("extensions"):
        logger.info(
            "%s: %s (%r) extensions %s are ignored",
            doc.source,
            what,
            name,
            ", ".join(sorted(map(str, mat["extensions"]))),
        )

    texture: Texture | None = None
    texcoord = 0
    wrap_s: WrapMode = "repeat"
    wrap_t: WrapMode = "repeat"
    filter_mode: FilterMode = "bilinear"
    info = pbr.get("baseColorTexture")
    if info is not None:
        info_what = f"{pbr_what}.baseColorTexture"
        if not isinstance(info, dict):
            raise doc.fail(f"{info_what} is not an object")
        texcoord = info.get("texCoord", 0)
        if not _is_int(texcoord) or texcoord < 0:
            raise doc.fail(f"{info_what} has an invalid texCoord {texcoord!r}")
        for ext in _object(doc, info, "extensions", info_what):
            reader.warn_once(f"{info_what} of material {name!r}", str(ext))
        tex_index = info.get("index")
        tex = doc.item("textures", tex_index, info_what)
        tex_what = f"textures[{tex_index}]"
        source = tex.get("source")
        for ext, body in _object(doc, tex, "extensions", tex_what).items():
            reader.warn_once(tex_what, str(ext))
            if source is None and isinstance(body, dict) and body.get("source") is not None:
                source = body["source"]  # no fallback image: try the extension's image
        if source is None:
            logger.warning(
                "%s: %s of material %r has no image; the material is used without texture",
                doc.source,
                tex_what,
                name,
            )
        else:
            doc.item("images", source, tex_what)
            texture = _decode_image(reader, source)
            if tex.get("sampler") is not None:
                sampler = doc.item("samplers", tex["sampler"], tex_what)
                at = f"samplers[{tex['sampler']}]"
                wrap_s = _sampler_mode(doc, sampler, "wrapS", _WRAP_MODES, wrap_s, at)
                wrap_t = _sampler_mode(doc, sampler, "wrapT", _WRAP_MODES, wrap_t, at)
                filter_mode = _sampler_mode(
                    doc, sampler, "magFilter", _MAG_FILTERS, filter_mode, at
                )

    return Material(
        name=name,
        base_color=np.asarray(factor, dtype=np.float64),
        texture=texture,
        texcoord=texcoord,
        wrap_s=wrap_s,
        wrap_t=wrap_t,
        filter=filter_mode,
        double_sided=double_sided,
        alpha_mode=alpha_mode,
        alpha_cutoff=_number(doc, mat, "alphaCutoff", 0.5, what),
        metallic=_number(doc, pbr, "metallicFactor", 1.0, pbr_what),
        roughness=_number(doc, pbr, "roughnessFactor", 1.0, pbr_what),
    )


def _sampler_mode(
    doc: _Document, sampler: Json, key: str, modes: dict[int, Any], default: Any, what: str
) -> Any:
    value = sampler.get(key)
    if value is None:
        return default
    if not _is_int(value) or value not in modes:
        raise doc.fail(f"{what} has an unknown {key} {value!r} (expected one of {list(modes)})")
    return modes[value]


# --------------------------------------------------------------------------------------
# Images
# --------------------------------------------------------------------------------------


def _image_suffix(mime: Any, data: bytes) -> str:
    if mime in _MIME_SUFFIX:
        return _MIME_SUFFIX[mime]
    if data.startswith(b"\x89PNG\r\n\x1a\n"):
        return ".png"
    if data.startswith(b"\xff\xd8\xff"):
        return ".jpg"
    if data[:4] == b"RIFF" and data[8:12] == b"WEBP":
        return ".webp"
    return ".img"  # OpenImageIO then tries every reader


def _decode_image(reader: _Reader, index: int) -> Texture:
    """Linear RGBA float32 ``(H,W,4)`` pixels of ``images[index]``, decoded once."""
    if index in reader.images:
        return reader.images[index]
    doc = reader.doc
    what = f"images[{index}]"
    image = doc.items("images")[index]
    uri = image.get("uri")
    mime = image.get("mimeType")
    if uri is not None:
        if not isinstance(uri, str):
            raise doc.fail(f"{what} has a uri that is not a string")
        if uri.startswith("data:"):
            try:
                data, media = decode_data_uri(uri)
            except ValueError as exc:
                raise doc.fail(f"{what} has a malformed data URI ({exc})") from exc
            media = media or mime
            pixels = _decode_bytes(doc, data, media, f"{what} (data URI)")
        else:
            file = doc.external_file(uri, what)
            if not file.is_file():
                raise doc.fail(
                    f"external image file {uri!r} ({what}) not found; expected it at {file}"
                )
            pixels = _decode_file(doc, file, f"{what} (external file {str(file)!r})")
    elif image.get("bufferView") is not None:
        view_index = image["bufferView"]
        view = doc.item("bufferViews", view_index, what)
        length = view.get("byteLength")
        if not _is_int(length) or length <= 0:
            raise doc.fail(f"bufferViews[{view_index}] ({what}) has an invalid byteLength")
        raw = doc._read_view(view_index, 0, length, np.dtype(np.uint8), (1,), what, strided=False)
        data = raw.tobytes()
        pixels = _decode_bytes(doc, data, mime, f"{what} (bufferViews[{view_index}])")
    else:
        raise doc.fail(f"{what} has neither a uri nor a bufferView")
    texture = _to_linear_rgba(pixels)
    logger.debug("%s: decoded %s, %dx%d", doc.source, what, texture.shape[1], texture.shape[0])
    reader.images[index] = texture
    return texture


def _decode_bytes(doc: _Document, data: bytes, mime: Any, what: str) -> NDArray[np.float32]:
    """Decode encoded image bytes through a temporary file (no in-memory reader in Python)."""
    if not data:
        raise doc.fail(f"cannot decode {what}: the image is empty")
    with tempfile.TemporaryDirectory(prefix="smear-gltf-image-") as tmp:
        file = Path(tmp) / f"image{_image_suffix(mime, data)}"
        file.write_bytes(data)
        return _decode_file(doc, file, what)


def _decode_file(doc: _Document, file: Path, what: str) -> NDArray[np.float32]:
    """Pixels ``(H,W,C)`` float32 in [0,1] as stored (sRGB-encoded), straight alpha."""
    config = oiio.ImageSpec()
    config.attribute("oiio:UnassociatedAlpha", 1)
    oiio.geterror()  # drop stale messages
    inp = oiio.ImageInput.open(str(file), config)
    if inp is None:
        raise doc.fail(f"cannot decode {what}: {oiio.geterror() or 'unknown image format'}")
    try:
        pixels = inp.read_image("float")
        error = inp.geterror()
    finally:
        inp.close()
    if pixels is None or not isinstance(pixels, np.ndarray):
        raise doc.fail(f"cannot decode {what}: {error or oiio.geterror() or 'read failed'}")
    if pixels.ndim == 2:
        pixels = pixels[:, :, None]
    if pixels.ndim != 3 or pixels.shape[0] == 0 or pixels.shape[1] == 0:
        raise doc.fail(f"cannot decode {what}: unexpected pixel array shape {pixels.shape}")
    if not np.isfinite(pixels).all():
        raise doc.fail(f"cannot decode {what}: the image contains NaN or infinite values")
    return np.asarray(pixels, dtype=np.float32)


def _to_linear_rgba(pixels: NDArray[np.float32]) -> Texture:
    """(H,W,C) sRGB-encoded pixels to read-only (H,W,4) linear float32 RGBA."""
    H, W, C = pixels.shape
    rgba = np.ones((H, W, 4), dtype=np.float64)
    if C >= 3:
        rgba[:, :, : min(C, 4)] = pixels[:, :, :4]
    else:  # gray or gray + alpha
        rgba[:, :, :3] = pixels[:, :, :1]
        if C == 2:
            rgba[:, :, 3] = pixels[:, :, 1]
    np.clip(rgba, 0.0, 1.0, out=rgba)
    out = np.ascontiguousarray(srgb_to_linear(rgba), dtype=np.float32)  # alpha copied as is
    out.setflags(write=False)
    return out


# --------------------------------------------------------------------------------------
# Lookup
# --------------------------------------------------------------------------------------


def _wrap(i: NDArray[np.int64], size: int, mode: str) -> NDArray[np.int64]:
    """Integer texel indices wrapped into ``[0, size)`` (OpenGL rules)."""
    if mode == "repeat":
        return np.mod(i, size)
    if mode == "clamp":
        return np.clip(i, 0, size - 1)
    m = np.mod(i, 2 * size)  # mirror: period 2*size, ... 1 0 | 0 1 ... size-1 | size-1 ...
    return np.where(m < size, m, 2 * size - 1 - m)


def sample_texture(material: Material, uv: ArrayLike) -> FloatArray:
    """Base color ``material.base_color * texture(uv)`` at texture coordinates ``uv``.

    glTF conventions: ``uv = (0,0)`` is the top-left corner of the image and ``(1,1)`` the
    bottom-right, so ``u`` runs along columns and ``v`` along rows (row 0 = top); texel
    ``(i, j)`` (column, row) has its centre at ``((i+0.5)/W, (j+0.5)/H)``.

    * ``"bilinear"``: with ``x = u W - 0.5``, ``y = v H - 0.5``, ``i = floor(x)``,
      ``j = floor(y)``, ``a = x - i``, ``b = y - j``:
      ``(1-a)(1-b) T[j,i] + a(1-b) T[j,i+1] + (1-a) b T[j+1,i] + a b T[j+1,i+1]``,
      each index wrapped on its own.
    * ``"nearest"``: ``T[floor(v H), floor(u W)]``, wrapped.
    * Wrapping of a texel index ``i`` into ``[0,W)``: ``"repeat"`` ``i mod W``; ``"clamp"``
      ``clip(i, 0, W-1)``; ``"mirror"`` ``m = i mod 2W``, ``m`` if ``m < W`` else
      ``2W-1-m``. ``wrap_s`` applies to ``u``, ``wrap_t`` to ``v``.

    Parameters
    ----------
    material : Material
        Without a texture the result is the factor on every row.
    uv : (n,2) float array
        Texture coordinates of set ``material.texcoord``; must be finite.

    Returns
    -------
    (n,4) float64 array
        Linear RGBA base color.

    Raises
    ------
    ValueError
        ``uv`` is not ``(n,2)`` or holds non-finite values.

    Examples
    --------
    >>> tex = np.zeros((2, 2, 4), np.float32); tex[0, 0] = 1.0
    >>> sample_texture(Material("m", texture=tex), [[0.25, 0.25]])
    array([[1., 1., 1., 1.]])
    """
    uv = np.asarray(uv, dtype=np.float64)
    if uv.ndim != 2 or uv.shape[1] != 2:
        raise ValueError(f"uv must have shape (n,2), got {uv.shape}")
    if not np.isfinite(uv).all():
        raise ValueError("uv contains NaN or infinite values")
    factor = material.base_color
    tex = material.texture
    if tex is None:
        return np.tile(factor, (len(uv), 1))
    H, W = tex.shape[:2]
    x = uv[:, 0] * W
    y = uv[:, 1] * H
    if material.filter == "nearest":
        i = _wrap(np.floor(x).astype(np.int64), W, material.wrap_s)
        j = _wrap(np.floor(y).astype(np.int64), H, material.wrap_t)
        texel = tex[j, i].astype(np.float64)
    else:
        x -= 0.5
        y -= 0.5
        x0 = np.floor(x)
        y0 = np.floor(y)
        a = (x - x0)[:, None]
        b = (y - y0)[:, None]
        i0 = x0.astype(np.int64)
        j0 = y0.astype(np.int64)
        i = _wrap(i0, W, material.wrap_s)
        i1 = _wrap(i0 + 1, W, material.wrap_s)
        j = _wrap(j0, H, material.wrap_t)
        j1 = _wrap(j0 + 1, H, material.wrap_t)
        top = (1.0 - a) * tex[j, i] + a * tex[j, i1]  # float32 texels promote to float64
        bottom = (1.0 - a) * tex[j1, i] + a * tex[j1, i1]
        texel = (1.0 - b) * top + b * bottom
    return np.asarray(factor * texel, dtype=np.float64)


def vertex_base_colors(anim: AnimatedMesh, materials: Sequence[Material]) -> FloatArray:
    """Per-vertex base color: ``sample_texture`` of each part's material at the vertex UV.

    Parameters
    ----------
    anim : AnimatedMesh
        Its ``part_ids`` (all 0 when absent) index ``materials``; UVs come from
        ``anim.attributes["TEXCOORD_0"]`` (the only set the loader keeps).
    materials : sequence of P Material
        One per part, e.g. ``read_gltf_materials(anim.source)``.

    Returns
    -------
    (n,4) float64 array
        Linear RGBA. Parts without texture get their factor. A textured material whose
        ``texcoord`` is not 0, or a mesh without ``TEXCOORD_0``, is sampled at
        ``TEXCOORD_0`` resp. ``(0,0)`` with a logged warning.

    Raises
    ------
    ValueError
        ``len(materials)`` differs from the number of parts.
    """
    n = anim.rest.shape[0]
    part_ids = np.zeros(n, np.int64) if anim.part_ids is None else np.asarray(anim.part_ids)
    n_parts = len(anim.part_names) if anim.part_names else int(part_ids.max(initial=-1)) + 1
    if len(materials) != n_parts:
        raise ValueError(
            f"{anim.source}: {len(materials)} materials for {n_parts} parts; "
            "expected one material per part"
        )
    uv = anim.attributes.get("TEXCOORD_0")
    out = np.empty((n, 4), dtype=np.float64)
    order = np.argsort(part_ids, kind="stable")
    bounds = np.searchsorted(part_ids[order], np.arange(n_parts + 1))
    for k, material in enumerate(materials):
        rows = order[bounds[k] : bounds[k + 1]]
        if material.texture is None:
            out[rows] = material.base_color
            continue
        if material.texcoord != 0:
            logger.warning(
                "%s: material %r uses TEXCOORD_%d; sampling TEXCOORD_0 instead",
                anim.source,
                material.name,
                material.texcoord,
            )
        if uv is None:
            logger.warning(
                "%s: material %r has a texture but the mesh has no TEXCOORD_0; sampling (0,0)",
                anim.source,
                material.name,
            )
            part_uv = np.zeros((len(rows), 2))
        else:
            part_uv = np.asarray(uv, dtype=np.float64)[rows]
        out[rows] = sample_texture(material, part_uv)
    return out
