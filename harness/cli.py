"""The ``smear`` command line."""

from __future__ import annotations

import dataclasses
import logging
import sys
import time
from pathlib import Path
from typing import Any

import click

from harness.errors import InputError
from harness.load import load_animation, parse_frame_range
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


@click.group(cls=_Group)
@click.option("-v", "--verbose", count=True, help="More log output (-vv for debug).")
@click.option("-q", "--quiet", is_flag=True, help="Only warnings and errors.")
@click.version_option(package_name="smear-frames")
def main(verbose: int, quiet: bool) -> None:
    """Smear frames for animated meshes (Basset, Bénard, Barla 2023)."""
    level = logging.WARNING if quiet else (logging.DEBUG if verbose > 1 else logging.INFO)
    logging.basicConfig(level=level, format="%(levelname)s %(name)s: %(message)s", force=True)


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
@click.option("--fps", type=float, help="Sampling rate (default 24).")
def info(input_path: str, clip: str | None, fps: float | None) -> None:
    """Frames, fps, vertices, faces, bones and clips of INPUT."""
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
    click.echo(f"parts     {len(anim.part_names)}")
    if anim.attributes:
        click.echo(f"attributes {', '.join(sorted(anim.attributes))}")
    if Path(input_path).suffix.lower() in (".gltf", ".glb"):
        from harness.gltf import list_clips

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
) -> StyleSpec:
    spec = load_style(style_file) if style_file else default_style_spec()
    changes: dict[str, Any] = {}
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
    return spec


@main.command()
@click.argument("input_path", metavar="INPUT")
@click.option(
    "--out", "out_dir", required=True, type=click.Path(file_okay=False), help="Output folder."
)
@click.option("--clip", help="glTF clip by name or index (default: the first).")
@click.option("--fps", type=float, help="Sampling rate (default 24).")
@click.option("--frames", "frame_range", help="Keep frames A:B (Python slice).")
@click.option("--style", "style_file", type=click.Path(dir_okay=False), help="Style TOML file.")
@click.option("--smoothing", type=click.IntRange(min=0), help="Eq. (4) half window k (default 2).")
@click.option("--velocity", type=click.Choice(["central", "forward"]), help="Finite difference.")
@click.option("--no-skeleton", is_flag=True, help="Ignore the skeleton: n = v, c = centroid.")
@click.option("--per-part", is_flag=True, help="Without skeleton: one body part per mesh part.")
@click.option("--no-bone-axis", is_flag=True, help="Ablation: planes not through the bone axis.")
@click.option("--no-collinearity", is_flag=True, help="Ablation: no collinearity weighting.")
@click.option("--naive", is_flag=True, help="Baseline weights n.v ([JK05]).")
@click.option("--no-ply", is_flag=True, help="Skip the per-frame PLY files.")
@click.option("--ascii", "ascii_ply", is_flag=True, help="Write ASCII PLY.")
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
    no_ply: bool,
    ascii_ply: bool,
) -> None:
    """Smear INPUT and write per-frame PLY meshes, smear.npz and manifest.json."""
    from harness.bake import bake as run_bake

    spec = _style_from_options(
        style_file,
        smoothing=smoothing,
        velocity=velocity,
        no_skeleton=no_skeleton,
        per_part=per_part,
        no_bone_axis=no_bone_axis,
        no_collinearity=no_collinearity,
        naive=naive,
    )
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
    )
    t = result.timings
    click.echo(
        f"baked {anim.n_frames} frames x {anim.n_vertices} vertices ({spec.name}) into "
        f"{result.out_dir}: load {t['load']:.2f} s, weights {t['weights']:.2f} s, "
        f"stylize+stretch {t['stylize_stretch']:.2f} s, write {t['write']:.2f} s"
    )


@main.command()
@click.option(
    "--out", "out_dir", default="renders/demo", show_default=True, type=click.Path(file_okay=False)
)
@click.option("--quick", is_flag=True, help="Fewer frames (for smoke tests).")
def demo(out_dir: str, quick: bool) -> None:
    """The main job on the built-in procedural animations."""
    from harness.demo import run_demo

    summary = run_demo(Path(out_dir), quick=quick, progress=sys.stderr.isatty())
    click.echo(summary)


@main.command()
@click.option("--quick", is_flag=True, help="Smaller cases, one repetition (for smoke tests).")
@click.option("--repeat", type=click.IntRange(min=1), default=5, show_default=True)
@click.option(
    "--json", "json_path", type=click.Path(dir_okay=False), help="Also write results as JSON."
)
@click.option("--assets", type=click.Path(file_okay=False), help="Folder of the shared assets.")
def bench(quick: bool, repeat: int, json_path: str | None, assets: str | None) -> None:
    """Time the weights pre-process and stylize+stretch; measure peak memory."""
    from harness.bench import format_report, run_bench

    rows = run_bench(quick=quick, repeat=1 if quick else repeat, assets=assets)
    click.echo(format_report(rows))
    if json_path:
        from harness.manifest import base_manifest, write_json

        data = base_manifest("bench")
        data["results"] = rows
        write_json(json_path, data)


if __name__ == "__main__":  # pragma: no cover
    main()
