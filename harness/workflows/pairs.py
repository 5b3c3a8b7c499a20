"""Paired comparisons in user studies (``[presentation] task = "2afc" | "sequential"``) and
the trial list of every study (``trials.json``).

:mod:`harness.workflows.stimuli` reads the design and renders the stimuli; this module adds
what a paired study needs on top: which stimuli are compared, the balanced order of the
pairs, catch trials, the composed side-by-side videos and the machine-readable trial list
a browser experiment runs.

Keys of ``[presentation]``
--------------------------
``task``
    ``"rating"`` (the default: one stimulus per trial, rated; the outputs of a design
    without the keys below are those of before, plus ``trials.json``), ``"2afc"`` (two
    stimuli side by side, "which one?") or ``"sequential"`` (two stimuli one after the
    other, "first or second?").
``question``
    What the page asks (default ``"How natural does the motion look?"`` for ratings,
    ``"Which animation looks more natural?"`` for pairs).
``loop``
    Whether the page loops the videos (default ``true``); they always play muted.
``rating``
    Rating task only: ``{min = 1, max = 7, labels = ["not at all", "very"]}`` (the
    defaults): integer bounds, ``max > min``, at most 100 steps; ``labels`` names the two
    ends, or every point (``max - min + 1`` labels).

Pair tasks only (each an error with ``task = "rating"``):

``compare``
    The factor whose levels are compared (default: the first factor). The two stimuli of
    a pair differ in that factor only: every other factor has the same level.
``pairs``
    ``"all"`` (the default: every unordered pair of the factor's levels, in level order)
    or ``"reference"`` with ``reference = LEVEL`` (every other level against it). Pairs
    are made in every combination of the other factors' levels (a *context*); with
    ``scheme = "subset"`` a pair exists where both of its conditions are listed.
``layout``
    ``"side_by_side"`` (the default of ``2afc``: one composed video per ordered pair, the
    left stimulus, ``gap`` pixels of ``gap_color``, the right stimulus, frame by frame, at
    the stimuli's fps and length) or ``"separate"`` (the page shows the two stimulus
    files, side by side or one after the other; ``sequential`` always uses it).
``gap``, ``gap_color``
    Side by side only: the even width in pixels between the two (default 32) and its
    8-bit sRGB color (default ``[255, 255, 255]``: the white the renders are composited
    over, and the page's background).
``catch``, ``catch_kind``, ``catch_expect``
    Catch trials per participant and repetition (default 0), of the kind ``"identical"``
    (the default: one stimulus on both sides; expected answer ``"same"``, any answer is
    right) or ``"obvious"`` (the *low* level against the *high* one of the compared
    factor in one context: low is the reference with ``pairs = "reference"``, else the
    first level; high is the last level, or the first when the reference is the last;
    ``catch_expect = LEVEL``, required, is the one of the two a participant should choose,
    and the expected answer is the side showing it: ``"left"`` or ``"right"``, which
    mean first and second in a ``sequential`` task).

Pairs, presentations and their ids
----------------------------------
The ``P`` unordered pairs ``(a, b)`` (``a`` the reference or earlier level) are numbered in
context order, then level order. Each is shown both ways: presentation ``x < P`` is pair
``x`` with ``a`` left/first, presentation ``x + P`` the same pair with ``b`` left/first.
A presentation's id is the first 10 hex digits of ``HMAC-SHA256(key, {"pair": [left
condition, right condition]})`` (canonical JSON, the key of the stimulus ids: the ``blind``
seed stage); a catch item's id is the same with ``"catch"`` for ``"pair"``, so an obvious
catch trial never shares the id (or the file) of the regular presentation of its pair.

Orders
------
Every repetition block of a participant shows each of the ``2P`` presentations once (so
every pair both ways round, equally often) and ``catch`` catch trials.

``latin``: a Latin square over the ``2P`` presentations built from the Williams design
over the ``P`` pairs (its first ``P`` rows ``W``): row ``r`` (``0 <= r < 2P``) takes
``i = r mod P`` and the side ``o = (i + r // P) mod 2``, and shows the pairs in the order
``W[i]`` with side ``o``, then again in the order ``W[i]`` with the other side. Over any
``2P`` consecutive rows every presentation is shown once at every position, and the first
half of a block follows a carry-over balanced Williams row over the pairs. Participant
``p`` sees row ``(p + j s) mod 2P`` in block ``j``, with the step ``s = 1`` (``s = 2`` for
two pairs, where row ``r + 1`` starts with the pair row ``r`` ends with), so every block is
a Latin square over the participants too. A row never shows a pair twice in a row, and
neither do the block boundaries, for ``P >= 2``; with ``no_repeat`` a design of one pair
(always shown twice in a row) is refused when the design is read.

``shuffle``: participant ``p``'s generator from the ``order`` stage (as for ratings) draws
each block as a uniform random permutation of the presentations; with ``no_repeat`` a block
that shows a pair twice in a row (either way round, the previous block's last trial
included) is redrawn, up to ``max_tries`` times.

Catch trials go into seeded gaps of each block, drawn by a second generator spawned from
participant ``p``'s (so the regular order does not depend on them): ``catch`` distinct gaps
among the ``2P - 1`` between the block's regular trials (never first, never last of a
block, never two in a row), each with a catch item drawn uniformly (identical: one of the
compared stimuli; obvious: a context, the sides balanced within the block, an odd one at
random). With ``no_repeat``, a placement putting an obvious catch next to a presentation
of the same pair is redrawn. "Twice in a row" always means the same two stimuli, in either
order.

Outputs (beside those of the stimuli)
-------------------------------------
::

    OUT/trials.json                     the trial list of every participant (below)
    OUT/orders/participant_<p>.csv      pair tasks: participant, trial, id, kind, left,
                                        right (blinded stimulus ids), repetition, expected
    OUT/pairs/pair_<id>.mp4, .png       side by side: one composed video (and poster, the
                                        frame N // 2) per presentation and catch item used
    OUT/pairs.csv                       part of the unblinding key: one row per pair id
                                        with both stimuli, their levels and the context
    OUT/jobs/<pair id>-<hash>/          side by side: one composition job per video

``trials.json`` (numbers participants and trials from 1, as a page shows them; the order
files number them from 0, ``participant_000.csv`` is participant ``"1"``)::

    {"task": "rating" | "2afc" | "sequential", "design": NAME,
     "layout": "single" | "side_by_side" | "separate",
     "video": {"width": W, "height": H, "fps": F, "loop": true, "muted": true},
     "question": "...", "choices": ["left", "right"] | ["first", "second"] | null,
     "rating": {"min": 1, "max": 7, "labels": [...]} | null,
     "participants": {"1": [TRIAL, ...], ...}}
    TRIAL = {"trial": 1, "id": ID, "kind": "stimulus" | "pair" | "catch",
             "videos": ["stimuli/stim_<id>.mp4"] | ["pairs/pair_<id>.mp4"]
                       | ["stimuli/stim_<left>.mp4", "stimuli/stim_<right>.mp4"],
             "left": ID | null, "right": ID | null,
             "expected": "left" | "right" | "same" | null}

``video`` gives the size of each file a trial lists (side by side: ``2 W + gap`` wide);
``id`` is the stimulus id (rating), the presentation id or the catch item id; ``left`` and
``right`` are the stimulus ids shown left/first and right/second; ``expected`` is set for
catch trials only (``"left"``/``"right"`` mean first/second in a sequential task, as
``left`` and ``right`` do; ``"same"`` for an identical pair, where any answer is right).

Composition
-----------
A side-by-side design's stimulus jobs also keep their frames losslessly
(``frames_<id>.mkv``, :func:`harness.render.video.write_lossless`), and each composition
job decodes the two (:func:`harness.render.video.read_frames`), joins them with the gap
and encodes the result once with the stimuli's MP4 settings: a composed video has the
quality of a single stimulus (no second lossy generation), and the same bytes for the
same inputs.
"""

from __future__ import annotations

import hashlib
import hmac
import itertools
import json
import os
import time
from collections.abc import Mapping, Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import TYPE_CHECKING, Any

import numpy as np

from harness.errors import InputError
from harness.validate import Where, as_str, fail, int_item, show

if TYPE_CHECKING:
    from harness.workflows.stimuli import Factor, StudyDesign, Trial

TASKS = ("rating", "2afc", "sequential")
PAIR_MODES = ("all", "reference")
LAYOUTS = ("side_by_side", "separate")
CATCH_KINDS = ("identical", "obvious")
#: The keys of ``[presentation]`` only a pair task has.
_PAIR_ONLY = (
    "compare",
    "pairs",
    "reference",
    "layout",
    "gap",
    "gap_color",
    "catch",
    "catch_kind",
    "catch_expect",
)
#: The keys of ``[presentation]`` this module reads.
TASK_KEYS = {"task", "question", "loop", "rating", *_PAIR_ONLY}
DEFAULT_QUESTIONS = {
    "rating": "How natural does the motion look?",
    "2afc": "Which animation looks more natural?",
    "sequential": "Which animation looks more natural?",
}
CHOICES = {"2afc": ("left", "right"), "sequential": ("first", "second")}
DEFAULT_GAP = 32
MAX_GAP = 4096
DEFAULT_GAP_COLOR = (255, 255, 255)
MAX_CATCH = 10_000
MAX_QUESTION_LENGTH = 1_000
MAX_RATING_STEPS = 100
PAIR_RUNNER = "harness.workflows.pairs:run_pair_job"
#: Bumped when a composition job would write other bytes for the same inputs.
COMPOSER_VERSION = 1


# ----------------------------------------------------------------------------- the task


@dataclass(frozen=True)
class RatingScale:
    """The answer scale of a rating task: integers ``min..max``, labelled ends or points."""

    min: int = 1
    max: int = 7
    labels: tuple[str, ...] = ("not at all", "very")

    def to_dict(self) -> dict[str, Any]:
        return {"min": self.min, "max": self.max, "labels": list(self.labels)}


@dataclass(frozen=True)
class TaskSpec:
    """What a trial shows and asks (the ``[presentation]`` task keys, module notes).

    ``given`` says whether the design set any of the keys (only then does ``design.json``
    carry a ``task`` table: a design without them writes the ``design.json`` of before).
    """

    task: str = "rating"
    question: str = DEFAULT_QUESTIONS["rating"]
    loop: bool = True
    rating: RatingScale | None = RatingScale()
    compare: str | None = None
    pairs: str = "all"
    reference: Any = None
    layout: str = "single"
    gap: int = 0
    gap_color: tuple[int, int, int] = DEFAULT_GAP_COLOR
    catch: int = 0
    catch_kind: str = "identical"
    catch_expect: Any = None
    given: bool = False

    @property
    def paired(self) -> bool:
        return self.task != "rating"

    @property
    def choices(self) -> tuple[str, str] | None:
        """The answers of a pair task (left/right, first/second); None for ratings."""
        return CHOICES.get(self.task)

    def to_dict(self) -> dict[str, Any]:
        out: dict[str, Any] = {
            "task": self.task,
            "question": self.question,
            "loop": self.loop,
            "layout": self.layout,
        }
        if not self.paired:
            assert self.rating is not None
            return out | {"rating": self.rating.to_dict()}
        return out | {
            "compare": self.compare,
            "pairs": self.pairs,
            "reference": self.reference,
            "gap": self.gap,
            "gap_color": list(self.gap_color),
            "catch": self.catch,
            "catch_kind": self.catch_kind,
            "catch_expect": self.catch_expect,
        }


def parse_task(where: str, table: Mapping[str, Any], factors: Sequence[Factor]) -> TaskSpec:
    """Read the task keys of ``[presentation]`` (already checked for unknown keys).

    Raises
    ------
    InputError
        A bad value, or a key of another task; the message names the file and the key.
    """
    w = Where(where, "[presentation] ")
    task = w.get_choice(table, "task", TASKS, "rating")
    given = bool(TASK_KEYS & set(table))
    question = w.get_str(table, "question", DEFAULT_QUESTIONS[task])
    if len(question) > MAX_QUESTION_LENGTH:
        raise InputError(
            where, f"[presentation] question: at most {MAX_QUESTION_LENGTH} characters"
        )
    loop = w.get_bool(table, "loop", True)
    if task == "rating":
        for key in _PAIR_ONLY:
            if key in table:
                raise InputError(
                    where,
                    f"[presentation] {key} is for task = '2afc' or 'sequential' "
                    "(this design's task is 'rating')",
                )
        rating = _parse_rating(where, table.get("rating", {}))
        return TaskSpec(task=task, question=question, loop=loop, rating=rating, given=given)
    if "rating" in table:
        raise InputError(where, f"[presentation] rating is for task = 'rating', not {task!r}")
    names = [f.name for f in factors]
    compare = w.get_str(table, "compare", names[0])
    if compare not in names:
        raise InputError(
            where,
            f"[presentation] compare: {show(compare)} is not a factor of the design "
            f"(its factors: {', '.join(names)})",
        )
    factor = factors[names.index(compare)]
    if len(factor.levels) < 2:
        raise InputError(
            where, f"[presentation] compare: factor {compare!r} needs at least 2 levels to pair"
        )
    mode = w.get_choice(table, "pairs", PAIR_MODES, "all")
    reference = None
    if mode == "reference":
        if "reference" not in table:
            raise InputError(
                where,
                f"[presentation] pairs = 'reference' needs reference = LEVEL (a level of "
                f"{compare}: {', '.join(map(repr, factor.levels))})",
            )
        reference = _level(where, "[presentation] reference", factor, table["reference"])
    elif "reference" in table:
        raise InputError(where, "[presentation] reference needs pairs = 'reference'")
    layout = w.get_choice(
        table, "layout", LAYOUTS, "side_by_side" if task == "2afc" else "separate"
    )
    if task == "sequential" and layout != "separate":
        raise InputError(
            where,
            "[presentation] layout: task = 'sequential' shows the two stimuli one after the "
            "other, as separate files (layout = 'separate')",
        )
    gap, gap_color = 0, DEFAULT_GAP_COLOR
    if layout == "side_by_side":
        gap = w.get_int(table, "gap", DEFAULT_GAP, ge=0, le=MAX_GAP)
        if gap % 2:
            raise fail(where, w.key("gap"), f"an even integer in [0, {MAX_GAP}] (yuv420p)", gap)
        color = w.get_list(
            table, "gap_color", int_item(where, ge=0, le=255), list(DEFAULT_GAP_COLOR), length=3
        )
        gap_color = (int(color[0]), int(color[1]), int(color[2]))
    else:
        for key in ("gap", "gap_color"):
            if key in table:
                raise InputError(where, f"[presentation] {key} needs layout = 'side_by_side'")
    catch = w.get_int(table, "catch", 0, ge=0, le=MAX_CATCH)
    kind = w.get_choice(table, "catch_kind", CATCH_KINDS, "identical")
    expect = None
    if kind == "obvious":
        low, high = obvious_levels(factor.levels, reference)
        if "catch_expect" not in table:
            raise InputError(
                where,
                f"[presentation] catch_kind = 'obvious' needs catch_expect = LEVEL: which of "
                f"{low!r} and {high!r} ({compare}) a participant should choose",
            )
        expect = _level(where, "[presentation] catch_expect", factor, table["catch_expect"])
        if expect not in (low, high):
            raise InputError(
                where,
                f"[presentation] catch_expect: an obvious catch trial shows {low!r} against "
                f"{high!r}; {expect!r} is neither",
            )
    elif "catch_expect" in table:
        raise InputError(where, "[presentation] catch_expect needs catch_kind = 'obvious'")
    return TaskSpec(
        task=task,
        question=question,
        loop=loop,
        rating=None,
        compare=compare,
        pairs=mode,
        reference=reference,
        layout=layout,
        gap=gap,
        gap_color=gap_color,
        catch=catch,
        catch_kind=kind,
        catch_expect=expect,
        given=given,
    )


def _parse_rating(where: str, table: Any) -> RatingScale:
    t = Where(where).check_keys(table, {"min", "max", "labels"}, "[presentation] rating")
    w = Where(where, "[presentation] rating.")
    lo = w.get_int(t, "min", 1, ge=-1000, le=1000)
    hi = w.get_int(t, "max", 7, ge=-1000, le=1000)
    if hi <= lo:
        raise InputError(
            where, f"[presentation] rating.max ({hi}) must be greater than rating.min ({lo})"
        )
    if hi - lo > MAX_RATING_STEPS:
        raise InputError(
            where, f"[presentation] rating: at most {MAX_RATING_STEPS} steps from min to max"
        )
    labels = w.get_list(t, "labels", lambda v, key: as_str(v, where, key), list(RatingScale.labels))
    if len(labels) not in (2, hi - lo + 1):
        raise InputError(
            where,
            f"[presentation] rating.labels: 2 labels (the ends) or {hi - lo + 1} (every "
            f"point of {lo}..{hi}), got {len(labels)}",
        )
    return RatingScale(min=lo, max=hi, labels=tuple(labels))


def _is_num(v: Any) -> bool:
    return isinstance(v, int | float) and not isinstance(v, bool)


def _level(where: str, key: str, factor: Factor, value: Any) -> Any:
    """``value`` as one of the factor's levels (numbers compared as numbers)."""
    v = float(value) if factor.name == "intensity" and _is_num(value) else value
    if isinstance(value, bool) or v not in factor.levels:
        raise InputError(
            where,
            f"{key}: {show(value)} is not a level of {factor.name} "
            f"({', '.join(map(repr, factor.levels))})",
        )
    return factor.levels[factor.levels.index(v)]


def obvious_levels(levels: Sequence[Any], reference: Any = None) -> tuple[Any, Any]:
    """The two levels of an obvious catch trial: the reference (or the first level) and the
    last level (or the first, when the reference is the last)."""
    low = levels[0] if reference is None else reference
    high = levels[-1] if levels[-1] != low else levels[0]
    return low, high


# ----------------------------------------------------------------------------- the pairs


@dataclass(frozen=True)
class PairItem:
    """One ordered pair a trial shows: a presentation of a compared pair, or a catch item.

    Attributes
    ----------
    id : str
        Blinded id (module notes).
    kind : str
        ``"pair"`` or ``"catch"``.
    left, right : int
        Indices of the stimuli shown left/first and right/second.
    pair : int
        Number of the unordered pair; -1 for a catch item.
    expected : str or None
        Catch items: the expected answer, ``"left"``/``"right"`` (first/second in a
        sequential task) or ``"same"``.
    catch_kind : str
        ``"identical"`` or ``"obvious"`` for catch items, else ``""``.
    """

    id: str
    kind: str
    left: int
    right: int
    pair: int = -1
    expected: str | None = None
    catch_kind: str = ""

    @property
    def video(self) -> str:
        return f"pair_{self.id}.mp4"

    @property
    def poster(self) -> str:
        return f"pair_{self.id}.png"

    @property
    def shown(self) -> frozenset[int]:
        """The stimuli shown (what "the same pair twice in a row" compares)."""
        return frozenset((self.left, self.right))


@dataclass(frozen=True)
class PairSet:
    """The pairs of a design: unordered ``(a, b)``, the ``2P`` presentations, catch items."""

    pairs: tuple[tuple[int, int], ...]
    presentations: tuple[PairItem, ...]
    catch_items: tuple[PairItem, ...]


def pair_blind_id(
    key: bytes,
    left: Mapping[str, Any],
    right: Mapping[str, Any],
    *,
    catch: bool = False,
    length: int = 10,
) -> str:
    """Blinded id of an ordered pair of conditions: the first ``length`` hex digits of
    ``HMAC-SHA256(key, {"pair" or "catch": [left, right]})`` as canonical JSON."""
    message = {"catch" if catch else "pair": [dict(left), dict(right)]}
    text = json.dumps(message, sort_keys=True, separators=(",", ":")).encode()
    return hmac.new(key, text, hashlib.sha256).hexdigest()[:length]


def resolve_pairs(
    where: str,
    task: TaskSpec,
    factors: Sequence[Factor],
    conditions: Sequence[Mapping[str, Any]],
    key: bytes,
) -> PairSet:
    """The pairs, presentations and catch items of a pair task (module notes).

    Raises
    ------
    InputError
        No two conditions differ in the compared factor only; more catch trials than gaps;
        an obvious catch with no context showing both of its levels.
    """
    assert task.compare is not None
    names = [f.name for f in factors]
    factor = factors[names.index(task.compare)]
    contexts: dict[tuple[Any, ...], dict[Any, int]] = {}
    for i, cond in enumerate(conditions):
        ctx = tuple((k, cond[k]) for k in names if k != task.compare)
        contexts.setdefault(ctx, {})[cond[task.compare]] = i
    pairs: list[tuple[int, int]] = []
    for by_level in contexts.values():
        if task.pairs == "all":
            combos = list(itertools.combinations(factor.levels, 2))
        else:
            combos = [(task.reference, y) for y in factor.levels if y != task.reference]
        pairs += [(by_level[x], by_level[y]) for x, y in combos if x in by_level and y in by_level]
    if not pairs:
        raise InputError(
            where,
            f"[presentation] no pairs: no two conditions differ in {task.compare} only"
            + (
                f" with one at the reference {task.reference!r}"
                if task.reference is not None
                else ""
            ),
        )
    n = len(pairs)
    shown = [(q, a, b) for q, (a, b) in enumerate(pairs)] + [
        (q, b, a) for q, (a, b) in enumerate(pairs)
    ]
    presentations = tuple(
        PairItem(pair_blind_id(key, conditions[le], conditions[ri]), "pair", le, ri, q)
        for q, le, ri in shown
    )
    if task.catch > 2 * n - 1:
        raise InputError(
            where,
            f"[presentation] catch = {task.catch}: at most {2 * n - 1} catch trials fit between "
            f"the {2 * n} pair trials of a repetition (never first, never two in a row)",
        )
    catch: list[PairItem] = []
    if task.catch and task.catch_kind == "identical":
        for s in sorted({s for p in pairs for s in p}):
            c = conditions[s]
            cid = pair_blind_id(key, c, c, catch=True)
            catch.append(PairItem(cid, "catch", s, s, -1, "same", "identical"))
    elif task.catch:
        low, high = obvious_levels(factor.levels, task.reference)
        for by_level in contexts.values():
            if low not in by_level or high not in by_level:
                continue
            a, b = by_level[low], by_level[high]
            for le, ri in ((a, b), (b, a)):
                side = 0 if conditions[le][task.compare] == task.catch_expect else 1
                catch.append(
                    PairItem(
                        pair_blind_id(key, conditions[le], conditions[ri], catch=True),
                        "catch",
                        le,
                        ri,
                        -1,
                        ("left", "right")[side],
                        "obvious",
                    )
                )
        if not catch:
            raise InputError(
                where,
                f"[presentation] catch_kind = 'obvious': no two conditions show {low!r} and "
                f"{high!r} of {task.compare} with the other factors equal",
            )
    return PairSet(tuple(pairs), presentations, tuple(catch))


# ----------------------------------------------------------------------------- orders


def pair_latin_rows(n_pairs: int) -> list[list[int]]:
    """The ``2P`` rows of the Latin square over the presentations of ``P`` pairs
    (presentation ``x < P`` is pair ``x``, ``x + P`` the same pair the other way round):
    row ``r`` shows the pairs in the order of Williams row ``i = r mod P`` with side
    ``o = (i + r // P) mod 2``, then in the same order with the other side.

    Example: ``pair_latin_rows(2) == [[0, 1, 2, 3], [3, 2, 1, 0], [2, 3, 0, 1], [1, 0, 3, 2]]``.
    """
    from harness.workflows.stimuli import williams_rows

    if n_pairs < 1:
        raise ValueError(f"a pair design needs at least 1 pair, got {n_pairs}")
    rows = williams_rows(n_pairs)[:n_pairs]
    out = []
    for r in range(2 * n_pairs):
        i = r % n_pairs
        o = (i + r // n_pairs) % 2
        out.append([q + n_pairs * o for q in rows[i]] + [q + n_pairs * (1 - o) for q in rows[i]])
    return out


def pair_block_step(n_pairs: int) -> int:
    """How many rows of :func:`pair_latin_rows` a participant moves on per repetition
    block: 2 for two pairs (row ``r + 1`` starts with the pair row ``r`` ends with), else
    1."""
    return 2 if n_pairs == 2 else 1


def check_pair_orders(
    where: str, n_pairs: int, *, order: str, no_repeat: bool, participants: int, repetitions: int
) -> None:
    """Refuse a ``no_repeat`` that the pair orders cannot honour (module notes)."""
    if not no_repeat:
        return
    if n_pairs == 1:
        raise InputError(
            where,
            "[presentation] no_repeat is impossible with one pair: its two presentations "
            "follow each other",
        )
    if order == "shuffle":
        return
    rows, step = pair_latin_rows(n_pairs), pair_block_step(n_pairs)
    for p in range(min(participants, len(rows))):  # participant p + 2P repeats p's rows
        seq = [x for j in range(repetitions) for x in rows[(p + j * step) % len(rows)]]
        for t in range(len(seq) - 1):
            if seq[t] % n_pairs == seq[t + 1] % n_pairs:
                raise InputError(
                    where,
                    f"[presentation] no_repeat: participant {p} sees pair {seq[t] % n_pairs} "
                    f"twice in a row (trials {t} and {t + 1}) in the Latin square of "
                    f"{n_pairs} pair(s); use order = 'shuffle'",
                )


@dataclass(frozen=True)
class PairTrial:
    """One trial of a pair task: what it shows (``item``), numbered from 0."""

    participant: int
    trial: int
    repetition: int
    item: PairItem


def pair_orders(design: StudyDesign) -> list[list[PairTrial]]:
    """Every participant's trials of a pair task (see the module notes).

    Raises
    ------
    InputError
        ``no_repeat`` could not be honoured in ``max_tries`` draws.
    """
    from harness.workflows.stimuli import seed_stages, shuffle_order

    n_pairs = len(design.pairs)
    n = 2 * n_pairs
    pres = design.presentation
    groups = [x % n_pairs for x in range(n)]
    rows = pair_latin_rows(n_pairs) if pres.order == "latin" else []
    step = pair_block_step(n_pairs)
    children = seed_stages(design.seed)["order"].spawn(design.participants)
    out = []
    for p in range(design.participants):
        try:
            if rows:
                blocks = [rows[(p + j * step) % len(rows)] for j in range(design.repetitions)]
            else:
                seq = shuffle_order(
                    n,
                    repetitions=design.repetitions,
                    rng=np.random.default_rng(children[p]),
                    no_repeat=pres.no_repeat,
                    max_tries=pres.max_tries,
                    groups=groups,
                )
                blocks = [[x for x, r in seq if r == j] for j in range(design.repetitions)]
            items = _with_catch(
                [[design.presentations[x] for x in b] for b in blocks],
                design,
                rng=np.random.default_rng(children[p].spawn(1)[0]),
            )
        except ValueError as err:
            raise InputError(design.source, f"[presentation] participant {p}: {err}") from None
        out.append([PairTrial(p, t, rep, item) for t, (item, rep) in enumerate(items)])
    return out


def _with_catch(
    blocks: list[list[PairItem]], design: StudyDesign, *, rng: np.random.Generator
) -> list[tuple[PairItem, int]]:
    """The blocks with their catch trials placed (module notes), as ``(item, repetition)``."""
    out: list[tuple[PairItem, int]] = []
    prev: PairItem | None = None
    for j, block in enumerate(blocks):
        merged = _place_catch(block, prev, design, rng=rng, repetition=j)
        out += [(item, j) for item in merged]
        prev = merged[-1]
    return out


def _place_catch(
    block: list[PairItem],
    prev: PairItem | None,
    design: StudyDesign,
    *,
    rng: np.random.Generator,
    repetition: int,
) -> list[PairItem]:
    """One block with ``catch`` catch items in distinct gaps between its trials; with
    ``no_repeat`` redrawn while an item sits next to one showing the same stimuli."""
    task, pres = design.task, design.presentation
    if not task.catch:
        return block
    for _ in range(pres.max_tries):
        gaps = set((rng.choice(len(block) - 1, size=task.catch, replace=False) + 1).tolist())
        drawn = iter(_draw_catch(design.catch_items, task.catch, task.catch_kind, rng))
        merged: list[PairItem] = []
        for g, item in enumerate(block):
            if g in gaps:
                merged.append(next(drawn))
            merged.append(item)
        if not pres.no_repeat or not _repeats(merged if prev is None else [prev, *merged]):
            return merged
    raise ValueError(
        f"no_repeat: no catch placement in repetition {repetition} in {pres.max_tries} "
        "tries (an obvious catch trial shows the stimuli of a compared pair and may not sit "
        "next to it); raise max_tries, use fewer catch trials or catch_kind = 'identical'"
    )


def _draw_catch(
    pool: Sequence[PairItem], count: int, kind: str, rng: np.random.Generator
) -> list[PairItem]:
    """``count`` catch items of a block: identical ones uniformly; obvious ones a context
    each, uniformly, with the sides balanced (``pool`` is two items per context, the low
    level left then right)."""
    if kind == "identical":
        return [pool[int(k)] for k in rng.integers(len(pool), size=count)]
    contexts = rng.integers(len(pool) // 2, size=count)
    start = int(rng.integers(2))
    sides = rng.permutation([(k + start) % 2 for k in range(count)])
    return [pool[2 * int(c) + int(s)] for c, s in zip(contexts, sides, strict=True)]


def _repeats(items: Sequence[PairItem]) -> bool:
    """Whether two consecutive items show the same stimuli."""
    return any(a.shown == b.shown for a, b in itertools.pairwise(items))


def used_catch_items(trials: Sequence[Sequence[PairTrial]]) -> list[PairItem]:
    """The catch items some participant sees, by id."""
    found = {t.item.id: t.item for ts in trials for t in ts if t.item.kind == "catch"}
    return [found[k] for k in sorted(found)]


# ----------------------------------------------------------------------------- trial lists


def trials_document(
    design: StudyDesign,
    *,
    rating_orders: Sequence[Sequence[Trial]] = (),
    pair_trials: Sequence[Sequence[PairTrial]] = (),
) -> dict[str, Any]:
    """The ``trials.json`` document (schema in the module notes)."""
    t, v = design.task, design.video
    width = 2 * v.width + t.gap if t.layout == "side_by_side" else v.width
    participants: dict[str, list[dict[str, Any]]] = {}
    if not t.paired:
        for p, trials in enumerate(rating_orders):
            participants[str(p + 1)] = [
                _trial(tr.trial, tr.blind_id, "stimulus", [f"stimuli/stim_{tr.blind_id}.mp4"])
                for tr in trials
            ]
    else:
        stim = design.stimuli
        for p, ptrials in enumerate(pair_trials):
            rows = []
            for tr in ptrials:
                it = tr.item
                left, right = stim[it.left], stim[it.right]
                if t.layout == "side_by_side":
                    videos = [f"pairs/{it.video}"]
                else:
                    videos = [f"stimuli/{left.video}", f"stimuli/{right.video}"]
                rows.append(
                    _trial(
                        tr.trial,
                        it.id,
                        it.kind,
                        videos,
                        left=left.blind_id,
                        right=right.blind_id,
                        expected=it.expected,
                    )
                )
            participants[str(p + 1)] = rows
    return {
        "task": t.task,
        "design": design.name,
        "layout": t.layout,
        "video": {"width": width, "height": v.height, "fps": v.fps, "loop": t.loop, "muted": True},
        "question": t.question,
        "choices": list(t.choices) if t.choices else None,
        "rating": t.rating.to_dict() if t.rating else None,
        "participants": participants,
    }


def _trial(
    trial: int,
    tid: str,
    kind: str,
    videos: list[str],
    *,
    left: str | None = None,
    right: str | None = None,
    expected: str | None = None,
) -> dict[str, Any]:
    return {
        "trial": trial + 1,
        "id": tid,
        "kind": kind,
        "videos": videos,
        "left": left,
        "right": right,
        "expected": expected,
    }


def order_rows(design: StudyDesign, trials: Sequence[PairTrial]) -> list[dict[str, Any]]:
    """Rows of a pair task's ``orders/participant_<p>.csv`` (blinded ids only)."""
    stim = design.stimuli
    return [
        {
            "participant": t.participant,
            "trial": t.trial,
            "id": t.item.id,
            "kind": t.item.kind,
            "left": stim[t.item.left].blind_id,
            "right": stim[t.item.right].blind_id,
            "repetition": t.repetition,
            "expected": t.item.expected or "",
        }
        for t in trials
    ]


def _level_text(level: Any) -> str:
    return repr(level) if isinstance(level, float) else str(level)


def key_rows(
    design: StudyDesign, items: Sequence[PairItem], files: Mapping[str, Mapping[str, Any]]
) -> list[dict[str, Any]]:
    """Rows of ``pairs.csv`` (the pairs' part of the unblinding key): one per item, with
    ``files[id]`` giving ``video``, ``poster``, ``mp4_sha256``, ``png_sha256``, ``job_id``
    and ``status``."""
    compare = design.task.compare
    assert compare is not None
    rows = []
    for it in items:
        a, b = design.stimuli[it.left], design.stimuli[it.right]
        context = {k: v for k, v in a.condition.items() if k != compare}
        rows.append(
            {
                "pair_id": it.id,
                "kind": it.kind,
                "catch_kind": it.catch_kind,
                "pair": "" if it.pair < 0 else it.pair,
                "left_id": a.blind_id,
                "right_id": b.blind_id,
                "compare": compare,
                "left_level": _level_text(a.condition[compare]),
                "right_level": _level_text(b.condition[compare]),
                "context": json.dumps(context, sort_keys=True, separators=(",", ":")),
                "expected": it.expected or "",
                **files[it.id],
            }
        )
    return rows


# ----------------------------------------------------------------------------- composition


def lossless_name(blind: str) -> str:
    """The lossless frames of stimulus ``blind`` in its job folder."""
    return f"frames_{blind}.mkv"


def pair_payloads(
    design: StudyDesign, stimulus_jobs: Mapping[str, str], items: Sequence[PairItem]
) -> list[dict[str, Any]]:
    """One composition job per side-by-side item (``stimulus_jobs``: blind id -> job id).

    The job id is ``<pair id>-<hash>``, the hash covering the two stimulus jobs (whose ids
    cover everything they render), the gap and the encoding.
    """
    from harness.workflows.stimuli import job_entry

    t, v = design.task, design.video
    out = []
    for it in items:
        a, b = design.stimuli[it.left], design.stimuli[it.right]
        payload = {
            "pair_id": it.id,
            "left": {"blind_id": a.blind_id, "job_id": stimulus_jobs[a.blind_id]},
            "right": {"blind_id": b.blind_id, "job_id": stimulus_jobs[b.blind_id]},
            "gap": t.gap,
            "gap_color": list(t.gap_color),
            "video": {
                "width": v.width,
                "height": v.height,
                "fps": v.fps,
                "n_frames": v.n_frames,
                "crf": v.crf,
                "preset": v.preset,
            },
            "composer": COMPOSER_VERSION,
        }
        out.append(job_entry(it.id, f"pair_{it.id}", PAIR_RUNNER, payload, payload))
    return out


def run_pair_job(job: dict[str, Any], folder: str | os.PathLike[str]) -> None:
    """Runner of one composition job: ``pair_<id>.mp4`` (left, gap, right, frame by frame)
    and ``pair_<id>.png`` (frame ``N // 2``) into ``folder``, then its ``manifest.json``.
    The stimulus jobs are the folder's siblings (``jobs/<job_id>/``)."""
    from harness.io.manifest import base_manifest, write_json
    from harness.render.images import srgb_to_linear, write_png
    from harness.render.video import read_frames, write_mp4

    t0 = time.perf_counter()
    out = Path(folder)
    v = job["video"]
    w, h, n = int(v["width"]), int(v["height"]), int(v["n_frames"])
    sources = [
        out.parent / s["job_id"] / lossless_name(s["blind_id"]) for s in (job["left"], job["right"])
    ]
    gap = np.empty((h, int(job["gap"]), 3), dtype=np.uint8)
    gap[:] = np.asarray(job["gap_color"], dtype=np.uint8)
    poster: list[np.ndarray] = []

    def composed() -> Any:
        k = -1
        left, right = (read_frames(s, width=w, height=h) for s in sources)
        for k, (a, b) in enumerate(zip(left, right, strict=True)):
            frame = np.concatenate([a, gap, b], axis=1)
            if k == n // 2:
                poster.append(frame)
            yield frame
        if k + 1 != n:
            raise ValueError(f"the stimuli have {k + 1} frames, the design {n}")

    mp4, png = f"pair_{job['pair_id']}.mp4", f"pair_{job['pair_id']}.png"
    write_mp4(out / mp4, composed(), fps=float(v["fps"]), crf=float(v["crf"]), preset=v["preset"])
    write_png(out / png, srgb_to_linear(poster[0].astype(np.float32) / 255.0))
    manifest = base_manifest("pair")
    manifest.update(
        {
            "job": job,
            "inputs": {s.name: _sha256(s) for s in sources},
            "size": [2 * w + int(job["gap"]), h],
            "poster_frame": n // 2,
            "timings_s": {"compose": time.perf_counter() - t0},
            "outputs": {mp4: _sha256(out / mp4), png: _sha256(out / png)},
        }
    )
    write_json(out / "manifest.json", manifest)


def _sha256(path: Path) -> str:
    h = hashlib.sha256()
    with open(path, "rb") as fh:
        for block in iter(lambda: fh.read(1 << 20), b""):
            h.update(block)
    return h.hexdigest()
