"""The trial lists of a study (``STUDY_DIR/trials.json``), read and checked.

``smear stimuli`` writes ``trials.json`` next to ``manifest.csv`` for designs with a
``[presentation] task``; :mod:`harness.workflows.experiment` turns it into a browser
experiment and :mod:`harness.workflows.analyze` joins the responses with it. Schema::

    {"task": "rating" | "2afc" | "sequential", "design": NAME,
     "layout": "single" | "side_by_side" | "separate",
     "video": {"width": W, "height": H, "fps": F, "loop": true|false, "muted": true},
     "question": "...",
     "choices": ["left", "right"] (2afc) | ["first", "second"] (sequential) | null (rating),
     "rating": {"min": 1, "max": 7, "labels": ["...", "..."]} | null,
     "participants": {"1": [TRIAL, ...], ...}}

    TRIAL = {"trial": 1-based position, "id": blinded trial id,
             "kind": "stimulus" | "pair" | "catch",
             "videos": [paths relative to STUDY_DIR, in display order],
             "left": blind id | null, "right": blind id | null,
             "expected": "left" | "right" | "same" | null}

Rules checked here (each refusal an :class:`~harness.errors.InputError` naming the file
and the key): ``videos`` has 1 path for layouts ``single`` and ``side_by_side``, 2 for
``separate`` (and a sequential task, which shows them one after the other, needs 2);
paths are relative, with ``/``, and stay inside the study folder; a pair or catch trial
of a 2AFC or sequential task names both stimuli (``left``, ``right``; an identical catch
has ``left == right``); a rating trial's stimulus is ``left`` when given, else ``id``;
for a sequential task, ``left``/``right`` and ``expected`` mean first/second; trials of a
participant are numbered 1, 2, ... in order; participant keys are 1 to 64 letters,
digits, ``_`` or ``-`` (they name the response files). Keys beyond the schema are ignored
(the file is written by a program, not typed).
"""

from __future__ import annotations

import json
import os
import re
from collections.abc import Mapping
from dataclasses import dataclass
from pathlib import Path, PurePosixPath
from typing import Any

from harness.errors import InputError
from harness.validate import Where, as_choice, as_name, as_str, show

TASKS = ("rating", "2afc", "sequential")
LAYOUTS = ("single", "side_by_side", "separate")
KINDS = ("stimulus", "pair", "catch")
EXPECTED = ("left", "right", "same")
#: The response names of the two keys, per task (left/first, right/second).
CHOICES = {"2afc": ("left", "right"), "sequential": ("first", "second")}
_PARTICIPANT = re.compile(r"^[A-Za-z0-9_-]{1,64}$")


@dataclass(frozen=True)
class TrialSpec:
    """One trial of a participant's list (see the module notes)."""

    trial: int
    id: str
    kind: str
    videos: tuple[str, ...]
    left: str | None
    right: str | None
    expected: str | None

    @property
    def stimulus(self) -> str:
        """The rated stimulus of a rating trial: ``left``, else ``id``."""
        return self.left if self.left is not None else self.id


@dataclass(frozen=True)
class TrialList:
    """``trials.json`` read and checked; ``data`` is the file's JSON as read."""

    path: str
    task: str
    design: str
    layout: str
    video: Mapping[str, Any]
    question: str
    choices: tuple[str, str] | None
    rating: Mapping[str, Any] | None
    participants: Mapping[str, tuple[TrialSpec, ...]]
    data: Mapping[str, Any]

    def blind_ids(self) -> set[str]:
        """Every stimulus blind id the trials name (``left``, ``right``, rated stimuli)."""
        out: set[str] = set()
        for trials in self.participants.values():
            for t in trials:
                if self.task == "rating":
                    out.add(t.stimulus)
                else:
                    out.update(x for x in (t.left, t.right) if x is not None)
        return out


def read_trial_list(path: str | os.PathLike[str]) -> TrialList:
    """Read and check a study's ``trials.json``.

    Parameters
    ----------
    path : path-like
        The file (``STUDY_DIR/trials.json``).

    Returns
    -------
    TrialList

    Raises
    ------
    InputError
        A missing file, invalid JSON, or a value against the schema, naming the file and
        the key (``participants.2[3].videos must be a list of 1 items, got [...]``).
    """
    p = Path(path)
    if not p.is_file():
        raise InputError(
            p,
            "trials.json not found: write the study with `smear stimuli` from a design "
            "with a [presentation] task",
        )
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except (ValueError, UnicodeDecodeError) as err:
        raise InputError(p, f"invalid JSON: {err}") from None
    w = Where(str(p))
    if not isinstance(data, Mapping):
        raise InputError(p, f"must hold a JSON object, got {show(data)}")
    task = w.get_choice(data, "task", TASKS)
    design = w.get_name(data, "design")
    layout = w.get_choice(data, "layout", LAYOUTS)
    video = w.get_table(data, "video")
    wv = w.sub("video")
    wv.get_int(video, "width", ge=1)
    wv.get_int(video, "height", ge=1)
    wv.get_float(video, "fps", gt=0)
    wv.get_bool(video, "loop")
    wv.get_bool(video, "muted")
    question = w.get_str(data, "question", nonempty=False)
    choices = _choices(w, data, task)
    rating = _rating(w, data, task)
    n_videos = 2 if layout == "separate" else 1
    if task == "sequential" and n_videos != 2:
        raise w.error(
            f'a sequential task shows 2 videos: layout must be "separate", got "{layout}"'
        )
    parts = w.get_table(data, "participants")
    if not parts:
        raise InputError(p, "participants must hold at least one participant, got {}")
    participants: dict[str, tuple[TrialSpec, ...]] = {}
    for key, trials in parts.items():
        if not _PARTICIPANT.match(key):
            raise InputError(
                p,
                f"participant keys must be 1 to 64 letters, digits, _ or -, got {show(key)}",
            )
        if not isinstance(trials, list) or not trials:
            raise InputError(p, f"participants.{key} must be a non-empty list, got {show(trials)}")
        participants[key] = tuple(
            _trial(Where(str(p), f"participants.{key}[{j}]"), t, j, task=task, n_videos=n_videos)
            for j, t in enumerate(trials)
        )
    return TrialList(
        path=str(p),
        task=task,
        design=design,
        layout=layout,
        video=dict(video),
        question=question,
        choices=choices,
        rating=rating,
        participants=participants,
        data=data,
    )


def _choices(w: Where, data: Mapping[str, Any], task: str) -> tuple[str, str] | None:
    value = data.get("choices", None)
    want = CHOICES.get(task)
    if want is None:
        if value is not None:
            raise w.error(f"choices must be null for a {task} task, got {show(value)}")
        return None
    if list(value or []) != list(want):
        raise w.error(f"choices must be {show(list(want))} for a {task} task, got {show(value)}")
    return want


def _rating(w: Where, data: Mapping[str, Any], task: str) -> Mapping[str, Any] | None:
    value = data.get("rating", None)
    if task != "rating":
        if value is not None:
            raise w.error(f"rating must be null for a {task} task, got {show(value)}")
        return None
    rating = w.get_table(data, "rating")
    wr = w.sub("rating")
    lo = wr.get_int(rating, "min")
    hi = wr.get_int(rating, "max", gt=lo)
    if hi - lo > 100:
        raise wr.error(f"a scale of at most 101 points, got {lo} to {hi}")
    labels = wr.get_list(rating, "labels", lambda v, k: as_str(v, w.path, k), [], nonempty=False)
    return {"min": lo, "max": hi, "labels": list(labels)}


def _trial(w: Where, t: Any, j: int, *, task: str, n_videos: int) -> TrialSpec:
    if not isinstance(t, Mapping):
        raise w.error(f"must be a table, got {show(t)}")
    number = w.get_int(t, "trial", ge=1)
    if number != j + 1:
        raise w.error(
            f"trial must be {j + 1} (trials are numbered 1, 2, ... in order), got {number}"
        )
    tid = w.get_name(t, "id")
    kind = w.get_choice(t, "kind", KINDS)
    if (task == "rating" and kind == "pair") or (task != "rating" and kind == "stimulus"):
        raise w.error(f'kind "{kind}" does not belong to a {task} task')
    videos = w.get_list(t, "videos", lambda v, k: _video_path(w, v, k), length=n_videos)
    left = _blind(w, t, "left")
    right = _blind(w, t, "right")
    if task != "rating" and (left is None or right is None):
        raise w.error(f"a {kind} trial of a {task} task names both stimuli (left and right)")
    expected = t.get("expected", None)
    if expected is not None:
        as_choice(expected, EXPECTED, w.path, w.key("expected"))
    return TrialSpec(number, tid, kind, tuple(videos), left, right, expected)


def _blind(w: Where, t: Mapping[str, Any], key: str) -> str | None:
    if key not in t:
        raise InputError(w.path, f"{w.key(key)} is required (a blind id or null)")
    v = t[key]
    return None if v is None else as_name(v, w.path, w.key(key))


def _video_path(w: Where, value: Any, key: str) -> str:
    s = as_str(value, w.path, key)
    pp = PurePosixPath(s)
    if "\\" in s or pp.is_absolute() or ".." in pp.parts or s.startswith("~") or ":" in s:
        raise InputError(
            w.path, f"{key} must be a path relative to the study folder, with /, got {show(s)}"
        )
    return str(pp)
