"""``smear bench --quality``: image quality against seconds for each quality preset.

The case is one smeared frame of the Knight's ``2H_Melee_Attack_Spin`` clip (frame 30,
clay studio scene, default :class:`~harness.render.scene.SceneSpec`, 512x512); without the
shared assets, the middle frame of ``builtin:capsule_bend`` (and the case name says so).
In a fresh subprocess (so that the timings are the renders' own):

* **reference**: a 4096-spp raw render (no denoising) of exactly the same scene by
  Mitsuba's ``volpath`` integrator when the scene asks for the exact shadow terminator, else
  by the presets' own ``studio_direct`` (:func:`reference_integrator`), as 64 passes of 64
  spp with the scene's own sampler (multijitter by default) and seeds
  ``REFERENCE_SEED + pass`` (apart from the seeds the presets use, so that their noise is
  not correlated with it), averaged (the box filter makes the average of equal passes the
  one render of all their samples). It is cached as an EXR under
  ``$SMEAR_CACHE/reference/`` (default ``~/.cache/smear-frames/reference/``), named by the
  SHA-256 of :func:`reference_key` (the scene without its sampling keys, the case, the
  geometry, the Mitsuba variant and version), with a JSON sidecar. The renderer's code is
  not in the key: bump :data:`KEY_VERSION` (or empty the folder) when a change to the
  studio or the backend changes the picture without changing the scene description;
* **presets**: for ``draft``, ``default`` and ``final`` (:data:`harness.render.quality.PRESETS`,
  sampling and denoising keys only: every preset at the case's resolution), one renderer
  each; a first frame (kernel compilation included) and ``repeat`` warm frames. Reported:
  PSNR of the shown image (denoised, tone-mapped) against the reference tone-mapped the same
  way, on sRGB values clipped to [0, 1]; the PSNR of the preset's raw beauty; relMSE on the
  tone-mapped linear RGB; the warm seconds (min and median, and per stage);
* **flicker**: a still subject with a static camera, ``default`` preset, 8 frames, per seed
  policy: mean absolute difference between consecutive frames' 8-bit sRGB values.
"""

from __future__ import annotations

import argparse
import gc
import hashlib
import itertools
import json
import math
import os
import resource
import subprocess
import sys
import time
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from harness.io.assets import knight_path
from harness.io.manifest import dumps_json

#: Environment variable with the root of the caches (the references are in ``reference/``).
CACHE_ENV = "SMEAR_CACHE"
#: Samples of the reference (full run, quick run) and of each of its passes.
REFERENCE_SPP = 4096
REFERENCE_SPP_QUICK = 256
REFERENCE_PASS_SPP = 64
#: First seed of the reference passes (the presets and the flicker frames use 0..N).
REFERENCE_SEED = 1_000_000
#: Render keys that the reference does not share with the presets (not in its cache key),
#: and those that change how the same integral is traced, not the integral
#: (``split_shadows``).
SAMPLING_KEYS = (
    "split_shadows",
    "spp",
    "adaptive_spp",
    "adaptive_fraction",
    "aux_spp",
    "denoise",
    "aux_prefilter",
    "aux_clean",
    "denoise_quality",
    "seed",
    "seed_policy",
    "sampler",
)
#: The reference of a scene with the exact shadow terminator (``render.shadow_terminator =
#: "none"``): Mitsuba's own volumetric path tracer (with the scene's ``max_depth``; its rays
#: pass through the lights' ``null`` spheres, as the studio's light does), whatever
#: integrator the presets use, so a bias of theirs would show as a PSNR ceiling.
REFERENCE_INTEGRATOR = "volpath"
#: Bumped when the way the reference is made changes (invalidates the cached files).
#: 2: ``volpath`` (lights that cast no shadow of each other) instead of ``path``;
#: 3: the integrator from :func:`reference_integrator` (the shadow terminator offset);
#: 4: the offset only for shadow rays that leave below the flat triangle.
KEY_VERSION = 4


def reference_integrator(spec: Any) -> str:
    """The renderer's ``integrator`` for the reference of scene ``spec``:
    :data:`REFERENCE_INTEGRATOR` for the exact integral, or ``"auto"`` (the presets'
    ``studio_direct``) when its shadow rays leave from the surface the vertex normals
    describe, which ``volpath`` cannot do: the reference then converges to what the
    presets estimate (``studio_direct`` converges to ``volpath`` without the offset:
    tested), so the PSNR measures their noise and the denoiser's error, not the offset."""
    return REFERENCE_INTEGRATOR if spec.render.shadow_terminator == "none" else "auto"


#: Targets (512x512, 2 cores): minimum PSNR (dB) and maximum warm median seconds per preset,
#: and the largest mean frame-to-frame change of a still subject (8-bit levels).
TARGETS: dict[str, Any] = {
    "default": {"psnr_db": 42.0, "seconds": 1.0},
    "final": {"psnr_db": 46.0, "seconds": 4.0},
    "flicker_levels": 1.0,
}
CLIP = "2H_Melee_Attack_Spin"
FRAME = 30

FloatArray = NDArray[np.float64]


def default_cache_dir() -> Path:
    """``$SMEAR_CACHE/reference`` if the variable is set, else
    ``~/.cache/smear-frames/reference``."""
    root = os.environ.get(CACHE_ENV)
    base = Path(root) if root else Path.home() / ".cache" / "smear-frames"
    return base / "reference"


# ----------------------------------------------------------------------------- metrics


def psnr(x: NDArray[Any], ref: NDArray[Any]) -> float:
    """PSNR (dB, peak 1) of display-referred linear RGB ``x`` against ``ref``, computed on
    their sRGB encodings clipped to [0, 1], over the three colour channels."""
    from harness.render.images import linear_to_srgb

    a = np.clip(linear_to_srgb(np.asarray(x, np.float64)[..., :3]), 0.0, 1.0).astype(np.float64)
    b = np.clip(linear_to_srgb(np.asarray(ref, np.float64)[..., :3]), 0.0, 1.0).astype(np.float64)
    mse = float(np.mean((a - b) ** 2))
    return math.inf if mse == 0.0 else 10.0 * math.log10(1.0 / mse)


def rel_mse(x: NDArray[Any], ref: NDArray[Any]) -> float:
    """``mean((x - ref)^2 / (ref^2 + 1e-2))`` over the RGB of linear images."""
    a = np.asarray(x, np.float64)[..., :3]
    b = np.asarray(ref, np.float64)[..., :3]
    return float(np.mean((a - b) ** 2 / (b**2 + 1e-2)))


def flicker_levels(frames: list[NDArray[np.uint8]]) -> tuple[float, int, list[float]]:
    """Mean absolute difference of consecutive 8-bit frames (levels, averaged over the
    pairs), the largest single difference, and the mean of each pair."""
    if len(frames) < 2:
        return 0.0, 0, []
    diffs = [np.abs(b.astype(np.int16) - a.astype(np.int16)) for a, b in itertools.pairwise(frames)]
    pairs = [float(d.mean()) for d in diffs]
    return float(np.mean(pairs)), int(max(d.max() for d in diffs)), pairs


def _stats(values: list[float]) -> dict[str, float]:
    return {"min": float(np.min(values)), "median": float(np.median(values))}


def _digest(a: NDArray[Any]) -> str:
    return hashlib.sha256(np.ascontiguousarray(a).tobytes()).hexdigest()


# ----------------------------------------------------------------------------- the case


def _load_case() -> tuple[str, str, FloatArray, NDArray[np.int64], int]:
    """``(case name, note, V, F, frame)``: the smeared frame to render."""
    from harness.io.load import load_animation
    from smear import smear_animation

    path = knight_path()
    if path.is_file():
        anim = load_animation(path, clip=CLIP)
        frame = FRAME
        case, note = f"knight_spin frame {frame}", f"{path.name}, clip {CLIP}, smeared"
    else:  # no shared assets: the built-in character
        anim = load_animation("builtin:capsule_bend")
        frame = anim.n_frames // 2
        case = f"capsule_bend frame {frame} (shared assets not found)"
        note = f"{path} not found; builtin:capsule_bend, smeared"
    res = smear_animation(anim)
    V = np.ascontiguousarray(res.positions[frame], dtype=np.float64)
    return case, note, V, np.ascontiguousarray(anim.F, dtype=np.int64), frame


def reference_key(
    spec: Any,
    *,
    case: str,
    V: FloatArray,
    F: NDArray[np.int64],
    variant: str,
    mitsuba_version: str,
    spp: int,
) -> dict[str, Any]:
    """What the reference image depends on: the scene without its sampling keys, the case,
    the geometry, the Mitsuba variant and version, and how the reference is sampled."""
    scene = spec.to_dict()
    scene.pop("effects", None)  # how multiples and lines are drawn: none in this case
    for k in SAMPLING_KEYS:
        scene["render"].pop(k, None)
    return {
        "key_version": KEY_VERSION,
        "scene": scene,
        "case": case,
        "vertices_sha256": _digest(np.asarray(V, dtype=np.float64)),
        "faces_sha256": _digest(np.asarray(F, dtype=np.int64)),
        "variant": variant,
        "mitsuba": mitsuba_version,
        "reference": {
            "spp": spp,
            "pass_spp": REFERENCE_PASS_SPP,
            "sampler": spec.render.sampler,
            "seed": REFERENCE_SEED,
            "integrator": reference_integrator(spec),
        },
    }


def _key_name(key: dict[str, Any]) -> str:
    text = json.dumps(key, sort_keys=True, separators=(",", ":"))
    return hashlib.sha256(text.encode()).hexdigest()


# ----------------------------------------------------------------------------- measurement


def _renderer(
    spec: Any,
    V: FloatArray,
    F: NDArray[np.int64],
    cam: Any,
    variant: str | None,
    *,
    integrator: str = "auto",
) -> Any:
    from harness.render.mitsuba_backend import MitsubaRenderer, single_part

    r = MitsubaRenderer(
        spec=spec,
        parts=[single_part(F, V.shape[0], color=spec.material.color)],
        extent=V,
        variant=variant,
        integrator=integrator,
    )
    r.set_positions(V)
    r.set_camera(cam)
    return r


def _stages(t: Any) -> dict[str, float]:
    return {
        "total": t.render + t.aux + t.denoise,
        "render": t.render,
        "aux": t.aux,
        "denoise": t.denoise,
        "adaptive": t.adaptive,
    }


def _reference(
    base: Any,
    V: FloatArray,
    F: NDArray[np.int64],
    cam: Any,
    variant: str | None,
    *,
    spp: int,
    key: dict[str, Any],
    cache_dir: Path,
) -> tuple[NDArray[np.float32], dict[str, Any]]:
    """The raw reference (``(H,W,4)`` linear), loaded from the cache or rendered into it."""
    from harness.render.images import read_image, write_exr

    name = _key_name(key)
    path = cache_dir / f"{name}.exr"
    side = cache_dir / f"{name}.json"
    info: dict[str, Any] = {
        "spp": spp,
        "pass_spp": REFERENCE_PASS_SPP,
        "sampler": base.render.sampler,
        "seed": REFERENCE_SEED,
        "path": str(path),
        "key": name,
        "integrator": {"auto": "studio_direct"}.get(
            key["reference"]["integrator"], key["reference"]["integrator"]
        ),
    }
    if path.is_file():
        t0 = time.perf_counter()
        img = read_image(path)
        meta = json.loads(side.read_text()) if side.is_file() else {}
        return img, info | {
            "cached": True,
            "load_s": time.perf_counter() - t0,
            "seconds": meta.get("seconds"),
            "spp_used": meta.get("spp_used", spp),
            "passes": meta.get("passes"),
        }
    passes = max(1, math.ceil(spp / REFERENCE_PASS_SPP))
    spec = base.replace(
        render={
            "spp": REFERENCE_PASS_SPP,
            "adaptive_spp": 0,
            "denoise": False,
            "seed": REFERENCE_SEED,
            "seed_policy": "frame",
        }
    )
    t0 = time.perf_counter()
    integrator = reference_integrator(spec)
    r = _renderer(spec, V, F, cam, variant, integrator=integrator)
    acc: FloatArray | None = None
    for k in range(passes):
        r.render(frame=k)
        raw = r.last.raw.astype(np.float64)
        acc = raw if acc is None else acc + raw
    assert acc is not None
    img = (acc / passes).astype(np.float32)
    seconds = time.perf_counter() - t0
    spp_used = r.spp * passes
    del r
    gc.collect()
    cache_dir.mkdir(parents=True, exist_ok=True)
    tmp = cache_dir / f"{name}.{os.getpid()}.tmp.exr"
    write_exr(tmp, img)
    os.replace(tmp, path)
    meta = {"key": key, "seconds": seconds, "spp_used": spp_used, "passes": passes}
    side.write_text(dumps_json(meta, indent=2) + "\n")
    return img, info | {
        "cached": False,
        "load_s": 0.0,
        "seconds": seconds,
        "spp_used": spp_used,
        "passes": passes,
    }


def _measure(*, quick: bool, variant: str | None, cache_dir: Path, repeat: int) -> dict[str, Any]:
    from harness.render.images import to_srgb8
    from harness.render.mitsuba_backend import tone_map
    from harness.render.quality import PRESETS, apply_quality
    from harness.render.scene import SceneSpec, camera_path
    from harness.render.variant import init_mitsuba

    size = 64 if quick else 512
    ref_spp = REFERENCE_SPP_QUICK if quick else REFERENCE_SPP
    n_flicker = 3 if quick else 8
    mi, choice = init_mitsuba(variant)
    case, note, V, F, frame = _load_case()
    base = SceneSpec().replace(render={"width": size, "height": size})
    cam = camera_path(V[None], base.camera, aspect=size / size)[0]
    rs = base.render

    def display(rgb: NDArray[np.float32]) -> NDArray[np.float32]:
        return tone_map(rgb[..., :3], exposure=rs.exposure, tone=rs.tone)

    presets: dict[str, dict[str, Any]] = {}
    images: dict[str, tuple[NDArray[np.float32], NDArray[np.float32]]] = {}
    for name, q in PRESETS.items():
        spec = apply_quality(base, name)
        r = _renderer(spec, V, F, cam, variant)
        t0 = time.perf_counter()
        r.render(frame=0)
        first_s = time.perf_counter() - t0
        first = _stages(r.timings[-1])
        assert r.last is not None
        first_raw, first_shown = r.last.raw.copy(), r.last.shown.copy()
        warm = []
        for _ in range(repeat):
            r.render(frame=0)
            warm.append(_stages(r.timings[-1]))
        assert r.last is not None
        images[name] = (r.last.shown[..., :3].copy(), display(r.last.raw))
        presets[name] = {
            "spp_requested": q.spp,
            "spp_used": r.spp,
            # the same seed, pose and camera: every frame must be the first one again (it is
            # not when a pass changes the sample count for the next frames' beauty)
            "warm_same_as_first": bool(
                np.array_equal(first_raw, r.last.raw) and np.array_equal(first_shown, r.last.shown)
            ),
            "adaptive_spp": q.adaptive_spp,
            "adaptive_spp_used": [k for _, k in r.extra_tiers],
            "adaptive_fraction": q.adaptive_fraction,
            "adaptive_pixels": r.extra_pixels,
            "adaptive_tier_pixels": list(r.extra_tier_pixels),
            "mean_spp": r.spp
            + sum(k * n for (_, k), n in zip(r.extra_tiers, r.extra_tier_pixels, strict=True))
            / (size * size),
            "guides_from_first_pass": bool(r._fused_guides),
            "aux_spp": q.aux_spp,
            "aux_prefilter": q.aux_prefilter,
            "aux_clean": q.aux_clean,
            "denoise_quality": q.denoise_quality,
            "denoised": bool(r.denoised),
            "denoise_note": r.denoise_note,
            "integrator": r.integrator_note,
            "setup_s": r.setup_seconds,
            "first_s": first_s,
            "first_stages": first,
            "warm_runs": repeat,
            "warm": {
                k: _stats([w[k] for w in warm])
                for k in ("total", "render", "aux", "denoise", "adaptive")
            },
        }
        del r
        gc.collect()

    flicker: dict[str, Any] = {"preset": "default", "frames": n_flicker, "policies": {}}
    for policy in ("fixed", "frame"):
        spec = apply_quality(base, "default").replace(render={"seed_policy": policy})
        r = _renderer(spec, V, F, cam, variant)
        shown8, raw8 = [], []
        for k in range(n_flicker):
            r.render(frame=k)
            assert r.last is not None
            shown8.append(to_srgb8(r.last.shown[..., :3]))
            raw8.append(to_srgb8(display(r.last.raw)))
        s_mean, s_max, s_pairs = flicker_levels(shown8)
        w_mean, w_max, w_pairs = flicker_levels(raw8)
        flicker["policies"][policy] = {
            "shown_levels": s_mean,
            "shown_max": s_max,
            "shown_pairs": s_pairs,
            "raw_levels": w_mean,
            "raw_max": w_max,
            "raw_pairs": w_pairs,
            "denoised": bool(r.denoised),
        }
        del r
        gc.collect()

    key = reference_key(
        base,
        case=case,
        V=V,
        F=F,
        variant=choice.variant,
        mitsuba_version=str(mi.__version__),
        spp=ref_spp,
    )
    ref_raw, ref_info = _reference(
        base, V, F, cam, variant, spp=ref_spp, key=key, cache_dir=cache_dir
    )
    ref = display(ref_raw)
    for name, (shown, raw) in images.items():
        presets[name] |= {
            "psnr_db": psnr(shown, ref),
            "psnr_raw_db": psnr(raw, ref),
            "relmse": rel_mse(shown, ref),
            "relmse_raw": rel_mse(raw, ref),
        }
    return {
        "case": case,
        "case_note": note,
        "frame": frame,
        "vertices": int(V.shape[0]),
        "faces": int(F.shape[0]),
        "variant": choice.variant,
        "variant_reason": choice.reason,
        "mitsuba_version": str(mi.__version__),
        "resolution": [size, size],
        "quick": quick,
        "sampler": rs.sampler,
        "filter": rs.filter,
        "tone": rs.tone,
        "exposure": rs.exposure,
        "reference": ref_info,
        "presets": presets,
        "flicker": flicker,
        "targets": TARGETS,
        "peak_rss_mb": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }


# ----------------------------------------------------------------------------- entry points


def run_quality_bench(
    *,
    quick: bool = False,
    variant: str | None = None,
    cache_dir: str | os.PathLike[str] | None = None,
    repeat: int = 3,
) -> dict[str, Any]:
    """Run the measurement in a subprocess and return its numbers.

    Parameters
    ----------
    quick : bool
        64x64, a 256-spp reference and 3 flicker frames (for tests).
    variant : str, optional
        Mitsuba variant (default: the automatic choice).
    cache_dir : path, optional
        Folder of the cached references (default :func:`default_cache_dir`).
    repeat : int
        Warm frames timed per preset (after the first).
    """
    if repeat < 1:
        raise ValueError(f"repeat must be >= 1, got {repeat}")
    folder = Path(cache_dir) if cache_dir is not None else default_cache_dir()
    cmd = [
        sys.executable,
        "-m",
        "harness.workflows.bench_quality",
        "--cache-dir",
        str(folder.expanduser().resolve()),
        "--repeat",
        str(repeat),
        "--variant",
        variant or "auto",
    ] + (["--quick"] if quick else [])
    out = subprocess.run(cmd, capture_output=True, text=True, check=False)
    if out.returncode != 0:
        raise RuntimeError(f"quality benchmark failed:\n{out.stderr[-4000:]}")
    line = [ln for ln in out.stdout.splitlines() if ln.startswith("{")][-1]
    return dict(json.loads(line))


def _mark(ok: bool) -> str:
    return "met" if ok else "MISSED"


def format_quality_report(d: dict[str, Any]) -> str:
    """A plain-text report of :func:`run_quality_bench`'s numbers."""
    w, h = d["resolution"]
    ref = d["reference"]
    lines = [
        f"quality benchmark: {d['case']} ({d['vertices']} vertices, {d['faces']} faces), "
        f"clay studio scene, {w}x{h}, {d['variant']} (Mitsuba {d['mitsuba_version']})",
        f"  every preset at {w}x{h} (sampling and denoising keys only), {d['sampler']} sampler, "
        f"{d['filter']} filter, {d['tone']} tone, exposure {d['exposure']:g}",
    ]
    source = "cached" if ref["cached"] else "rendered"
    secs = ref.get("seconds")
    took = f"rendered in {secs:.1f} s" if secs is not None else "render time unknown"
    if ref["cached"]:
        took += f", loaded in {ref['load_s']:.2f} s"
    passes = ref.get("passes")
    split = f"{passes} passes of {ref['pass_spp']} spp, " if passes else ""
    lines.append(
        f"  reference: {ref['spp_used']} spp raw, {ref['integrator']} integrator ({split}"
        f"{ref['sampler']} sampler, seeds from {ref['seed']}), {source} ({took})"
    )
    lines.append(f"    {ref['path']}")
    lines.append(
        "  PSNR: sRGB display values in [0,1] against the reference tone-mapped the same way; "
        "relMSE on tone-mapped linear RGB"
    )
    head = (
        f"  {'preset':<8} {'spp':>9} {'denoised':>8} {'PSNR dB':>8} {'raw dB':>7} "
        f"{'relMSE':>9} {'warm s min/med':>15}  {'render+aux+denoise (med)':<24} "
        f"{'first s':>7} {'setup s':>7}"
    )
    lines += [head, "  " + "-" * (len(head) - 2)]
    notes: list[str] = []
    warnings: list[str] = []
    for name, p in d["presets"].items():
        wm = p["warm"]
        stages = (
            f"{wm['render']['median']:.2f}+{wm['aux']['median']:.2f}+{wm['denoise']['median']:.2f}"
        )
        spp = f"{p['spp_requested']}->{p['spp_used']}"
        if p.get("adaptive_spp_used"):
            spp += "+" + "/".join(str(k) for k in p["adaptive_spp_used"])
        if not p.get("warm_same_as_first", True):
            spp += "!"
            warnings.append(
                f"  WARNING {name}: the warm frames differ from the first one (same seed, pose "
                "and camera), so their seconds and PSNR are not those of the first frame's "
                "settings (e.g. mi.render(..., spp=N) for the aux pass sets the sensor's "
                "sample count for the next frames' beauty)"
            )
        lines.append(
            f"  {name:<8} {spp:>9} {'yes' if p['denoised'] else 'no':>8} "
            f"{p['psnr_db']:>8.2f} {p['psnr_raw_db']:>7.2f} {p['relmse']:>9.2e} "
            f"{wm['total']['min']:>7.2f}/{wm['total']['median']:<7.2f}  {stages:<24} "
            f"{p['first_s']:>7.2f} {p['setup_s']:>7.2f}"
        )
        if p.get("guides_from_first_pass"):
            extra = ", guides from the passes' own samples"
        else:
            extra = f", aux {p['aux_spp']} spp" + (" prefiltered" if p["aux_prefilter"] else "")
        if p.get("aux_clean") and not p["aux_prefilter"]:
            extra += " taken as clean"
        if p["denoised"]:
            extra += f", {p.get('denoise_quality', 'high')} quality"
        if p.get("adaptive_spp_used"):
            tiers = [
                f"{k} in {n} ({n / (w * h):.0%})"
                for k, n in zip(p["adaptive_spp_used"], p["adaptive_tier_pixels"], strict=True)
            ]
            tiers[0] = tiers[0].replace(" in ", " spp more in ", 1).replace(" (", " pixels (", 1)
            extra += (
                f"; adaptive: {' and '.join(tiers)}, {p['mean_spp']:.1f} spp on average, the "
                f"second pass {wm['adaptive']['median']:.2f} s of the render"
            )
        notes.append(f"    {name}: {p.get('integrator', '?')}; {p['denoise_note']}{extra}")
    lines += notes + warnings
    n_runs = next(iter(d["presets"].values()))["warm_runs"]
    lines.append(
        f"  warm s: {n_runs} frames after the first (render + aux + denoise, from the "
        "renderer's timings); first s: the first frame (start-up + kernel compilation, or a "
        "Dr.Jit cache hit); setup s: building the scene"
    )
    fl = d["flicker"]
    lines.append(
        f"  flicker: still subject, static camera, {fl['preset']} preset, {fl['frames']} frames, "
        "mean |difference| of consecutive 8-bit sRGB frames"
    )
    for policy, f in fl["policies"].items():
        lines.append(
            f"    seed_policy {policy:<5}: shown {f['shown_levels']:.3f} levels "
            f"(max {f['shown_max']}), raw {f['raw_levels']:.3f} levels (max {f['raw_max']}); "
            f"per pair shown {' '.join(f'{x:.2f}' for x in f['shown_pairs'])}"
        )
    t = d["targets"]
    parts = []
    for name in ("default", "final"):
        if name not in d["presets"]:
            continue
        p, tt = d["presets"][name], t[name]
        ok_q = p["psnr_db"] >= tt["psnr_db"]
        ok_s = p["warm"]["total"]["median"] <= tt["seconds"]
        parts.append(
            f"{name} >= {tt['psnr_db']:g} dB ({_mark(ok_q)}) and <= {tt['seconds']:g} s "
            f"({_mark(ok_s)})"
        )
    fl_parts = [
        f"{pol} {_mark(f['shown_levels'] <= t['flicker_levels'])}"
        for pol, f in fl["policies"].items()
    ]
    parts.append(f"flicker <= {t['flicker_levels']:g} level ({', '.join(fl_parts)})")
    scope = " [quick run: the targets are for 512x512]" if d.get("quick") else ""
    lines.append("targets (warm median): " + "; ".join(parts) + scope)
    return "\n".join(lines)


def main(argv: list[str] | None = None) -> None:  # pragma: no cover (run by run_quality_bench)
    ap = argparse.ArgumentParser(prog="python -m harness.workflows.bench_quality")
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--variant", default="auto")
    ap.add_argument("--cache-dir", default=None)
    ap.add_argument("--repeat", type=int, default=3)
    a = ap.parse_args(argv)
    folder = Path(a.cache_dir) if a.cache_dir else default_cache_dir()
    variant = None if a.variant == "auto" else a.variant
    d = _measure(quick=a.quick, variant=variant, cache_dir=folder, repeat=a.repeat)
    print(json.dumps(d))


if __name__ == "__main__":  # pragma: no cover
    main()
