/*
 * One participant's session of a smear-frame study (harness/workflows/experiment.py).
 *
 * trials.js sets window.SMEAR_STUDY: the study's trials.json (video paths made relative
 * to this page) plus "config" {iti_ms, gap_ms}. The participant comes from the URL
 * (index.html?participant=N); a missing or unknown one gets a message listing the valid
 * ones. The session: load the participant's videos, instructions, the trials (a fixation
 * cross between them), then the responses are saved as responses_participant_<N>.csv
 * (a browser download; blinded ids only) with the columns of study.columns.
 */
/* global initJsPsych, jsPsychHtmlKeyboardResponse, jsPsychSmearPreload, jsPsychSmearVideo */
(function () {
  "use strict";

  // the CSV's columns come with the study (RESPONSE_COLUMNS in harness/workflows/experiment.py)
  const COLUMNS = (window.SMEAR_STUDY || {}).columns || [];

  function message(title, lines, links) {
    const box = document.createElement("div");
    box.className = "smear-message";
    box.setAttribute("data-smear-state", "message");
    const h = document.createElement("h1");
    h.textContent = title;
    box.appendChild(h);
    for (const line of lines) {
      const p = document.createElement("p");
      p.textContent = line;
      box.appendChild(p);
    }
    if (links && links.length > 0) {
      const p = document.createElement("p");
      p.className = "smear-participants";
      for (const id of links) {
        const a = document.createElement("a");
        a.href = "?participant=" + encodeURIComponent(id);
        a.textContent = id;
        p.append(a, " ");
      }
      box.appendChild(p);
    }
    document.body.replaceChildren(box);
  }

  window.addEventListener("error", (e) => {
    message("The experiment stopped on an error.", [String(e.message || e.error)]);
  });
  window.addEventListener("unhandledrejection", (e) => {
    message("The experiment stopped on an error.", [String(e.reason)]);
  });

  const study = window.SMEAR_STUDY;
  if (!study || typeof study.participants !== "object") {
    message("This experiment is incomplete.", ["trials.js is missing or damaged: write it again."]);
    return;
  }
  const has = (k) => Object.prototype.hasOwnProperty.call(study.participants, k);
  const valid = Object.keys(study.participants).sort((a, b) =>
    /^\d+$/.test(a) && /^\d+$/.test(b) ? Number(a) - Number(b) : a < b ? -1 : a > b ? 1 : 0,
  );
  let pid = new URLSearchParams(window.location.search).get("participant");
  if (pid !== null) pid = pid.trim();
  if (pid && !has(pid) && /^\d+$/.test(pid) && has(String(Number(pid)))) pid = String(Number(pid));
  if (!pid || !has(pid)) {
    message(
      pid ? `Unknown participant "${pid}".` : "No participant given.",
      [
        "Open this page as index.html?participant=N, where N is one of: " + valid.join(", ") + ".",
      ],
      valid,
    );
    return;
  }

  const config = study.config || {};
  const itiMs = Number.isInteger(config.iti_ms) ? config.iti_ms : 500;
  const gapMs = Number.isInteger(config.gap_ms) ? config.gap_ms : 500;
  const trials = study.participants[pid];
  const filename = `responses_participant_${pid}.csv`;
  const blank = (v) => (v === null || v === undefined ? "" : String(v));

  const jsPsych = initJsPsych({
    on_finish: () => {
      window.onbeforeunload = null;
      save();
      finished();
    },
  });
  jsPsych.data.addProperties({ participant: pid, design: study.design, task: study.task });

  function save() {
    jsPsych.data.get().filter({ smear: true }).filterColumns(COLUMNS).localSave("csv", filename);
  }

  function finished() {
    const box = document.createElement("div");
    box.className = "smear-message";
    box.setAttribute("data-smear-state", "finished");
    const h = document.createElement("h1");
    h.textContent = "Thank you!";
    const p = document.createElement("p");
    p.textContent =
      `Your answers were saved as ${filename} (look in your downloads folder). ` +
      "Please send that file to the experimenter.";
    const b = document.createElement("button");
    b.className = "jspsych-btn";
    b.textContent = "Save the file again";
    b.addEventListener("click", save);
    box.append(h, p, b);
    jsPsych.getDisplayElement().replaceChildren(box);
  }

  function instructions() {
    const n = trials.length;
    const q = study.question ? `“${study.question}”` : "";
    let what;
    let how;
    if (study.task === "rating") {
      const r = study.rating;
      what = `You will see ${n} short videos, one at a time. For each one, answer ${q}`;
      how =
        `Answer on a scale from ${r.min}` +
        (r.labels && r.labels.length ? ` (${r.labels[0]})` : "") +
        ` to ${r.max}` +
        (r.labels && r.labels.length > 1 ? ` (${r.labels[r.labels.length - 1]})` : "") +
        (r.min >= 0 && r.max <= 9 ? " with the number keys, or click a button." : " by clicking a button.");
    } else if (study.task === "sequential") {
      what =
        `You will see ${n} pairs of short videos, one video after the other. ` +
        `After each pair, answer ${q}`;
      how = "Press F or the left arrow key for the first video, J or the right arrow key for the second.";
    } else {
      what = `You will see ${n} pairs of short videos side by side. For each pair, answer ${q}`;
      how = "Press F or the left arrow key for the left video, J or the right arrow key for the right one.";
    }
    const esc = (s) =>
      s.replace(/[&<>"]/g, (c) => ({ "&": "&amp;", "<": "&lt;", ">": "&gt;", '"': "&quot;" })[c]);
    return (
      `<div class="smear-instructions"><p>${esc(what)}</p><p>${esc(how)}</p>` +
      "<p>Answer as quickly and accurately as you can: the time is counted from when you can answer. " +
      "The videos have no sound.</p><p><strong>Press the space bar to begin.</strong></p></div>"
    );
  }

  const timeline = [
    {
      type: jsPsychSmearPreload,
      videos: trials.flatMap((t) => t.videos),
    },
    {
      type: jsPsychHtmlKeyboardResponse,
      stimulus: instructions(),
      choices: [" "],
    },
  ];
  trials.forEach((t, i) => {
    if (itiMs > 0) {
      timeline.push({
        type: jsPsychHtmlKeyboardResponse,
        stimulus: '<div class="smear-fixation">+</div>',
        choices: "NO_KEYS",
        trial_duration: itiMs,
      });
    }
    timeline.push({
      type: jsPsychSmearVideo,
      videos: t.videos,
      task: study.task,
      layout: study.layout,
      loop: Boolean(study.video && study.video.loop),
      question: study.question || "",
      choices: study.choices || [],
      rating: study.rating,
      left: blank(t.left),
      right: blank(t.right),
      gap_ms: gapMs,
      progress: `${i + 1} / ${trials.length}`,
      data: {
        smear: true,
        trial: t.trial,
        id: t.id,
        kind: t.kind,
        layout: study.layout,
        left: blank(t.left),
        right: blank(t.right),
        expected: blank(t.expected),
      },
    });
  });

  window.onbeforeunload = (e) => {
    e.preventDefault();
    return "";
  };
  jsPsych.run(timeline);
})();
