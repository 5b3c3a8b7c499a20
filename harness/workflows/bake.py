"""``smear bake``: smear an animation and write per-frame meshes, an NPZ and a manifest.

Output folder layout::

    OUT/
      frames/frame_0000.ply ...   stretched mesh per frame, input connectivity, with vertex
                                  properties ``delta`` (delta_bar, Eq. 4) and ``beta`` (Eq. 5)
      smear.npz                   positions (T,n,3) stretched, faces (m,3), weights (T,n)
                                  delta_bar, beta (T,n), plus delta_hat (T,n), frames (T,)
                                  source frame of each output frame, times (T,), fps
      multiples.npz               ghost copies (styles with a ``multiples`` op): positions
                                  (T,K,n,3), opacity (T,K,n), times (T,K,n), faces
      lines.npz                   motion lines (styles with a ``lines`` op): points, width,
                                  opacity, line_offsets, frame_offsets, seeds
                                  (:mod:`harness.io.effects_npz`)
      export/NAME.usdc .glb .pc2  with ``export``: the bake as USD, glTF 2.0 binary or a PC2
                                  point cache (:mod:`harness.workflows.export`), written
                                  after the manifest (which does not list them)
      manifest.json               resolved options and style, input checksum, versions,
                                  git commit, timings

The folder is written atomically (:func:`harness.io.atomic.staged_output`): everything goes
into a hidden staging folder, published only when the bake is complete (``manifest.json``
last), so a failed re-bake leaves the previous bake untouched and no partial new one; a lock
stops a second bake into the same folder. Other entries of the folder (e.g. a ``render/``
folder of ``smear render``) are kept.
"""

from __future__ import annotations

import logging
import os
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import dataclass, field, replace
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray
from tqdm import tqdm

from harness.errors import InputError
from harness.io.atomic import staged_output
from harness.io.effects_npz import LINES_FILE, MULTIPLES_FILE, lines_arrays, multiples_arrays
from harness.io.load import source_checksum
from harness.io.manifest import base_manifest, write_json
from harness.io.mapped import release_pages
from harness.io.npzwrite import (
    NpzWriter,
    PreallocatedNpz,
    RowWriter,
    map_npz_array,
    npz_writer,
    save_npz,
)
from harness.io.ply import write_ply, write_ply_sequence
from harness.styles import (
    StyleSpec,
    apply_style_effects,
    build_effects,
    build_style,
    check_beta,
    default_style_spec,
    style_errors,
)
from smear import AnimatedMesh, SmearResult, Style, compute_weights, smear_animation
from smear.camera import to_camera_space
from smear.chunks import chunkable, clip_stats, iter_chunks, output_chunks, output_frames
from smear.pipeline import result_to_world, stretch_frames

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class BakeResult:
    """What :func:`bake` wrote and how long each stage took (seconds)."""

    out_dir: Path
    result: SmearResult
    timings: dict[str, float] = field(default_factory=dict)
    files: tuple[str, ...] = ()


def bake(
    anim: AnimatedMesh,
    out_dir: str | os.PathLike[str],
    *,
    style: StyleSpec | None = None,
    write_frames: bool = True,
    binary: bool = True,
    progress: bool = False,
    load_seconds: float | None = None,
    extra: dict[str, Any] | None = None,
    scene: Any = None,
    export: tuple[str, ...] = (),
    chunk_frames: int | str | None = "auto",
    workers: int = 1,
    scheduler: Any = None,
    scheduler_timeout: float | None = None,
) -> BakeResult:
    """Smear ``anim`` with ``style`` and write the results into ``out_dir``.

    Parameters
    ----------
    anim : AnimatedMesh
    out_dir : path
        Created if needed. A previous bake there is replaced only when this one is complete
        (its ``frames/``, ``smear.npz`` and ``manifest.json``; other entries are kept); a
        failure leaves it as it was.
    style : StyleSpec, optional
        Weight options and stylization chain (default: paper defaults, identity style).
    write_frames : bool
        Write one PLY per frame (``frames/``).
    binary : bool
        Binary (default) or ASCII PLY.
    progress : bool
        Show a progress bar while writing frames.
    load_seconds : float, optional
        Time spent loading the input, recorded in the manifest.
    extra : dict, optional
        More fields for the manifest (e.g. the command-line options).
    scene : harness.render.scene.SceneSpec, optional
        Whose camera (``fixed``, ``follow``, or the input's glTF camera with ``gltf``) a
        style with ``camera_space`` smears in (default: the studio scene's).
    export : tuple of str
        Interchange formats (``usd``, ``gltf``, ``pc2``) also written, into ``export/``
        (:mod:`harness.workflows.export`); timed as ``export_<format>``.
    chunk_frames : int, "auto" or None
        Bake this many frames at a time: the smeared positions of the whole clip are never
        in memory, nor, for a frame-local style without effects (:mod:`smear.chunks`), its
        weights and ``beta``; the files hold the same bytes as without it, and the
        result's ``positions`` (and the arrays not kept) are read-only memory maps of
        ``smear.npz``. Not with camera-space styles. ``"auto"`` (the default): see
        :func:`_auto_chunk` (chunks of :data:`AUTO_CHUNK_FRAMES` frames for a large clip of
        a frame-local style, the whole clip otherwise when it fits the memory budget);
        None: the whole clip.
    workers : int
        Share the clip's frames among this many local processes
        (:mod:`harness.workflows.bake_workers`; a frame-local style without effects, not in
        camera space): the same files as a serial bake.
    scheduler : str or distributed.Client, optional
        A Dask scheduler's address (``tcp://host:8786``) whose workers share the frames
        instead (the input and the output folder on a file system they all see).
    scheduler_timeout : float, optional
        Seconds to wait for the scheduler and a first worker (default: the batch runner's).

    Returns
    -------
    BakeResult

    Raises
    ------
    InputError
        The folder cannot be written (a file in the way, a full disk...), is in use by
        another run, or holds the output of another command.
    """
    out = Path(out_dir)
    if (
        chunk_frames is not None
        and chunk_frames != "auto"
        and (
            isinstance(chunk_frames, bool) or not isinstance(chunk_frames, int) or chunk_frames < 1
        )
    ):
        raise ValueError(f"chunk_frames must be an integer >= 1 or 'auto', got {chunk_frames!r}")
    if isinstance(workers, bool) or not isinstance(workers, int) or workers < 1:
        raise ValueError(f"workers must be an integer >= 1, got {workers!r}")
    spec = style or default_style_spec()
    with style_errors(spec):  # errors of the style name its file
        built = build_style(spec, anim)
    whole_clip = _whole_clip_reason(spec, built)
    parallel = workers > 1 or scheduler is not None
    if parallel:
        if whole_clip:
            raise InputError(
                spec.source,
                f"style {spec.name!r} cannot be shared among workers: {whole_clip}; "
                "drop --workers/--scheduler",
            )
        if scheduler is None:
            _check_local_workers(anim, workers)
    chunk_source = "given"
    if chunk_frames == "auto" or (chunk_frames is None and parallel):
        chunk_frames, chunk_source = _auto_chunk(
            anim, spec, frame_local=not whole_clip, workers=workers, parallel=parallel
        )
    if chunk_frames is not None and spec.weights.camera_space:
        raise InputError(
            spec.source,
            f"style {spec.name!r} smears in camera space, which bakes the whole clip at "
            "once: drop --chunk-frames (or camera_space)",
        )
    with staged_output(out, owned=BAKE_OUTPUTS, command="bake") as stage:
        camera = None
        if spec.weights.camera_space:
            from harness.render.camera_space import scene_camera

            camera, path = scene_camera(anim, scene)
            info = {"path": path}
            if path == "gltf" and scene is not None:
                from harness.render.scene import gltf_camera

                info["node"] = gltf_camera(anim, scene.camera)[0]
            extra = {**(extra or {}), "camera_space": info}
        # A writer thread overlaps what does not need the main one: the input's checksum
        # while the weights are computed, smear.npz while the PLY files are written
        # (hashing, CRCs and file writes release the GIL).
        with ThreadPoolExecutor(max_workers=1, thread_name_prefix="bake-writer") as writer:
            res, timings, files = _bake_into(
                anim,
                stage,
                writer,
                camera=camera,
                spec=spec,
                write_frames=write_frames,
                binary=binary,
                progress=progress,
                load_seconds=load_seconds,
                extra=extra
                if chunk_frames is None
                else {
                    **(extra or {}),
                    "chunk_frames": chunk_frames,
                    "chunk_frames_from": chunk_source,
                },
                chunk=chunk_frames,
                style=built,
                frame_local=not whole_clip,
                workers=workers,
                scheduler=scheduler,
                scheduler_timeout=scheduler_timeout,
            )
        if chunk_frames is not None:  # the positions as written, read when used
            res = res._replace(positions=map_npz_array(stage / "smear.npz", "positions"))
            npz_path = stage / "smear.npz"
            if res.delta_hat.shape[0] == 0:  # not kept in memory (see _bake_into)
                res = res._replace(delta_hat=map_npz_array(npz_path, "delta_hat"))
            if res.delta_bar.shape[0] == 0:  # computed by chunks (_bake_by_chunks)
                res = res._replace(
                    delta_bar=map_npz_array(npz_path, "weights"),
                    beta=map_npz_array(npz_path, "beta"),
                )
        if export:
            from harness.io.export.source import export_data
            from harness.workflows.export import default_path, export_bake

            data = export_data(
                anim,
                positions=res.positions,
                delta=res.delta_bar[res.frames],
                beta=res.beta,
                multiples=res.multiples,
                lines=res.lines,
            )
            for fmt in export:
                path = default_path(stage / "export", data.name, fmt)
                summary = export_bake(stage, fmt, path, data=data)
                timings[f"export_{fmt}"] = summary["write_seconds"]
                files.append(f"export/{path.name}")
    return BakeResult(out_dir=out, result=res, timings=timings, files=(*files, "manifest.json"))


def _whole_clip_reason(spec: StyleSpec, style: Style) -> str:
    """Why ``spec`` needs the whole clip in one place (its weights or effects are not
    computed a window at a time, :mod:`smear.chunks`), or "" when it does not."""
    if spec.effects:
        return f"it draws {' and '.join(spec.effects)}, computed over the whole clip"
    if spec.weights.camera_space:
        return "it smears in camera space, which bakes the whole clip at once"
    ok, reason = chunkable(style)
    return "" if ok else f"{reason} (it needs the whole clip)"


#: ``--chunk-frames auto`` bakes a frame-local style by chunks once a whole bake would
#: need more than this (frames x vertices x 120 bytes): measured with ``smear bench
#: --scale``, the chunked bake is then as fast as the whole one with half its memory or
#: less, while a small clip bakes faster whole (31k x 100: 0.62 s whole, 0.79 s chunked).
AUTO_CHUNK_ABOVE = 10**9
#: Frames per chunk ``auto`` takes for a frame-local style (when they fit the budget):
#: the fastest measured on the 250k x 100 cylinder (5.2-5.3 s at 10 frames, 6.1 s at 20,
#: 6.5 s at 40, 7.0 s at 5; one ``smear bench --scale --chunk-frames N`` run each).
AUTO_CHUNK_FRAMES = 10


#: Most local worker processes a bake starts (``--workers``).
MAX_LOCAL_WORKERS = 64


def _check_local_workers(anim: AnimatedMesh, workers: int) -> None:
    """Refuse local workers past :data:`MAX_LOCAL_WORKERS`, or more than the memory
    budget can hold baking a frame at a time each (before any is started); warn when
    they outnumber the cores."""
    from harness.budget import chunked_bake_bytes, format_bytes, memory_limit

    if workers > MAX_LOCAL_WORKERS:
        raise InputError(
            anim.source,
            f"--workers {workers}: at most {MAX_LOCAL_WORKERS} local processes "
            "(use --scheduler for a cluster)",
        )
    need = workers * chunked_bake_bytes(anim.n_vertices, 1)
    if need > memory_limit():
        raise InputError(
            anim.source,
            f"{workers} workers would need {format_bytes(need)} even a frame at a time; "
            f"the limit is {format_bytes(memory_limit())}: fewer --workers or more "
            "--max-memory",
        )
    cores = os.cpu_count() or 1
    if workers > cores:
        log.warning("more workers (%d) than cores (%d): they will take turns", workers, cores)


def _auto_chunk(
    anim: AnimatedMesh, spec: StyleSpec, *, frame_local: bool, workers: int, parallel: bool
) -> tuple[int | None, str]:
    """``--chunk-frames auto``: the whole clip when its bake fits the memory budget and
    either is small (:data:`AUTO_CHUNK_ABOVE`) or its style needs the whole clip for its
    weights; else chunks of :data:`AUTO_CHUNK_FRAMES` frames for a frame-local style,
    fewer when the budget asks (:func:`harness.budget.chunk_frames_for`); never for a
    camera-space style (whole). Returns the choice and how it was made."""
    from harness.budget import (
        BAKE_BYTES_PER_VERTEX_FRAME,
        chunk_frames_for,
        format_bytes,
        memory_limit,
    )
    from harness.io.mapped import is_mapped
    from smear.chunks import weights_halo

    T, n = anim.n_frames, anim.n_vertices
    limit = memory_limit()
    whole = float(T) * n * BAKE_BYTES_PER_VERTEX_FRAME
    need = f"needs about {format_bytes(whole)}"
    if spec.weights.camera_space:
        return None, f"auto: the whole clip (camera space; {need})"
    if not parallel and whole <= limit and (whole <= AUTO_CHUNK_ABOVE or not frame_local):
        return None, f"auto: the whole clip ({need})"
    resident = 0 if is_mapped(anim.X) else anim.X.nbytes
    processes = workers if parallel else 1
    fit = chunk_frames_for(
        n, halo=weights_halo(spec.weights), processes=processes, resident=resident
    )
    c = min(fit, AUTO_CHUNK_FRAMES) if frame_local else fit
    c = max(1, min(c, -(-T // max(1, processes)), T))
    why = "fits" if c == fit else "of a frame-local style, within"
    return c, f"auto: {c} frames per chunk ({why} {format_bytes(limit)}; the whole clip {need})"


#: The entries of a bake folder (replaced by a re-bake; anything else there is kept).
BAKE_OUTPUTS = ("frames", "smear.npz", "multiples.npz", "lines.npz", "export", "manifest.json")


def _smear_arrays(res: SmearResult, anim: AnimatedMesh) -> dict[str, Any]:
    """The arrays of ``smear.npz`` but ``positions`` (:func:`_npz_entries`) of a result."""
    identity = bool(np.array_equal(res.frames, np.arange(res.delta_bar.shape[0])))
    return _npz_entries(
        anim,
        delta_hat=res.delta_hat if identity else res.delta_hat[res.frames],
        weights=res.delta_bar if identity else res.delta_bar[res.frames],
        beta=res.beta,
        frames=res.frames,
    )


def _npz_entries(
    anim: AnimatedMesh, *, delta_hat: Any, weights: Any, beta: Any, frames: Any
) -> dict[str, Any]:
    """``smear.npz`` but ``positions``, in the file's order (``positions`` comes last, so
    that a chunked bake can write these first and stream the frames; ``delta_hat`` first,
    so that it can let it go as soon as it is written). The ``(S,n)`` entries may be
    arrays, or ``(dtype, shape)`` for a :class:`~harness.io.npzwrite.PreallocatedNpz`."""
    return {
        "delta_hat": delta_hat,
        "faces": anim.F,
        "weights": weights,
        "beta": beta,
        "frames": frames,
        "times": anim.times,
        "fps": np.float64(anim.fps),
    }


def _write_smear_npz(out: Path, res: SmearResult, anim: AnimatedMesh) -> float:
    """Write ``smear.npz`` (the smeared result of ``anim``) into ``out``; the seconds."""
    return _write_npz(out / "smear.npz", {**_smear_arrays(res, anim), "positions": res.positions})


class _StreamedNpz:
    """``smear.npz`` written by the writer thread while the frames are stretched in
    chunks: :meth:`start` (the first array), :meth:`open` (the other arrays but
    ``positions``; each is forgotten once written), :meth:`put` for each chunk of
    positions, :meth:`finish`; each call is submitted to the one writer
    thread, so they run in order."""

    def __init__(self, path: Path, shape: tuple[int, ...], rest: dict[str, Any]) -> None:
        self.path, self.shape, self.rest = path, shape, rest
        self._w: NpzWriter | None = None

    def start(self) -> None:
        """Create the file and write its first array (``delta_hat``), then let it go."""
        self._w = npz_writer(self.path)
        name = next(iter(self.rest))
        self._w.write(name, self.rest.pop(name))

    def open(self) -> None:
        assert self._w is not None
        for name in list(self.rest):
            self._w.write(name, self.rest.pop(name))  # written: need not stay in memory
        self._entry = self._w.begin("positions", np.float64, self.shape)

    def put(self, block: NDArray[np.float64]) -> None:
        self._entry.write(block)

    def finish(self) -> None:
        assert self._w is not None
        self._entry.close()
        self._w.close()

    def abandon(self) -> None:
        """Close the file after an error (the staging folder is discarded)."""
        if self._w is not None:
            try:
                self._w.close()
            except Exception:  # the first error is the one raised
                pass


def _check_positions(P: NDArray[np.float64], anim: AnimatedMesh, spec: StyleSpec) -> None:
    """Refuse smeared positions that are not finite, naming the style and its file."""
    if not np.isfinite(P).all():
        raise InputError(
            anim.source,
            f"smearing with style {spec.name!r} ({spec.source}) gave NaN or infinite "
            "positions (an input of absurd scale, or a style's factors too large)",
        )


def _write_frames(
    paths: list[Path],
    P: NDArray[np.float64],
    F: NDArray[Any],
    props: dict[str, NDArray[np.float64]],
    *,
    binary: bool,
    bar: Any,
    reuse: dict[str, Any] | None = None,
) -> None:
    """The PLY files of the frames ``P`` (one per path), ``bar`` updated after each;
    ``reuse`` keeps the encoded faces for the next chunk (:func:`write_ply_sequence`)."""
    if binary:
        write_ply_sequence(paths, P, F, vertex_properties=props, on_frame=bar.update, reuse=reuse)
        return
    for j, path in enumerate(paths):
        write_ply(
            path, P[j], F, vertex_properties={k: a[j] for k, a in props.items()}, binary=False
        )
        bar.update()


def _stream_frames(
    out: Path,
    writer: ThreadPoolExecutor,
    anim: AnimatedMesh,
    res: SmearResult,
    *,
    spec: StyleSpec,
    chunk: int,
    write_frames: bool,
    binary: bool,
    progress: bool,
    delta_out: NDArray[np.float64],
    npz: _StreamedNpz,
) -> tuple[float, float, list[str]]:
    """Stretch the output frames ``chunk`` at a time (Eq. 6, each frame on its own, so
    the same numbers as the whole clip at once) and write each chunk's PLY files here and
    its rows of ``smear.npz`` on the writer thread: at most two chunks of positions exist
    at a time. ``npz`` holds the file's other arrays (:func:`_smear_arrays`), written
    first and then let go; ``res`` need not hold ``delta_hat`` (``npz`` has it). Returns
    the seconds spent stretching, the largest displacement and the files written."""
    S = res.beta.shape[0]
    try:
        # delta_hat written (and let go) before the chunk buffers exist: the bake's peak
        # is then the input, delta_hat and delta_bar, whichever way it goes
        writer.submit(npz.start).result()
    except BaseException:
        writer.submit(npz.abandon).result()
        raise
    pending = writer.submit(npz.open)
    frame_dir = out / "frames"
    names = [f"frame_{f:04d}.ply" for f in range(S)]
    if write_frames:
        frame_dir.mkdir(exist_ok=True)
    stretch_s, max_disp = 0.0, 0.0
    # two buffers in turn: one being written by the writer thread while the next chunk is
    # stretched into the other (no fresh allocation per chunk)
    width = min(chunk, S)
    buffers = [np.empty((width, anim.n_vertices, 3)) for _ in range(min(2, -(-S // width)))]
    reuse: dict[str, Any] = {}  # the PLY faces and header, encoded once
    try:
        with tqdm(
            total=S, desc="writing frames", unit="frame", disable=not progress, leave=False
        ) as bar:
            for i, c0 in enumerate(range(0, S, chunk)):
                c = slice(c0, min(S, c0 + chunk))
                t0 = time.perf_counter()
                # this buffer's last write (two chunks back) was waited for a chunk ago
                P = buffers[i % 2][: c.stop - c0]
                beta = res.beta[c]
                if spec.elongate:
                    stretch_frames(anim.X, beta, res.frames[c], out=P)
                else:
                    np.take(anim.X, res.frames[c], axis=0, out=P)
                stretch_s += time.perf_counter() - t0
                _check_positions(P, anim, spec)
                pending.result()  # the previous chunk is written: at most two in memory
                pending = writer.submit(npz.put, P)
                max_disp = max(max_disp, _max_displacement(P, anim.X, res.frames[c]))
                release_pages(anim.X)  # a memory-mapped clip: the frames read leave memory
                if write_frames:
                    props = {"delta": delta_out[c], "beta": beta}
                    paths = [frame_dir / name for name in names[c]]
                    _write_frames(paths, P, anim.F, props, binary=binary, bar=bar, reuse=reuse)
                else:
                    bar.update(c.stop - c0)
            pending.result()
            writer.submit(npz.finish).result()
    except BaseException:
        pending.cancel()
        writer.submit(npz.abandon).result()
        raise
    files = [f"frames/{name}" for name in names] if write_frames else []
    return stretch_s, max_disp, files


def _chunk_frames_out(
    anim: AnimatedMesh,
    spec: StyleSpec,
    ch: Any,
    P: NDArray[np.float64],
    lo: dict[str, float],
    hi: dict[str, float],
) -> tuple[float, float]:
    """The stretched frames of output chunk ``ch`` (a :class:`smear.chunks.OutputChunk`)
    into ``P`` (Eq. 6; held frames of stepped timing stretched once), checked finite;
    ``lo``/``hi`` widened to the ranges of its source rows' weights and of its ``beta``
    (as the whole bake's manifest has them). Returns the seconds stretching took and the
    chunk's largest displacement (shared by the serial chunked bake and its workers)."""
    t0 = time.perf_counter()
    if spec.elongate:
        stretch_frames(anim.X, ch.beta, ch.frames, out=P)
    else:
        np.take(anim.X, ch.frames, axis=0, out=P)
    seconds = time.perf_counter() - t0
    _check_positions(P, anim, spec)
    for name, rows in (("weights", ch.source.delta_bar), ("beta", ch.beta)):
        lo[name] = min(lo[name], float(rows.min()))
        hi[name] = max(hi[name], float(rows.max()))
    return seconds, _max_displacement(P, anim.X, ch.frames)


def _chunk_rows(ch: Any, P: NDArray[np.float64]) -> dict[str, NDArray[np.float64]]:
    """Chunk ``ch``'s rows of each of :data:`ROW_ENTRIES`."""
    return {"delta_hat": ch.delta_hat, "weights": ch.delta_bar, "beta": ch.beta, "positions": P}


def _chunk_plys(
    out: Path,
    anim: AnimatedMesh,
    ch: Any,
    P: NDArray[np.float64],
    *,
    binary: bool,
    bar: Any,
    reuse: dict[str, Any] | None = None,
) -> None:
    """The PLY files of chunk ``ch``'s frames ``P`` into ``out/frames`` (``reuse``: one
    dict for all the chunks of a bake, see :func:`_write_frames`)."""
    paths = [out / "frames" / f"frame_{f:04d}.ply" for f in range(ch.start, ch.stop)]
    props = {"delta": ch.delta_bar, "beta": ch.beta}
    _write_frames(paths, P, anim.F, props, binary=binary, bar=bar, reuse=reuse)


def _chunked_result(
    anim: AnimatedMesh, write_frames: bool, lo: dict[str, float], hi: dict[str, float]
) -> tuple[SmearResult, list[str], dict[str, list[float]]]:
    """What a bake by chunks returns: a result of empty arrays (:func:`bake` maps them
    from ``smear.npz``, whose ``(T,n)`` arrays have a row per output frame, so its
    ``frames`` are the identity, whatever the file's), the files written and the
    manifest's ranges."""
    T, n = anim.n_frames, anim.n_vertices
    empty = np.empty((0, n))
    res = SmearResult(
        positions=np.empty((0, n, 3)),
        delta_hat=empty,
        delta_bar=empty,
        beta=empty,
        frames=np.arange(T, dtype=np.int64),
    )
    files = [f"frames/frame_{f:04d}.ply" for f in range(T)] if write_frames else []
    files.append("smear.npz")
    ranges = {
        "delta_bar_range": [lo["weights"], hi["weights"]],
        "beta_range": [lo["beta"], hi["beta"]],
    }
    return res, files, ranges


#: The entries of ``smear.npz`` a chunked bake computes row by row (the holes of its
#: :class:`~harness.io.npzwrite.PreallocatedNpz`).
ROW_ENTRIES = ("delta_hat", "weights", "beta", "positions")


def _preallocated_npz(out: Path, anim: AnimatedMesh, style: Style) -> PreallocatedNpz:
    """``smear.npz`` laid out in the whole bake's order with its ``(T,n)`` entries and
    ``positions`` as holes, to be written in place a chunk (or a range) at a time; its
    ``frames`` are the source frame of each output frame (:func:`smear.chunks.
    output_frames`: held frames with stepped timing)."""
    T, n = anim.n_frames, anim.n_vertices
    rows = (np.float64, (T, n))
    entries = _npz_entries(
        anim, delta_hat=rows, weights=rows, beta=rows, frames=output_frames(style, T)
    )
    return PreallocatedNpz(out / "smear.npz", {**entries, "positions": (np.float64, (T, n, 3))})


def _bake_by_chunks(
    out: Path,
    writer: ThreadPoolExecutor,
    anim: AnimatedMesh,
    *,
    spec: StyleSpec,
    style: Style,
    chunk: int,
    write_frames: bool,
    binary: bool,
    progress: bool,
    timings: dict[str, float],
) -> tuple[SmearResult, list[str], float, dict[str, list[float]]]:
    """A chunked bake whose weights and style are computed a chunk at a time as well
    (:mod:`smear.chunks`; a frame-local style, no effects), in one pass: each chunk's
    weights, ``beta`` and stretched frames (Eq. 6) are computed, its rows written in
    place into the preallocated ``smear.npz`` by the writer thread (which carries each
    entry's CRC-32 along) and its PLY files here. No ``(T,n)`` array of the whole clip
    is held, and at most two chunks of positions. The result's arrays are empty
    (:func:`bake` maps them from ``smear.npz``). Returns it, the files, the largest
    displacement and the weights' ranges."""
    T, n = anim.n_frames, anim.n_vertices
    t0 = time.perf_counter()
    # a memory-mapped clip's pages are let go after each block (release_pages): what a
    # chunk read does not stay resident, so the peak does not grow with the clip
    stats = clip_stats(anim, spec.weights, style, on_block=lambda: release_pages(anim.X))
    npz = _preallocated_npz(out, anim, style)
    rows = RowWriter(npz.path, {name: npz.spec(name) for name in ROW_ENTRIES}, first=0)

    lo = {"weights": np.inf, "beta": np.inf}
    hi = {"weights": -np.inf, "beta": -np.inf}
    first_pass = time.perf_counter() - t0
    seconds = {"weights": first_pass, "stylize_stretch": 0.0}
    t_all = time.perf_counter()
    if write_frames:
        (out / "frames").mkdir(exist_ok=True)
    width = min(chunk, T)
    buffers = [np.empty((width, n, 3)) for _ in range(min(2, -(-T // width)))]
    max_disp = 0.0
    pending = None
    ply_reuse: dict[str, Any] = {}  # the PLY faces and header, encoded once
    try:
        chunks = output_chunks(
            iter_chunks(anim, chunk, options=spec.weights, style=style, stats=stats), style, T
        )
        with tqdm(
            total=T, desc="baking frames", unit="frame", disable=not progress, leave=False
        ) as bar:
            for i in range(-(-T // chunk)):
                t0 = time.perf_counter()
                with style_errors(spec):  # errors of the style name its file
                    ch = next(chunks)
                seconds["weights"] += time.perf_counter() - t0
                check_beta(spec, ch.beta)
                # this buffer's last write (two chunks back) was waited for a chunk ago
                P = buffers[i % 2][: ch.stop - ch.start]
                dt, disp = _chunk_frames_out(anim, spec, ch, P, lo, hi)
                seconds["stylize_stretch"] += dt
                max_disp = max(max_disp, disp)
                if pending is not None:
                    pending.result()  # the previous chunk is written: two in memory at most
                pending = writer.submit(rows.put, _chunk_rows(ch, P))  # in frame order
                if write_frames:
                    _chunk_plys(out, anim, ch, P, binary=binary, bar=bar, reuse=ply_reuse)
                else:
                    bar.update(ch.stop - ch.start)
                release_pages(anim.X)  # a memory-mapped clip: the frames read leave memory
            if pending is not None:
                pending.result()
        npz.finish({name: [rows.piece(name)] for name in ROW_ENTRIES})
    except BaseException:
        if pending is not None:
            pending.cancel()
        raise
    # weights: the first pass and each chunk's weights and beta; write: the rest of the
    # loop (PLY files, waits for the writer thread) and the archive's directory
    timings["weights"] = seconds["weights"]
    timings["stylize_stretch"] = seconds["stylize_stretch"]
    loop_weights = seconds["weights"] - first_pass
    timings["write"] = time.perf_counter() - t_all - loop_weights - seconds["stylize_stretch"]
    res, files, ranges = _chunked_result(anim, write_frames, lo, hi)
    return res, files, max_disp, ranges


def _bake_by_workers(
    out: Path,
    anim: AnimatedMesh,
    *,
    spec: StyleSpec,
    style: Style,
    chunk: int,
    workers: int,
    scheduler: Any,
    scheduler_timeout: float,
    write_frames: bool,
    binary: bool,
    timings: dict[str, float],
) -> tuple[SmearResult, list[str], float, dict[str, list[float]], dict[str, Any]]:
    """:func:`_bake_by_chunks` with the clip's frames shared among workers
    (:mod:`harness.workflows.bake_workers`): ``smear.npz`` is laid out here, each range
    writes its rows into it and its PLY frames, and the CRC-32s the ranges return make
    the archive whole. Returns what :func:`_bake_by_chunks` does and the workers' report
    for the manifest."""
    from harness.workflows.bake_workers import (
        INPUT_FILE,
        RangeJob,
        _worker_input,
        run_ranges,
        split_frames,
    )

    T = anim.n_frames
    t0 = time.perf_counter()
    stats = clip_stats(anim, spec.weights, style, on_block=lambda: release_pages(anim.X))
    release_pages(anim.X)
    npz = _preallocated_npz(out, anim, style)
    specs = {name: npz.spec(name) for name in ROW_ENTRIES}
    if write_frames:
        (out / "frames").mkdir(exist_ok=True)
    try:
        input_path = _worker_input(anim, out)
        timings["first_pass"] = time.perf_counter() - t0

        def jobs_for(count: int) -> list[RangeJob]:
            return [
                RangeJob(
                    input_path=input_path,
                    source=anim.source,
                    fps=float(anim.fps),
                    times=np.asarray(anim.times, dtype=np.float64),
                    out_dir=str(out.resolve()),
                    npz_path=str(Path(npz.path).resolve()),
                    specs=specs,
                    start=a,
                    stop=b,
                    chunk=chunk,
                    spec=spec,
                    scale=stats.scale,
                    peak_speed=stats.peak_speed,
                    write_frames=write_frames,
                    binary=binary,
                )
                for a, b in split_frames(T, count)
            ]

        t1 = time.perf_counter()
        jobs, results, count = run_ranges(
            jobs_for, workers=workers, scheduler=scheduler, scheduler_timeout=scheduler_timeout
        )
        timings["workers"] = time.perf_counter() - t1
        for stage in ("weights", "stylize_stretch"):  # summed over the ranges
            timings[stage] = sum(r["seconds"][stage] for r in results)
        timings["write_ranges"] = sum(r["seconds"]["write"] for r in results)
        t2 = time.perf_counter()
        npz.finish({name: [r["crc"][name] for r in results] for name in ROW_ENTRIES})
        timings["write"] = time.perf_counter() - t2
    finally:
        (out / INPUT_FILE).unlink(missing_ok=True)
    lo = {name: min(r["lo"][name] for r in results) for name in ("weights", "beta")}
    hi = {name: max(r["hi"][name] for r in results) for name in ("weights", "beta")}
    res, files, stat_ranges = _chunked_result(anim, write_frames, lo, hi)
    info = {
        "workers": count,
        "scheduler": None if scheduler is None else str(scheduler),
        "ranges": [[j.start, j.stop] for j in jobs],
        "chunk_frames": chunk,
        "seconds": [round(r["wall_s"], 3) for r in results],
        "peak_rss_bytes": [r["peak_rss_bytes"] for r in results],
        "processes": len({r["pid"] for r in results}),
    }
    max_disp = max(r["max_displacement"] for r in results)
    return res, files, max_disp, stat_ranges, info


def _write_npz(path: Path, arrays: dict[str, Any]) -> float:
    """Write ``arrays`` as the NPZ file ``path``; the seconds it took."""
    t0 = time.perf_counter()
    save_npz(path, arrays)
    return time.perf_counter() - t0


def _bake_into(
    anim: AnimatedMesh,
    out: Path,
    writer: ThreadPoolExecutor,
    *,
    spec: StyleSpec,
    write_frames: bool,
    binary: bool,
    progress: bool,
    load_seconds: float | None,
    extra: dict[str, Any] | None,
    camera: NDArray[np.float64] | None = None,
    chunk: int | None = None,
    style: Style | None = None,
    frame_local: bool = False,
    workers: int = 1,
    scheduler: Any = None,
    scheduler_timeout: float | None = None,
) -> tuple[SmearResult, dict[str, float], list[str]]:
    """The work of :func:`bake`, written into the (staging) folder ``out``; ``writer``
    takes the checksum and ``smear.npz``. With ``chunk``, the frames are stretched and
    written that many at a time (:func:`_stream_frames`) and the result's ``positions``
    is empty."""
    checksum = writer.submit(source_checksum, anim)
    timings: dict[str, float] = {}
    if load_seconds is not None:
        timings["load"] = load_seconds
    world_anim = anim
    if camera is not None:  # camera-space smears: computed in the camera's frame
        anim = to_camera_space(anim, camera)

    effects = build_effects(spec)
    if style is None:
        with style_errors(spec):
            style = build_style(spec, anim)
    # a frame-local style: weights and styles a chunk at a time too
    by_chunks = style if chunk is not None and frame_local else None
    ranges: dict[str, list[float]] | None = None
    workers_info: dict[str, Any] | None = None
    if by_chunks is not None and (workers > 1 or scheduler is not None):
        assert chunk is not None
        from harness.workflows.batch import DASK_TIMEOUT_S

        res, files, max_disp, ranges, workers_info = _bake_by_workers(
            out,
            anim,
            spec=spec,
            style=by_chunks,
            chunk=chunk,
            workers=workers,
            scheduler=scheduler,
            scheduler_timeout=DASK_TIMEOUT_S if scheduler_timeout is None else scheduler_timeout,
            write_frames=write_frames,
            binary=binary,
            timings=timings,
        )
        streamed, npz_done = True, None
    elif by_chunks is not None:
        assert chunk is not None
        res, files, max_disp, ranges = _bake_by_chunks(
            out,
            writer,
            anim,
            spec=spec,
            style=by_chunks,
            chunk=chunk,
            write_frames=write_frames,
            binary=binary,
            progress=progress,
            timings=timings,
        )
        streamed, npz_done = True, None
    else:
        t0 = time.perf_counter()
        weights = compute_weights(anim, spec.weights)
        timings["weights"] = time.perf_counter() - t0
        t0 = time.perf_counter()
        with style_errors(spec):  # errors of the style name its file
            res = smear_animation(
                anim,
                weights=spec.weights,
                style=style,
                precomputed=weights,
                effects=replace(effects, multiples=None, lines=None),
                positions=chunk is None,
            )
        check_beta(spec, res.beta)
        _check_positions(res.positions, anim, spec)
        timings["stylize_stretch"] = time.perf_counter() - t0
        # smear.npz is written by the writer thread while this one computes the effects (in
        # world space; in camera space it waits for the mapping back) and writes the PLYs
        streamed = chunk is not None
        npz_done = None
        if camera is None and not streamed:
            npz_done = writer.submit(_write_smear_npz, out, res, anim)
        if effects.any:
            res = apply_style_effects(anim, spec, effects, res, timings)
        if camera is not None:  # back to world space, each frame with its camera
            res = result_to_world(res, camera)
            anim = world_anim
            npz_done = writer.submit(_write_smear_npz, out, res, anim)
        identity = bool(np.array_equal(res.frames, np.arange(res.delta_bar.shape[0])))
        delta_out = res.delta_bar if identity else res.delta_bar[res.frames]
        if streamed:  # the frames a chunk at a time (smear.npz with them)
            assert chunk is not None
            t0 = time.perf_counter()
            # delta_hat is only written: once the writer thread has it in smear.npz, no
            # (T,n) copy of it stays in memory while the frames are stretched (the result
            # gets the file's array back, memory-mapped, like its positions)
            S = res.beta.shape[0]
            npz = _StreamedNpz(out / "smear.npz", (S, anim.n_vertices, 3), _smear_arrays(res, anim))
            if identity:  # (with held frames the file has delta_hat of the output frames)
                res = res._replace(delta_hat=np.empty((0, anim.n_vertices)))
            del weights
            stretch_s, max_disp, files = _stream_frames(
                out,
                writer,
                anim,
                res,
                spec=spec,
                chunk=chunk,
                write_frames=write_frames,
                binary=binary,
                progress=progress,
                delta_out=delta_out,
                npz=npz,
            )
            timings["stylize_stretch"] += stretch_s
            timings["write"] = time.perf_counter() - t0 - stretch_s
            files.append("smear.npz")
    multiples_res, lines_res = res.multiples, res.lines
    # then the effects' files, also while this thread writes the PLY files
    effect_files = [
        (name, writer.submit(_write_npz, out / name, arrays))
        for name, arrays in (
            (MULTIPLES_FILE, multiples_arrays(multiples_res, anim.F) if multiples_res else None),
            (LINES_FILE, lines_arrays(lines_res) if lines_res else None),
        )
        if arrays is not None
    ]
    if not streamed:
        t0 = time.perf_counter()
        files = []
    if write_frames and not streamed:
        frame_dir = out / "frames"
        frame_dir.mkdir(exist_ok=True)
        names = [f"frame_{f:04d}.ply" for f in range(anim.n_frames)]
        props = {"delta": delta_out, "beta": res.beta}
        with tqdm(
            total=len(names), desc="writing frames", unit="frame", disable=not progress, leave=False
        ) as bar:
            _write_frames(
                [frame_dir / n for n in names], res.positions, anim.F, props, binary=binary, bar=bar
            )
        files.extend(f"frames/{name}" for name in names)
    if npz_done is not None:  # the writer thread's smear.npz (its errors are raised here)
        npz_done.result()
        files.append("smear.npz")
        timings["write"] = time.perf_counter() - t0
        max_disp = _max_displacement(res.positions, anim.X, res.frames)
    for name, done in effect_files:  # seconds of each file on the writer thread
        timings[f"write_{name.split('.')[0]}"] = done.result()
        files.append(name)
    effect_stats: dict[str, Any] = {}
    if multiples_res is not None:
        op = multiples_res.opacity
        effect_stats["multiples"] = {
            "copies": int(op.shape[1]),
            "copies_drawn": int((op > 0).any(axis=2).sum()),
            "max_opacity": float(op.max()) if op.size else 0.0,
        }
    if lines_res is not None:
        seg = np.linalg.norm(np.diff(lines_res.points, axis=0), axis=1)
        inner = np.ones(seg.size, dtype=bool)
        inner[lines_res.line_offsets[1:-1] - 1] = False  # no segment across two lines
        effect_stats["lines"] = {
            "seeds": int(lines_res.seed_faces.size),
            "lines": int(lines_res.line_offsets.size - 1),
            "points": int(lines_res.points.shape[0]),
            "total_length": float(seg[inner].sum()) if seg.size else 0.0,
        }

    manifest = base_manifest("bake")
    manifest.update(
        {
            "input": {
                "source": anim.source,
                "sha256": checksum.result(),
                "clip": anim.clip,
                "fps": anim.fps,
                "frames": anim.n_frames,
                "vertices": anim.n_vertices,
                "faces": anim.n_faces,
                "bones": anim.n_bones,
                "first_time": float(anim.times[0]),
            },
            "style": spec.to_dict(),
            "effects": {"elongate": spec.elongate, **effect_stats},
            "outputs": files,
            "timings_s": timings,
            "stats": {
                **(
                    ranges
                    or {
                        "delta_bar_range": [
                            float(res.delta_bar.min()),
                            float(res.delta_bar.max()),
                        ],
                        "beta_range": [float(res.beta.min()), float(res.beta.max())],
                    }
                ),
                "max_displacement": max_disp,
            },
        }
    )
    if workers_info is not None:
        manifest["workers"] = workers_info
    if extra:
        manifest["options"] = extra
    write_json(out / "manifest.json", manifest)
    return res, timings, files


def _max_displacement(P: NDArray[np.float64], X: NDArray[np.float64], frames: Any) -> float:
    """Largest distance between a smeared vertex and its input position (chunks of frames,
    no full-size temporary)."""
    best = 0.0
    T = P.shape[0]
    frames = np.asarray(frames)
    step = max(1, (1 << 22) // max(1, 24 * P.shape[1]))
    for t0 in range(0, T, step):
        f = frames[t0 : t0 + step]
        # consecutive frames (no stepped timing) as a slice: no gathered copy of X
        run = f.size > 0 and bool((np.diff(f) == 1).all())
        d = P[t0 : t0 + step] - (X[int(f[0]) : int(f[-1]) + 1] if run else X[f])
        best = max(best, float(np.einsum("tnc,tnc->tn", d, d).max(initial=0.0)))
    return float(np.sqrt(best))
