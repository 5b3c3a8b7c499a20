"""A browser experiment for a study (``smear stimuli DESIGN.toml --experiment``).

:func:`write_experiment` turns a study folder's ``trials.json`` (see
:mod:`harness.workflows.trial_list`) into a page that runs one participant's session in a
browser, from the local disk, without a server::

    STUDY_DIR/experiment/index.html         open as index.html?participant=N
    STUDY_DIR/experiment/trials.js          the trial lists (a JS assignment: file:// pages
                                            cannot fetch JSON), video paths made relative
                                            to the page (../stimuli/..., ../pairs/...)
    STUDY_DIR/experiment/experiment.js      the session (harness/web/experiment.js)
    STUDY_DIR/experiment/plugin-smear-video.js, experiment.css
    STUDY_DIR/experiment/jspsych/           jsPsych 8 and the plugins it uses, with
                                            VERSIONS.json (copied from harness/web/vendor/,
                                            filled by scripts/fetch_jspsych.sh)
    STUDY_DIR/experiment/manifest.json      versions, the trials.json checksum, options

The session
-----------
The participant comes from the URL (``index.html?participant=2``; a missing or unknown
one gets a message listing the valid ones, ``?participant=02`` is read as ``2``). The page
loads the participant's videos (jsPsych's own video preloading is off on ``file://``
pages, so a small plugin loads them into ``<video>`` elements), shows the instructions
(the question and the keys), then each trial after a fixation cross of ``iti_ms``:

- rating: the video (looped when ``video.loop``), the question and a scale (digit keys
  for scales within 0-9, or buttons);
- 2afc: the side-by-side video (``side_by_side``) or the two videos started and looped
  together (``separate``); F or Left arrow answers "left", J or Right arrow "right";
- sequential: the first video, a blank ``gap_ms``, the second video (each once), then
  the question; F / Left arrow answers "first", J / Right arrow "second".

Videos are always muted. The response becomes possible when the videos start (after the
second video for sequential); ``rt_ms`` counts from then (integer ms, jsPsych's
``performance.now()`` clock), ``onset_ms`` is that moment after the trial's start. At the
end the browser downloads ``responses_participant_<N>.csv`` (jsPsych's ``localSave``; a
button saves it again), one row per trial with the columns :data:`RESPONSE_COLUMNS`:
blinded ids only (``chosen`` is the blind id of the chosen stimulus; ``response`` is
``left``/``right``, ``first``/``second`` or the rating).

Deploying
---------
The page links the videos of the study folder; to run a session elsewhere, copy
``experiment/``, ``stimuli/`` and ``pairs/`` (when present) together, keeping their
places, and never ``manifest.csv``, ``pairs.csv``, ``design.json``, ``jobs/`` or
``analysis/``, which unblind the stimuli. Browsers that open the page from the disk must
play H.264 MP4 (Chromium, Chrome, Firefox, Safari and Edge do).
"""

from __future__ import annotations

import hashlib
import json
import os
import shutil
from pathlib import Path
from typing import Any
from urllib.parse import quote

from harness.errors import InputError
from harness.io.atomic import staged_output, write_text
from harness.io.manifest import base_manifest, write_json
from harness.validate import as_int
from harness.workflows.trial_list import TrialList, read_trial_list

#: The committed page files (harness/web/), copied as they are.
WEB_DIR = Path(__file__).resolve().parents[1] / "web"
PAGE_FILES = ("index.html", "experiment.js", "plugin-smear-video.js", "experiment.css")
#: What scripts/fetch_jspsych.sh puts in harness/web/vendor/ (copied to experiment/jspsych/).
VENDOR_DIR = WEB_DIR / "vendor"
VENDOR_FILES = ("jspsych.js", "jspsych.css", "plugin-html-keyboard-response.js", "VERSIONS.json")
EXPERIMENT_OUTPUTS = (*PAGE_FILES, "trials.js", "jspsych", "manifest.json")
#: Columns of the responses CSV the page saves (in this order).
RESPONSE_COLUMNS = (
    "participant",
    "design",
    "task",
    "trial",
    "id",
    "kind",
    "layout",
    "left",
    "right",
    "response",
    "chosen",
    "key",
    "rt_ms",
    "onset_ms",
    "expected",
)
MAX_PAUSE_MS = 10_000


def write_experiment(
    study_dir: str | os.PathLike[str],
    out: str | os.PathLike[str] | None = None,
    *,
    iti_ms: int = 500,
    gap_ms: int = 500,
    vendor_dir: str | os.PathLike[str] | None = None,
) -> Path:
    """Write the browser experiment of a study folder.

    Parameters
    ----------
    study_dir : path-like
        A folder of ``smear stimuli`` with ``trials.json`` and the videos it names.
    out : path-like, optional
        The experiment folder (default ``STUDY_DIR/experiment``). Video links are relative
        to it, so it may sit elsewhere, as long as it keeps its place relative to the study.
    iti_ms : int
        Fixation cross before each trial, ms (0: none).
    gap_ms : int
        Blank between the two videos of a sequential trial, ms.
    vendor_dir : path-like, optional
        Where jsPsych's files are (default ``harness/web/vendor``).

    Returns
    -------
    Path
        The experiment folder (open ``index.html?participant=N`` in a browser).

    Raises
    ------
    InputError
        No or a bad ``trials.json``, a video it names missing, jsPsych not vendored (run
        ``bash scripts/fetch_jspsych.sh``), or an output folder that cannot be written.
    """
    study = Path(study_dir)
    if not study.is_dir():
        raise InputError(study, "study folder not found")
    trials = read_trial_list(study / "trials.json")
    iti_ms = as_int(iti_ms, "experiment", "iti_ms", ge=0, le=MAX_PAUSE_MS)
    gap_ms = as_int(gap_ms, "experiment", "gap_ms", ge=0, le=MAX_PAUSE_MS)
    vendor = Path(vendor_dir) if vendor_dir is not None else VENDOR_DIR
    missing = [f for f in VENDOR_FILES if not (vendor / f).is_file()]
    if missing:
        raise InputError(
            vendor,
            f"jsPsych is not vendored ({', '.join(missing)} missing): run "
            "`bash scripts/fetch_jspsych.sh` (needs npm) once",
        )
    _check_videos(study, trials)
    final = Path(out) if out is not None else study / "experiment"
    if final.resolve() == study.resolve():
        raise InputError(final, "the experiment needs its own folder, not the study folder")
    prefix = Path(os.path.relpath(study.resolve(), final.resolve())).as_posix()
    page = _page_data(trials, prefix, iti_ms=iti_ms, gap_ms=gap_ms)
    versions = json.loads((vendor / "VERSIONS.json").read_text(encoding="utf-8"))
    with staged_output(final, owned=EXPERIMENT_OUTPUTS, command="experiment") as stage:
        for name in PAGE_FILES:
            shutil.copyfile(WEB_DIR / name, stage / name)
        (stage / "jspsych").mkdir()
        for name in VENDOR_FILES:
            shutil.copyfile(vendor / name, stage / "jspsych" / name)
        write_text(stage / "trials.js", _trials_js(page))
        manifest = base_manifest("experiment")
        manifest.update(
            {
                "study_dir": str(study.resolve()),
                "trials_json": {
                    "path": str((study / "trials.json").resolve()),
                    "sha256": _sha256(study / "trials.json"),
                },
                "design": trials.design,
                "task": trials.task,
                "layout": trials.layout,
                "participants": {k: len(v) for k, v in trials.participants.items()},
                "videos": len(
                    {v for ts in trials.participants.values() for t in ts for v in t.videos}
                ),
                "video_prefix": prefix,
                "options": {"iti_ms": iti_ms, "gap_ms": gap_ms},
                "jspsych": versions.get("packages", versions),
                "response_columns": list(RESPONSE_COLUMNS),
                "outputs": list(EXPERIMENT_OUTPUTS),
            }
        )
        write_json(stage / "manifest.json", manifest)
    return final


def _check_videos(study: Path, trials: TrialList) -> None:
    for key, ts in trials.participants.items():
        for t in ts:
            for v in t.videos:
                if not (study / v).is_file():
                    raise InputError(
                        trials.path,
                        f"participants.{key}[{t.trial - 1}]: video {v} not found in {study}",
                    )


def _page_data(trials: TrialList, prefix: str, *, iti_ms: int, gap_ms: int) -> dict[str, Any]:
    """trials.json with every video as a URL relative to the page, plus the options."""

    def url(rel: str) -> str:
        return quote(f"{prefix}/{rel}" if prefix != "." else rel, safe="/._-~")

    participants = {
        key: [
            {
                "trial": t.trial,
                "id": t.id,
                "kind": t.kind,
                "videos": [url(v) for v in t.videos],
                "left": t.left,
                "right": t.right,
                "expected": t.expected,
            }
            for t in ts
        ]
        for key, ts in trials.participants.items()
    }
    return {
        "task": trials.task,
        "design": trials.design,
        "layout": trials.layout,
        "video": dict(trials.video),
        "question": trials.question,
        "choices": list(trials.choices) if trials.choices else None,
        "rating": dict(trials.rating) if trials.rating else None,
        "participants": participants,
        "config": {"iti_ms": iti_ms, "gap_ms": gap_ms},
        "columns": list(RESPONSE_COLUMNS),  # the page saves these, in this order
    }


def _trials_js(page: dict[str, Any]) -> str:
    # ASCII JSON with "</" broken up, so no text of the study can end the script element
    text = json.dumps(page, indent=1, ensure_ascii=True, allow_nan=False).replace("</", "<\\/")
    return (
        "// The study's trial lists (harness/workflows/experiment.py); read by experiment.js.\n"
        f"window.SMEAR_STUDY = {text};\n"
    )


def _sha256(path: Path) -> str:
    return hashlib.sha256(path.read_bytes()).hexdigest()
