"""What every exporter writes: a bake folder (or an input animation) split back into the
input's parts, with names, node hierarchy, texture coordinates and materials.

:func:`collect_export` reads a bake folder through :func:`harness.render.job.open_source`
(the same checks as ``smear render``), re-loads its input for the part structure, and
returns an :class:`ExportData`: positions of every frame (smeared, or the input's with
``original``), the faces, and one :class:`ExportPart` per mesh part of the input (a glTF
primitive, in the loader's part order) with its own vertex and face numbering.

Positions keep the loader's convention: world space of the input, glTF's Y-up and
metres for glTF inputs (``up`` says which axis is up).
"""

from __future__ import annotations

import re
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.int64]


@dataclass(frozen=True)
class ExportPart:
    """One mesh part of the input.

    Attributes
    ----------
    name : str
        The loader's part name (``node/mesh/primitive`` for glTF, ``mesh`` otherwise).
    node_path : tuple of str
        Names of the glTF nodes from the scene root down to the node holding the mesh
        (``(name,)`` for inputs without a node hierarchy).
    vertices : (n_p,) int64 array
        Indices of the part's vertices in the whole mesh, increasing; local vertex ``j``
        of the part is global vertex ``vertices[j]``.
    faces : (m_p,3) int64 array
        The part's faces in local vertex numbers.
    material : int
        Index into :attr:`ExportData.materials` (``-1``: none).
    """

    name: str
    node_path: tuple[str, ...]
    vertices: IntArray
    faces: IntArray
    material: int = -1


@dataclass(frozen=True)
class ExportData:
    """A whole bake, ready to write.

    Attributes
    ----------
    name : str
        A name for the root (the input's file stem, or the built-in's name).
    source : str
        The input's path or ``builtin:NAME``.
    original : bool
        Whether ``positions`` are the input's (not smeared).
    fps : float
    frames : (T,) int64 array
        Frame numbers of the exported frames: the bake's output frames ``0..T-1`` (a bake
        of ``--frames 5:20`` starts again at 0, like its ``smear.npz``).
    times : (T,) float64 array
        Seconds of each frame.
    positions : (T,n,3) float64 array
    faces : (m,3) int64 array
        The whole mesh (the union of the parts' faces, in global numbering).
    parts : tuple of ExportPart
    uv : (n,2) float64 array or None
        ``TEXCOORD_0`` of the input (glTF convention: ``v = 0`` at the top of the image).
    materials : tuple
        :class:`harness.render.materials.Material` objects (empty for inputs without).
    delta, beta : (T,n) float64 arrays or None
        Displacement weights and stylized offsets of the bake (None for ``original`` or
        for an input that is not a bake).
    multiples, lines : smear.MultiplesResult / smear.LinesResult or None
        The bake's other effects, when it holds them.
    up : {"y", "z"}
        The up axis of ``positions``: always ``"y"`` today (glTF inputs are Y-up; the
        built-ins and mesh sequences follow the same convention).
    """

    name: str
    source: str
    original: bool
    fps: float
    frames: IntArray
    times: FloatArray
    positions: FloatArray
    faces: IntArray
    parts: tuple[ExportPart, ...]
    uv: FloatArray | None = None
    materials: tuple[Any, ...] = ()
    delta: FloatArray | None = None
    beta: FloatArray | None = None
    multiples: Any = None
    lines: Any = None
    up: str = "y"
    extra: dict[str, Any] = field(default_factory=dict)

    @property
    def n_frames(self) -> int:
        return int(self.positions.shape[0])

    @property
    def n_vertices(self) -> int:
        return int(self.positions.shape[1])


_IDENT = re.compile(r"[^A-Za-z0-9_]")


def identifier(name: str, taken: set[str] | None = None) -> str:
    """``name`` as a valid identifier (USD prim names, file-safe names): letters, digits
    and ``_``, not starting with a digit, at most 64 characters; made unique against
    ``taken`` (which it updates) by a ``_2``, ``_3``... suffix."""
    base = _IDENT.sub("_", name)[:64] or "part"
    if base[0].isdigit():
        base = "_" + base[:63]
    out, k = base, 2
    if taken is not None:
        while out in taken:
            out = f"{base}_{k}"
            k += 1
        taken.add(out)
    return out


def collect_export(source: str | Path, *, original: bool = False) -> ExportData:
    """Read a bake folder (or any input ``smear render`` reads) for export.

    Raises
    ------
    InputError
        The folder or its input cannot be read, or the bake does not match its input
        (vertex count), naming the file.
    """
    from harness.render.job import open_source

    src = open_source(source, original=original)
    P = np.asarray(src.positions, dtype=np.float64)
    T, n = P.shape[:2]
    F = np.asarray(src.faces, dtype=np.int64)
    anim = src.anim
    if anim is not None and anim.n_vertices != n:
        raise InputError(
            source, f"the bake has {n} vertices but its input {anim.source} has {anim.n_vertices}"
        )
    npz = Path(source) / "smear.npz"
    frames = times = None
    if npz.is_file() and not original:
        from harness.io.npzcache import read_npz_arrays

        arrays = read_npz_arrays(npz)
        if "frames" in arrays and np.shape(arrays["frames"]) == (T,):
            frames = np.asarray(arrays["frames"], dtype=np.int64)
        if "times" in arrays and np.shape(arrays["times"]) == (T,):
            t = np.asarray(arrays["times"], dtype=np.float64)
            if np.isfinite(t).all():
                times = t
    return export_data(
        anim,
        positions=P,
        faces=F,
        fps=float(src.fps),
        frames=frames,
        times=times,
        original=original,
        delta=None if original else src.delta,
        beta=None if original else src.beta,
        multiples=None if original else src.multiples,
        lines=None if original else src.lines,
        label=str(source),
    )


def export_data(
    anim: Any,
    *,
    positions: FloatArray,
    faces: IntArray | None = None,
    fps: float | None = None,
    frames: IntArray | None = None,
    times: FloatArray | None = None,
    original: bool = False,
    delta: FloatArray | None = None,
    beta: FloatArray | None = None,
    multiples: Any = None,
    lines: Any = None,
    label: str | None = None,
) -> ExportData:
    """An :class:`ExportData` from results in memory (``smear bake --export`` uses it to
    skip reading back what it just wrote): ``anim`` is the input animation (its parts,
    UVs and, for glTF inputs, materials and node hierarchy) or None, ``positions``
    ``(T,n,3)`` what to write. ``frames`` default to ``0..T-1`` (bake indices), ``times``
    to the input's (or ``frames / fps``)."""
    P = np.asarray(positions, dtype=np.float64)
    T, n = P.shape[:2]
    F = np.asarray(anim.F if faces is None else faces, dtype=np.int64)
    rate = float(fps if fps is not None else anim.fps)
    f = np.arange(T, dtype=np.int64) if frames is None else np.asarray(frames, np.int64)
    if times is None:
        t = anim.times if anim is not None and np.shape(anim.times) == (T,) else f / rate
        times = np.asarray(t, dtype=np.float64)
    if anim is not None:
        ids = (
            np.zeros(n, np.int64)
            if anim.part_ids is None
            else np.asarray(anim.part_ids, dtype=np.int64)
        )
        names = list(anim.part_names) or ["mesh"]
        source = anim.source
    else:
        ids = np.zeros(n, np.int64)
        names = ["mesh"]
        source = label or "smear"
    materials: tuple[Any, ...] = ()
    node_paths: list[tuple[str, ...]] | None = None
    if source.lower().endswith((".gltf", ".glb")):
        from harness.render.materials import read_gltf_materials

        materials = read_gltf_materials(source)
        node_paths = gltf_node_paths(source)
    parts = _split_parts(F, ids, names, node_paths, len(materials))
    uv = None
    if anim is not None and "TEXCOORD_0" in anim.attributes:
        uv = np.asarray(anim.attributes["TEXCOORD_0"], dtype=np.float64)
    stem = source[len("builtin:") :] if source.startswith("builtin:") else Path(source).stem
    return ExportData(
        name=stem or "smear",
        source=source,
        original=original,
        fps=rate,
        frames=f,
        times=np.asarray(times, dtype=np.float64),
        positions=P,
        faces=F,
        parts=parts,
        uv=uv,
        materials=materials,
        delta=delta,
        beta=beta,
        multiples=multiples,
        lines=lines,
    )


def _split_parts(
    F: IntArray,
    ids: IntArray,
    names: list[str],
    node_paths: list[tuple[str, ...]] | None,
    n_materials: int,
) -> tuple[ExportPart, ...]:
    """One :class:`ExportPart` per part id, faces assigned by their first vertex
    (vectorized; the loader never builds a face across parts)."""
    n = ids.size
    P = max(len(names), int(ids.max()) + 1 if n else 1)
    face_part = ids[F[:, 0]] if F.size else np.zeros(0, np.int64)
    order = np.argsort(face_part, kind="stable")
    bounds = np.searchsorted(face_part[order], np.arange(P + 1))
    vorder = np.argsort(ids, kind="stable")
    vbounds = np.searchsorted(ids[vorder], np.arange(P + 1))
    local = np.empty(n, dtype=np.int64)
    parts = []
    for p in range(P):  # a loop over parts (tens), each vectorized
        verts = vorder[vbounds[p] : vbounds[p + 1]]
        local[verts] = np.arange(verts.size)
        faces = F[order[bounds[p] : bounds[p + 1]]]
        if faces.size and (ids[faces] != p).any():
            raise ValueError(f"part {p} has faces using vertices of other parts")
        name = names[p] if p < len(names) else f"part{p}"
        path = node_paths[p] if node_paths is not None and p < len(node_paths) else (name,)
        parts.append(
            ExportPart(
                name=name,
                node_path=path,
                vertices=verts.astype(np.int64),
                faces=local[faces] if faces.size else np.zeros((0, 3), np.int64),
                material=p if p < n_materials else -1,
            )
        )
    return tuple(parts)


def gltf_node_paths(path: str | Path) -> list[tuple[str, ...]]:
    """For every part of a glTF file (loader order), the names of the nodes from its
    scene root down to the node holding its mesh."""
    from harness.io import gltf as g
    from harness.render.materials import _TRIANGLE_MODES

    doc = g._open(path)
    nodes = g._read_nodes(doc)
    scene = g._scene_order(doc, nodes)
    out: list[tuple[str, ...]] = []
    for node_index, _node, _mesh, prim, _name in g._scene_primitives(doc, nodes, scene):
        if not isinstance(prim, dict) or not isinstance(prim.get("attributes"), dict):
            continue
        if prim["attributes"].get("POSITION") is None or prim.get("mode", 4) not in _TRIANGLE_MODES:
            continue
        chain = []
        k = int(node_index)
        for _ in range(len(nodes.names) + 1):  # bounded climb (a cycle is refused by the loader)
            chain.append(nodes.names[k])
            k = int(nodes.parents[k])
            if k < 0:
                break
        out.append(tuple(reversed(chain)))
    return out


def texture_png(material: Any) -> bytes | None:
    """The base color texture of ``material`` as PNG bytes (8-bit sRGB RGBA), or None."""
    tex = getattr(material, "texture", None)
    if tex is None:
        return None
    from harness.render.images import linear_to_srgb

    rgba = np.asarray(tex, dtype=np.float32)
    rgb = linear_to_srgb(rgba[..., :3])
    img = np.concatenate([rgb, rgba[..., 3:4]], axis=-1)
    u8 = np.clip(np.rint(img * 255.0), 0, 255).astype(np.uint8)
    return _encode_png(u8)


def _encode_png(u8: NDArray[np.uint8]) -> bytes:
    import os
    import tempfile

    import OpenImageIO as oiio

    h, w, c = u8.shape
    fd, tmp = tempfile.mkstemp(suffix=".png")
    os.close(fd)
    try:
        out = oiio.ImageOutput.create(tmp)
        if out is None:
            raise RuntimeError(f"OpenImageIO cannot write PNG: {oiio.geterror()}")
        spec = oiio.ImageSpec(w, h, c, "uint8")
        # The pixels are straight (glTF) alpha: without this, OpenImageIO takes them as
        # premultiplied and divides the colour by alpha when writing the PNG.
        spec.attribute("oiio:UnassociatedAlpha", 1)
        try:
            out.open(tmp, spec)
            out.write_image(np.ascontiguousarray(u8))
        finally:
            out.close()
        return Path(tmp).read_bytes()
    finally:
        os.unlink(tmp)
