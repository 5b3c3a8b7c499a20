/*
 * jsPsych 8 plugins of the smear-frame studies (harness/workflows/experiment.py).
 *
 * jsPsychSmearPreload: loads every video of the session into <video> elements (jsPsych's
 *   own video preloading fetches files with XMLHttpRequest, which browsers refuse on
 *   file:// pages, so jsPsych turns it off there); the video trials reuse those elements.
 * jsPsychSmearVideo: one trial of a rating, 2AFC or sequential study. Videos are muted.
 *   - layout "single" / "side_by_side": one video (a composed pair for side_by_side);
 *   - layout "separate": two videos side by side, started together and (when looping)
 *     restarted together, so they stay in step;
 *   - task "sequential": the first video, a blank gap, the second video (each played once),
 *     then the question.
 *   The response becomes possible when the videos start playing (after the second video
 *   for sequential); rt_ms counts from then, onset_ms is that moment from the trial start.
 *   Keys: F or Left arrow = choices[0] (left / first), J or Right arrow = choices[1]
 *   (right / second); ratings: the digit keys (scales within 0-9) or the buttons.
 *   While the response is possible the trial's root element has data-smear-state =
 *   "responding" (scripted sessions wait for it).
 */
/* global jsPsychModule */
var jsPsychSmearPreload = (function (jspsych) {
  "use strict";

  const info = {
    name: "smear-preload",
    version: "1.0.0",
    parameters: {
      /** URLs of the videos to load. */
      videos: { type: jspsych.ParameterType.STRING, array: true, default: [] },
      /** Give up on a video that is not ready after this many milliseconds. */
      timeout_ms: { type: jspsych.ParameterType.INT, default: 60000 },
    },
    data: {
      preload_ms: { type: jspsych.ParameterType.INT },
      videos_loaded: { type: jspsych.ParameterType.INT },
    },
  };

  class SmearPreloadPlugin {
    constructor(jsPsych) {
      this.jsPsych = jsPsych;
    }
    static {
      this.info = info;
    }
    trial(display_element, trial) {
      const t0 = performance.now();
      const urls = Array.from(new Set(trial.videos));
      const box = document.createElement("div");
      box.className = "smear-message";
      box.setAttribute("data-smear-state", "loading");
      display_element.replaceChildren(box);
      let done = 0;
      const show = () => {
        box.textContent = `Loading videos: ${done} of ${urls.length}`;
      };
      show();
      const loads = urls.map((url) => {
        const v = SmearMedia.make(url);
        SmearMedia.cache.set(url, v);
        return SmearMedia.whenLoaded(v, trial.timeout_ms).then(() => {
          done += 1;
          show();
        });
      });
      Promise.allSettled(loads).then((results) => {
        const failed = urls.filter((_, i) => results[i].status === "rejected");
        if (failed.length > 0) {
          SmearMedia.fail(
            display_element,
            "These videos could not be loaded:",
            failed.map((u) => `${u} (${results[urls.indexOf(u)].reason})`),
          );
          return; // the session cannot go on
        }
        this.jsPsych.finishTrial({
          preload_ms: Math.round(performance.now() - t0),
          videos_loaded: urls.length,
        });
      });
    }
  }
  return SmearPreloadPlugin;
})(jsPsychModule);

/** Video elements shared by the two plugins. */
var SmearMedia = (function () {
  "use strict";
  const cache = new Map();

  function make(url) {
    const v = document.createElement("video");
    v.muted = true;
    v.defaultMuted = true;
    v.setAttribute("muted", "");
    v.playsInline = true;
    v.setAttribute("playsinline", "");
    v.disablePictureInPicture = true;
    v.controls = false;
    v.preload = "auto";
    v.className = "smear-video";
    v.src = url;
    v.load();
    return v;
  }

  function describe(v) {
    const e = v.error;
    const codes = { 1: "aborted", 2: "network error", 3: "decode error", 4: "not supported" };
    return e ? codes[e.code] || `media error ${e.code}` : "unknown error";
  }

  /** Resolves when the element can play through (or has stopped buffering with enough data). */
  function whenLoaded(v, timeoutMs) {
    return new Promise((resolve, reject) => {
      if (v.readyState >= 4) {
        resolve();
        return;
      }
      let timer = null;
      const finish = (ok, why) => {
        v.removeEventListener("canplaythrough", onReady);
        v.removeEventListener("suspend", onSuspend);
        v.removeEventListener("error", onError);
        clearTimeout(timer);
        if (ok) resolve();
        else reject(why);
      };
      const onReady = () => finish(true);
      const onSuspend = () => {
        if (v.readyState >= 3) finish(true);
      };
      const onError = () => finish(false, describe(v));
      v.addEventListener("canplaythrough", onReady);
      v.addEventListener("suspend", onSuspend);
      v.addEventListener("error", onError);
      timer = setTimeout(() => finish(false, `not ready after ${timeoutMs} ms`), timeoutMs);
    });
  }

  /** A loaded element for url: the preloaded one, or a new one when it is already in use. */
  function take(url, used) {
    let v = cache.get(url);
    if (!v || used.has(v) || v.error) {
      v = make(url);
    }
    used.add(v);
    v.loop = false;
    v.pause();
    if (v.readyState >= 1) v.currentTime = 0;
    return v;
  }

  function fail(display_element, title, lines) {
    const box = document.createElement("div");
    box.className = "smear-message smear-error";
    box.setAttribute("data-smear-state", "error");
    const h = document.createElement("p");
    h.textContent = title;
    const ul = document.createElement("ul");
    for (const line of lines) {
      const li = document.createElement("li");
      li.textContent = line;
      ul.appendChild(li);
    }
    const hint = document.createElement("p");
    hint.textContent =
      "Keep the experiment folder inside the study folder, beside stimuli/ (and pairs/), " +
      "and use a browser that plays H.264 MP4 videos.";
    box.append(h, ul, hint);
    display_element.replaceChildren(box);
  }

  return { cache, make, whenLoaded, take, fail, describe };
})();

var jsPsychSmearVideo = (function (jspsych) {
  "use strict";

  const P = jspsych.ParameterType;
  const info = {
    name: "smear-video",
    version: "1.0.0",
    parameters: {
      /** Video URLs, in display order (1 for single / side_by_side, 2 for separate). */
      videos: { type: P.STRING, array: true, default: undefined },
      /** "rating", "2afc" or "sequential". */
      task: { type: P.STRING, default: "2afc" },
      /** "single", "side_by_side" or "separate". */
      layout: { type: P.STRING, default: "single" },
      /** Loop the videos (not for sequential: each plays once). */
      loop: { type: P.BOOL, default: true },
      /** The question, shown as text. */
      question: { type: P.STRING, default: "" },
      /** Response names of the two keys (left/first, right/second); null for ratings. */
      choices: { type: P.STRING, array: true, default: null },
      /** {min, max, labels: [low, high]} for ratings. */
      rating: { type: P.OBJECT, default: null },
      /** Blind ids of the left/first and right/second stimuli ("" when none). */
      left: { type: P.STRING, default: "" },
      right: { type: P.STRING, default: "" },
      /** Blank gap between the two videos of a sequential trial, ms. */
      gap_ms: { type: P.INT, default: 500 },
      /** A line above the videos, e.g. "Trial 2 of 10". */
      progress: { type: P.STRING, default: "" },
    },
    data: {
      response: { type: P.STRING },
      chosen: { type: P.STRING },
      key: { type: P.STRING },
      rt_ms: { type: P.INT },
      onset_ms: { type: P.INT },
    },
  };

  const LEFT_KEYS = ["f", "arrowleft"];
  const RIGHT_KEYS = ["j", "arrowright"];

  function el(tag, cls, text) {
    const e = document.createElement(tag);
    if (cls) e.className = cls;
    if (text !== undefined) e.textContent = text;
    return e;
  }

  function sleep(ms) {
    return new Promise((r) => setTimeout(r, ms));
  }

  function ended(v) {
    return new Promise((resolve) => {
      if (v.ended) resolve();
      else v.addEventListener("ended", () => resolve(), { once: true });
    });
  }

  class SmearVideoPlugin {
    constructor(jsPsych) {
      this.jsPsych = jsPsych;
    }
    static {
      this.info = info;
    }

    trial(display_element, trial) {
      const t0 = performance.now();
      const used = new Set();
      const videos = trial.videos.map((u) => SmearMedia.take(u, used));
      const isRating = trial.task === "rating";
      const sequential = trial.task === "sequential";

      const root = el("div", "smear-trial");
      root.setAttribute("data-smear-state", "playing");
      if (trial.progress) root.appendChild(el("div", "smear-progress", trial.progress));
      const stage = el("div", "smear-stage smear-" + trial.layout);
      root.appendChild(stage);
      const response = el("div", "smear-response");
      response.hidden = true;
      root.appendChild(response);
      display_element.replaceChildren(root);

      let listener = null;
      let onset = null;
      let finished = false;

      const cleanup = () => {
        if (listener) this.jsPsych.pluginAPI.cancelKeyboardResponse(listener);
        for (const v of videos) {
          v.onended = null;
          v.pause();
          v.remove();
        }
      };

      const respond = (value, key, rt) => {
        if (finished) return;
        finished = true;
        let chosen = "";
        if (!isRating) chosen = value === trial.choices[0] ? trial.left : trial.right;
        cleanup();
        this.jsPsych.finishTrial({
          response: value,
          chosen: chosen,
          key: key,
          rt_ms: rt,
          onset_ms: Math.round(onset - t0),
        });
      };

      const enable = () => {
        onset = performance.now();
        response.hidden = false;
        if (isRating) {
          const r = trial.rating;
          const keys = [];
          for (let k = r.min; k <= r.max; k++) {
            const b = response.querySelector(`button[data-value="${k}"]`);
            b.disabled = false;
            b.addEventListener("click", () =>
              respond(String(k), "click", Math.round(performance.now() - onset)),
            );
            if (r.min >= 0 && r.max <= 9) keys.push(String(k));
          }
          if (keys.length > 0) {
            listener = this.jsPsych.pluginAPI.getKeyboardResponse({
              callback_function: (info) => respond(info.key, info.key, info.rt),
              valid_responses: keys,
              rt_method: "performance",
              persist: false,
              allow_held_key: false,
            });
          }
        } else {
          listener = this.jsPsych.pluginAPI.getKeyboardResponse({
            callback_function: (info) => {
              const k = info.key.toLowerCase();
              respond(LEFT_KEYS.includes(k) ? trial.choices[0] : trial.choices[1], info.key, info.rt);
            },
            valid_responses: LEFT_KEYS.concat(RIGHT_KEYS),
            rt_method: "performance",
            persist: false,
            allow_held_key: false,
          });
        }
        root.setAttribute("data-smear-state", "responding");
      };

      this.buildResponse(response, trial, isRating);

      const play = async (list) => {
        await Promise.all(list.map((v) => SmearMedia.whenLoaded(v, 60000)));
        for (const v of list) v.currentTime = 0;
        try {
          await Promise.all(list.map((v) => v.play()));
        } catch (err) {
          if (err && err.name === "NotAllowedError") {
            // autoplay refused (it should not be, muted): one click starts the videos
            const b = el("button", "jspsych-btn smear-start", "Click to play the video");
            root.appendChild(b);
            await new Promise((r) => b.addEventListener("click", r, { once: true }));
            b.remove();
            await Promise.all(list.map((v) => v.play()));
          } else {
            throw err;
          }
        }
      };

      const loopTogether = (list) => {
        if (!trial.loop) return;
        if (list.length === 1) {
          list[0].loop = true;
          return;
        }
        // the longest video sets the beat: when it ends, both start again together (a
        // shorter one holds its last frame meanwhile)
        const longest = list.reduce((a, b) => (b.duration > a.duration ? b : a));
        longest.onended = () => {
          if (finished) return;
          for (const v of list) v.pause();
          for (const v of list) v.currentTime = 0;
          Promise.all(list.map((v) => v.play())).catch(() => {});
        };
      };

      const run = async () => {
        if (sequential) {
          for (let i = 0; i < videos.length; i++) {
            if (i > 0) await sleep(trial.gap_ms);
            stage.replaceChildren(videos[i]);
            await play([videos[i]]);
            await ended(videos[i]);
            videos[i].remove();
          }
          stage.replaceChildren(el("div", "smear-blank"));
          enable();
        } else {
          stage.replaceChildren(...videos);
          await play(videos);
          loopTogether(videos);
          enable();
        }
      };

      run().catch((err) => {
        cleanup();
        SmearMedia.fail(display_element, "A video could not be played:", [
          `${trial.videos.join(", ")}: ${err && err.message ? err.message : err}`,
        ]);
      });
    }

    buildResponse(box, trial, isRating) {
      if (trial.question) box.appendChild(el("p", "smear-question", trial.question));
      if (isRating) {
        const r = trial.rating;
        const scale = el("div", "smear-scale");
        const labels = r.labels || [];
        if (labels.length > 0) scale.appendChild(el("span", "smear-scale-label", labels[0]));
        for (let k = r.min; k <= r.max; k++) {
          const b = el("button", "jspsych-btn smear-rate", String(k));
          b.setAttribute("data-value", String(k));
          b.disabled = true;
          scale.appendChild(b);
        }
        if (labels.length > 1)
          scale.appendChild(el("span", "smear-scale-label", labels[labels.length - 1]));
        box.appendChild(scale);
        const keyed = r.min >= 0 && r.max <= 9;
        box.appendChild(
          el(
            "p",
            "smear-keys",
            keyed
              ? `Press a number key from ${r.min} to ${r.max}, or click a button.`
              : "Click a button.",
          ),
        );
      } else {
        const [a, b] = trial.choices;
        box.appendChild(
          el("p", "smear-keys", `Press F or \u2190 for ${a}, J or \u2192 for ${b}.`),
        );
      }
    }
  }
  return SmearVideoPlugin;
})(jsPsychModule);
