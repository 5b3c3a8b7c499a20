"""A tiny study folder (tests of the experiment page and the analysis).

Six blinded stimuli (style none/ours/noise x intensity 0.5/1.5) with a ``manifest.csv``
shaped like ``smear stimuli``'s, tiny solid-colour MP4s, and a ``trials.json`` of the
schema of :mod:`harness.workflows.trial_list` for a rating, 2afc or sequential task.
"""

from __future__ import annotations

import csv
import itertools
import json
from pathlib import Path
from typing import Any

import numpy as np

from harness.render.video import write_mp4

STYLES = ("none", "ours", "noise")
INTENSITIES = ("0.5", "1.5")
#: blind id of each (style, intensity), in the design's condition order
IDS = {
    ("none", "0.5"): "a1b2c3d4e5",
    ("none", "1.5"): "0f1e2d3c4b",
    ("ours", "0.5"): "5a6b7c8d9e",
    ("ours", "1.5"): "9988776655",
    ("noise", "0.5"): "1234abcdef",
    ("noise", "1.5"): "fedcba4321",
}
W, H, FPS, FRAMES = 64, 48, 24, 6


def _frames(color: tuple[float, float, float], *, width: int = W) -> list[np.ndarray]:
    out = []
    for k in range(FRAMES):
        f = np.empty((H, width, 3), np.float32)
        f[:] = color
        f[:, (k * 8) % width : (k * 8) % width + 8] = 0.0  # a moving bar
        out.append(f)
    return out


def _color(i: int) -> tuple[float, float, float]:
    return ((i * 0.37) % 1.0, (i * 0.61 + 0.2) % 1.0, (i * 0.83 + 0.5) % 1.0)


def write_manifest(study: Path) -> None:
    rows = []
    for i, ((style, inten), bid) in enumerate(IDS.items()):
        rows.append(
            {
                "blind_id": bid,
                "video": f"stim_{bid}.mp4",
                "poster": f"stim_{bid}.png",
                "condition": i,
                "style": style,
                "intensity": inten,
                "intensity_scales": "beta",
                "animation": "bend",
                "camera": "default",
                "stepped": 1,
                "factors": "style;intensity",
                "status": "done",
            }
        )
    with open(study / "manifest.csv", "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=list(rows[0]), lineterminator="\n")
        w.writeheader()
        w.writerows(rows)


def write_videos(study: Path, *, pairs: list[tuple[str, str]] = ()) -> None:
    (study / "stimuli").mkdir(parents=True, exist_ok=True)
    for i, bid in enumerate(IDS.values()):
        write_mp4(
            study / "stimuli" / f"stim_{bid}.mp4", _frames(_color(i)), fps=FPS, preset="ultrafast"
        )
    if pairs:
        (study / "pairs").mkdir(exist_ok=True)
        index = {bid: i for i, bid in enumerate(IDS.values())}
        for a, b in pairs:
            fa, fb = _frames(_color(index[a])), _frames(_color(index[b]))
            gap = np.ones((H, 8, 3), np.float32)
            frames = [np.concatenate([x, gap, y], axis=1) for x, y in zip(fa, fb, strict=True)]
            write_mp4(study / "pairs" / f"pair_{a}_{b}.mp4", frames, fps=FPS, preset="ultrafast")


def trial(
    n: int, tid: str, kind: str, left: str, right: str | None, *, layout: str, expected: Any = None
) -> dict[str, Any]:
    if layout == "single":
        videos = [f"stimuli/stim_{left}.mp4"]
    elif layout == "side_by_side":
        videos = [f"pairs/pair_{left}_{right}.mp4"]
    else:
        videos = [f"stimuli/stim_{left}.mp4", f"stimuli/stim_{right}.mp4"]
    return {
        "trial": n,
        "id": tid,
        "kind": kind,
        "videos": videos,
        "left": left,
        "right": right,
        "expected": expected,
    }


def choice_lists(layout: str) -> dict[str, list[dict[str, Any]]]:
    """Two participants, 4 trials each: 3 pairs of styles at intensity 0.5 (ours vs none
    both ways round) and one catch (identical for participant 1, obvious for 2)."""
    n05, o05, z05 = IDS["none", "0.5"], IDS["ours", "0.5"], IDS["noise", "0.5"]
    p1 = [
        trial(1, "t01", "pair", o05, n05, layout=layout),
        trial(2, "t02", "pair", z05, o05, layout=layout),
        trial(3, "c01", "catch", o05, o05, layout=layout, expected="same"),
        trial(4, "t03", "pair", n05, z05, layout=layout),
    ]
    p2 = [
        trial(1, "t04", "pair", n05, o05, layout=layout),
        trial(2, "c02", "catch", n05, z05, layout=layout, expected="right"),
        trial(3, "t05", "pair", o05, z05, layout=layout),
        trial(4, "t06", "pair", z05, n05, layout=layout),
    ]
    return {"1": p1, "2": p2}


def write_study(
    study: Path, *, task: str = "2afc", layout: str | None = None, videos: bool = True
) -> dict[str, Any]:
    """Write the study folder (the MP4s only with ``videos``); returns the trials.json data."""
    study.mkdir(parents=True, exist_ok=True)
    write_manifest(study)
    if task == "rating":
        layout = "single"
        ids = list(IDS.values())
        parts = {
            "1": [
                trial(i + 1, ids[k], "stimulus", ids[k], None, layout=layout)
                for i, k in enumerate((0, 2, 4))
            ],
            "2": [
                trial(i + 1, ids[k], "stimulus", ids[k], None, layout=layout)
                for i, k in enumerate((4, 0, 2))
            ],
        }
        for ts in parts.values():
            for t in ts:
                t["right"] = None
        choices = None
        rating = {"min": 1, "max": 7, "labels": ["not at all", "very"]}
        question = "How natural does the motion look?"
    else:
        layout = layout or ("side_by_side" if task == "2afc" else "separate")
        parts = choice_lists(layout)
        choices = ["left", "right"] if task == "2afc" else ["first", "second"]
        rating = None
        question = "Which motion looks more natural?"
    pairs = (
        sorted({(t["left"], t["right"]) for ts in parts.values() for t in ts})
        if layout == "side_by_side"
        else []
    )
    if videos:
        write_videos(study, pairs=pairs)
    data = {
        "task": task,
        "design": "study-test",
        "layout": layout,
        "video": {"width": W, "height": H, "fps": FPS, "loop": True, "muted": True},
        "question": question,
        "choices": choices,
        "rating": rating,
        "participants": parts,
    }
    (study / "trials.json").write_text(json.dumps(data, indent=1), encoding="utf-8")
    return data


def all_style_pairs() -> list[tuple[str, str]]:
    return list(itertools.combinations(STYLES, 2))


def write_responses(
    path: Path, data: dict[str, Any], pid: str, choose: Any, *, rt: float = 400.0
) -> Path:
    """A responses CSV as the page saves it (every value quoted, CRLF). ``choose(trial)``
    gives the response ("left"/"right", "first"/"second" or a rating)."""
    from harness.workflows.experiment import RESPONSE_COLUMNS

    cols = list(RESPONSE_COLUMNS)
    rows = []
    for t in data["participants"][pid]:
        resp = choose(t)
        chosen = ""
        if data["choices"]:
            chosen = t["left"] if resp == data["choices"][0] else t["right"]
        rows.append(
            {
                "participant": pid,
                "design": data["design"],
                "task": data["task"],
                "trial": t["trial"],
                "id": t["id"],
                "kind": t["kind"],
                "layout": data["layout"],
                "left": t["left"] or "",
                "right": t["right"] or "",
                "response": resp,
                "chosen": chosen,
                "key": "f",
                "rt_ms": rt,
                "onset_ms": 5,
                "expected": t["expected"] or "",
            }
        )
    with open(path, "w", newline="", encoding="utf-8") as fh:
        w = csv.DictWriter(fh, fieldnames=cols, quoting=csv.QUOTE_ALL, lineterminator="\r\n")
        w.writeheader()
        w.writerows(rows)
    return path
