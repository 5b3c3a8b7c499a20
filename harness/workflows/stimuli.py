"""User-study stimuli (``smear stimuli DESIGN.toml``): blinded videos and per-participant orders.

A design file declares factors, the conditions they make (a full factorial or a listed
subset), how videos are rendered, and how many participants see the conditions in which
order. Every condition becomes one stimulus, rendered as one resumable job of
:func:`harness.workflows.batch.run_payloads`.

Example (``experiments/study_demo.toml``)::

    name = "study-demo"
    seed = 0                     # one seed, split per stage (blinding, orders, rendering)
    participants = 4
    repetitions = 1              # times each condition is shown to each participant

    [video]                      # every key optional (these are the defaults)
    width = 1280                 # even (H.264 yuv420p); 720p by default
    height = 720
    fps = 24
    duration = 2.0               # seconds: every video has round(fps * duration) frames
    crf = 18
    spp = 4                      # samples of every pixel; the scene's adaptive sampling adds
                                 # 16 on average in the noisiest 20% (the default preset's)
    preset = "medium"            # x264 preset
    fit = "loop"                 # clip shorter than the video: "loop", "hold" or "strict"

    [[factors]]
    name = "style"               # levels name [styles.NAME] tables
    levels = ["none", "ours"]

    [[factors]]
    name = "intensity"           # global smear length, multiplies beta
    levels = [0.5, 1.5]

    [[factors]]
    name = "animation"           # levels name [animations.NAME] tables
    levels = ["bend"]

    [presentation]
    scheme = "full"              # "full" (factorial) or "subset" (with conditions = [...])
    order = "latin"              # "latin" (Williams design) or "shuffle"
    # no_repeat = true           # no condition twice in a row (checked for "latin")
    # max_tries = 100            # shuffle only: rejection-sampling tries per block
    # task = "rating"            # or "2afc" / "sequential": paired comparisons (below)
    # question = "..."           # what the page asks; loop = true; rating = {min, max, labels}

    [styles.none]                # the style-file format (weights + ops), or file = "x.toml"
    ops = [{ op = "scale", length = 0.0 }]

    [styles.ours]

    [animations.bend]
    source = "builtin:capsule_bend"   # or a file, relative to the design file
    frames = "8:32"                   # optional; clip = "Run" for glTF files

    [cameras.front]              # keys of the scene's [camera] section
    azimuth = 0.0

    [scene]                      # optional: light, ground, material (clay or gltf), camera,
    [scene.light]                # render (filter, max_depth, background); size, spp and
    key_intensity = 3.5          # seed come from [video] and the design seed

Factors
-------
``style`` (names of ``[styles.NAME]`` tables), ``intensity`` (non-negative numbers: a
``scale`` op of that length appended after the style's ops), ``animation`` (names of
``[animations.NAME]`` tables), ``camera`` (names of ``[cameras.NAME]`` tables, applied over
the scene's camera), ``stepped`` (integers >= 1: a ``stepped`` op with ``every`` = the level
appended last; 1 is full rate, 2 on twos, 3 on threes). A known factor left out of the
design takes its default: the only table of its kind if exactly one is defined, else the
identity style (named ``ours``) or the scene's camera; ``intensity`` 1 and ``stepped`` 1 add
no op; an animation is always needed. Unknown factors, keys, levels and tables are errors
(:class:`~harness.errors.InputError` naming the design file and the key).

Styles: effects, swept volumes and what the intensity scales
------------------------------------------------------------
A ``[styles.NAME]`` table is a style file's table (``weights``, ``ops``, ``elongate``), so
a condition can draw multiples and motion lines (``op = "multiples"`` / ``"lines"``) with
or without the elongated in-between (``elongate = false``): they are drawn over the
frame as in ``smear render`` (:mod:`harness.render.effects`), colored by the scene's
``[effects]`` section. Two keys belong to the design only:

``intensity``
    What an ``intensity`` level multiplies in this style: ``"beta"`` (the default: a
    ``scale`` op of that length appended after the style's ops, i.e. the smear length),
    ``"OP.KEY"`` (the numeric key ``KEY``, written explicitly, of the style's one ``OP``
    op, e.g. ``"multiples.span"``, ``"multiples.copies"``, ``"lines.length"``,
    ``"lines.count"``; an integer key must stay an integer), a list of those (``"beta"``
    included: ``["beta", "lines.length"]`` lengthens both), ``"window"``
    (swept volumes, their default) or ``"none"`` (the level changes nothing: a control).
    It may accompany ``file = "x.toml"``.
``baseline = "swept"``
    The condition shows the swept-volume baseline (:mod:`harness.baselines.swept`) instead
    of a smeared mesh: every shown frame ``f`` is replaced by the swept volume of the
    input over ``[f - window, f + window]`` (clamped to the clip, which is smeared and
    swept before a loop extends it), like the ``swept`` panels of ``smear figures``. Keys:
    ``window`` (integer frames each side, default 1: the paper's "one adjacent frame in
    the past and future"), ``grid_res`` (cells along the longest side of the window's
    bounding box, default 48: affordable, a fraction of a second per frame for the
    built-ins), ``steps`` (sub-steps per frame, default the fewest that move by at most a
    cell), ``rigid`` (default false: the marching-cubes path for every input, seconds per
    frame where libigl's rigid ``swept_volume`` takes tens), ``iso`` (the surface that many
    grid cells outside the swept solid, 0 to 2, default 0: about 0.5-1 keeps a part
    thinner than a cell, a blade swept edge-on, whole). No ``ops``/``weights``. The
    surface is a new mesh, so it is drawn in the clay color (``[scene.material] color``)
    even when the material is ``gltf``; the camera, lights and ground are those of the
    unsmeared frames, as for every condition. Its intensity scales ``window`` (which must
    stay a whole number of frames); a ``stepped`` factor other than 1 is an error.

Frames
------
Each animation is sampled at the video's ``fps`` (built-ins and glTF clips are evaluated at
that rate; caches and mesh sequences are shown at it frame for frame), cut to ``frames``,
and smeared as a whole. Every video has exactly ``N = round(fps * duration)`` frames
(Python's ``round``, halves to even). A clip of ``T >= N`` frames shows its first ``N``
frames; a shorter one is extended by ``fit``: ``loop`` (frame ``k`` shows clip frame
``k mod T``), ``hold`` (the last frame is held) or ``strict`` (an error). Smearing happens
before the extension, so a loop's seam is a cut, not a smeared jump.

Rendering
---------
The camera, the lights and the ground are placed for the *unsmeared* frames shown, so all
conditions of one animation and camera share the same framing and lighting: the smear is
the only thing that changes (the scene's ``camera.margin`` leaves room for it). All
stimuli share one sampler seed, drawn from the design seed. The MP4 is H.264 yuv420p at a
constant rate, written deterministically (:func:`harness.render.video.write_mp4`); the
poster PNG is the middle frame (index ``N // 2``) composited over white like the video.

Blinding
--------
A stimulus's id is the first 10 hex digits of ``HMAC-SHA256(key, condition)``, with the
condition as canonical JSON (``{"factor": level, ...}``, sorted keys) and a 32-byte key
drawn from the design seed's ``blind`` stage. Ids are stable for the same design and seed,
change with the seed, and say nothing about the condition without the key (which is never
written; ``manifest.csv`` is the unblinding table). File names, order files and
``run.log`` name stimuli by id only (jobs are labelled ``stim_<id>`` and run in the order
of their ids, not the design's condition order; the swept-volume baseline's log lines,
which would say what a job computes, are kept out of the log; job times are logged and
differ between conditions, a side channel to keep in mind before showing the log). The
job folders' ``manifest.json`` files hold the resolved job, condition included, like
``manifest.csv``: keep them, with ``manifest.csv`` and ``design.json``, away from
participants and from whoever rates blind.

Orders
------
``latin``: a Williams design over the ``n`` conditions. For even ``n`` it has ``n`` rows,
each a Latin-square row, and every ordered pair of distinct conditions follows each other
exactly once (first-order carry-over balance). For odd ``n`` no single square is
carry-over balanced, so the design has ``2n`` rows: the ``n`` rows and their mirror images;
the first ``n`` rows are still a Latin square (position balance over any ``n`` consecutive
participants) and carry-over is balanced over ``2n`` participants. Participant ``p``
(0-based) sees row ``(p + j) mod R`` in repetition block ``j`` (``R`` rows), so every block
is a Latin square over the participants as well. A Williams row never shows a condition
twice in a row; with ``no_repeat`` the design is checked for the one place where it could
happen, a block's last trial and the next block's first (only with 2 or 3 conditions and
several repetitions), and refused there.

``shuffle``: participant ``p`` gets generator ``p`` spawned from the ``order`` stage (adding
participants leaves the earlier orders unchanged); each repetition block is a uniform
random permutation of the conditions. With ``no_repeat``, a block whose first condition is
the previous block's last is redrawn (rejection sampling, so blocks stay uniform among the
valid ones) up to ``max_tries`` times; the one impossible case (one condition shown more
than once) is an error when the design is read.

Tasks: ratings and paired comparisons
-------------------------------------
``[presentation] task`` says what a trial shows: ``"rating"`` (the default: one stimulus,
rated; everything above) or a paired comparison, ``"2afc"`` (two stimuli side by side,
composed into one video or as two files) or ``"sequential"`` (one after the other). A pair
task compares the levels of one factor (``compare``) with the other factors equal: every
pair, or each level against a ``reference``, shown both ways round equally often, in a
Latin square over the ordered pairs or shuffled, with catch trials. Its keys, orders,
blinded pair ids and outputs are described in :mod:`harness.workflows.pairs`; the stimuli
are rendered exactly as for a rating study.

Outputs
-------
::

    OUT/stimuli/stim_<id>.mp4, .png   the blinded stimuli (hard links or copies)
    OUT/manifest.csv                  one row per stimulus: id, files, every factor's level,
                                      the resolved parameters, sha256 of the MP4 and PNG
    OUT/orders/participant_<p>.csv    participant, trial, blind_id, repetition, video, poster
                                      (pair tasks: participant, trial, id, kind, left, right,
                                      repetition, expected)
    OUT/trials.json                   every participant's trials for a browser experiment
                                      (schema in :mod:`harness.workflows.pairs`)
    OUT/design.json                   the resolved design (defaults filled, conditions listed)
    OUT/manifest.json                 seeds, versions, design checksum, variants, timings
    OUT/jobs/<id>-<hash>/             one job per stimulus (the videos and its manifest.json)
    OUT/run.log, OUT/failed/          the batch runner's log and failures
    OUT/pairs/, OUT/pairs.csv         pair tasks: composed side-by-side videos, the pairs' key

The unblinding key is ``manifest.csv`` (with ``pairs.csv`` for a pair task); ``design.json``
and the jobs' ``manifest.json`` files name the conditions too. Every other file names
stimuli and pairs by blinded id only. Everything but the ``manifest.json`` files and
``run.log`` (which hold times and command lines) is byte-identical for the same design,
seed and machine. Trials, repetitions and participants are numbered from 0 (in
``trials.json`` from 1, as a page shows them).
"""

from __future__ import annotations

import contextlib
import csv
import dataclasses
import glob
import hashlib
import hmac
import io
import itertools
import json
import logging
import math
import os
import shutil
import time
from collections.abc import Iterator, Mapping, Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.errors import InputError, read_toml
from harness.io.manifest import base_manifest, dumps_json, write_json
from harness.render.scene import RenderSettings
from harness.validate import (
    Where,
    as_float,
    as_int,
    check_clip,
    check_frame_range,
    fail,
    parse_frames,
    source_frame_count,
)
from harness.workflows.batch import JobOutcome, job_done, run_payloads
from harness.workflows.pairs import (
    TASK_KEYS,
    PairItem,
    PairTrial,
    TaskSpec,
    check_pair_orders,
    key_rows,
    lossless_name,
    order_rows,
    pair_orders,
    pair_payloads,
    parse_task,
    resolve_pairs,
    trials_document,
    used_catch_items,
)
from harness.workflows.runconfig import SWEPT_MAX_ISO

log = logging.getLogger(__name__)

FACTORS = ("style", "intensity", "animation", "camera", "stepped")
FIT_MODES = ("loop", "hold", "strict")
SCHEMES = ("full", "subset")
ORDERS = ("latin", "shuffle")
#: Upper bounds of the design's counts (a typo must not make a run that never ends).
MAX_PARTICIPANTS = 100_000
MAX_REPETITIONS = 1_000
MAX_VIDEO_FPS = 1_000.0
MAX_DURATION_S = 3_600.0
#: Hex digits of a blinded id (40 bits: collisions are checked, and practically never occur).
BLIND_ID_LENGTH = 10
#: The seed stages, in the order they are spawned from the design seed.
SEED_STAGES = ("blind", "order", "render")
RUNNER = "harness.workflows.stimuli:run_stimulus_job"

_TOP = {
    "name",
    "seed",
    "participants",
    "repetitions",
    "video",
    "factors",
    "presentation",
    "styles",
    "animations",
    "cameras",
    "scene",
}
_VIDEO_DEFAULTS: dict[str, Any] = {
    "width": 1280,
    "height": 720,
    "fps": 24,
    "duration": 2.0,
    "crf": 18,
    "spp": RenderSettings.spp,  # the scene's (adaptive sampling adds its own)
    "preset": "medium",
    "fit": "loop",
}
_FACTOR_KEYS = {"name", "levels"}
_PRESENTATION_KEYS = {"scheme", "conditions", "order", "no_repeat", "max_tries"}
_ANIMATION_KEYS = {"source", "clip", "frames"}
_SCENE_RENDER_FROM_VIDEO = {"width", "height", "spp", "seed"}
#: Keys of a design's style table that are not the style file format's.
_DESIGN_STYLE_KEYS = {"intensity"}
#: Baselines a style table may show instead of a smear (``baseline = "swept"``).
BASELINES = ("swept",)
_SWEPT_KEYS = {"name", "baseline", "window", "grid_res", "steps", "rigid", "iso", "intensity"}
#: Defaults of a swept-volume condition (see the module notes).
SWEPT_DEFAULTS: dict[str, Any] = {"window": 1, "grid_res": 48, "rigid": False}
MAX_SWEPT_WINDOW = 64


# ----------------------------------------------------------------------------- the design


@dataclass(frozen=True)
class VideoSpec:
    """How every stimulus video is encoded (see the module notes)."""

    width: int = 1280
    height: int = 720
    fps: float = 24.0
    duration: float = 2.0
    crf: float = 18.0
    spp: int = RenderSettings.spp
    preset: str = "medium"
    fit: str = "loop"

    @property
    def n_frames(self) -> int:
        """Frames of every video: ``round(fps * duration)``."""
        return round(self.fps * self.duration)

    def to_dict(self) -> dict[str, Any]:
        return dataclasses.asdict(self) | {"n_frames": self.n_frames}


@dataclass(frozen=True)
class Factor:
    name: str
    levels: tuple[Any, ...]


@dataclass(frozen=True)
class Presentation:
    scheme: str = "full"
    order: str = "latin"
    no_repeat: bool = False
    max_tries: int = 100


@dataclass(frozen=True)
class Stimulus:
    """One condition: its blinded id, the levels and the resolved parameters.

    Attributes
    ----------
    index : int
        Position of the condition in the design (factorial order, or the subset's order).
    blind_id : str
    condition : mapping factor -> level
        Only the design's factors.
    style : mapping
        The resolved style table (its ops followed by the intensity and stepped ops, or
        the keys scaled by the intensity); a swept-volume condition's table has
        ``baseline = "swept"``.
    style_name, animation_name, camera_name : str
        Level names (or defaults) of the style, animation and camera.
    intensity : float
    stepped : int
    animation : mapping
        ``source`` as written, ``clip``, ``frames``.
    camera : mapping
        Every key of the scene's camera section.
    intensity_scales : tuple of str
        What the intensity level multiplied (the style's ``intensity`` targets).
    """

    index: int
    blind_id: str
    condition: Mapping[str, Any]
    style_name: str
    style: Mapping[str, Any]
    style_base_dir: str
    intensity: float
    animation_name: str
    animation: Mapping[str, Any]
    animation_path: str
    camera_name: str
    camera: Mapping[str, Any]
    stepped: int
    intensity_scales: tuple[str, ...] = ("beta",)

    @property
    def video(self) -> str:
        return f"stim_{self.blind_id}.mp4"

    @property
    def poster(self) -> str:
        return f"stim_{self.blind_id}.png"


@dataclass(frozen=True)
class Trial:
    """One row of a participant's order."""

    participant: int
    trial: int
    blind_id: str
    repetition: int
    condition: int  # index of the stimulus (never written to the order files)


@dataclass(frozen=True)
class StudyDesign:
    """A design file resolved: factors, conditions as stimuli, orders' inputs, video."""

    name: str
    seed: int
    participants: int
    repetitions: int
    video: VideoSpec
    factors: tuple[Factor, ...]
    presentation: Presentation
    stimuli: tuple[Stimulus, ...]
    scene: Mapping[str, Any]
    render_seed: int
    source: str
    resolved: Mapping[str, Any] = field(default_factory=dict)
    #: What a trial shows and asks (:mod:`harness.workflows.pairs`); rating by default.
    task: TaskSpec = field(default_factory=TaskSpec)
    #: Pair tasks: the unordered pairs ``(a, b)`` of stimulus indices, the ``2P`` ordered
    #: presentations (pair ``x`` as ``(a, b)``, then as ``(b, a)`` at ``x + P``) and the
    #: catch items a catch trial may show.
    pairs: tuple[tuple[int, int], ...] = ()
    presentations: tuple[PairItem, ...] = ()
    catch_items: tuple[PairItem, ...] = ()


def _check(where: str, table: Any, allowed: set[str], what: str) -> Mapping[str, Any]:
    return Where(where).check_keys(table, allowed, what)


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v)


def seed_stages(seed: int) -> dict[str, np.random.SeedSequence]:
    """The design seed split into one :class:`numpy.random.SeedSequence` per stage
    (:data:`SEED_STAGES`: ``blind``, ``order``, ``render``)."""
    children = np.random.SeedSequence(seed).spawn(len(SEED_STAGES))
    return dict(zip(SEED_STAGES, children, strict=True))


def load_design(path: str | os.PathLike[str]) -> StudyDesign:
    """Read and resolve a design file.

    Raises
    ------
    InputError
        Missing file, invalid TOML, unknown keys, factors, levels or tables, bad values;
        the message names the file and the key.
    """
    p = Path(path)
    data = read_toml(p, what="design file")
    return parse_design(data, source=str(p), base_dir=str(p.resolve().parent))


def parse_design(data: Mapping[str, Any], *, source: str, base_dir: str = ".") -> StudyDesign:
    """Validate a design table (from TOML) and resolve its conditions (module notes)."""
    where = source
    top = Where(source)
    top.check_keys(data, _TOP, "the design")
    name = top.get_name(data, "name", Path(source).stem)
    seed = top.get_int(data, "seed", 0, ge=0)
    if "participants" not in data:
        raise InputError(where, "participants is required (the number of participants)")
    participants = top.get_int(data, "participants", ge=1, le=MAX_PARTICIPANTS)
    repetitions = top.get_int(data, "repetitions", 1, ge=1, le=MAX_REPETITIONS)
    video = _parse_video(where, data.get("video", {}))
    scene = _parse_scene(where, data.get("scene", {}))
    styles = _parse_styles(where, data.get("styles", {}), base_dir)
    animations = _parse_animations(where, data.get("animations", {}), base_dir, video)
    cameras = _parse_cameras(where, data.get("cameras", {}), scene["camera"])
    factors = _parse_factors(where, data.get("factors", []), styles, animations, cameras)
    presentation, levels_list = _parse_presentation(where, data.get("presentation", {}), factors)
    task = parse_task(where, data.get("presentation", {}), factors)
    if presentation.no_repeat and not task.paired:  # pair tasks: check_pair_orders below
        if len(levels_list) == 1 and repetitions > 1:
            raise InputError(
                where,
                "[presentation] no_repeat is impossible: one condition shown "
                f"{repetitions} times is always shown twice in a row",
            )
        if presentation.order == "latin":
            _check_latin_no_repeat(where, len(levels_list), participants, repetitions)
    stages = seed_stages(seed)
    key = stages["blind"].generate_state(8, dtype=np.uint32).astype("<u4").tobytes()
    render_seed = int(stages["render"].generate_state(1, dtype=np.uint32)[0] & 0x7FFFFFFF)
    ids = [blind_id(key, cond) for cond in levels_list]
    pair_set, pair_ids = None, []
    if task.paired:
        pair_set = resolve_pairs(where, task, factors, levels_list, key)
        check_pair_orders(
            where,
            len(pair_set.pairs),
            order=presentation.order,
            no_repeat=presentation.no_repeat,
            participants=participants,
            repetitions=repetitions,
        )
        pair_ids = [it.id for it in (*pair_set.presentations, *pair_set.catch_items)]
    if len(set(ids + pair_ids)) != len(ids) + len(pair_ids):  # pragma: no cover (40 bits)
        raise InputError(where, "two conditions got the same blinded id; change the seed")
    factor_names = [f.name for f in factors]
    stimuli = []
    for i, (cond, bid) in enumerate(zip(levels_list, ids, strict=True)):
        stimuli.append(
            _resolve_stimulus(
                where, i, bid, cond, factor_names, styles, animations, cameras, scene["camera"]
            )
        )
    resolved = {
        "name": name,
        "seed": seed,
        "participants": participants,
        "repetitions": repetitions,
        "video": video.to_dict(),
        "factors": [{"name": f.name, "levels": list(f.levels)} for f in factors],
        "presentation": dataclasses.asdict(presentation) | {"conditions": levels_list},
        "styles": {k: v["table"] for k, v in styles.items()},
        "animations": {k: v["table"] for k, v in animations.items()},
        "cameras": cameras,
        "scene": scene,
        "render_seed": render_seed,
        "seed_stages": list(SEED_STAGES),
    }
    if task.given:  # a design without task keys keeps the design.json of before
        resolved["task"] = task.to_dict()
    if pair_set is not None:
        resolved["task"]["pairs"] = [
            {"pair": q, "a": levels_list[a], "b": levels_list[b]}
            for q, (a, b) in enumerate(pair_set.pairs)
        ]
    return StudyDesign(
        name=name,
        seed=seed,
        participants=participants,
        repetitions=repetitions,
        video=video,
        factors=tuple(factors),
        presentation=presentation,
        stimuli=tuple(stimuli),
        scene=scene,
        render_seed=render_seed,
        source=source,
        resolved=resolved,
        task=task,
        pairs=() if pair_set is None else pair_set.pairs,
        presentations=() if pair_set is None else pair_set.presentations,
        catch_items=() if pair_set is None else pair_set.catch_items,
    )


def _parse_video(where: str, table: Any) -> VideoSpec:
    from harness.render.scene import VALUE_RANGES
    from harness.render.video import X264_PRESETS

    t = dict(_check(where, table, set(_VIDEO_DEFAULTS), "[video]"))
    w = Where(where, "[video] ")
    size = {}
    for key in ("width", "height"):
        size[key] = w.get_int(t, key, _VIDEO_DEFAULTS[key], ge=2, le=16384)
        if size[key] % 2:
            raise fail(where, w.key(key), "an even integer in [2, 16384] (yuv420p)", t[key])
    spec = VideoSpec(
        width=size["width"],
        height=size["height"],
        fps=float(w.get_float(t, "fps", _VIDEO_DEFAULTS["fps"], gt=0.0, le=MAX_VIDEO_FPS)),
        duration=float(
            w.get_float(t, "duration", _VIDEO_DEFAULTS["duration"], gt=0.0, le=MAX_DURATION_S)
        ),
        crf=float(w.get_float(t, "crf", _VIDEO_DEFAULTS["crf"], ge=0.0, le=51.0)),
        spp=w.get_int(t, "spp", _VIDEO_DEFAULTS["spp"], **VALUE_RANGES[("render", "spp")]),
        preset=w.get_choice(t, "preset", X264_PRESETS, _VIDEO_DEFAULTS["preset"]),
        fit=w.get_choice(t, "fit", FIT_MODES, _VIDEO_DEFAULTS["fit"]),
    )
    if spec.n_frames < 1:
        raise InputError(where, "[video] round(fps * duration) must be at least 1 frame")
    return spec


def _parse_scene(where: str, table: Any) -> dict[str, Any]:
    from harness.render.scene import parse_scene

    t = _check(
        where, table, {"camera", "light", "ground", "material", "render", "effects"}, "[scene]"
    )
    render = t.get("render", {})
    if isinstance(render, Mapping):
        for key in sorted(_SCENE_RENDER_FROM_VIDEO & set(render)):
            raise InputError(
                where,
                f"[scene.render] {key} is set by "
                + ("the design seed" if key == "seed" else f"[video] {key}"),
            )
    try:
        spec = parse_scene(dict(t), source=where)
    except TypeError as err:
        raise InputError(where, f"[scene]: {err}") from None
    except InputError as err:
        raise InputError(where, f"[scene]: {err.problem}") from None
    if spec.material.mode not in ("clay", "gltf"):
        raise InputError(where, "[scene.material] mode must be 'clay' or 'gltf' for stimuli")
    return spec.to_dict()


def _parse_styles(where: str, table: Any, base_dir: str) -> dict[str, dict[str, Any]]:
    """The ``[styles.NAME]`` tables: ``table`` (as resolved into ``design.json``), ``style``
    (the style table a condition starts from), ``base_dir``, ``intensity`` (what a level
    scales) and ``swept`` (whether it is the swept-volume baseline)."""
    from harness.styles import load_style, parse_style

    if not isinstance(table, Mapping):
        raise InputError(where, "styles must be tables [styles.NAME]")
    out: dict[str, dict[str, Any]] = {}
    for sname, t in table.items():
        what = f"[styles.{sname}]"
        if not isinstance(t, Mapping):
            raise InputError(where, f"{what} must be a table")
        if "name" in t and t["name"] != sname:
            raise InputError(where, f"{what}: name must be {sname!r} (the table's name)")
        if "baseline" in t:
            style = _parse_swept_style(where, what, str(sname), t)
            targets = _intensity_targets(where, what, t.get("intensity", "window"), None)
            out[str(sname)] = {
                "table": {**style, "intensity": list(targets)},
                "style": style,
                "base_dir": base_dir,
                "intensity": targets,
                "swept": True,
            }
            continue
        if "file" in t:
            if set(t) - {"file", *_DESIGN_STYLE_KEYS}:
                raise InputError(where, f"{what}: a style file cannot be combined with other keys")
            spec = load_style(Path(base_dir) / Where(where, f"{what} ").get_str(t, "file"))
            style = {k: v for k, v in spec.raw.items() if k != "name"}
            sdir = spec.base_dir
        else:
            style = {k: v for k, v in t.items() if k not in ("name", *_DESIGN_STYLE_KEYS)}
            sdir = base_dir
        style = {"name": str(sname), **style}
        parse_style(style, source=f"{where} {what}", base_dir=sdir)  # validate now
        targets = _intensity_targets(where, what, t.get("intensity", "beta"), style)
        table_out = dict(style)
        if "intensity" in t:
            table_out["intensity"] = list(targets)
        out[str(sname)] = {
            "table": table_out,
            "style": style,
            "base_dir": sdir,
            "intensity": targets,
            "swept": False,
        }
    return out


def _parse_swept_style(where: str, what: str, sname: str, t: Mapping[str, Any]) -> dict[str, Any]:
    """A swept-volume condition's table, defaults filled (see the module notes)."""
    _check(where, t, _SWEPT_KEYS, f"{what} (baseline = 'swept': no ops or weights)")
    w = Where(where, f"{what} ")
    w.get_choice(t, "baseline", BASELINES)
    style: dict[str, Any] = {
        "name": sname,
        "baseline": "swept",
        "window": w.get_int(t, "window", SWEPT_DEFAULTS["window"], ge=1, le=MAX_SWEPT_WINDOW),
        "grid_res": w.get_int(t, "grid_res", SWEPT_DEFAULTS["grid_res"], ge=8, le=512),
        "rigid": w.get_bool(t, "rigid", SWEPT_DEFAULTS["rigid"]),
    }
    if "steps" in t:
        style["steps"] = w.get_int(t, "steps", ge=1, le=10_000)
    if "iso" in t:  # kept out of the table when not given (its hash names the stimuli)
        style["iso"] = w.get_float(t, "iso", ge=0.0, le=SWEPT_MAX_ISO)
    return style


def _intensity_targets(
    where: str, what: str, value: Any, style: Mapping[str, Any] | None
) -> tuple[str, ...]:
    """What an intensity level multiplies in a style (``style`` None: a swept volume)."""
    raw = [value] if isinstance(value, str) else value
    key = f"{what} intensity"
    if not isinstance(raw, list) or not raw or not all(isinstance(v, str) for v in raw):
        raise InputError(
            where, f"{key} must be a string or a non-empty list of strings, got {value!r}"
        )
    if len(set(raw)) != len(raw):
        raise InputError(where, f"{key}: {raw!r} names a target twice")
    if len(raw) > 1 and {"none", "window"} & set(raw):
        raise InputError(where, f"{key}: 'none' and 'window' stand alone, got {raw!r}")
    ops = [] if style is None else list(style.get("ops", []))
    for target in raw:
        if target == "none":
            continue
        if style is None:
            if target != "window":
                raise InputError(
                    where, f"{key}: a swept volume scales 'window' (or 'none'), got {target!r}"
                )
            continue
        if target == "beta":
            continue
        op_name, dot, op_key = target.partition(".")
        if not dot or not op_name or not op_key:
            raise InputError(
                where,
                f"{key}: {target!r} is not 'beta', 'none' or 'OP.KEY' (e.g. 'multiples.span')",
            )
        found = [op for op in ops if isinstance(op, Mapping) and op.get("op") == op_name]
        if len(found) != 1:
            raise InputError(
                where,
                f"{key}: {target!r} needs exactly one {op_name!r} op in the style "
                f"(it has {len(found)})",
            )
        if op_key == "op" or not _is_num(found[0].get(op_key)):
            raise InputError(
                where,
                f"{key}: {target!r}: set {op_key} explicitly to a number in the {op_name} op "
                "to scale it",
            )
    return tuple(raw)


def _parse_animations(
    where: str, table: Any, base_dir: str, video: VideoSpec
) -> dict[str, dict[str, Any]]:
    """The ``[animations.NAME]`` tables, each checked at load time: the source exists (a
    known built-in, an existing file), the glTF clip exists, ``frames`` lies inside the
    clip sampled at the video's fps, and with ``fit = "strict"`` the clip is long enough."""
    from harness.io.load import BUILTIN_PREFIX
    from harness.procedural import BUILTINS

    if not isinstance(table, Mapping):
        raise InputError(where, "animations must be tables [animations.NAME]")
    out: dict[str, dict[str, Any]] = {}
    for aname, t in table.items():
        what = f"[animations.{aname}]"
        _check(where, t, _ANIMATION_KEYS, what)
        w = Where(where, f"{what} ")
        src = t.get("source")
        if not isinstance(src, str) or not src:
            raise InputError(where, f"{what} needs source = 'builtin:NAME' or a file")
        clip = check_clip(t["clip"], where, w.key("clip")) if "clip" in t else None
        frames = t.get("frames")
        span = parse_frames(frames, where, w.key("frames")) if "frames" in t else None
        if src.startswith(BUILTIN_PREFIX):
            if src[len(BUILTIN_PREFIX) :] not in BUILTINS:
                raise InputError(
                    where, f"{what} source: unknown built-in (known: {', '.join(sorted(BUILTINS))})"
                )
            if clip is not None:
                raise InputError(where, f"{what}: built-in animations have no clips")
            path = src
        else:
            p = Path(src) if Path(src).is_absolute() else Path(base_dir) / src
            if not p.exists() and not any(c in src for c in "*?["):
                raise InputError(where, f"{what} source: {p} not found")
            path = str(p)
        n = source_frame_count(path, clip=clip, fps=video.fps, where=w)
        kept = check_frame_range(span, n, w, text=frames)
        if kept is not None and video.fit == "strict" and kept < video.n_frames:
            raise InputError(
                where,
                f"{what} has {kept} frames at {video.fps:g} fps, the videos need "
                f'{video.n_frames} ([video] fit = "strict"; "loop" or "hold" extend it)',
            )
        table_out = {"source": src, "clip": clip, "frames": frames}
        out[str(aname)] = {"table": table_out, "path": path}
    return out


def _parse_cameras(where: str, table: Any, base: Mapping[str, Any]) -> dict[str, dict[str, Any]]:
    from harness.render.scene import CameraSpec, SceneSpec

    if not isinstance(table, Mapping):
        raise InputError(where, "cameras must be tables [cameras.NAME]")
    keys = {f.name for f in dataclasses.fields(CameraSpec)}
    out: dict[str, dict[str, Any]] = {}
    for cname, t in table.items():
        what = f"[cameras.{cname}]"
        _check(where, t, keys, what)
        w = Where(where, f"{what} ")
        for k in ("azimuth", "elevation", "fov", "margin"):
            if k in t:
                w.get_float(t, k)
        values = {k: float(v) if _is_num(v) else v for k, v in t.items()}
        try:
            spec = SceneSpec().replace(camera={**base, **values})
        except InputError as err:
            raise InputError(where, f"{what}: {err.problem}") from None
        out[str(cname)] = dataclasses.asdict(spec.camera)
    return out


def _parse_factors(
    where: str,
    factors: Any,
    styles: Mapping[str, Any],
    animations: Mapping[str, Any],
    cameras: Mapping[str, Any],
) -> list[Factor]:
    if not isinstance(factors, list) or not factors:
        raise InputError(where, "the design needs at least one [[factors]] table")
    tables = {"style": styles, "animation": animations, "camera": cameras}
    out: list[Factor] = []
    for i, t in enumerate(factors):
        what = f"factors[{i}]"
        _check(where, t, _FACTOR_KEYS, what)
        fname = t.get("name")
        if fname not in FACTORS:
            raise InputError(
                where, f"{what}: unknown factor {fname!r} (known: {', '.join(FACTORS)})"
            )
        if any(f.name == fname for f in out):
            raise InputError(where, f"{what}: factor {fname!r} is declared twice")
        levels = t.get("levels")
        if not isinstance(levels, list) or not levels:
            raise InputError(where, f"{what} ({fname}): levels must be a non-empty list")
        clean: list[Any] = []
        for j, level in enumerate(levels):
            clean.append(_check_level(where, f"{what} ({fname}) levels[{j}]", fname, level, tables))
        if len(set(clean)) != len(clean):
            raise InputError(where, f"{what} ({fname}): levels must be distinct")
        out.append(Factor(name=fname, levels=tuple(clean)))
    names = {f.name for f in out}
    if "animation" not in names and len(animations) != 1:
        raise InputError(
            where,
            "no animation factor: define exactly one [animations.NAME] table"
            + (f" (there are {len(animations)})" if animations else ""),
        )
    for fname in ("style", "camera"):
        if fname not in names and len(tables[fname]) > 1:
            raise InputError(
                where, f"several [{fname}s] tables but no {fname} factor: which one is meant?"
            )
    return out


def _check_level(where: str, what: str, fname: str, level: Any, tables: Mapping[str, Any]) -> Any:
    if fname in tables:
        if not isinstance(level, str) or level not in tables[fname]:
            have = ", ".join(sorted(tables[fname])) or "none"
            raise InputError(
                where, f"{what}: {level!r} is not a [{fname}s.NAME] table (defined: {have})"
            )
        return level
    if fname == "intensity":
        return as_float(level, where, f"{what}: intensity", ge=0.0)
    return as_int(level, where, f"{what}: stepped", ge=1)


def _parse_presentation(
    where: str, table: Any, factors: Sequence[Factor]
) -> tuple[Presentation, list[dict[str, Any]]]:
    t = _check(where, table, _PRESENTATION_KEYS | TASK_KEYS, "[presentation]")
    w = Where(where, "[presentation] ")
    scheme = w.get_choice(t, "scheme", SCHEMES, "full")
    order = w.get_choice(t, "order", ORDERS, "latin")
    no_repeat = w.get_bool(t, "no_repeat", False)
    max_tries = w.get_int(t, "max_tries", 100, ge=1, le=1_000_000)
    by_name = {f.name: f for f in factors}
    if scheme == "full":
        if "conditions" in t:
            raise InputError(where, "[presentation] conditions need scheme = 'subset'")
        conditions = [
            dict(zip(by_name, combo, strict=True))
            for combo in itertools.product(*[f.levels for f in factors])
        ]
    else:
        raw = t.get("conditions")
        if not isinstance(raw, list) or not raw:
            raise InputError(
                where, "[presentation] scheme = 'subset' needs conditions = [{factor = level}]"
            )
        conditions = []
        for i, c in enumerate(raw):
            what = f"[presentation] conditions[{i}]"
            if not isinstance(c, Mapping):
                raise InputError(where, f"{what} must be a table {{factor = level}}")
            for key in c:
                if key not in by_name:
                    raise InputError(
                        where,
                        f"{what}: unknown factor {key!r} (the design's: {', '.join(by_name)})",
                    )
            cond = {}
            for fname, factor in by_name.items():
                if fname not in c:
                    raise InputError(where, f"{what}: no level for factor {fname!r}")
                level = c[fname]
                if fname == "intensity" and _is_num(level):
                    level = float(level)
                if level not in factor.levels or isinstance(level, bool):
                    raise InputError(
                        where,
                        f"{what}: {fname} = {level!r} is not one of its levels "
                        f"({', '.join(map(repr, factor.levels))})",
                    )
                cond[fname] = level
            if cond in conditions:
                raise InputError(where, f"{what} repeats an earlier condition")
            conditions.append(cond)
    return Presentation(scheme, order, no_repeat, max_tries), conditions


def _check_latin_no_repeat(where: str, n: int, participants: int, repetitions: int) -> None:
    """``no_repeat`` with ``order = "latin"``: a Williams row never shows a condition twice
    in a row, so only a block's last trial and the next block's first can (rows ``r`` and
    ``r + 1``; it happens for 2 and 3 conditions only)."""
    rows = williams_rows(n)
    for p in range(min(participants, len(rows))):  # participant p + R repeats p's rows
        for j in range(repetitions - 1):
            r = (p + j) % len(rows)
            nxt = rows[(r + 1) % len(rows)]
            if rows[r][-1] == nxt[0]:
                raise InputError(
                    where,
                    f"[presentation] no_repeat: participant {p} sees condition {nxt[0]} twice "
                    f"in a row (end of repetition {j}, start of {j + 1}) in the Williams "
                    f"design of {n} conditions; use order = 'shuffle'",
                )


def _resolve_stimulus(
    where: str,
    index: int,
    bid: str,
    cond: Mapping[str, Any],
    factor_names: Sequence[str],
    styles: Mapping[str, dict[str, Any]],
    animations: Mapping[str, dict[str, Any]],
    cameras: Mapping[str, dict[str, Any]],
    base_camera: Mapping[str, Any],
) -> Stimulus:
    from harness.styles import parse_style

    if "style" in cond:
        style_name = cond["style"]
    elif styles:
        style_name = next(iter(styles))
    else:
        style_name = "ours"
    default_entry = {
        "style": {"name": "ours"},
        "base_dir": ".",
        "intensity": ("beta",),
        "swept": False,
    }
    entry = styles.get(style_name, default_entry)
    table = json.loads(json.dumps(entry["style"]))  # a deep copy
    intensity = float(cond.get("intensity", 1.0))
    stepped = int(cond.get("stepped", 1))
    targets = tuple(entry["intensity"])
    what = f"[styles.{style_name}]"
    if entry["swept"]:
        if "intensity" in factor_names and targets == ("window",):
            window = table["window"] * intensity
            if window != round(window) or window < 1:
                raise InputError(
                    where,
                    f"{what} window {table['window']} x intensity {intensity:g} = {window:g}: "
                    "a swept window must be a whole number of frames >= 1",
                )
            table["window"] = round(window)
        if stepped != 1:
            raise InputError(where, f"{what}: a swept volume has no stepped timing")
    else:
        ops = list(table.get("ops", []))
        if "intensity" in factor_names:
            ops = _scale_ops(where, what, ops, targets, intensity)
        if "stepped" in factor_names:
            if any(op.get("op") == "stepped" for op in table.get("ops", [])):
                raise InputError(where, f"{what} has a stepped op and the design a stepped factor")
            ops.append({"op": "stepped", "every": stepped})
        if ops:
            table["ops"] = ops
        parse_style(table, source=f"{where} (condition {index})", base_dir=entry["base_dir"])
    anim_name = cond.get("animation", next(iter(animations)) if animations else "")
    anim = animations[anim_name]
    if "camera" in cond:
        camera_name = cond["camera"]
    elif cameras:
        camera_name = next(iter(cameras))
    else:
        camera_name = "default"
    camera = cameras.get(camera_name, dict(base_camera))
    return Stimulus(
        index=index,
        blind_id=bid,
        condition={k: cond[k] for k in factor_names},
        style_name=style_name,
        style=table,
        style_base_dir=entry["base_dir"],
        intensity=intensity,
        animation_name=anim_name,
        animation=anim["table"],
        animation_path=anim["path"],
        camera_name=camera_name,
        camera=camera,
        stepped=stepped,
        intensity_scales=targets,
    )


def _scale_ops(
    where: str, what: str, ops: list[Any], targets: Sequence[str], intensity: float
) -> list[Any]:
    """A style's ops with an intensity level applied to each target (module notes)."""
    ops = list(ops)
    for target in targets:
        if target == "beta":
            ops.append({"op": "scale", "length": intensity})
        elif target != "none":
            op_name, _, op_key = target.partition(".")
            i = next(j for j, op in enumerate(ops) if op.get("op") == op_name)
            value = ops[i][op_key] * intensity
            if isinstance(ops[i][op_key], int):
                if value != round(value):
                    raise InputError(
                        where,
                        f"{what} {op_name}.{op_key} = {ops[i][op_key]} x intensity "
                        f"{intensity:g} = {value:g} is not an integer",
                    )
                value = round(value)
            ops[i] = {**ops[i], op_key: value}
    return ops


# ----------------------------------------------------------------------------- blinding


def canonical_condition(condition: Mapping[str, Any]) -> bytes:
    """A condition as canonical JSON bytes (sorted keys, no spaces)."""
    return json.dumps(dict(condition), sort_keys=True, separators=(",", ":")).encode()


def blind_id(key: bytes, condition: Mapping[str, Any], *, length: int = BLIND_ID_LENGTH) -> str:
    """Blinded id of a condition: the first ``length`` hex digits of
    ``HMAC-SHA256(key, canonical_condition(condition))``."""
    return hmac.new(key, canonical_condition(condition), hashlib.sha256).hexdigest()[:length]


# ----------------------------------------------------------------------------- orders


def williams_rows(n: int) -> list[list[int]]:
    """Rows of a Williams design over conditions ``0..n-1``.

    For even ``n``: ``n`` rows; each is a Latin-square row and every ordered pair of
    distinct conditions is adjacent exactly once. For odd ``n``: ``2n`` rows, the ``n``
    rows of the same construction and their reverses (carry-over balanced over all ``2n``).

    Example: ``williams_rows(4) == [[0, 1, 3, 2], [1, 2, 0, 3], [2, 3, 1, 0], [3, 0, 2, 1]]``.
    """
    if n < 1:
        raise ValueError(f"a Williams design needs at least 1 condition, got {n}")
    first = [0] + [(j + 1) // 2 if j % 2 else n - j // 2 for j in range(1, n)]
    rows = [[(x + r) % n for x in first] for r in range(n)]
    if n % 2 and n > 1:
        rows += [row[::-1] for row in rows]
    return rows


def latin_orders(n: int, *, participants: int, repetitions: int) -> list[list[tuple[int, int]]]:
    """``(condition, repetition)`` per trial for each participant: participant ``p``
    sees Williams row ``(p + j) mod R`` in repetition block ``j``."""
    rows = williams_rows(n)
    return [
        [(c, j) for j in range(repetitions) for c in rows[(p + j) % len(rows)]]
        for p in range(participants)
    ]


def shuffle_order(
    n: int,
    *,
    repetitions: int,
    rng: np.random.Generator,
    no_repeat: bool = False,
    max_tries: int = 100,
    groups: Sequence[int] | None = None,
) -> list[tuple[int, int]]:
    """One participant's ``(condition, repetition)`` per trial: each repetition block a
    random permutation of ``0..n-1``; with ``no_repeat`` a block starting with the previous
    block's last condition is redrawn (rejection, at most ``max_tries`` draws).

    ``groups`` (one number per item) makes items of the same group count as a repeat
    (the two presentations of a pair, :mod:`harness.workflows.pairs`): with ``no_repeat`` a
    block is then also redrawn while two items of a group are adjacent inside it. Without
    it, each item is its own group (the draws are the same).

    Raises
    ------
    ValueError
        When no valid order exists (``n == 1`` shown more than once with ``no_repeat``) or
        none was drawn in ``max_tries`` tries.
    """
    key = list(range(n)) if groups is None else [int(g) for g in groups]
    if no_repeat and len(set(key)) == 1 and n * repetitions > 1:
        raise ValueError("no_repeat is impossible with one condition shown more than once")
    out: list[tuple[int, int]] = []
    prev: int | None = None
    for j in range(repetitions):
        for _ in range(max_tries):
            perm = [int(c) for c in rng.permutation(n)]
            seq = perm if prev is None else [prev, *perm]
            if not (no_repeat and any(key[a] == key[b] for a, b in itertools.pairwise(seq))):
                break
        else:
            raise ValueError(f"no_repeat: no valid block {j} in {max_tries} tries; raise max_tries")
        out += [(c, j) for c in perm]
        prev = perm[-1]
    return out


def participant_orders(design: StudyDesign) -> list[list[Trial]]:
    """Every participant's trials (see the module notes)."""
    n = len(design.stimuli)
    pres = design.presentation
    if pres.order == "latin":
        seqs = latin_orders(n, participants=design.participants, repetitions=design.repetitions)
    else:
        children = seed_stages(design.seed)["order"].spawn(design.participants)
        seqs = []
        for p in range(design.participants):
            try:
                seqs.append(
                    shuffle_order(
                        n,
                        repetitions=design.repetitions,
                        rng=np.random.default_rng(children[p]),
                        no_repeat=pres.no_repeat,
                        max_tries=pres.max_tries,
                    )
                )
            except ValueError as err:
                raise InputError(design.source, f"[presentation] participant {p}: {err}") from None
    return [
        [Trial(p, t, design.stimuli[c].blind_id, rep, c) for t, (c, rep) in enumerate(seq)]
        for p, seq in enumerate(seqs)
    ]


# ----------------------------------------------------------------------------- jobs


def frame_indices(n_source: int, n_out: int, *, fit: str = "loop") -> NDArray[np.int64]:
    """Clip frame shown at each of ``n_out`` video frames (see the module notes)."""
    k = np.arange(n_out, dtype=np.int64)
    if n_source >= n_out:
        return k
    if fit == "loop":
        return k % n_source
    if fit == "hold":
        return np.minimum(k, n_source - 1)
    if fit == "strict":
        raise ValueError(
            f"the clip has {n_source} frames, the video needs {n_out} (fit = 'strict')"
        )
    raise ValueError(f"fit must be one of {', '.join(FIT_MODES)}, got {fit!r}")


def _source_digest(path: str) -> str:
    """Content checksum of a file input (or the files of a folder), for job ids."""
    if path.startswith("builtin:"):
        return path
    p = Path(path)
    if p.is_file():
        files = [p]
    elif p.is_dir():
        files = sorted(q for q in p.iterdir() if q.is_file())
    else:  # a glob pattern of frames
        files = sorted(Path(f) for f in glob.glob(path) if Path(f).is_file())
    if p.is_file() and p.suffix.lower() == ".gltf":
        files += sorted(p.parent.glob("*.bin"))
    h = hashlib.sha256()
    for f in files:
        h.update(f.name.encode())
        h.update(f.read_bytes())
    return h.hexdigest() if files else f"unresolved:{path}"


def stimulus_payloads(
    design: StudyDesign, *, quality: str | None = None, denoise: bool | None = None
) -> list[dict[str, Any]]:
    """One job dict per stimulus for :func:`harness.workflows.batch.run_payloads`.

    ``quality`` (a preset of :mod:`harness.render.quality`) replaces the design's samples
    and denoising settings; ``denoise`` switches denoising on or off.

    The job id is ``<blind id>-<hash>``, the hash covering everything the job renders
    (so an edited design re-renders exactly the stimuli it changes); the label is the
    blinded file stem, so logs do not reveal conditions either. A side-by-side pair
    design's jobs also keep their frames losslessly (``"lossless": true``).
    """
    video = design.video.to_dict()
    out = []
    for s in design.stimuli:
        scene = json.loads(json.dumps(design.scene))
        scene["camera"] = dict(s.camera)
        scene["render"] |= {
            "width": design.video.width,
            "height": design.video.height,
            "spp": design.video.spp,
            "seed": design.render_seed,
        }
        if quality is not None:
            from harness.render.quality import get_quality

            scene["render"] |= get_quality(quality).render_keys()
        if denoise is not None:
            scene["render"]["denoise"] = bool(denoise)
        payload = {
            "blind_id": s.blind_id,
            "condition": dict(s.condition),
            "style": {"table": s.style, "base_dir": s.style_base_dir},
            "animation": {**s.animation, "path": s.animation_path},
            "scene": scene,
            "video": video,
        }
        if design.task.layout == "side_by_side":  # the frames, kept for the compositions
            payload["lossless"] = True
        identity = json.loads(json.dumps(payload))
        identity["style"].pop("base_dir")
        identity["animation"]["path"] = _source_digest(s.animation_path)
        out.append(job_entry(s.blind_id, f"stim_{s.blind_id}", RUNNER, payload, identity))
    return out


def job_entry(
    blind_id: str, label: str, runner: str, payload: dict[str, Any], identity: Any
) -> dict[str, Any]:
    """A batch job for ``payload``: id ``<blind id>-<hash of identity>`` (what the job
    computes, so a changed design redoes exactly the jobs it changes), label and runner."""
    digest = hashlib.sha256(
        json.dumps(identity, sort_keys=True, separators=(",", ":")).encode()
    ).hexdigest()
    return {"job_id": f"{blind_id}-{digest[:8]}", "label": label, "runner": runner, **payload}


def run_stimulus_job(job: dict[str, Any], folder: str | os.PathLike[str]) -> None:
    """Runner of one stimulus job: smear (or sweep), render and encode ``stim_<id>.mp4``
    and ``stim_<id>.png`` into ``folder``, then its ``manifest.json``."""
    from harness.io.load import load_animation, parse_frame_range, source_checksum
    from harness.render.images import write_png
    from harness.render.scene import camera_path, parse_scene
    from harness.render.video import write_lossless, write_mp4

    out = Path(folder)
    label = job["label"]
    video = job["video"]
    timings: dict[str, Any] = {}
    t = time.perf_counter()
    a = job["animation"]
    anim = load_animation(
        a["path"],
        clip=a.get("clip"),
        fps=float(video["fps"]),
        frames=parse_frame_range(a["frames"]) if a.get("frames") else None,
    )
    timings["load"] = time.perf_counter() - t
    n_out = int(video["n_frames"])
    try:
        idx = frame_indices(anim.n_frames, n_out, fit=video["fit"])
    except ValueError as err:
        raise InputError(anim.source, str(err)) from None
    X_shown = anim.X[idx]
    scene = parse_scene(job["scene"], source=f"stimulus {label}")
    # framing, lights and ground from the unsmeared frames: the same for every condition
    cams = camera_path(
        X_shown,
        scene.camera,
        aspect=scene.render.width / scene.render.height,
        anim=anim,
        frame_index=idx,
    )
    table = job["style"]["table"]
    if table.get("baseline") == "swept":
        images, info, extra = _render_swept(anim, idx, X_shown, cams, scene, table, timings)
    else:
        images, info, extra = _render_smeared(
            anim, idx, X_shown, cams, scene, job["style"], label, timings
        )
    t = time.perf_counter()
    mp4, png = f"stim_{job['blind_id']}.mp4", f"stim_{job['blind_id']}.png"
    write_mp4(
        out / mp4, images, fps=float(video["fps"]), crf=float(video["crf"]), preset=video["preset"]
    )
    write_png(out / png, images[n_out // 2], background=(1.0, 1.0, 1.0))
    outputs = [mp4, png]
    if job.get("lossless"):
        outputs.append(lossless_name(job["blind_id"]))
        write_lossless(out / outputs[-1], images, fps=float(video["fps"]))
    timings["encode"] = time.perf_counter() - t
    manifest = base_manifest("stimulus")
    manifest.update(
        {
            "job": job,
            "render_seed": scene.render.seed,
            **info,
            "input": {
                "source": anim.source,
                "sha256": source_checksum(anim),
                "clip": anim.clip,
                "frames": anim.n_frames,
                "vertices": anim.n_vertices,
            },
            "frames_shown": idx.tolist(),
            "poster_frame": n_out // 2,
            **extra,
            "timings_s": timings,
            "outputs": {name: _sha256(out / name) for name in outputs},
        }
    )
    write_json(out / "manifest.json", manifest)


def _renderer_info(renderer: Any) -> dict[str, Any]:
    return {
        "variant": renderer.choice.variant,
        "variant_reason": renderer.choice.reason,
        **renderer.sampling_info(),
        "denoised": renderer.denoised,
        "denoiser": renderer.denoise_note,
        "integrator": renderer.integrator_note,
    }


#: This worker's Mitsuba scenes of the latest stimuli, by :func:`_renderer_key`: the
#: smeared conditions of one clip share the scene (same mesh, materials, lights and ground,
#: which come from the unsmeared frames), so a later stimulus only moves the vertices and
#: the camera (no scene build, no kernel compilation). Least recently used first.
_RENDERERS: dict[str, Any] = {}
_RENDERER_CACHE = 2


def _renderer_key(anim: Any, X_shown: NDArray[np.float64], scene: Any) -> str:
    """What a stimulus's renderer is built from: the clip's mesh and materials (its source
    file's checksum, faces), the shown unsmeared frames (lights and ground), the scene."""
    from harness.io.load import source_checksum

    h = hashlib.sha256()
    h.update(source_checksum(anim).encode())
    h.update(str(anim.clip).encode())
    h.update(np.ascontiguousarray(anim.F).tobytes())
    h.update(np.ascontiguousarray(X_shown).tobytes())
    h.update(json.dumps(dataclasses.asdict(scene), sort_keys=True, default=str).encode())
    return h.hexdigest()


def _render_smeared(
    anim: Any,
    idx: NDArray[np.int64],
    X_shown: NDArray[np.float64],
    cams: Sequence[Any],
    scene: Any,
    style: Mapping[str, Any],
    label: str,
    timings: dict[str, Any],
) -> tuple[list[NDArray[np.float32]], dict[str, Any], dict[str, Any]]:
    """Smear the clip with the style (elongation, multiples, lines) and render the shown
    frames, the effects drawn over them (:mod:`harness.render.effects`)."""
    from harness.render.effects import attach_effects, effect_frames
    from harness.render.mitsuba_backend import MitsubaRenderer
    from harness.render.pipeline import build_parts
    from harness.styles import build_effects, build_style, parse_style
    from smear import smear_animation

    t = time.perf_counter()
    spec = parse_style(style["table"], source=f"stimulus {label}", base_dir=style["base_dir"])
    res = smear_animation(
        anim, weights=spec.weights, style=build_style(spec, anim), effects=build_effects(spec)
    )
    timings["smear"] = time.perf_counter() - t
    P = res.positions[idx]
    fx = effect_frames(res.multiples, res.lines, idx)
    t = time.perf_counter()
    key = _renderer_key(anim, X_shown, scene)
    renderer = _RENDERERS.pop(key, None)
    reused = renderer is not None
    if renderer is None:
        parts = build_parts(anim.F, anim.n_vertices, scene, anim=anim)
        renderer = MitsubaRenderer(spec=scene, parts=parts, extent=X_shown)
    else:  # this worker's scene of an earlier stimulus of the same clip and scene
        renderer.effects_pass = None
        renderer.timings.clear()
    _RENDERERS[key] = renderer
    while len(_RENDERERS) > _RENDERER_CACHE:
        _RENDERERS.pop(next(iter(_RENDERERS)))  # the least recently used
    attach_effects(renderer, scene, fx, painted=False)
    images: list[NDArray[np.float32]] = []
    for k in range(len(idx)):
        if k == 0 or not np.array_equal(P[k], P[k - 1]):
            renderer.set_positions(P[k])
        renderer.set_camera(cams[k])
        images.append(renderer.render(frame=k, effects=fx[k] if fx else None))
    timings["render"] = time.perf_counter() - t
    extra: dict[str, Any] = {}
    if fx:
        timings["effects"] = float(sum(tm.effects for tm in renderer.timings))
        extra["effects"] = {
            "drawn": list(spec.effects),
            "elongate": spec.elongate,
            "copies": 0 if res.multiples is None else int(res.multiples.positions.shape[1]),
            "lines_per_frame": []
            if res.lines is None
            else np.diff(np.asarray(res.lines.frame_offsets))[idx].astype(int).tolist(),
        }
    return images, {**_renderer_info(renderer), "scene_reused": reused}, extra


def _render_swept(
    anim: Any,
    idx: NDArray[np.int64],
    X_shown: NDArray[np.float64],
    cams: Sequence[Any],
    scene: Any,
    table: Mapping[str, Any],
    timings: dict[str, Any],
) -> tuple[list[NDArray[np.float32]], dict[str, Any], dict[str, Any]]:
    """Render the swept-volume baseline: each shown frame replaced by the swept volume of
    the clip over ``[f - window, f + window]`` (one per distinct clip frame), in one clay
    part, with the camera and lights of the unsmeared frames."""
    from harness.baselines.swept import swept_baseline
    from harness.render.mitsuba_backend import MitsubaRenderer, single_part

    window = int(table["window"])
    grid = int(table["grid_res"])
    rigid = bool(table.get("rigid", False))
    steps = table.get("steps")
    iso = float(table.get("iso", 0.0))
    sweeps: dict[int, Any] = {}
    t = time.perf_counter()
    with _quiet("harness.baselines.swept"):  # its log lines would name the condition
        for f in dict.fromkeys(int(f) for f in idx):
            sweeps[f] = swept_baseline(
                anim,
                f,
                grid_res=grid,
                steps=None if steps is None else int(steps),
                rigid=rigid,
                window=window,
                iso=iso,
            )
    timings["swept"] = time.perf_counter() - t
    t = time.perf_counter()
    images: list[NDArray[np.float32]] = []
    renderer: Any = None
    for k, f in enumerate(int(f) for f in idx):
        sv = sweeps[f]
        if k == 0 or f != int(idx[k - 1]):
            # a new surface each frame: a new scene (lights and ground from X_shown)
            part = single_part(sv.F, sv.V.shape[0], color=scene.material.color)
            renderer = MitsubaRenderer(spec=scene, parts=[part], extent=X_shown)
            renderer.set_positions(sv.V)
        renderer.set_camera(cams[k])
        images.append(renderer.render(frame=k))
    timings["render"] = time.perf_counter() - t
    extra = {
        "swept": {
            "window": window,
            "grid_res": grid,
            "iso": iso,
            "method": sorted({sv.method for sv in sweeps.values()}),
            "steps": {str(f): sv.steps for f, sv in sweeps.items()},
            "faces": {str(f): int(sv.F.shape[0]) for f, sv in sweeps.items()},
            "seconds_per_frame": {str(f): sv.seconds for f, sv in sweeps.items()},
        }
    }
    return images, _renderer_info(renderer), extra


@contextlib.contextmanager
def _quiet(name: str) -> Iterator[None]:
    """Silence a logger's INFO lines for a while (the run log must stay blinded)."""
    logger = logging.getLogger(name)
    level = logger.level
    logger.setLevel(max(level, logging.WARNING))
    try:
        yield
    finally:
        logger.setLevel(level)


# ----------------------------------------------------------------------------- the run


@dataclass
class StimuliResult:
    """What :func:`generate_stimuli` made.

    ``orders`` are the rating trials (over the stimuli: for a pair task, the order a rating
    study of its stimuli would have); ``pair_trials`` the trials of a pair task, and
    ``pair_outcomes`` its composition jobs (side by side).
    """

    out_dir: Path
    design: StudyDesign
    outcomes: list[JobOutcome]
    orders: list[list[Trial]]
    seconds: float
    pair_trials: list[list[PairTrial]] = field(default_factory=list)
    pair_outcomes: list[JobOutcome] = field(default_factory=list)

    @property
    def failed(self) -> list[JobOutcome]:
        return [o for o in (*self.outcomes, *self.pair_outcomes) if o.status == "failed"]

    def summary(self) -> str:
        """A few lines for the command line."""
        d = self.design
        done = sum(o.status == "done" for o in self.outcomes)
        skipped = sum(o.status == "skipped" for o in self.outcomes)
        failed = sum(o.status == "failed" for o in self.outcomes)
        head = (
            f"study {d.name}: {len(d.stimuli)} stimuli "
            f"({done} rendered, {skipped} already done, {failed} failed), "
        )
        if d.task.paired:
            n_trials = len(self.pair_trials[0]) if self.pair_trials else 0
            lines = [
                head + f"{d.task.task}: {len(d.pairs)} pairs shown both ways, "
                f"{d.participants} participants x {n_trials} trials "
                f"({d.task.catch} catch per repetition), {self.seconds:.1f} s"
            ]
            if self.pair_outcomes:
                made = sum(o.status == "done" for o in self.pair_outcomes)
                kept = sum(o.status == "skipped" for o in self.pair_outcomes)
                lines.append(
                    f"{len(self.pair_outcomes)} side-by-side videos ({made} composed, "
                    f"{kept} already done) in {self.out_dir / 'pairs'}"
                )
            key = f"{self.out_dir / 'manifest.csv'} and {self.out_dir / 'pairs.csv'}"
        else:
            lines = [
                head + f"{d.participants} participants x {len(d.stimuli) * d.repetitions} "
                f"trials, {self.seconds:.1f} s"
            ]
            key = str(self.out_dir / "manifest.csv")
        lines.append(f"stimuli in {self.out_dir / 'stimuli'}, key in {key}")
        lines.append(f"trial list in {self.out_dir / 'trials.json'}")
        lines += [f"FAILED {o.label} ({o.job_id}): {o.error}" for o in self.failed]
        return "\n".join(lines)


def generate_stimuli(
    design_path: str | os.PathLike[str],
    out_dir: str | os.PathLike[str],
    *,
    workers: int = 1,
    scheduler: Any = None,
    scheduler_timeout: float = 60.0,
    force: bool = False,
    progress: bool = False,
    quality: str | None = None,
    denoise: bool | None = None,
) -> StimuliResult:
    """Render every stimulus of a design (resumable) and write the study folder.

    ``quality`` and ``denoise`` override the design's sampling and denoising (see
    :func:`stimulus_payloads`). A side-by-side pair design then composes its pair videos
    (resumable jobs too, :mod:`harness.workflows.pairs`).

    Parameters
    ----------
    design_path : path-like
        The design TOML file (see the module notes).
    out_dir : path-like
        Study folder; finished stimuli found there are not rendered again.
    workers : int
        Local worker processes (0: in this process); ignored with ``scheduler``.
    scheduler : str or distributed.Client, optional
        Dask scheduler address or client.
    scheduler_timeout : float
        Seconds to wait for the Dask scheduler and a first worker.
    force : bool
        Render every stimulus again.
    progress : bool
        Show a progress bar.

    Returns
    -------
    StimuliResult

    Raises
    ------
    InputError
        A bad design (nothing is rendered then), a study folder that cannot be written or
        is in use by another run (its lock).
    """
    from harness.io.atomic import check_output_dir, cleanup_leftovers, output_lock

    t0 = time.perf_counter()
    design = load_design(design_path)
    orders = participant_orders(design)  # before rendering: bad orders fail fast
    pair_trials = pair_orders(design) if design.task.paired else []
    out = check_output_dir(out_dir)
    with output_lock(out, command="stimuli"):
        cleanup_leftovers(out)
        out.mkdir(parents=True, exist_ok=True)
        return _generate_locked(
            design_path,
            design,
            orders,
            pair_trials,
            out,
            t0=t0,
            workers=workers,
            scheduler=scheduler,
            scheduler_timeout=scheduler_timeout,
            force=force,
            progress=progress,
            quality=quality,
            denoise=denoise,
        )


def _generate_locked(
    design_path: str | os.PathLike[str],
    design: StudyDesign,
    orders: list[list[Trial]],
    pair_trials: list[list[PairTrial]],
    out: Path,
    *,
    t0: float,
    workers: int,
    scheduler: Any,
    scheduler_timeout: float,
    force: bool,
    progress: bool,
    quality: str | None,
    denoise: bool | None,
) -> StimuliResult:
    """The work of :func:`generate_stimuli`, holding the lock of ``out``."""
    payloads = stimulus_payloads(design, quality=quality, denoise=denoise)
    t_jobs = time.perf_counter()
    run = {
        "workers": workers,
        "scheduler": scheduler,
        "scheduler_timeout": scheduler_timeout,
        "force": force,
        "progress": progress,
        "name": design.name,
    }
    # jobs run (and are logged) in blinded-id order, not in the design's condition order,
    # which would tell the conditions of the ids in run.log apart
    outcomes = run_payloads(sorted(payloads, key=lambda q: q["blind_id"]), out, **run)
    jobs_s = time.perf_counter() - t_jobs
    rows, variants = _collect(design, payloads, out)
    _write_text(out / "manifest.csv", _csv_text(rows))
    pair_outcomes: list[JobOutcome] = []
    if design.task.paired:
        t_pairs = time.perf_counter()
        pair_outcomes = _make_pairs(design, payloads, pair_trials, out, run)
        pairs_s = time.perf_counter() - t_pairs
        _write_pair_orders(out / "orders", pair_trials, design)
    else:
        _write_orders(out / "orders", orders, design)
        shutil.rmtree(out / "pairs", ignore_errors=True)  # of an earlier pair design
        (out / "pairs.csv").unlink(missing_ok=True)
    _write_text(out / "design.json", dumps_json(design.resolved, indent=2) + "\n")
    document = trials_document(design, rating_orders=orders, pair_trials=pair_trials)
    _write_text(out / "trials.json", dumps_json(document, indent=1) + "\n")
    manifest = base_manifest("stimuli")
    stages = seed_stages(design.seed)
    design_file = Path(design_path)
    timings = {"jobs": jobs_s} | ({"pairs": pairs_s} if design.task.paired else {})
    outputs = ["stimuli/", "manifest.csv", "orders/", "design.json", "trials.json"]
    if design.task.paired:
        outputs += ["pairs.csv"] + (["pairs/"] if pair_outcomes else [])
    manifest.update(
        {
            "design": {
                "source": str(design_file.resolve()),
                "sha256": _sha256(design_file),
                "name": design.name,
            },
            "seed": design.seed,
            "seed_stages": {
                k: {"entropy": str(ss.entropy), "spawn_key": list(ss.spawn_key)}
                for k, ss in stages.items()
            },
            "render_seed": design.render_seed,
            "blinding": {
                "method": "HMAC-SHA256 of the canonical condition JSON",
                "key": "32 bytes from the 'blind' seed stage (not written)",
                "id_hex_digits": BLIND_ID_LENGTH,
            },
            "order": dataclasses.asdict(design.presentation),
            # no level names here: this file is not part of the unblinding key
            "task": {
                "task": design.task.task,
                "layout": design.task.layout,
                "pairs": len(design.pairs),
                "catch": design.task.catch,
                "catch_kind": design.task.catch_kind if design.task.catch else None,
            },
            "stimuli": len(design.stimuli),
            "participants": design.participants,
            "repetitions": design.repetitions,
            "variants": sorted(variants),
            "jobs": [
                {"job_id": o.job_id, "status": o.status, "seconds": o.seconds, "error": o.error}
                for o in (*outcomes, *pair_outcomes)
            ],
            "timings_s": timings | {"total": time.perf_counter() - t0},
            "outputs": outputs,
        }
    )
    write_json(out / "manifest.json", manifest)
    result = StimuliResult(
        out_dir=out,
        design=design,
        outcomes=outcomes,
        orders=orders,
        seconds=time.perf_counter() - t0,
        pair_trials=pair_trials,
        pair_outcomes=pair_outcomes,
    )
    log.debug("%s", result.summary())
    return result


def _make_pairs(
    design: StudyDesign,
    payloads: list[dict[str, Any]],
    pair_trials: list[list[PairTrial]],
    out: Path,
    run: Mapping[str, Any],
) -> list[JobOutcome]:
    """Compose the side-by-side videos (jobs), link them into ``pairs/``, write
    ``pairs.csv``; returns the composition outcomes (none for separate files)."""
    items = [*design.presentations, *used_catch_items(pair_trials)]
    stim_jobs = {p["blind_id"]: p["job_id"] for p in payloads}
    done = {p["blind_id"] for p in payloads if job_done(out, p["job_id"])}
    files: dict[str, dict[str, Any]] = {}
    outcomes: list[JobOutcome] = []
    pair_dir = out / "pairs"
    if design.task.layout != "side_by_side":
        shutil.rmtree(pair_dir, ignore_errors=True)
        for it in items:
            ok = {design.stimuli[it.left].blind_id, design.stimuli[it.right].blind_id} <= done
            files[it.id] = {
                "video": "",
                "poster": "",
                "mp4_sha256": "",
                "png_sha256": "",
                "job_id": "",
                "status": "done" if ok else "failed",
            }
        _write_text(out / "pairs.csv", _csv_text(key_rows(design, items, files)))
        return outcomes
    jobs = pair_payloads(design, stim_jobs, items)
    ready: list[dict[str, Any]] = []
    blocked: list[dict[str, Any]] = []
    for job in jobs:
        ids = {job["left"]["blind_id"], job["right"]["blind_id"]}
        (ready if ids <= done else blocked).append(job)
    outcomes = run_payloads(sorted(ready, key=lambda q: q["pair_id"]), out, **run)
    outcomes += [
        JobOutcome(j["job_id"], j["label"], "failed", 0.0, "a stimulus of the pair failed")
        for j in blocked
    ]
    pair_dir.mkdir(exist_ok=True)
    wanted = {n for it in items for n in (it.video, it.poster)}
    for f in pair_dir.glob("pair_*"):  # stale pairs of an earlier design
        if f.name not in wanted:
            f.unlink()
    for it, job in zip(items, jobs, strict=True):
        ok = job_done(out, job["job_id"])
        sums = {}
        for name in (it.video, it.poster):
            dest = pair_dir / name
            dest.unlink(missing_ok=True)
            if ok:
                _link_or_copy(out / "jobs" / job["job_id"] / name, dest)
                sums[name] = _sha256(dest)
        files[it.id] = {
            "video": it.video,
            "poster": it.poster,
            "mp4_sha256": sums.get(it.video, ""),
            "png_sha256": sums.get(it.poster, ""),
            "job_id": job["job_id"],
            "status": "done" if ok else "failed",
        }
    _write_text(out / "pairs.csv", _csv_text(key_rows(design, items, files)))
    return outcomes


def _collect(
    design: StudyDesign, payloads: list[dict[str, Any]], out: Path
) -> tuple[list[dict[str, Any]], set[str]]:
    """Link finished stimuli into ``stimuli/`` and build the ``manifest.csv`` rows."""
    stim_dir = out / "stimuli"
    stim_dir.mkdir(exist_ok=True)
    wanted = {s.video for s in design.stimuli} | {s.poster for s in design.stimuli}
    for f in stim_dir.glob("stim_*"):  # stale stimuli of an earlier design
        if f.name not in wanted:
            f.unlink()
    rows = []
    variants: set[str] = set()
    for s, p in zip(design.stimuli, payloads, strict=True):
        job_dir = out / "jobs" / p["job_id"]
        done = job_done(out, p["job_id"])
        sums = {}
        for name in (s.video, s.poster):
            dest = stim_dir / name
            dest.unlink(missing_ok=True)
            if done:
                _link_or_copy(job_dir / name, dest)
                sums[name] = _sha256(dest)
        anim_sha = ""
        if done:
            jm = json.loads((job_dir / "manifest.json").read_text())
            variants.add(str(jm.get("variant", "")))
            anim_sha = jm.get("input", {}).get("sha256", "")
        a = s.animation
        rows.append(
            {
                "blind_id": s.blind_id,
                "video": s.video,
                "poster": s.poster,
                "condition": s.index,
                "style": s.style_name,
                "intensity": repr(s.intensity),
                "intensity_scales": "+".join(s.intensity_scales),
                "animation": s.animation_name,
                "camera": s.camera_name,
                "stepped": s.stepped,
                "factors": ";".join(s.condition),
                "style_json": _compact(s.style),
                "animation_source": a["source"],
                "animation_clip": "" if a.get("clip") is None else a["clip"],
                "animation_frames": a.get("frames") or "",
                "animation_sha256": anim_sha,
                "camera_json": _compact(s.camera),
                "n_frames": design.video.n_frames,
                "width": design.video.width,
                "height": design.video.height,
                "fps": repr(design.video.fps),
                "mp4_sha256": sums.get(s.video, ""),
                "png_sha256": sums.get(s.poster, ""),
                "job_id": p["job_id"],
                "status": "done" if done else "failed",
            }
        )
    return rows, variants


def _write_orders(folder: Path, orders: list[list[Trial]], design: StudyDesign) -> None:
    folder.mkdir(exist_ok=True)
    for f in folder.glob("participant_*.csv"):
        f.unlink()
    width = max(3, len(str(design.participants - 1)))
    for p, trials in enumerate(orders):
        rows = [
            {
                "participant": t.participant,
                "trial": t.trial,
                "blind_id": t.blind_id,
                "repetition": t.repetition,
                "video": f"stim_{t.blind_id}.mp4",
                "poster": f"stim_{t.blind_id}.png",
            }
            for t in trials
        ]
        _write_text(folder / f"participant_{p:0{width}d}.csv", _csv_text(rows))


def _write_pair_orders(folder: Path, trials: list[list[PairTrial]], design: StudyDesign) -> None:
    folder.mkdir(exist_ok=True)
    for f in folder.glob("participant_*.csv"):
        f.unlink()
    width = max(3, len(str(design.participants - 1)))
    for p, ptrials in enumerate(trials):
        rows = order_rows(design, ptrials)
        _write_text(folder / f"participant_{p:0{width}d}.csv", _csv_text(rows))


def _compact(value: Any) -> str:
    return json.dumps(value, sort_keys=True, separators=(",", ":"))


def _csv_text(rows: list[dict[str, Any]]) -> str:
    buf = io.StringIO()
    writer = csv.DictWriter(buf, fieldnames=list(rows[0]), lineterminator="\n")
    writer.writeheader()
    writer.writerows(rows)
    return buf.getvalue()


def _write_text(path: Path, text: str) -> None:
    from harness.io.atomic import write_text

    write_text(path, text)


def _link_or_copy(src: Path, dest: Path) -> None:
    """Hard-link ``src`` as ``dest``, or copy it (atomically: never a half copy)."""
    try:
        os.link(src, dest)
    except OSError:
        from harness.io.atomic import atomic_path

        with atomic_path(dest) as tmp:
            shutil.copyfile(src, tmp)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
