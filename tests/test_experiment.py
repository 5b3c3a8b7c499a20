"""The browser experiment: the folder written, and whole sessions driven in headless Chromium.

The session tests need Debian's ``chromium`` (``apt-get install chromium``) and Playwright
for Python (``pip install playwright``; no browser download: it drives /usr/bin/chromium);
they skip with a message where either is missing. jsPsych must be vendored
(``bash scripts/fetch_jspsych.sh``).
"""

from __future__ import annotations

import csv
import json
import os
import shutil
import time
from collections.abc import Iterator
from pathlib import Path
from typing import Any
from urllib.parse import unquote

import pytest
import study_fixture as sf

from harness.errors import InputError
from harness.workflows.analyze import analyze
from harness.workflows.experiment import (
    RESPONSE_COLUMNS,
    VENDOR_DIR,
    VENDOR_FILES,
    write_experiment,
)

CHROMIUM = os.environ.get("SMEAR_CHROMIUM") or shutil.which("chromium") or "/usr/bin/chromium"
CHROMIUM_ARGS = [
    "--no-sandbox",
    "--disable-gpu",
    "--disable-background-networking",
    "--disable-component-update",
    "--no-first-run",
    "--disable-sync",
]
#: A scripted session must end within this (issue 14).
#: How long the script waits once a response is possible before pressing (rt_ms >= this).
HOLD_MS = 150

needs_vendor = pytest.mark.skipif(
    not all((VENDOR_DIR / f).is_file() for f in VENDOR_FILES),
    reason=f"jsPsych is not vendored in {VENDOR_DIR}: run `bash scripts/fetch_jspsych.sh`",
)


def _trials_js(folder: Path) -> dict[str, Any]:
    text = (folder / "trials.js").read_text()
    head = "window.SMEAR_STUDY = "
    body = text[text.index(head) + len(head) :].rstrip().rstrip(";")
    return json.loads(body)


# ----------------------------------------------------------------------------- the folder


@needs_vendor
def test_write_experiment_folder(tmp_path: Path) -> None:
    study = tmp_path / "study"
    sf.write_study(study, task="2afc")
    folder = write_experiment(study, iti_ms=250)
    assert folder == study / "experiment"
    for name in (
        "index.html",
        "trials.js",
        "experiment.js",
        "plugin-smear-video.js",
        "experiment.css",
    ):
        assert (folder / name).is_file(), name
    for name in VENDOR_FILES:
        assert (folder / "jspsych" / name).is_file(), name
    page = _trials_js(folder)
    assert page["config"] == {"iti_ms": 250, "gap_ms": 500}
    assert page["task"] == "2afc" and set(page["participants"]) == {"1", "2"}
    for ts in page["participants"].values():
        for t in ts:
            for v in t["videos"]:
                assert v.startswith("../pairs/")
                assert (folder / unquote(v)).resolve().is_file()
    manifest = json.loads((folder / "manifest.json").read_text())
    assert manifest["command"] == "experiment"
    assert manifest["jspsych"]["jspsych"]["version"].startswith("8.")
    assert manifest["participants"] == {"1": 4, "2": 4}
    # no unblinding key in the folder a participant opens
    for name in ("trials.js", "manifest.json"):
        text = (folder / name).read_text()
        assert "style" not in text and "intensity" not in text and "noise" not in text
    # a second run replaces the folder; another place keeps the links relative
    write_experiment(study)
    other = write_experiment(study, out=tmp_path / "pages" / "exp")
    v = _trials_js(other)["participants"]["1"][0]["videos"][0]
    assert v.startswith("../../study/pairs/") and (other / unquote(v)).resolve().is_file()


@needs_vendor
def test_write_experiment_refusals(tmp_path: Path) -> None:
    study = tmp_path / "study"
    data = sf.write_study(study, task="sequential")
    with pytest.raises(InputError, match=r"jsPsych is not vendored .*scripts/fetch_jspsych\.sh"):
        write_experiment(study, vendor_dir=tmp_path / "no-vendor")
    with pytest.raises(InputError, match="its own folder"):
        write_experiment(study, out=study)
    victim = study / data["participants"]["2"][3]["videos"][1]
    victim.unlink()
    with pytest.raises(InputError, match=rf"video stimuli/{victim.name} not found") as err:
        write_experiment(study)
    assert err.value.path == str(study / "trials.json")
    with pytest.raises(InputError, match=r"trials\.json not found"):
        write_experiment(tmp_path)


# ----------------------------------------------------------------------------- sessions

#: Logs, in the page's clock, when a response becomes possible and when a key goes down.
PAGE_LOG = """
window.__smear = [];
new MutationObserver(() => {
  const e = document.querySelector('[data-smear-state="responding"]');
  if (e && !e.__logged) { e.__logged = true; window.__smear.push(['open', performance.now()]); }
}).observe(document, {subtree: true, childList: true, attributes: true});
document.addEventListener('keydown', (e) => window.__smear.push(['key', performance.now()]), true);
document.addEventListener('click', (e) => window.__smear.push(['key', performance.now()]), true);
"""


@pytest.fixture(scope="module")
def browser() -> Iterator[Any]:
    if not Path(CHROMIUM).is_file():
        pytest.skip(
            f"no chromium binary at {CHROMIUM} (apt-get install chromium, or set SMEAR_CHROMIUM)"
        )
    sync_api = pytest.importorskip(
        "playwright.sync_api",
        reason="Playwright for Python is not installed (pip install playwright)",
    )
    with sync_api.sync_playwright() as p:
        b = p.chromium.launch(executable_path=CHROMIUM, args=CHROMIUM_ARGS)
        try:
            yield b
        finally:
            b.close()


def _open(browser: Any, url: str) -> tuple[Any, Any, list[str]]:
    ctx = browser.new_context(accept_downloads=True)
    page = ctx.new_page()
    errors: list[str] = []
    page.on("pageerror", lambda e: errors.append(str(e)))
    page.add_init_script(PAGE_LOG)
    page.goto(url)
    return ctx, page, errors


def _run_session(
    browser: Any,
    folder: Path,
    participant: str,
    answers: list[str],
    save: Path,
    *,
    probe: Any = None,
) -> tuple[Path, float, list[Any]]:
    """Press through a session: space, then each answer (a key, or "click:N" for a rating
    button) once responses are possible; returns the saved CSV, the seconds from opening
    the page to the download, and the page's log."""
    t0 = time.perf_counter()
    ctx, page, errors = _open(
        browser, (folder / "index.html").as_uri() + f"?participant={participant}"
    )
    try:
        page.wait_for_selector(".smear-instructions", timeout=20_000)
        page.keyboard.press("Space")
        with page.expect_download(timeout=30_000) as download:
            for k, answer in enumerate(answers):
                page.wait_for_function(
                    "n => document.querySelector('[data-smear-state=\"responding\"]') &&"
                    " window.__smear.filter(x => x[0] === 'open').length === n",
                    arg=k + 1,
                    polling="raf",
                    timeout=20_000,
                )
                page.wait_for_timeout(HOLD_MS)
                if probe is not None:
                    probe(page, k)
                if answer.startswith("click:"):
                    page.click(f'button[data-value="{answer[6:]}"]')
                else:
                    page.keyboard.press(answer)
        d = download.value
        assert d.suggested_filename == f"responses_participant_{participant.lstrip('0')}.csv"
        d.save_as(save / d.suggested_filename)
        seconds = time.perf_counter() - t0
        page.wait_for_selector('[data-smear-state="finished"]', timeout=10_000)
        log = page.evaluate("window.__smear")
    finally:
        ctx.close()
    assert errors == []
    return save / d.suggested_filename, seconds, log


def _read(path: Path) -> list[dict[str, str]]:
    with open(path, newline="", encoding="utf-8") as fh:
        reader = csv.DictReader(fh)
        assert reader.fieldnames == list(RESPONSE_COLUMNS)
        return list(reader)


def _check_rts(rows: list[dict[str, str]], log: list[Any]) -> None:
    """rt_ms is the time from when the response became possible to the key press."""
    opens = [t for kind, t in log if kind == "open"]
    keys = [t for kind, t in log if kind == "key"]
    assert len(opens) == len(rows)
    for row, t_open in zip(rows, opens, strict=True):
        t_key = min(t for t in keys if t > t_open)
        rt = int(row["rt_ms"])
        assert rt >= HOLD_MS
        assert abs(rt - (t_key - t_open)) <= 5, (rt, t_key - t_open)


@needs_vendor
@pytest.mark.slow
def test_session_2afc_side_by_side_then_analyze(browser: Any, tmp_path: Path) -> None:
    study = tmp_path / "study"
    data = sf.write_study(study, task="2afc")
    folder = write_experiment(study, iti_ms=200)
    keys = ["f", "j", "ArrowLeft", "ArrowRight"]
    csv_path, seconds, log = _run_session(browser, folder, "1", keys, tmp_path)
    print(f"2afc side_by_side session: 4 trials in {seconds:.2f} s")
    rows = _read(csv_path)
    trials = data["participants"]["1"]
    assert [int(r["trial"]) for r in rows] == [1, 2, 3, 4]
    assert [r["id"] for r in rows] == [t["id"] for t in trials]
    assert [r["response"] for r in rows] == ["left", "right", "left", "right"]
    assert [r["key"] for r in rows] == keys
    for r, t in zip(rows, trials, strict=True):
        assert (r["participant"], r["design"], r["task"], r["layout"]) == (
            "1",
            "study-test",
            "2afc",
            "side_by_side",
        )
        assert (r["left"], r["right"], r["kind"]) == (t["left"], t["right"], t["kind"])
        assert r["chosen"] == (t["left"] if r["response"] == "left" else t["right"])
        assert r["expected"] == (t["expected"] or "")
    _check_rts(rows, log)
    result = analyze(study, [csv_path])
    cond = result["tables"]["choices"]
    cond = cond[cond["scope"] == "condition"].set_index("style")
    # trial 1 ours (left) over none, 2 ours (right) over noise, 4 noise (right) over none
    assert cond.loc["ours", "chosen"] == 2 and cond.loc["noise", "chosen"] == 1
    assert cond.loc["none", "chosen"] == 0 and int(cond["shown"].sum()) == 6
    assert (result["out_dir"] / "analysis.png").is_file()


@needs_vendor
@pytest.mark.slow
def test_session_sequential(browser: Any, tmp_path: Path) -> None:
    study = tmp_path / "study"
    sf.write_study(study, task="sequential")
    folder = write_experiment(study, iti_ms=100, gap_ms=300)
    csv_path, seconds, log = _run_session(
        browser, folder, "2", ["f", "ArrowRight", "j", "ArrowLeft"], tmp_path
    )
    print(f"sequential session: 4 trials in {seconds:.2f} s")
    rows = _read(csv_path)
    assert [r["response"] for r in rows] == ["first", "second", "second", "first"]
    # the question comes after both videos (6 frames at 24 fps each) and the gap
    video_ms = 1000 * sf.FRAMES / sf.FPS
    for r in rows:
        assert int(r["onset_ms"]) >= 2 * video_ms + 300 - 60
    _check_rts(rows, log)
    result = analyze(study, [csv_path])
    assert result["task"] == "sequential" and result["responses"] == 4
    catch = result["tables"]["catch"].set_index("participant")
    assert catch.loc["2", "n_correct"] == 1  # the catch trial expected "right" = second


@needs_vendor
@pytest.mark.slow
def test_session_separate_and_rating(browser: Any, tmp_path: Path) -> None:
    study = tmp_path / "sep"
    sf.write_study(study, task="2afc", layout="separate")
    folder = write_experiment(study, iti_ms=0)
    in_step: list[Any] = []

    # Both videos playing, their loop positions within 60 ms (modulo the loop: one may
    # have wrapped around while the other has not yet). Polled, since one reading of two
    # currentTimes can land on a wrap or on a frame the browser is still decoding; videos
    # out of step keep a constant offset, so polling does not hide that.
    in_step_js = """() => {
        const v = Array.from(document.querySelectorAll('video'));
        if (v.length !== 2 || v.some(x => x.paused)) return false;
        const d = v[0].duration || 0.25;
        const diff = Math.abs((v[0].currentTime % d) - (v[1].currentTime % d));
        return Math.min(diff, d - diff) < 0.06;
    }"""

    def watch(page: Any, k: int) -> None:
        if k == 0:  # over two loops of the 250 ms videos, they stay in step
            page.wait_for_timeout(600)
            try:
                page.wait_for_function(in_step_js, timeout=3_000, polling=50)
                in_step.append(True)
            except Exception:  # playwright's TimeoutError: say what was seen
                in_step.append(
                    page.evaluate(
                        "Array.from(document.querySelectorAll('video'), "
                        "v => [v.currentTime, v.paused, v.duration])"
                    )
                )

    csv_path, _seconds, log = _run_session(
        browser, folder, "2", ["j", "f", "f", "j"], tmp_path, probe=watch
    )
    assert in_step == [True], f"videos not in step (time, paused, duration): {in_step}"
    rows = _read(csv_path)
    assert [r["response"] for r in rows] == ["right", "left", "left", "right"]
    assert {r["layout"] for r in rows} == {"separate"}
    _check_rts(rows, log)

    study = tmp_path / "rating"
    sf.write_study(study, task="rating")
    folder = write_experiment(study, iti_ms=0)
    # "02" is read as participant 2
    csv_path, _seconds, log = _run_session(browser, folder, "02", ["1", "click:5", "7"], tmp_path)
    rows = _read(csv_path)
    assert [r["response"] for r in rows] == ["1", "5", "7"]
    assert [r["key"] for r in rows] == ["1", "click", "7"]
    _check_rts(rows, log)
    result = analyze(study, [csv_path])
    ratings = result["tables"]["ratings"].set_index("style")
    # participant 2 rates noise, none, ours (trials.json order)
    assert ratings.loc["noise", "mean"] == 1 and ratings.loc["ours", "mean"] == 7


@needs_vendor
def test_unknown_participant_lists_the_valid_ones(browser: Any, tmp_path: Path) -> None:
    study = tmp_path / "study"
    sf.write_study(study, task="2afc")
    folder = write_experiment(study)
    for query, title in (
        ("?participant=9", 'Unknown participant "9".'),
        ("", "No participant given."),
    ):
        ctx, page, errors = _open(browser, (folder / "index.html").as_uri() + query)
        try:
            page.wait_for_selector('[data-smear-state="message"]', timeout=10_000)
            text = page.inner_text("body")
        finally:
            ctx.close()
        assert title in text
        assert "index.html?participant=N, where N is one of: 1, 2." in text
        assert errors == []
