"""One entry point for every input: glTF, NPZ caches, OBJ/PLY sequences, built-ins.

An uncompressed ``.npz`` cache's positions are memory-mapped (see
:mod:`harness.io.npzcache`): they are not held in memory, so :func:`load_animation` checks
the memory budget of a chunked bake (one frame at a time,
:func:`harness.budget.chunked_bake_bytes`) rather than of a whole-clip bake,
:func:`select_frames` keeps them mapped, and :func:`source_checksum` never holds more
than a block of them resident.
"""

from __future__ import annotations

import dataclasses
import glob
import hashlib
import os
from pathlib import Path

import numpy as np

from harness.budget import check_allocation, check_frames, chunked_bake_bytes
from harness.errors import InputError
from harness.io.mapped import is_mapped, row_blocks
from smear import AnimatedMesh, AnimationError, Skeleton

BUILTIN_PREFIX = "builtin:"
GLTF_SUFFIXES = (".gltf", ".glb")
MESH_SUFFIXES = (".obj", ".ply")
#: Bytes of mapped positions hashed at a time by :func:`source_checksum`.
_HASH_BLOCK_BYTES = 1 << 23


def load_animation(
    source: str | os.PathLike[str],
    *,
    clip: str | int | None = None,
    fps: float | None = None,
    frames: tuple[int | None, int | None] | None = None,
) -> AnimatedMesh:
    """Load an animated mesh from any supported source.

    Parameters
    ----------
    source : str or path-like
        ``builtin:NAME`` (see :mod:`harness.procedural`), a ``.gltf``/``.glb`` file, a
        ``.npz`` cache, or a folder / glob pattern of per-frame ``.obj``/``.ply`` files.
    clip : str or int, optional
        glTF animation clip by name or index (default: the first).
    fps : float, optional
        Sampling rate. glTF clips and built-ins are sampled at this rate (default 24);
        for caches and mesh sequences it relabels the frames' rate.
    frames : (start, stop), optional
        Keep frames ``start:stop`` (Python slice semantics) after loading.

    Raises
    ------
    InputError
        Unknown format, missing file, or a loader's error (always naming the source); an
        animation whose bake would exceed the memory budget (:mod:`harness.budget`; the
        loaders check it before allocating the frames). When the positions are
        memory-mapped (an uncompressed ``.npz`` cache), the check is of a chunked bake
        one frame at a time (:func:`harness.budget.chunked_bake_bytes`), not of the whole
        clip.
    """
    src = os.fspath(source)
    if fps is not None and not (np.isfinite(fps) and fps > 0):
        raise InputError(src, f"fps must be positive, got {fps}")
    try:
        anim = _dispatch(src, clip=clip, fps=fps)
    except AnimationError as err:
        raise InputError(src, str(err).removeprefix(f"{src}: ")) from None
    # The loaders check the budget before allocating; this also covers what they could not
    # (a built-in at its default size), so every command refuses the same animations.
    if is_mapped(anim.X):  # not in memory: a bake can go a chunk of frames at a time
        need = chunked_bake_bytes(anim.n_vertices, 1)
        check_allocation(
            src,
            "a chunked bake of this memory-mapped animation",
            need,
            detail=f"one frame at a time, {anim.n_vertices} vertices",
        )
    else:
        check_frames(src, "a bake of this animation", anim.n_frames, anim.n_vertices)
    if frames is not None:
        anim = select_frames(anim, *frames)
    return anim


def _dispatch(src: str, *, clip: str | int | None, fps: float | None) -> AnimatedMesh:
    if src.startswith(BUILTIN_PREFIX):
        from harness.procedural import BUILTINS, load_builtin

        if clip is not None:
            raise InputError(src, "built-in animations have no clips")
        name = src[len(BUILTIN_PREFIX) :]
        if name not in BUILTINS:
            raise InputError(src, f"unknown built-in (known: {', '.join(sorted(BUILTINS))})")
        return load_builtin(name, fps=fps or 24.0)
    path = Path(src)
    suffix = path.suffix.lower()
    if suffix in GLTF_SUFFIXES:
        from harness.io.gltf import load_gltf

        return load_gltf(path, clip=clip, fps=fps or 24.0)
    if clip is not None:
        raise InputError(src, "only glTF files have animation clips")
    if suffix == ".npz":
        from harness.io.npzcache import load_npz

        anim = load_npz(path)
        return dataclasses.replace(anim, fps=fps) if fps else anim
    if path.is_dir() or glob.has_magic(src) or suffix in MESH_SUFFIXES:
        from harness.io.meshseq import load_mesh_sequence

        return load_mesh_sequence(src, fps=fps or 24.0)
    if not path.exists():
        raise InputError(src, "no such file or folder")
    raise InputError(
        src,
        "unknown input format (expected .gltf, .glb, .npz, a folder or glob of .obj/.ply "
        "frames, or builtin:NAME)",
    )


def select_frames(anim: AnimatedMesh, start: int | None, stop: int | None) -> AnimatedMesh:
    """Keep frames ``start:stop`` of an animation (skeleton and cameras included).

    The frames are basic slices (views, no copies): memory-mapped positions stay mapped,
    and, being a subset of checked positions, keep ``positions_checked``."""
    sl = slice(*slice(start, stop).indices(anim.n_frames)[:2])
    kept = sl.stop - sl.start
    if kept < 2:
        raise InputError(
            anim.source,
            f"frames {start}:{stop} keep {max(kept, 0)} of {anim.n_frames} frames; "
            "at least 2 needed",
        )
    skel = anim.skeleton
    if skel is not None:
        skel = Skeleton(
            joint_names=skel.joint_names,
            parents=skel.parents,
            heads=skel.heads[sl],
            tails=skel.tails[sl],
            world=None if skel.world is None else skel.world[sl],
        )
    cameras = {name: cam.at_frames(sl) for name, cam in anim.cameras.items()}
    return dataclasses.replace(
        anim,
        X=anim.X[sl],
        times=anim.times[sl],
        skeleton=skel,
        cameras=cameras,
        positions_checked=anim.positions_checked,
    )


def parse_frame_range(text: str) -> tuple[int | None, int | None]:
    """``"A:B"``, ``"A:"`` or ``":B"`` to a ``(start, stop)`` pair."""
    a, sep, b = text.partition(":")
    if not sep:
        raise ValueError(f"frame range must look like A:B, got {text!r}")
    try:
        return (int(a) if a.strip() else None, int(b) if b.strip() else None)
    except ValueError:
        raise ValueError(f"frame range must look like A:B with integers, got {text!r}") from None


def source_checksum(anim: AnimatedMesh) -> str:
    """SHA-256 identifying the input: of the file(s) for file inputs, of the sampled
    positions and faces for built-ins."""
    h = hashlib.sha256()
    src = anim.source
    files: list[Path] = []
    if not src.startswith(BUILTIN_PREFIX):
        p = Path(src)
        if p.is_file():
            files = [p]
            if p.suffix.lower() == ".gltf":
                files += sorted(p.parent.glob("*.bin"))
        elif p.is_dir():
            files = sorted(q for q in p.iterdir() if q.suffix.lower() in MESH_SUFFIXES)
        else:
            files = [Path(f) for f in sorted(glob.glob(src))]
    if files:
        for f in files:
            h.update(f.name.encode())
            with open(f, "rb") as fh:
                for block in iter(lambda: fh.read(1 << 20), b""):
                    h.update(block)
    else:
        h.update(src.encode())
        # the arrays' own buffers, not a bytes copy (a copy of a long clip's positions
        # was the largest allocation of a bake of a built-in)
        X = np.ascontiguousarray(anim.X)
        if is_mapped(X):  # a block of frames at a time, its pages released after it
            rows = max(1, _HASH_BLOCK_BYTES // max(1, X[0].nbytes))
            for block in row_blocks(X, rows):
                h.update(memoryview(block).cast("B"))
        else:
            h.update(memoryview(X).cast("B"))
        h.update(memoryview(np.ascontiguousarray(anim.F)).cast("B"))
    return h.hexdigest()
