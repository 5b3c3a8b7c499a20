"""The ``smear`` command line."""

from __future__ import annotations

import dataclasses
import logging
import re
import sys
import time
from pathlib import Path
from typing import Any

import click

from harness.errors import InputError
from harness.io.atomic import check_output_dir
from harness.io.load import load_animation, parse_frame_range
from harness.styles import StyleSpec, default_style_spec, load_style
from smear import AnimationError, StyleError

log = logging.getLogger("harness")


class _Group(click.Group):
    """Bad input ends with one clear line and exit status 2, not a traceback."""

    def invoke(self, ctx: click.Context) -> Any:
        try:
            return super().invoke(ctx)
        except (InputError, AnimationError, StyleError) as err:
            click.echo(f"error: {err}", err=True)
            sys.exit(2)
        except (click.exceptions.ClickException, click.exceptions.Exit, click.exceptions.Abort):
            raise  # click's own usage errors and exits, as click prints them
        except OSError as err:  # the last resort: a file or the system refused
            _log_traceback(ctx)
            if err.filename is not None:
                click.echo(f"error: {err.filename}: {err.strerror or err}", err=True)
            else:
                click.echo(f"error: {err.strerror or err}", err=True)
            sys.exit(2)
        except Exception as err:  # the last resort: a bug, said in one line
            _log_traceback(ctx)
            lines = str(err).strip().splitlines()
            what = f"{type(err).__name__}: {lines[0]}" if lines else type(err).__name__
            click.echo(f"error: internal error ({what}); run with -vv for the traceback", err=True)
            sys.exit(1)


def _log_traceback(ctx: click.Context) -> None:
    """Print the current exception's traceback to stderr with ``-vv`` (else nothing)."""
    if (ctx.params.get("verbose") or 0) >= 2:
        import traceback

        traceback.print_exc(file=sys.stderr)


@click.group(cls=_Group)
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors.")
@click.option(
    "--max-memory",
    metavar="SIZE",
    help="Refuse inputs whose bake would need more memory than SIZE (e.g. 4G, 512M; "
    "default: half the available memory, or SMEAR_MAX_MEMORY).",
)
@click.option(
    "--threads",
    type=click.IntRange(min=1, max=256),
    metavar="N",
    help="Threads for the weights' blocks of frames (default: SMEAR_THREADS, else the "
    "CPUs, at most 4; workers of a batch or bake use 1 each).",
)
@click.version_option(package_name="smear-frames")
def main(verbose: int, quiet: bool, max_memory: str | None, threads: int | None) -> None:
    """Smear frames for animated meshes (Basset, Bénard, Barla 2023)."""
    from harness.allocator import tune_malloc
    from smear import parallel

    if threads is not None:
        parallel.set_threads(threads)
    else:
        try:
            parallel.threads()  # a bad SMEAR_THREADS is a usage error, here
        except ValueError as err:
            raise click.UsageError(str(err)) from None
    try:
        tune_malloc()  # freed numpy temporaries kept for reuse (harness.allocator)
    except ValueError as err:
        raise click.UsageError(str(err)) from None
    if max_memory is not None:
        from harness.budget import parse_size, set_memory_limit

        try:
            set_memory_limit(parse_size(max_memory))
        except ValueError as err:
            raise click.BadParameter(str(err), param_hint="'--max-memory'") from None
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)
    for handler in logging.getLogger().handlers:  # run logs may lower logger levels later
        handler.setLevel(level)


def _number_option(**rng: float) -> Any:
    """A click callback: the option's number must be finite and in range (``nan``, ``inf``
    and out-of-range values are usage errors), read by :func:`harness.validate.as_float`
    like the numbers of every config file."""

    def check(ctx: click.Context, param: click.Parameter, value: float | None) -> Any:
        from harness.validate import as_float

        if value is None:
            return None
        try:
            return as_float(value, "", "it", **rng)
        except InputError as err:
            raise click.BadParameter(err.problem.removeprefix("it ")) from None

    return check


#: ``--fps``: frames per second, finite, > 0 and at most 1000.
_fps_option = _number_option(gt=0.0, le=1000.0)

_SCHEDULER = re.compile(r"(?:tcp://)?(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.-]+):([0-9]{1,5})/?")


def _scheduler_option(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    """``--scheduler``: ``HOST:PORT`` or ``tcp://HOST:PORT`` (port 1 to 65535)."""
    if value is None:
        return None
    m = _SCHEDULER.fullmatch(value.strip())
    if m is None or not 1 <= int(m.group(2)) <= 65535:
        raise click.BadParameter(
            f"must be HOST:PORT or tcp://HOST:PORT with a port in [1, 65535] "
            f"(e.g. tcp://127.0.0.1:8786), got {value!r}"
        )
    return value.strip()


def _chunk_frames_option(help_text: str) -> Any:
    """``--chunk-frames N`` (an integer >= 1), as ``smear bake`` and ``smear bench`` take it."""
    return click.option("--chunk-frames", type=click.IntRange(min=1), metavar="N", help=help_text)


def _scheduler_timeout_option() -> Any:
    """``--scheduler-timeout S``, as the commands with ``--scheduler`` take it."""
    return click.option(
        "--scheduler-timeout",
        type=float,
        callback=_number_option(gt=0.0, le=86400.0),
        default=60.0,
        show_default=True,
        help="Seconds to wait for the Dask scheduler and a first worker.",
    )


def _chunk_or_auto(ctx: click.Context, param: click.Parameter, value: str | None) -> Any:
    """``--chunk-frames N|auto`` of ``smear bake``: an integer >= 1, or ``auto``."""
    if value is None or value.strip().lower() == "auto":
        return "auto"
    try:
        n = int(value)
    except ValueError:
        n = 0
    if n < 1 or str(n) != value.strip():
        raise click.BadParameter(f"must be an integer >= 1 or 'auto', got {value!r}")
    return n


_CASE = re.compile(r"([0-9]+(?:\.[0-9]+)?)([kKmM]?)[xX]([0-9]+)")


def _scale_case_option(
    ctx: click.Context, param: click.Parameter, value: tuple[str, ...]
) -> tuple[tuple[int, int], ...]:
    """``--case NxT`` of ``smear bench``: vertices (``250k``, ``1M`` or a count, at least
    200) x frames (at least 2)."""
    cases = []
    for text in value:
        m = _CASE.fullmatch(text.strip())
        if m is None:
            raise click.BadParameter(f"must be VERTICESxFRAMES (e.g. 1Mx300), got {text!r}")
        scale = {"": 1, "k": 1_000, "m": 1_000_000}[m.group(2).lower()]
        n, t = round(float(m.group(1)) * scale), int(m.group(3))
        if n < 200 or t < 2 or n > 10**8 or t > 10**5:
            raise click.BadParameter(f"vertices in [200, 1e8] and frames in [2, 1e5], got {text!r}")
        cases.append((n, t))
    return tuple(cases)


def _frames_option(value: str | None) -> tuple[int | None, int | None] | None:
    if value is None:
        return None
    try:
        return parse_frame_range(value)
    except ValueError as err:
        raise click.BadParameter(str(err)) from None


def _clip_option(value: str | None) -> str | int | None:
    if value is None:
        return None
    return int(value) if value.isdigit() else value


@main.command()
@click.argument("input_path", metavar="INPUT")
@click.option("--clip", help="glTF clip by name or index (default: the first).")
@click.option("--fps", type=float, callback=_fps_option, help="Sampling rate (default 24).")
def info(input_path: str, clip: str | None, fps: float | None) -> None:
    """Frames, fps, vertices, faces, bones, parts (skinned, or rigid on a bone) and clips."""
    anim = load_animation(input_path, clip=_clip_option(clip), fps=fps)
    click.echo(f"input     {anim.source}")
    click.echo(f"clip      {anim.clip}")
    click.echo(
        f"frames    {anim.n_frames} at {anim.fps:g} fps "
        f"({anim.times[0]:.3f} s to {anim.times[-1]:.3f} s)"
    )
    click.echo(f"vertices  {anim.n_vertices}")
    click.echo(f"faces     {anim.n_faces}")
    click.echo(f"bones     {anim.n_bones}")
    from harness.io.parts import format_parts, part_structure

    parts = part_structure(anim)
    kinds = {k: sum(p.kind == k for p in parts) for k in ("skinned", "rigid", "unbound")}
    summary = ", ".join(f"{v} {k}" for k, v in kinds.items() if v)
    click.echo(f"parts     {len(parts)}" + (f" ({summary})" if summary else ""))
    for line in format_parts(parts):
        click.echo(line)
    if anim.attributes:
        click.echo(f"attributes {', '.join(sorted(anim.attributes))}")
    if anim.cameras:
        import math

        click.echo(f"cameras   {len(anim.cameras)}")
        for name, cam in anim.cameras.items():
            lens = f"yfov {math.degrees(cam.yfov):.1f} deg" if cam.yfov else cam.projection
            click.echo(f"  {name}  {lens}")
    if Path(input_path).suffix.lower() in (".gltf", ".glb"):
        from harness.io.gltf import list_clips

        clips = list_clips(input_path)
        click.echo(f"clips     {len(clips)}")
        for c in clips:
            click.echo(f"  [{c.index:3d}] {c.name}  {c.start:.3f}-{c.end:.3f} s")
    elif anim.clips:
        click.echo(f"clips     {', '.join(anim.clips)}")


def _style_from_options(
    style_file: str | None,
    *,
    smoothing: int | None,
    velocity: str | None,
    no_skeleton: bool,
    per_part: bool,
    no_bone_axis: bool,
    no_collinearity: bool,
    naive: bool,
    method: str | None = None,
    prune: str | None = None,
    camera_space: bool = False,
) -> StyleSpec:
    spec = load_style(style_file) if style_file else default_style_spec()
    changes: dict[str, Any] = {}
    if method is not None:
        changes["method"] = {"plane": "secant"}.get(method, method)
    if prune is not None:
        names = tuple(x.strip() for x in prune.split(",") if x.strip())
        if not names:
            raise click.BadParameter("give bone names, comma-separated", param_hint="'--prune'")
        changes["prune"] = names
    if camera_space:
        changes["camera_space"] = True
    if smoothing is not None:
        changes["smoothing"] = smoothing
    if velocity is not None:
        changes["velocity"] = velocity
    if no_skeleton:
        changes["use_skeleton"] = False
    if per_part:
        changes["per_part"] = True
    if no_bone_axis:
        changes["bone_axis"] = False
    if no_collinearity:
        changes["collinearity"] = False
    if naive:
        changes["method"] = "naive"
    if changes:
        try:
            spec = dataclasses.replace(spec, weights=dataclasses.replace(spec.weights, **changes))
        except ValueError as err:
            raise click.BadParameter(str(err)) from None
        if style_file is None:  # name the variant after what the options changed
            tags = {
                "method": "naive" if naive else str(changes.get("method")),
                "bone_axis": "no_bone_axis",
                "collinearity": "no_collinearity",
                "use_skeleton": "no_skeleton",
                "per_part": "per_part",
                "camera_space": "camera_space",
            }
            parts = [
                tags[k] if k in tags else f"{k}={','.join(v) if k == 'prune' else v}"
                for k, v in changes.items()
            ]
            spec = dataclasses.replace(spec, name="+".join(parts))
    return spec


@main.command()
@click.argument("input_path", metavar="INPUT")
@click.option("--out", "out_dir", required=True, type=click.Path(), help="Output folder.")
@click.option("--clip", help="glTF clip by name or index (default: the first).")
@click.option("--fps", type=float, callback=_fps_option, help="Sampling rate (default 24).")
@click.option("--frames", "frame_range", help="Keep frames A:B (Python slice).")
@click.option("--style", "style_file", type=click.Path(dir_okay=False), help="Style TOML file.")
@click.option("--smoothing", type=click.IntRange(min=0), help="Eq. (4) half window k (default 2).")
@click.option("--velocity", type=click.Choice(["central", "forward"]), help="Finite difference.")
@click.option("--no-skeleton", is_flag=True, help="Ignore the skeleton: n = v, c = centroid.")
@click.option("--per-part", is_flag=True, help="Without skeleton: one body part per mesh part.")
@click.option("--no-bone-axis", is_flag=True, help="Ablation: planes not through the bone axis.")
@click.option("--no-collinearity", is_flag=True, help="Ablation: no collinearity weighting.")
@click.option("--naive", is_flag=True, help="Baseline weights n.v ([JK05]).")
@click.option(
    "--weights",
    "method",
    type=click.Choice(["plane", "ribbon"]),
    help="plane: the 2023 secant planes (default); ribbon: the 2024 follow-up's ribbons.",
)
@click.option("--prune", metavar="NAME[,NAME...]", help="Bones to ignore (skeleton pruning).")
@click.option("--camera-space", is_flag=True, help="Smear the motion seen by the scene's camera.")
@click.option(
    "--scene",
    "scene_file",
    type=click.Path(dir_okay=False),
    help="Scene TOML whose camera --camera-space uses (default: the studio camera).",
)
@click.option("--no-ply", is_flag=True, help="Skip the per-frame PLY files.")
@click.option("--ascii", "ascii_ply", is_flag=True, help="Write ASCII PLY.")
@click.option(
    "--export",
    "export_formats",
    metavar="FORMAT[,FORMAT...]",
    help="Also export into OUT/export/: usd, gltf, pc2.",
)
@click.option(
    "--chunk-frames",
    callback=_chunk_or_auto,
    metavar="N|auto",
    default="auto",
    show_default=True,
    help="Bake N frames at a time (bounded memory; the same files); auto: chunks of 10 "
    "frames for a large clip of a frame-local style (fewer if the memory budget asks), "
    "else the whole clip when it fits.",
)
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    help="Share the clip's frames among N local processes (frame-local styles; same files).",
)
@click.option(
    "--scheduler",
    callback=_scheduler_option,
    help="Share the clip's frames among the workers of this Dask scheduler (tcp://host:8786).",
)
@_scheduler_timeout_option()
def bake(
    input_path: str,
    out_dir: str,
    clip: str | None,
    fps: float | None,
    frame_range: str | None,
    style_file: str | None,
    smoothing: int | None,
    velocity: str | None,
    no_skeleton: bool,
    per_part: bool,
    no_bone_axis: bool,
    no_collinearity: bool,
    naive: bool,
    method: str | None,
    prune: str | None,
    camera_space: bool,
    scene_file: str | None,
    no_ply: bool,
    ascii_ply: bool,
    export_formats: str | None,
    chunk_frames: int | str,
    workers: int,
    scheduler: str | None,
    scheduler_timeout: float,
) -> None:
    """Smear INPUT and write per-frame PLY meshes, smear.npz and manifest.json."""
    from harness.render.scene import load_scene
    from harness.workflows.bake import bake as run_bake
    from harness.workflows.export import parse_formats

    check_output_dir(out_dir)
    try:
        exports = parse_formats(export_formats) if export_formats is not None else ()
    except ValueError as err:
        raise click.BadParameter(str(err), param_hint="--export") from None
    spec = _style_from_options(
        style_file,
        smoothing=smoothing,
        velocity=velocity,
        no_skeleton=no_skeleton,
        per_part=per_part,
        no_bone_axis=no_bone_axis,
        no_collinearity=no_collinearity,
        naive=naive,
        method=method,
        prune=prune,
        camera_space=camera_space,
    )
    if naive and method is not None:
        raise click.BadParameter("choose --naive or --weights, not both")
    t0 = time.perf_counter()
    anim = load_animation(
        input_path, clip=_clip_option(clip), fps=fps, frames=_frames_option(frame_range)
    )
    load_s = time.perf_counter() - t0
    options = {
        "input": input_path,
        "clip": clip,
        "fps": fps,
        "frames": frame_range,
        "style_file": style_file,
        "write_ply": not no_ply,
        "ascii": ascii_ply,
        "export": list(exports),
        "workers": workers,
        "scheduler": scheduler,
    }
    result = run_bake(
        anim,
        out_dir,
        style=spec,
        write_frames=not no_ply,
        binary=not ascii_ply,
        progress=sys.stderr.isatty(),
        load_seconds=load_s,
        extra=options,
        scene=load_scene(scene_file) if scene_file else None,
        export=exports,
        chunk_frames=chunk_frames,
        workers=workers,
        scheduler=scheduler,
        scheduler_timeout=scheduler_timeout,
    )
    t = result.timings
    write_s = t["write"] + t.get("write_ranges", 0.0)  # with workers: theirs too
    how = f" on the workers of {scheduler}" if scheduler else ""
    how = how or (f" on {workers} workers" if workers > 1 else "")
    click.echo(
        f"baked {anim.n_frames} frames x {anim.n_vertices} vertices ({spec.name}) into "
        f"{result.out_dir}{how}: load {t['load']:.2f} s, weights {t['weights']:.2f} s, "
        f"stylize+stretch {t['stylize_stretch']:.2f} s, write {write_s:.2f} s"
        + "".join(
            f", {k} {t[k] + t.get('write_' + k, 0.0):.2f} s"
            for k in ("multiples", "lines")
            if k in t
        )
        + "".join(f", export {f} {t['export_' + f]:.2f} s" for f in exports)
    )


@main.command("export")
@click.argument("source", metavar="BAKE_DIR")
@click.option(
    "--format",
    "fmt",
    type=click.Choice(["usd", "gltf", "pc2"]),
    required=True,
    help="usd (.usdc/.usda), gltf (.glb) or pc2 (+ .obj of frame 0).",
)
@click.option(
    "--out",
    "out_file",
    type=click.Path(dir_okay=False),
    help="Output file (default: BAKE_DIR/export/NAME.usdc, .glb or .pc2).",
)
@click.option("--original", is_flag=True, help="Export the bake's input animation instead.")
def export(source: str, fmt: str, out_file: str | None, original: bool) -> None:
    """Write a bake as an animation that Blender, Houdini, Maya or a web viewer opens."""
    from harness.workflows.export import export_bake

    summary = export_bake(source, fmt, out_file, original=original)
    extra = f" + {Path(summary['sidecar']).name}" if summary.get("sidecar") else ""
    click.echo(
        f"exported {summary['frames']} frames x {summary.get('vertices', '?')} vertices, "
        f"{summary.get('parts', 1)} parts into {summary['path']}{extra} "
        f"({summary.get('bytes', 0) / 1e6:.1f} MB): read {summary['collect_seconds']:.2f} s, "
        f"write {summary['write_seconds']:.2f} s"
    )


def _resolution(value: str | None) -> tuple[int, int] | None:
    if value is None:
        return None
    w, sep, h = value.lower().partition("x")
    try:
        size = (int(w), int(h) if sep else int(w))
    except ValueError:
        raise click.BadParameter(f"resolution must be N or WxH, got {value!r}") from None
    if not all(1 <= n <= 16384 for n in size):
        raise click.BadParameter(f"resolution must be in [1, 16384] pixels, got {value!r}")
    return size


_EFFECT_NAMES = ("multiples", "lines")


def _effects_option(ctx: click.Context, param: click.Parameter, value: str) -> tuple[str, ...]:
    """``--effects none|all|multiples,lines``: the bake's effects to draw."""
    v = value.strip().lower()
    if v == "all":
        return _EFFECT_NAMES
    if v == "none":
        return ()
    names = tuple(x.strip() for x in v.split(",") if x.strip())
    bad = [x for x in names if x not in _EFFECT_NAMES]
    if bad or not names:
        raise click.BadParameter(
            f"must be none, all or a comma-separated list of {', '.join(_EFFECT_NAMES)}, "
            f"got {value!r}"
        )
    return names


def _effects_flag(command: Any) -> Any:
    return click.option(
        "--effects",
        default="all",
        show_default=True,
        callback=_effects_option,
        help="Effects of the bake to draw: none, all, or multiples,lines.",
    )(command)


def _look_options(command: Any) -> Any:
    """``--quality`` and ``--no-denoise``, shared by every command that renders."""
    command = click.option(
        "--no-denoise", is_flag=True, help="Keep the raw render (no OIDN denoising)."
    )(command)
    return click.option(
        "--quality",
        type=click.Choice(["draft", "default", "final"]),
        help="Preset of samples, denoising and resolution (default: the scene's, = default).",
    )(command)


def _apply_look(
    scene: Any, quality: str | None, no_denoise: bool, *, resolution: bool = True
) -> Any:
    """The scene with a quality preset (and its resolution) and --no-denoise applied."""
    from harness.render.quality import apply_quality

    if quality:
        scene = apply_quality(scene, quality, resolution=resolution)
    if no_denoise:
        scene = scene.replace(render={"denoise": False})
    return scene


@main.command()
@click.argument("source", metavar="BAKE_DIR_OR_INPUT")
@click.option("--out", "out_dir", required=True, type=click.Path(), help="Output folder.")
@click.option("--scene", "scene_file", type=click.Path(dir_okay=False), help="Scene TOML file.")
@click.option("--frames", "frame_range", help="Render frames A:B (Python slice).")
@click.option("--turntable", type=click.IntRange(min=1), help="N views orbiting one frame.")
@click.option(
    "--frame", "turntable_frame", type=int, help="Frame of the turntable (default: middle)."
)
@_look_options
@click.option(
    "--spp",
    type=click.IntRange(min=1),
    help="Samples of every pixel (default 4; the noisiest 20% get 16 more on average).",
)
@click.option("--res", "resolution", help="N or WxH pixels (default 512).")
@click.option("--seed", type=click.IntRange(min=0), help="Sampler seed (default 0).")
@click.option("--weights", is_flag=True, help="Paint delta_bar: white +1, black -1.")
@click.option("--beta", is_flag=True, help="Paint beta instead.")
@click.option("--colormap", type=click.Choice(["gray", "diverging"]), help="Weight colors.")
@click.option("--material", type=click.Choice(["clay", "gltf"]), help="Clay or the glTF's own.")
@click.option(
    "--camera",
    type=click.Choice(["fixed", "follow", "gltf"]),
    help="Camera path (gltf: the input's animated glTF camera).",
)
@click.option("--original", is_flag=True, help="Render a bake's input animation.")
@click.option("--clip", help="glTF clip, when rendering an input file.")
@_effects_flag
@click.option("--variant", help="Force a Mitsuba variant (cuda_ad_rgb, llvm_ad_rgb, scalar_rgb).")
@click.option("--no-video", is_flag=True, help="Skip MP4/GIF.")
def render(
    source: str,
    out_dir: str,
    scene_file: str | None,
    frame_range: str | None,
    turntable: int | None,
    turntable_frame: int | None,
    spp: int | None,
    resolution: str | None,
    seed: int | None,
    weights: bool,
    beta: bool,
    colormap: str | None,
    material: str | None,
    camera: str | None,
    original: bool,
    clip: str | None,
    variant: str | None,
    no_video: bool,
    quality: str | None,
    no_denoise: bool,
    effects: tuple[str, ...],
) -> None:
    """Render a bake folder, an input animation or a mesh sequence with Mitsuba 3, with
    the multiples and motion lines the bake holds."""
    from harness.render.job import open_source, run_render
    from harness.render.pipeline import samples_text
    from harness.render.scene import load_scene
    from harness.render.variant import VariantError

    if weights and beta:
        raise click.BadParameter("choose --weights or --beta, not both")
    check_output_dir(out_dir)
    scene = _apply_look(load_scene(scene_file), quality, no_denoise)
    render_changes: dict[str, Any] = {}
    if spp is not None:
        render_changes["spp"] = spp
    res = _resolution(resolution)
    if res is not None:
        render_changes["width"], render_changes["height"] = res
    if seed is not None:
        render_changes["seed"] = seed
    mat: dict[str, Any] = {}
    if weights or beta:
        mat["mode"] = "weights" if weights else "beta"
    elif material:
        mat["mode"] = material
    if colormap:
        mat["colormap"] = colormap
    cam = {"path": camera} if camera else {}
    scene = scene.replace(render=render_changes, material=mat, camera=cam)
    src = open_source(source, original=original, clip=_clip_option(clip), effects=effects)
    try:
        manifest = run_render(
            src,
            out_dir,
            scene=scene,
            frames=_frames_option(frame_range),
            turntable=turntable,
            turntable_frame=turntable_frame,
            variant=variant,
            video=not no_video,
            progress=sys.stderr.isatty(),
        )
    except VariantError as err:
        click.echo(f"error: {err}", err=True)
        sys.exit(2)
    t = manifest["timings_s"]
    n = len(t["frames"])
    later = t["frames"][1:]
    click.echo(
        f"rendered {n} image(s) with {manifest['variant']}, {samples_text(manifest)}, "
        f"{'denoised' if manifest['denoised'] else 'not denoised'}, into {out_dir}: "
        f"set-up {t['setup']:.2f} s, first {t['frames'][0]:.2f} s"
        + (f", then {sum(later) / len(later):.2f} s per image" if later else "")
    )


@main.command()
@click.argument("sources", nargs=-1, required=True, metavar="BAKE_DIR_OR_INPUT...")
@click.option(
    "--out",
    "out_file",
    required=True,
    type=click.Path(),
    help="Image file (.png or .exr).",
)
@click.option("--frame", type=int, help="Frame to compare (default: the middle one).")
@click.option("--labels", help="Comma-separated labels, one per source (default: names).")
@click.option("--weights", is_flag=True, help="Paint delta_bar on the bakes (inputs stay clay).")
@click.option("--columns", type=click.IntRange(min=1), help="Grid columns (default: one row).")
@click.option("--scene", "scene_file", type=click.Path(dir_okay=False), help="Scene TOML file.")
@_look_options
@click.option(
    "--spp", type=click.IntRange(min=1), help="Samples of every pixel (adaptive ones added)."
)
@click.option("--res", "resolution", help="N or WxH pixels per panel.")
@click.option("--clip", help="glTF clip for sources that are input files.")
@_effects_flag
@click.option("--variant", help="Force a Mitsuba variant.")
def compare(
    sources: tuple[str, ...],
    out_file: str,
    frame: int | None,
    labels: str | None,
    weights: bool,
    columns: int | None,
    scene_file: str | None,
    spp: int | None,
    resolution: str | None,
    clip: str | None,
    variant: str | None,
    quality: str | None,
    no_denoise: bool,
    effects: tuple[str, ...],
) -> None:
    """Render several bakes or inputs at one frame side by side, labelled, as one image
    (with the multiples and motion lines each bake holds)."""
    from harness.render.compare import Panel, check_grid_path, comparison_grid, write_grid
    from harness.render.effects import effect_frames
    from harness.render.job import open_source
    from harness.render.scene import load_scene

    check_grid_path(out_file)
    names = labels.split(",") if labels else [Path(s).name or s for s in sources]
    if len(names) != len(sources):
        raise click.BadParameter(f"{len(names)} labels for {len(sources)} sources")
    scene = _apply_look(load_scene(scene_file), quality, no_denoise)
    changes: dict[str, Any] = {}
    if spp is not None:
        changes["spp"] = spp
    res = _resolution(resolution)
    if res is not None:
        changes["width"], changes["height"] = res
    scene = scene.replace(render=changes)
    panels = []
    for src_path, name in zip(sources, names, strict=True):
        src = open_source(src_path, clip=_clip_option(clip), effects=effects)
        S = src.positions.shape[0]
        f = S // 2 if frame is None else frame
        if not 0 <= f < S:
            raise InputError(src.label, f"frame {f} outside [0, {S})")
        w = src.delta[f] if (weights and src.delta is not None) else None
        fx = effect_frames(src.multiples, src.lines, [f])
        panels.append(
            Panel(
                name,
                src.positions[f],
                src.faces,
                weights=w,
                anim=src.anim,
                effects=fx[0] if fx else None,
            )
        )
    img = comparison_grid(panels, spec=scene, columns=columns, variant=variant)
    write_grid(out_file, img)
    click.echo(f"compared {len(panels)} panels into {out_file} ({img.shape[1]}x{img.shape[0]})")


def _worker_options(command: Any) -> Any:
    """``--workers`` and ``--scheduler``, shared by the commands that run batches of jobs."""
    command = _scheduler_timeout_option()(command)
    command = click.option(
        "--scheduler",
        callback=_scheduler_option,
        help="Dask distributed scheduler address (tcp://host:8786).",
    )(command)
    return click.option(
        "--workers",
        type=click.IntRange(min=0),
        default=1,
        show_default=True,
        help="Local single-threaded worker processes (0: run jobs in this process).",
    )(command)


@main.command("run")
@click.argument("config_file", metavar="CONFIG.toml", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(), help="Run folder.")
@click.option("--input", "inputs", multiple=True, help="Replace the config's inputs (repeatable).")
@_worker_options
@click.option("--force", is_flag=True, help="Redo finished jobs.")
def run_cmd(
    config_file: str,
    out_dir: str,
    inputs: tuple[str, ...],
    workers: int,
    scheduler: str | None,
    scheduler_timeout: float,
    force: bool,
) -> None:
    """Run a batch of jobs (inputs x styles x baselines) with metrics; resumable."""
    from harness.workflows.batch import format_summary, run_batch
    from harness.workflows.runconfig import load_run_config

    check_output_dir(out_dir)
    config = load_run_config(config_file, inputs=list(inputs) or None)
    t0 = time.perf_counter()
    outcomes = run_batch(
        config,
        out_dir,
        workers=workers,
        scheduler=scheduler,
        scheduler_timeout=scheduler_timeout,
        force=force,
        progress=sys.stderr.isatty(),
    )
    click.echo(format_summary(outcomes, Path(out_dir)))
    click.echo(f"run {config.name}: {time.perf_counter() - t0:.1f} s, results in {out_dir}")
    failed = [o for o in outcomes if o.status == "failed"]
    if failed:
        click.echo(
            f"error: {len(failed)} job(s) failed: {', '.join(o.label for o in failed)}", err=True
        )
        sys.exit(1)


@main.command()
@click.option(
    "--out",
    "out_dir",
    default="renders/figures",
    show_default=True,
    type=click.Path(),
)
@click.option("--quick", is_flag=True, help="Low resolution and few samples (for CI).")
@click.option("--only", multiple=True, help="Only this figure (repeatable), e.g. fig3.")
@_look_options
def figures(
    out_dir: str, quick: bool, only: tuple[str, ...], quality: str | None, no_denoise: bool
) -> None:
    """The paper's figures from experiments/figures/*.toml, plus a contact sheet."""
    from harness.workflows.figures import make_figures

    check_output_dir(out_dir)
    t0 = time.perf_counter()
    results = make_figures(
        out_dir,
        quick=quick,
        only=list(only) or None,
        progress=sys.stderr.isatty(),
        quality=quality or "default",
        denoise=not no_denoise,
    )
    for r in results:
        if r.skipped:
            click.echo(f"{r.name:<8} {r.skipped}")
            continue
        click.echo(
            f"{r.name:<8} {r.seconds:6.1f} s  {r.image}" + (f"  {r.video}" if r.video else "")
        )
    dt = time.perf_counter() - t0
    made = sum(not r.skipped for r in results)
    skipped = f", {len(results) - made} skipped" if made < len(results) else ""
    sheet = " and a contact sheet" if made else ""
    click.echo(f"{made} figures{skipped}{sheet} in {out_dir} ({dt:.1f} s)")


@main.command("stimuli")
@click.argument("design_file", metavar="DESIGN.toml", type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(), help="Study folder.")
@_worker_options
@click.option("--force", is_flag=True, help="Render every stimulus again.")
@click.option(
    "--experiment",
    is_flag=True,
    help="Also write the browser experiment (OUT/experiment/index.html?participant=N).",
)
@_look_options
def stimuli_cmd(
    design_file: str,
    out_dir: str,
    workers: int,
    scheduler: str | None,
    scheduler_timeout: float,
    force: bool,
    experiment: bool,
    quality: str | None,
    no_denoise: bool,
) -> None:
    """Blinded user-study stimuli and participant orders from DESIGN.toml; resumable."""
    from harness.workflows.stimuli import generate_stimuli

    check_output_dir(out_dir)
    result = generate_stimuli(
        design_file,
        out_dir,
        workers=workers,
        scheduler=scheduler,
        scheduler_timeout=scheduler_timeout,
        force=force,
        progress=sys.stderr.isatty(),
        quality=quality,
        denoise=False if no_denoise else None,
    )
    click.echo(result.summary())
    if result.failed:
        labels = ", ".join(o.label for o in result.failed)
        click.echo(f"error: {len(result.failed)} stimulus job(s) failed: {labels}", err=True)
        sys.exit(1)
    if experiment:
        from harness.workflows.experiment import write_experiment

        folder = write_experiment(out_dir)
        click.echo(f"experiment in {folder}: open {(folder / 'index.html').as_uri()}?participant=1")


@main.command("analyze")
@click.argument("study_dir", metavar="STUDY_DIR", type=click.Path(file_okay=False))
@click.argument(
    "responses", metavar="RESPONSES...", nargs=-1, required=True, type=click.Path(dir_okay=False)
)
@click.option(
    "--out", "out_dir", type=click.Path(), help="Analysis folder (default STUDY_DIR/analysis)."
)
def analyze_cmd(study_dir: str, responses: tuple[str, ...], out_dir: str | None) -> None:
    """Join response CSVs with the unblinding key: tables, Bradley-Terry, a plot."""
    from harness.workflows.analyze import analyze

    r = analyze(study_dir, [Path(p) for p in responses], out=out_dir)
    unfinished = f", unfinished: {', '.join(r['incomplete'])}" if r["incomplete"] else ""
    click.echo(
        f"{r['responses']} responses of {len(r['participants'])} participants "
        f"({r['task']}{unfinished}); tables and analysis.png in {r['out_dir']}"
    )


@main.command()
@click.argument("suite", metavar="[SUITE]", required=False, type=click.Path(dir_okay=False))
@click.option("--out", "out_dir", required=True, type=click.Path(), help="Report folder.")
@click.option(
    "--update-golden", is_flag=True, help="Rewrite the goldens instead of comparing (review!)."
)
@click.option(
    "--golden-dir",
    type=click.Path(file_okay=False),
    help="Golden folder (default: the suite's golden_dir).",
)
def regress(suite: str | None, out_dir: str, update_golden: bool, golden_dir: str | None) -> None:
    """Nightly render regression: SUITE (default experiments/regress_suite.toml) against its
    goldens; writes OUT/report.html and OUT/summary.json; exit status 1 on any regression."""
    from harness.workflows.regress import DEFAULT_SUITE, run_regression

    check_output_dir(out_dir)
    if golden_dir is not None and update_golden:
        check_output_dir(golden_dir)
    report = run_regression(
        Path(suite) if suite else DEFAULT_SUITE,
        out_dir,
        update_golden=update_golden,
        golden_dir=golden_dir,
        progress=sys.stderr.isatty(),
    )
    click.echo(report.format_summary())
    sys.exit(report.exit_code)


@main.command()
@click.option("--out", "out_dir", default="renders/demo", show_default=True, type=click.Path())
@click.option("--quick", is_flag=True, help="Fewer frames (for smoke tests).")
@_look_options
def demo(out_dir: str, quick: bool, quality: str | None, no_denoise: bool) -> None:
    """The main job on the built-in procedural animations."""
    from harness.workflows.demo import run_demo

    check_output_dir(out_dir)
    summary = run_demo(
        Path(out_dir),
        quick=quick,
        progress=sys.stderr.isatty(),
        quality=quality or "default",
        denoise=not no_denoise,
    )
    click.echo(summary)


@main.command()
@click.option("--quick", is_flag=True, help="Smaller cases, one repetition (for smoke tests).")
@click.option("--repeat", type=click.IntRange(min=1), default=5, show_default=True)
@click.option(
    "--json", "json_path", type=click.Path(dir_okay=False), help="Also write results as JSON."
)
@click.option("--assets", type=click.Path(file_okay=False), help="Folder of the shared assets.")
@click.option("--render", "with_render", is_flag=True, help="Also benchmark Mitsuba rendering.")
@click.option(
    "--quality",
    "with_quality",
    is_flag=True,
    help="Also measure PSNR, relMSE and seconds of each quality preset, and flicker.",
)
@click.option(
    "--batch", "with_batch", is_flag=True, help="Also benchmark batch throughput (1 vs 2 workers)."
)
@click.option(
    "--baselines",
    "with_baselines",
    is_flag=True,
    help="Also time self-intersections and swept volumes.",
)
@click.option(
    "--effects",
    "with_effects",
    is_flag=True,
    help="Also time multiples and motion lines in a bake and in a render.",
)
@click.option(
    "--export",
    "with_export",
    is_flag=True,
    help="Also time smear export in each format (Knight spin, 31k cylinder).",
)
@click.option(
    "--commands",
    "with_commands",
    is_flag=True,
    help="Also time whole commands: start-up, a cylinder bake, a batch re-run.",
)
@click.option(
    "--scale",
    "with_scale",
    is_flag=True,
    help="Also bake the cylinder at 31k-1M vertices x 100-500 frames: seconds, peak memory.",
)
@_chunk_frames_option("With --scale: bake N frames at a time (smear bake --chunk-frames).")
@click.option(
    "--workers",
    type=click.IntRange(min=1),
    default=1,
    show_default=True,
    metavar="N",
    help="With --scale: bake with --workers N.",
)
@click.option(
    "--mapped",
    is_flag=True,
    help="With --scale: build each case's positions into a file and bake them memory-mapped.",
)
@click.option(
    "--case",
    "scale_cases",
    multiple=True,
    callback=_scale_case_option,
    metavar="NxT",
    help="With --scale: this case (vertices x frames, e.g. 1Mx300) instead of the table; "
    "repeatable.",
)
@click.option("--variant", help="Mitsuba variant for --render, --quality and --effects.")
def bench(
    quick: bool,
    repeat: int,
    json_path: str | None,
    assets: str | None,
    with_render: bool,
    with_quality: bool,
    with_batch: bool,
    with_baselines: bool,
    with_effects: bool,
    with_export: bool,
    with_commands: bool,
    with_scale: bool,
    chunk_frames: int | None,
    workers: int,
    mapped: bool,
    scale_cases: tuple[tuple[int, int], ...],
    variant: str | None,
) -> None:
    """Time the weights pre-process and stylize+stretch; measure peak memory."""
    from harness.workflows.bench import format_report, run_bench

    rows = run_bench(quick=quick, repeat=1 if quick else repeat, assets=assets)
    click.echo(format_report(rows))
    render_result = None
    if with_render:
        from harness.workflows.bench_render import format_render_report, run_render_bench

        render_result = run_render_bench(quick=quick, variant=variant)
        click.echo(format_render_report(render_result))
    quality_result = None
    if with_quality:
        from harness.workflows.bench_quality import format_quality_report, run_quality_bench

        quality_result = run_quality_bench(quick=quick, variant=variant)
        click.echo(format_quality_report(quality_result))
    baseline_rows = None
    if with_baselines:
        from harness.workflows.bench import format_baseline_report, run_baseline_bench

        baseline_rows = run_baseline_bench(quick=quick)
        click.echo(format_baseline_report(baseline_rows))
    effects_result = None
    if with_effects:
        from harness.workflows.bench_effects import format_effects_report, run_effects_bench

        effects_result = run_effects_bench(
            quick=quick, repeat=1 if quick else repeat, variant=variant
        )
        click.echo(format_effects_report(effects_result))
    export_rows = None
    if with_export:
        from harness.workflows.bench_export import format_export_report, run_export_bench

        export_rows = run_export_bench(quick=quick, repeat=1 if quick else repeat)
        click.echo(format_export_report(export_rows))
    e2e_result = None
    if with_commands:
        from harness.workflows.bench_e2e import format_e2e_report, run_e2e_bench

        e2e_result = run_e2e_bench(quick=quick, repeat=1 if quick else repeat)
        click.echo(format_e2e_report(e2e_result))
    scale_result = None
    if with_scale:
        from harness.workflows.bench_scale import format_scale_report, run_scale_bench

        scale_result = run_scale_bench(
            quick=quick,
            cases=scale_cases or None,
            chunk_frames=chunk_frames,
            workers=workers,
            mapped=mapped,
        )
        click.echo(format_scale_report(scale_result))
    batch_result = None
    if with_batch:
        from harness.workflows.bench import format_batch_report, run_batch_bench

        batch_result = run_batch_bench()
        click.echo(format_batch_report(batch_result))
    if json_path:
        from harness.allocator import malloc_settings
        from harness.io.manifest import base_manifest, write_json
        from smear.parallel import threads

        data = base_manifest("bench")
        data["settings"] = {"threads": threads(), "malloc": malloc_settings()}
        data["results"] = rows
        if render_result is not None:
            data["render"] = render_result
        if quality_result is not None:
            data["quality"] = quality_result
        if batch_result is not None:
            data["batch"] = batch_result
        if baseline_rows is not None:
            data["baselines"] = baseline_rows
        if effects_result is not None:
            data["effects"] = effects_result
        if export_rows is not None:
            data["export"] = export_rows
        if e2e_result is not None:
            data["e2e"] = e2e_result
        if scale_result is not None:
            data["scale"] = scale_result
        write_json(json_path, data)


if __name__ == "__main__":  # pragma: no cover
    main()
