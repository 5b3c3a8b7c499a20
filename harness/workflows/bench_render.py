"""``smear bench --render``: rendering throughput and memory on one smeared character.

The Knight's ``2H_Melee_Attack_Spin`` clip is smeared with the paper's defaults, then, in a
fresh subprocess (so that its peak memory is the render's own):

* one frame at 512x512 with the default preset (4 spp, then 30 more in the noisiest 5% of
  the pixels and 12 in the next 15%, denoised), clay studio scene:
  set-up seconds and the first frame's seconds (kernel compilation included);
* a 24-frame sequence with the same scene built once: seconds of every frame, of its pure
  render + aux + denoise work, the ratio of later frames to that pure time (set-up amortized
  when close to 1) and the whole sequence against 24 single-frame renders;
* the process's peak resident memory (``ru_maxrss``);
* stimulus throughput: a 6-frame sequence at the stimuli's default 1280x720 (``default``
  preset), in a second subprocess: frames per second of the whole sequence (set-up and
  first frame included) and of the frames after the first.
"""

from __future__ import annotations

import json
import resource
import subprocess
import sys
import time
from typing import Any

from harness.io.assets import knight_path


def _measure(width: int, height: int, spp: int, frames: int, variant: str | None) -> dict[str, Any]:
    from harness.io.load import load_animation
    from harness.render.pipeline import render_frames, samples_text
    from harness.render.scene import SceneSpec
    from smear import smear_animation

    path = knight_path()
    if path.is_file():
        anim = load_animation(path, clip="2H_Melee_Attack_Spin")
        case = "knight_spin"
    else:  # no shared assets: the built-in character
        anim = load_animation("builtin:capsule_bend")
        case = "capsule_bend (shared assets not found)"
    res = smear_animation(anim)
    # spp 0: the scene's default sampling (the default preset's, adaptive); else that many
    # in every pixel
    render: dict[str, Any] = {"width": width, "height": height}
    if spp > 0:
        render |= {"spp": spp, "adaptive_spp": 0}
    spec = SceneSpec().replace(render=render)
    mid = anim.n_frames // 2
    t0 = time.perf_counter()
    single = render_frames(res.positions[mid : mid + 1], anim.F, spec=spec, variant=variant)
    single_wall = time.perf_counter() - t0
    lo = max(0, mid - frames // 2)
    idx = slice(lo, min(anim.n_frames, lo + frames))
    t0 = time.perf_counter()
    seq = render_frames(res.positions[idx], anim.F, spec=spec, variant=variant)
    seq_wall = time.perf_counter() - t0
    frames_s = seq.timings["frames"]
    # the renderer's own work per frame: beauty + denoiser's guides + denoising
    pure = [
        a + b + c
        for a, b, c in zip(
            seq.timings["render_only"], seq.timings["aux"], seq.timings["denoise"], strict=True
        )
    ]
    later = frames_s[1:]
    pure_later = pure[1:]
    single_frame = single.timings["frames"][0]
    return {
        "case": case,
        "variant": single.variant,
        "resolution": [width, height],
        "spp": samples_text(single.render_info()),
        "vertices": anim.n_vertices,
        "single_setup_s": single.timings["setup"],
        "single_frame_s": single_frame,
        "single_total_s": single_wall,
        "sequence_frames": len(frames_s),
        "sequence_setup_s": seq.timings["setup"],
        "sequence_frame_s": frames_s,
        "sequence_pure_render_s": pure,
        "later_over_pure": (sum(later) / sum(pure_later)) if later else None,
        "sequence_total_s": seq_wall,
        "sequence_over_singles": seq_wall / (len(frames_s) * single_wall),
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


def _subprocess(args: list[str], variant: str | None) -> dict[str, Any]:
    cmd = [sys.executable, "-m", "harness.workflows.bench_render", *args, variant or "auto"]
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"render benchmark failed:\n{out.stderr[-4000:]}")
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("{")][-1]
    return dict(json.loads(line))


def run_render_bench(*, quick: bool = False, variant: str | None = None) -> dict[str, Any]:
    """Run the measurements in subprocesses and return their numbers."""
    r = _subprocess(["64", "64", "0", "3"] if quick else ["512", "512", "0", "24"], variant)
    stim = _subprocess(["64", "36", "0", "3"] if quick else ["1280", "720", "0", "6"], variant)
    frames = stim["sequence_frame_s"]
    r["stimulus"] = {
        "resolution": stim["resolution"],
        "spp": stim["spp"],
        "frames": len(frames),
        "setup_s": stim["sequence_setup_s"],
        "frame_s": frames,
        "fps_whole": len(frames) / stim["sequence_total_s"],
        "fps_later": (len(frames) - 1) / sum(frames[1:]) if len(frames) > 1 else None,
    }
    return r


def format_render_report(r: dict[str, Any]) -> str:
    w, h = r["resolution"]
    lines = [
        f"render benchmark: {r['case']}, {r['vertices']} vertices, {w}x{h}, {r['spp']}, "
        f"denoised, box filter, {r['variant']}",
        f"  one frame:     set-up {r['single_setup_s']:.2f} s + frame {r['single_frame_s']:.2f} s "
        f"(total {r['single_total_s']:.2f} s)",
        f"  {r['sequence_frames']}-frame sequence: {r['sequence_total_s']:.2f} s "
        f"({r['sequence_over_singles']:.2f}x {r['sequence_frames']} single-frame renders); "
        f"frames after the first cost {r['later_over_pure']:.3f}x their pure render + denoise time",
        f"  peak memory:   {r['peak_rss_mb']:.0f} MB (resident)",
    ]
    st = r.get("stimulus")
    if st:
        sw, sh = st["resolution"]
        later = "" if st["fps_later"] is None else f", {st['fps_later']:.2f} after the first"
        lines.append(
            f"  stimuli ({sw}x{sh}, {st['spp']}, {st['frames']} frames): "
            f"{st['fps_whole']:.2f} frames/s for the whole sequence (set-up "
            f"{st['setup_s']:.2f} s){later}"
        )
    lines += [
        "targets: one frame <= 1.5 s, later frames <= 1.1x pure render, sequence <= 24x single, "
        "peak <= 500 MB",
    ]
    return "\n".join(lines)


if __name__ == "__main__":  # pragma: no cover (run by run_render_bench)
    w_, h_, spp_, n_ = (int(a) for a in sys.argv[1:5])
    v_ = None if sys.argv[5] == "auto" else sys.argv[5]
    print(json.dumps(_measure(w_, h_, spp_, n_, v_)))
