"""``smear export`` and ``smear bake --export``: a bake as USD, glTF 2.0 binary or PC2.

=======  =====================  =====================================================
format   file                   keeps
=======  =====================  =====================================================
usd      ``NAME.usdc`` (or      parts with names and node hierarchy, topology once,
         ``.usda``)             points/normals/extent per frame, UVs, preview
                                materials and textures, ``delta``/``beta`` primvars,
                                motion lines (BasisCurves), multiples (meshes with
                                ``displayOpacity``)
gltf     ``NAME.glb``           parts, node hierarchy, materials and textures, UVs;
                                the animation as one morph target per frame driven by
                                a weights animation (STEP) at the bake's fps
pc2      ``NAME.pc2`` +         positions of every frame (Blender's Mesh Cache
         ``NAME.obj``           modifier), with frame 0 as an OBJ in the same vertex
                                order (parts as ``o`` groups, UVs)
=======  =====================  =====================================================
"""

from __future__ import annotations

import logging
import time
from pathlib import Path
from typing import Any

from harness.errors import InputError

log = logging.getLogger(__name__)

#: Export formats and the extension of the file each writes by default.
FORMATS: dict[str, str] = {"usd": ".usdc", "gltf": ".glb", "pc2": ".pc2"}
#: Extensions accepted for ``--out`` with each format.
EXTENSIONS: dict[str, tuple[str, ...]] = {
    "usd": (".usdc", ".usda", ".usd"),
    "gltf": (".glb",),
    "pc2": (".pc2",),
}


def parse_formats(value: str, what: str = "--export") -> tuple[str, ...]:
    """``"usd,gltf"`` -> ``("usd", "gltf")`` (each once, in the order given)."""
    names = [v.strip().lower() for v in str(value).split(",") if v.strip()]
    bad = [v for v in names if v not in FORMATS]
    if bad or not names:
        raise ValueError(
            f"{what}: unknown format {', '.join(bad) or repr(value)} "
            f"(choose from {', '.join(FORMATS)})"
        )
    return tuple(dict.fromkeys(names))


def default_path(folder: Path, name: str, fmt: str, *, original: bool = False) -> Path:
    """``FOLDER/NAME[_original].EXT`` for ``fmt``."""
    return Path(folder) / f"{name}{'_original' if original else ''}{FORMATS[fmt]}"


def export_bake(
    source: str | Path,
    fmt: str,
    out: str | Path | None = None,
    *,
    original: bool = False,
    data: Any = None,
) -> dict[str, Any]:
    """Write ``source`` (a bake folder, or an input) as ``fmt`` into ``out`` (default:
    :func:`default_path` in the bake's ``export/`` folder, where ``smear bake --export``
    writes too; the current folder for an input). ``data`` reuses an already collected
    :class:`~harness.io.export.source.ExportData`. Returns the writer's summary plus
    ``collect_seconds`` and ``write_seconds``."""
    from harness.io.export.source import collect_export

    if fmt not in FORMATS:
        raise ValueError(f"unknown export format {fmt!r} (choose from {', '.join(FORMATS)})")
    t0 = time.perf_counter()
    if data is None:
        data = collect_export(source, original=original)
    t1 = time.perf_counter()
    if out is None:
        folder = Path(source) / "export" if Path(source).is_dir() else Path(".")
        path = default_path(folder, data.name, fmt, original=original)
    else:
        path = Path(out)
        if path.suffix.lower() not in EXTENSIONS[fmt]:
            raise InputError(
                path, f"a {fmt} export needs the extension {' or '.join(EXTENSIONS[fmt])}"
            )
    path.parent.mkdir(parents=True, exist_ok=True)
    if fmt == "usd":
        from harness.io.export.usd import write_usd

        summary = write_usd(data, path)
    elif fmt == "gltf":
        from harness.io.export.gltf import write_gltf

        summary = write_gltf(data, path)
    else:
        from harness.io.export.pc2 import write_pc2

        summary = write_pc2(data, path)
    t2 = time.perf_counter()
    out_summary = dict(summary)
    out_summary.update(format=fmt, path=str(path), collect_seconds=t1 - t0, write_seconds=t2 - t1)
    log.debug("exported %s (%s) in %.2f s", path, fmt, t2 - t0)
    return out_summary
