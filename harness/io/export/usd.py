"""USD export of a bake: one animated ``UsdGeom.Mesh`` per input part (``smear export``).

:func:`write_usd` writes an :class:`~harness.io.export.source.ExportData` as a USD stage
that Blender, Houdini, Maya and usdview open as an animation::

    /<name>                      Xform, defaultPrim, kind component
        Rig/root/.../handslot_r  Xform per glTF node (identity: positions are world space)
            _1H_Sword/Cube_11839_0   Mesh per part (displayName: the part's name)
        Materials/<material>     UsdPreviewSurface (+ UsdUVTexture reading a PNG)
        Multiples/ghost_<k>      Mesh per ghost copy (the multiples effect), if any
        MotionLines              BasisCurves (linear), if the bake has motion lines

Topology (``faceVertexCounts``, ``faceVertexIndices``) and texture coordinates
(``primvars:st``, flipped to USD's bottom-left origin: ``st = (u, 1 - v)``) are written
once; ``points``, ``normals`` (area-weighted vertex normals), ``extent`` and the vertex
primvars ``delta`` and ``beta`` are time-sampled at every frame. Time codes are the bake's
frame numbers (``data.frames``, or 0..T-1 when they are not increasing), with
``timeCodesPerSecond = framesPerSecond = fps``; the stage is Y-up with
``metersPerUnit = 1`` (the positions are glTF's metres).

Base color textures are written as 8-bit sRGB PNG files beside the USD file, in
``<stem>_textures/`` (one per distinct image), and referenced by relative paths.

Everything array-valued goes through ``Vt.*Array.FromNumpy`` and time samples are
authored with ``Sdf.Layer.SetTimeSample`` inside one ``Sdf.ChangeBlock``: no Python loop
over vertices, one call per attribute and frame. ``pxr`` is imported only when a file is
written.
"""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError
from harness.io.export.source import ExportData, ExportPart, identifier, texture_png

__all__ = ["write_usd"]

log = logging.getLogger(__name__)

#: Extensions :func:`write_usd` writes (``.usd`` is crate unless ``ascii=True``).
USD_SUFFIXES = (".usdc", ".usda", ".usd")
#: Ink of the motion lines (the studio look's default, harness/render/scene.py).
LINE_COLOR = (0.03, 0.03, 0.035)
#: Names of the root's children that are not glTF nodes.
_RESERVED = ("Materials", "Multiples", "MotionLines")

F32 = NDArray[np.float32]


def write_usd(
    data: ExportData, out: str | os.PathLike[str], *, ascii: bool | None = None
) -> dict[str, Any]:
    """Write ``data`` as an animated USD stage at ``out``.

    Parameters
    ----------
    data : ExportData
        From :func:`harness.io.export.source.collect_export`: positions (T,n,3) in
        metres, Y-up, world space.
    out : path
        ``.usdc`` (binary crate), ``.usda`` (text) or ``.usd`` (crate, or text with
        ``ascii=True``). Written atomically (a temporary file beside it, then renamed);
        textures go to ``<out.parent>/<out.stem>_textures/``.
    ascii : bool, optional
        Text (``True``) or crate (``False``); default: by the extension. A choice that
        contradicts the extension (``ascii=True`` with ``.usdc``) is an error.

    Returns
    -------
    dict
        ``path`` (str), ``format`` (``"usda"`` or ``"usdc"``), ``parts``, ``frames``,
        ``vertices``, ``textures`` (paths of the PNG files written), ``seconds`` (export
        time, without reading the bake) and ``bytes`` (size of the USD file).

    Raises
    ------
    InputError
        Unknown extension, a format that contradicts it, or a path that cannot be
        written (naming the file and the problem).

    Examples
    --------
    >>> from harness.io.export.source import collect_export  # doctest: +SKIP
    >>> write_usd(collect_export("bakes/knight"), "knight.usdc")  # doctest: +SKIP
    {'path': 'knight.usdc', 'format': 'usdc', 'parts': 15, 'frames': 58, ...}
    """
    from harness.io.atomic import atomic_path, check_output_file, output_error

    t0 = time.perf_counter()
    path = Path(out)
    fmt = _format(path, ascii)
    check_output_file(path)
    if data.n_frames < 1:
        raise InputError(path, "nothing to export: the bake has no frames")

    tex_dir = path.parent / f"{path.stem}_textures"
    try:
        stage, textures = _build_stage(data, tex_dir)
    except OSError as err:
        raise output_error(tex_dir, err) from None
    layer = stage.GetRootLayer()
    args = {"format": fmt} if path.suffix.lower() == ".usd" else {}
    try:
        with atomic_path(path) as tmp:
            if not layer.Export(str(tmp), args=args):
                raise OSError(f"USD could not write {tmp.name}")
    except InputError:
        raise
    except Exception as err:  # pxr raises Tf.ErrorException (a RuntimeError)
        raise output_error(path, err) from None
    seconds = time.perf_counter() - t0
    size = path.stat().st_size
    log.debug(
        "wrote %s (%d parts, %d frames, %.1f MB) in %.2f s",
        path,
        len(data.parts),
        data.n_frames,
        size / 1e6,
        seconds,
    )
    return {
        "path": str(path),
        "format": fmt,
        "parts": len(data.parts),
        "frames": data.n_frames,
        "vertices": data.n_vertices,
        "textures": [str(p) for p in textures],
        "seconds": seconds,
        "bytes": size,
    }


def _format(path: Path, ascii: bool | None) -> str:
    suffix = path.suffix.lower()
    if suffix not in USD_SUFFIXES:
        what = f"unknown USD extension {path.suffix!r}" if path.suffix else "no USD extension"
        raise InputError(path, f"{what} (use {', '.join(USD_SUFFIXES)})")
    if suffix == ".usda":
        if ascii is False:
            raise InputError(path, "a .usda file is text: use .usdc (or .usd) for binary")
        return "usda"
    if suffix == ".usdc":
        if ascii:
            raise InputError(path, "a .usdc file is binary: use .usda (or .usd) for text")
        return "usdc"
    return "usda" if ascii else "usdc"


# ----------------------------------------------------------------------------- the stage


def _build_stage(data: ExportData, tex_dir: Path) -> tuple[Any, list[Path]]:
    """The stage in memory, and the texture files written into ``tex_dir``."""
    from pxr import Sdf, Usd, UsdGeom, Vt

    stage = Usd.Stage.CreateInMemory()
    layer = stage.GetRootLayer()
    T = data.n_frames
    codes = _time_codes(data)
    fps = float(data.fps)
    stage.SetStartTimeCode(float(codes[0]))
    stage.SetEndTimeCode(float(codes[-1]))
    stage.SetTimeCodesPerSecond(fps)
    stage.SetFramesPerSecond(fps)
    UsdGeom.SetStageUpAxis(stage, UsdGeom.Tokens.y if data.up == "y" else UsdGeom.Tokens.z)
    UsdGeom.SetStageMetersPerUnit(stage, 1.0)
    layer.documentation = f"smear-frames export of {data.source}"
    layer.customLayerData = {
        "smear": {
            "source": data.source,
            "original": bool(data.original),
            "fps": fps,
            "frames": Vt.IntArray.FromNumpy(np.asarray(data.frames, np.int32)),
            "times": Vt.DoubleArray.FromNumpy(np.asarray(data.times, np.float64)),
        }
    }

    root_name = identifier(data.name)
    root_path = Sdf.Path.absoluteRootPath.AppendChild(root_name)
    root = UsdGeom.Xform.Define(stage, root_path).GetPrim()
    root.SetDisplayName(data.name)
    Usd.ModelAPI(root).SetKind("component")
    stage.SetDefaultPrim(root)

    P32 = np.ascontiguousarray(data.positions, dtype=np.float32)
    normals = _vertex_normals(P32, data.faces)
    samples: list[tuple[Any, F32]] = []  # (attribute path, (T, ...) per-frame values)
    weights = {
        key: np.ascontiguousarray(values, dtype=np.float32)
        for key, values in (("delta", data.delta), ("beta", data.beta))
        if values is not None
    }

    taken: dict[Any, set[str]] = {root_path: set(_RESERVED)}
    materials, ghost_materials, textures = _materials(stage, root_path, data, tex_dir)

    xforms: dict[tuple[str, ...], Any] = {}
    for index, part in enumerate(data.parts):
        parent, name = _mesh_place(stage, root_path, part, xforms, taken)
        mesh = UsdGeom.Mesh.Define(stage, parent.AppendChild(name))
        prim = mesh.GetPrim()
        prim.SetDisplayName(part.name)
        prim.SetCustomDataByKey("smear:part", part.name)
        prim.SetCustomDataByKey("smear:partIndex", index)
        prim.SetCustomDataByKey("smear:node", part.node_path[-1])
        v = part.vertices
        _topology(mesh, part.faces)
        material = data.materials[part.material] if part.material >= 0 else None
        if material is not None:
            mesh.CreateDoubleSidedAttr(bool(material.double_sided))
            mesh.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
                Vt.Vec3fArray.FromNumpy(np.asarray(material.base_color[:3], np.float32)[None])
            )
        if data.uv is not None:
            _st(mesh, data.uv[v])
        sel = _selector(v)
        samples += _animated_points(mesh, P32[:, sel], normals[:, sel])
        pv = UsdGeom.PrimvarsAPI(mesh)
        for key, values in weights.items():
            attr = pv.CreatePrimvar(key, Sdf.ValueTypeNames.FloatArray, "vertex").GetAttr()
            samples.append((attr.GetPath(), values[:, sel]))
        if material is not None and part.material in materials:
            _bind(prim, materials[part.material])

    if data.multiples is not None:
        samples += _ghosts(stage, root_path, data, ghost_materials)
    lines = _lines(stage, root_path, data) if data.lines is not None else []

    with Sdf.ChangeBlock():
        for attr_path, values in samples:
            make = Vt.Vec3fArray.FromNumpy if values.ndim == 3 else Vt.FloatArray.FromNumpy
            for t in range(T):
                # a view when the part's vertices are a range (the loaders' numbering)
                frame = np.ascontiguousarray(values[t])
                layer.SetTimeSample(attr_path, float(codes[t]), make(frame))
        for attr_path, per_frame in lines:
            for t in range(T):
                layer.SetTimeSample(attr_path, float(codes[t]), per_frame[t])
    return stage, textures


def _selector(v: NDArray[np.int64]) -> slice | NDArray[np.int64]:
    """``v`` as a slice when it is a range of vertices (the loaders number each part's
    vertices consecutively), so that per-part arrays are views, not copies."""
    if v.size and int(v[-1]) - int(v[0]) + 1 == v.size and (np.diff(v) == 1).all():
        return slice(int(v[0]), int(v[-1]) + 1)
    return v


def _time_codes(data: ExportData) -> NDArray[np.float64]:
    """The bake's frame numbers when they are increasing, else 0..T-1."""
    T = data.n_frames
    frames = np.asarray(data.frames, dtype=np.float64)
    if frames.shape == (T,) and (T == 1 or (np.diff(frames) > 0).all()):
        return frames
    return np.arange(T, dtype=np.float64)


def _mesh_place(
    stage: Any,
    root_path: Any,
    part: ExportPart,
    xforms: dict[tuple[str, ...], Any],
    taken: dict[Any, set[str]],
) -> tuple[Any, str]:
    """The parent path of a part's mesh (its glTF node chain as Xforms, created on first
    use) and the mesh's prim name."""
    from pxr import UsdGeom

    path = root_path
    node = part.node_path[-1] if part.node_path else part.name
    if part.node_path == (part.name,):  # no node hierarchy (builtins, mesh sequences)
        return path, identifier(part.name, taken.setdefault(path, set()))
    for k in range(len(part.node_path)):
        key = part.node_path[: k + 1]
        if key not in xforms:
            name = identifier(key[-1], taken.setdefault(path, set()))
            child = path.AppendChild(name)
            prim = UsdGeom.Xform.Define(stage, child).GetPrim()
            prim.SetDisplayName(key[-1])
            prim.SetCustomDataByKey("smear:node", key[-1])
            xforms[key] = child
        path = xforms[key]
    rest = part.name[len(node) + 1 :] if part.name.startswith(node + "/") else part.name
    return path, identifier(rest or part.name, taken.setdefault(path, set()))


def _topology(mesh: Any, F: NDArray[np.int64]) -> None:
    from pxr import UsdGeom, Vt

    F = np.asarray(F, dtype=np.int32).reshape(-1, 3)
    mesh.CreateFaceVertexCountsAttr(Vt.IntArray.FromNumpy(np.full(F.shape[0], 3, np.int32)))
    mesh.CreateFaceVertexIndicesAttr(Vt.IntArray.FromNumpy(np.ascontiguousarray(F.ravel())))
    mesh.CreateSubdivisionSchemeAttr(UsdGeom.Tokens.none)


def _st(mesh: Any, uv: NDArray[np.float64]) -> None:
    from pxr import Sdf, UsdGeom, Vt

    st = np.empty(uv.shape, np.float32)
    st[:, 0] = uv[:, 0]
    st[:, 1] = 1.0 - uv[:, 1]  # glTF v = 0 at the image top, USD t = 0 at the bottom
    pv = UsdGeom.PrimvarsAPI(mesh).CreatePrimvar(
        "st", Sdf.ValueTypeNames.TexCoord2fArray, UsdGeom.Tokens.vertex
    )
    pv.Set(Vt.Vec2fArray.FromNumpy(st))


def _animated_points(mesh: Any, P: F32, N: F32) -> list[tuple[Any, F32]]:
    """Create the animated attributes of a point-based prim; the samples to author:
    points and normals (T,k,3), extent (T,2,3)."""
    from pxr import UsdGeom

    points = mesh.CreatePointsAttr()
    normals = mesh.CreateNormalsAttr()
    mesh.SetNormalsInterpolation(UsdGeom.Tokens.vertex)
    extent = mesh.CreateExtentAttr()
    if P.shape[1]:
        ext = np.stack([P.min(axis=1), P.max(axis=1)], axis=1)
    else:
        ext = np.zeros((P.shape[0], 2, 3), np.float32)
    return [
        (points.GetPath(), P),
        (normals.GetPath(), N),
        (extent.GetPath(), ext),
    ]


def _vertex_normals(P: F32, F: NDArray[np.int64]) -> F32:
    """Area-weighted unit vertex normals of every frame (0 at isolated vertices), as
    :func:`smear.weights.vertex_normals` but float32 and one sparse product per frame.

    Parameters
    ----------
    P : (T,n,3) float32 array
    F : (m,3) int64 array

    Returns
    -------
    N : (T,n,3) float32 array
    """
    from scipy.sparse import csr_matrix

    T, n = P.shape[:2]
    F = np.asarray(F, dtype=np.int64).reshape(-1, 3)
    m = F.shape[0]
    out = np.zeros((T, n, 3), np.float32)
    if m == 0 or n == 0:
        return out
    A = csr_matrix(
        (np.ones(3 * m, np.float32), (F.ravel(), np.repeat(np.arange(m), 3))), shape=(n, m)
    )
    f0, f1, f2 = F[:, 0], F[:, 1], F[:, 2]
    for t in range(T):  # a loop over frames, each vectorized
        V = P[t]
        a = V[f0]
        FN = np.cross(V[f1] - a, V[f2] - a)  # twice the area, per face
        N = np.asarray(A @ FN)
        length = np.sqrt(np.einsum("ij,ij->i", N, N))
        np.divide(N, length[:, None], out=out[t], where=length[:, None] > 0)
    return out


# ----------------------------------------------------------------------------- materials


def _materials(
    stage: Any, root_path: Any, data: ExportData, tex_dir: Path
) -> tuple[dict[int, Any], dict[int, Any], list[Path]]:
    """UsdPreviewSurface materials under ``/<root>/Materials``: one per distinct material
    used by a part (by value; the glTF reader gives one object per part), and for the
    ghosts one more whose opacity reads the ``displayOpacity`` primvar.

    Returns ``{material index: UsdShade.Material}`` for the parts and for the ghosts, and
    the texture files written."""
    from pxr import UsdGeom

    used = sorted({p.material for p in data.parts if 0 <= p.material < len(data.materials)})
    if not used:
        return {}, {}, []
    scope = root_path.AppendChild("Materials")
    UsdGeom.Scope.Define(stage, scope)
    names: set[str] = set()
    tex_names: set[str] = set()
    tex_files: dict[int, Path] = {}  # id(texture array) -> file
    by_key: dict[tuple, tuple[Any, Any]] = {}
    out: dict[int, Any] = {}
    ghosts: dict[int, Any] = {}
    for index in used:
        mat = data.materials[index]
        tex = getattr(mat, "texture", None)
        key = (
            mat.name,
            tuple(np.asarray(mat.base_color, np.float64).tolist()),
            None if tex is None else id(tex),
            float(mat.metallic),
            float(mat.roughness),
            str(mat.alpha_mode),
            float(getattr(mat, "alpha_cutoff", 0.5)),
            getattr(mat, "wrap_s", "repeat"),
            getattr(mat, "wrap_t", "repeat"),
        )
        if key not in by_key:
            file = None
            if tex is not None:
                file = tex_files.get(id(tex))
                if file is None:
                    file = _write_texture(mat, tex_dir, tex_names)
                    tex_files[id(tex)] = file
            asset = None if file is None else f"./{tex_dir.name}/{file.name}"
            name = identifier(mat.name, names)
            surface = _preview_material(stage, scope.AppendChild(name), mat, asset, ghost=False)
            ghost = None
            if data.multiples is not None:
                gname = identifier(f"{name}_ghost", names)
                ghost = _preview_material(stage, scope.AppendChild(gname), mat, asset, ghost=True)
            by_key[key] = (surface, ghost)
        out[index], ghosts[index] = by_key[key]
    return out, ghosts, list(tex_files.values())


def _write_texture(material: Any, tex_dir: Path, taken: set[str]) -> Path:
    from harness.io.atomic import write_bytes

    png = texture_png(material)
    assert png is not None
    tex_dir.mkdir(parents=True, exist_ok=True)
    file = tex_dir / f"{identifier(material.name, taken)}.png"
    write_bytes(file, png)
    return file


def _preview_material(stage: Any, path: Any, mat: Any, asset: str | None, *, ghost: bool) -> Any:
    """A UsdPreviewSurface network for a glTF metallic-roughness material: base color
    factor (times the texture, through ``UsdUVTexture.scale``), metallic, roughness,
    opacity (from the base color alpha, the texture's alpha for BLEND/MASK, or the
    ``displayOpacity`` primvar for ghosts)."""
    from pxr import Gf, Sdf, UsdShade

    material = UsdShade.Material.Define(stage, path)
    material.GetPrim().SetDisplayName(mat.name)
    surface = UsdShade.Shader.Define(stage, path.AppendChild("PreviewSurface"))
    surface.CreateIdAttr("UsdPreviewSurface")
    rgba = np.asarray(mat.base_color, np.float64)
    inp = surface.CreateInput
    inp("useSpecularWorkflow", Sdf.ValueTypeNames.Int).Set(0)
    inp("metallic", Sdf.ValueTypeNames.Float).Set(float(mat.metallic))
    inp("roughness", Sdf.ValueTypeNames.Float).Set(float(mat.roughness))
    diffuse = inp("diffuseColor", Sdf.ValueTypeNames.Color3f)
    diffuse.Set(Gf.Vec3f(*map(float, rgba[:3])))
    blend = str(mat.alpha_mode).upper()
    opacity = inp("opacity", Sdf.ValueTypeNames.Float)
    opacity.Set(1.0 if blend == "OPAQUE" else float(rgba[3]))  # glTF OPAQUE ignores alpha
    if blend == "MASK":
        inp("opacityThreshold", Sdf.ValueTypeNames.Float).Set(float(mat.alpha_cutoff))
    if asset is not None:
        reader = UsdShade.Shader.Define(stage, path.AppendChild("stReader"))
        reader.CreateIdAttr("UsdPrimvarReader_float2")
        reader.CreateInput("varname", Sdf.ValueTypeNames.String).Set("st")
        st = reader.CreateOutput("result", Sdf.ValueTypeNames.Float2)
        tex = UsdShade.Shader.Define(stage, path.AppendChild("BaseColorTexture"))
        tex.CreateIdAttr("UsdUVTexture")
        tex.CreateInput("file", Sdf.ValueTypeNames.Asset).Set(Sdf.AssetPath(asset))
        tex.CreateInput("st", Sdf.ValueTypeNames.Float2).ConnectToSource(st)
        tex.CreateInput("sourceColorSpace", Sdf.ValueTypeNames.Token).Set("sRGB")
        tex.CreateInput("wrapS", Sdf.ValueTypeNames.Token).Set(_wrap(mat.wrap_s))
        tex.CreateInput("wrapT", Sdf.ValueTypeNames.Token).Set(_wrap(mat.wrap_t))
        tex.CreateInput("scale", Sdf.ValueTypeNames.Float4).Set(Gf.Vec4f(*map(float, rgba)))
        diffuse.ConnectToSource(tex.CreateOutput("rgb", Sdf.ValueTypeNames.Float3))
        if blend in ("BLEND", "MASK") and not ghost:
            opacity.ConnectToSource(tex.CreateOutput("a", Sdf.ValueTypeNames.Float))
    if ghost:
        fade = UsdShade.Shader.Define(stage, path.AppendChild("opacityReader"))
        fade.CreateIdAttr("UsdPrimvarReader_float")
        fade.CreateInput("varname", Sdf.ValueTypeNames.String).Set("displayOpacity")
        fade.CreateInput("fallback", Sdf.ValueTypeNames.Float).Set(1.0)
        opacity.ConnectToSource(fade.CreateOutput("result", Sdf.ValueTypeNames.Float))
    material.CreateSurfaceOutput().ConnectToSource(
        surface.CreateOutput("surface", Sdf.ValueTypeNames.Token)
    )
    return material


def _wrap(mode: str) -> str:
    return {"repeat": "repeat", "mirror": "mirror", "clamp": "clamp"}.get(str(mode), "repeat")


def _bind(prim: Any, material: Any) -> None:
    from pxr import UsdShade

    UsdShade.MaterialBindingAPI.Apply(prim).Bind(material)


# ----------------------------------------------------------------------------- effects


def _ghosts(
    stage: Any, root_path: Any, data: ExportData, ghost_materials: dict[int, Any]
) -> list[tuple[Any, F32]]:
    """The multiples effect: ``/<root>/Multiples/ghost_<k>``, the whole mesh (the input's
    faces) per copy, with points, normals and a ``displayOpacity`` vertex primvar per
    frame, and one ``materialBind`` GeomSubset per part (when the input has materials)."""
    from pxr import UsdGeom, Vt

    M = data.multiples
    G = np.asarray(M.positions, np.float32)  # (T,K,n,3)
    A = np.asarray(M.opacity, np.float32)  # (T,K,n)
    K = G.shape[1]
    group = root_path.AppendChild("Multiples")
    UsdGeom.Xform.Define(stage, group)
    subsets: list[tuple[str, NDArray[np.int32], Any]] = []
    if ghost_materials:
        owner = np.zeros(data.n_vertices, np.int64)
        for p, part in enumerate(data.parts):
            owner[part.vertices] = p
        face_part = owner[data.faces[:, 0]] if data.faces.size else np.zeros(0, np.int64)
        names: set[str] = set()
        for p, part in enumerate(data.parts):
            mat = ghost_materials.get(part.material)
            ids = np.flatnonzero(face_part == p).astype(np.int32)
            if mat is not None and ids.size:
                subsets.append((identifier(part.name, names), ids, mat))
    uv = data.uv
    samples: list[tuple[Any, F32]] = []
    for k in range(K):
        mesh = UsdGeom.Mesh.Define(stage, group.AppendChild(f"ghost_{k}"))
        prim = mesh.GetPrim()
        prim.SetCustomDataByKey("smear:ghost", k)
        _topology(mesh, data.faces)
        mesh.CreateDoubleSidedAttr(True)
        if uv is not None:
            _st(mesh, uv)
        Pk = np.ascontiguousarray(G[:, k])
        samples += _animated_points(mesh, Pk, _vertex_normals(Pk, data.faces))
        opacity = mesh.CreateDisplayOpacityPrimvar(UsdGeom.Tokens.vertex).GetAttr()
        samples.append((opacity.GetPath(), np.ascontiguousarray(A[:, k])))
        if subsets:
            for name, ids, mat in subsets:
                subset = UsdGeom.Subset.Define(stage, prim.GetPath().AppendChild(name))
                subset.CreateElementTypeAttr(UsdGeom.Tokens.face)
                subset.CreateFamilyNameAttr("materialBind")
                subset.CreateIndicesAttr(Vt.IntArray.FromNumpy(ids))
                _bind(subset.GetPrim(), mat)
            UsdGeom.Subset.SetFamilyType(mesh, "materialBind", UsdGeom.Tokens.nonOverlapping)
    return samples


def _lines(stage: Any, root_path: Any, data: ExportData) -> list[tuple[Any, list[Any]]]:
    """The motion lines: ``/<root>/MotionLines``, one linear BasisCurves prim whose
    ``points``, ``curveVertexCounts``, ``widths``, ``displayOpacity`` and ``extent`` are
    time-sampled (the number of lines changes from frame to frame)."""
    from pxr import UsdGeom, Vt

    L = data.lines
    curves = UsdGeom.BasisCurves.Define(stage, root_path.AppendChild("MotionLines"))
    curves.CreateTypeAttr(UsdGeom.Tokens.linear)
    curves.CreateWrapAttr(UsdGeom.Tokens.nonperiodic)
    curves.CreateDisplayColorPrimvar(UsdGeom.Tokens.constant).Set(
        Vt.Vec3fArray.FromNumpy(np.asarray([LINE_COLOR], np.float32))
    )
    attrs = {
        "points": curves.CreatePointsAttr(),
        "counts": curves.CreateCurveVertexCountsAttr(),
        "widths": curves.CreateWidthsAttr(),
        "opacity": curves.CreateDisplayOpacityPrimvar(UsdGeom.Tokens.vertex).GetAttr(),
        "extent": curves.CreateExtentAttr(),
    }
    curves.SetWidthsInterpolation(UsdGeom.Tokens.vertex)
    pts = np.asarray(L.points, np.float32).reshape(-1, 3)
    width = np.asarray(L.width, np.float32).ravel()
    opac = np.asarray(L.opacity, np.float32).ravel()
    lo = np.asarray(L.line_offsets, np.int64)
    fo = np.asarray(L.frame_offsets, np.int64)
    per: dict[str, list[Any]] = {k: [] for k in attrs}
    for t in range(data.n_frames):  # a loop over frames, each vectorized
        a, b = (int(fo[t]), int(fo[t + 1])) if t + 1 < fo.size else (0, 0)
        s, e = int(lo[a]), int(lo[b])
        P = np.ascontiguousarray(pts[s:e])
        w = width[s:e]
        per["points"].append(Vt.Vec3fArray.FromNumpy(P))
        per["counts"].append(Vt.IntArray.FromNumpy(np.diff(lo[a : b + 1]).astype(np.int32)))
        per["widths"].append(Vt.FloatArray.FromNumpy(np.ascontiguousarray(w)))
        per["opacity"].append(Vt.FloatArray.FromNumpy(np.ascontiguousarray(opac[s:e])))
        if e > s:
            r = (w / 2.0)[:, None]
            ext = np.stack([(P - r).min(axis=0), (P + r).max(axis=0)])
        else:
            ext = np.zeros((2, 3), np.float32)
        per["extent"].append(Vt.Vec3fArray.FromNumpy(ext.astype(np.float32)))
    return [(attrs[k].GetPath(), per[k]) for k in attrs]
