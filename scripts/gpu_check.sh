#!/usr/bin/env bash
# GPU check (optional; tests never depend on it). Where a CUDA device answers, bake the
# Knight's 2H_Melee_Attack_Spin clip, render frame 30 on cuda_ad_rgb and on llvm_ad_rgb
# (same scene, seed and preset), compare the two images, and print seconds per frame of a
# 12-frame cuda_ad_rgb sequence. Finishes in well under 5 minutes; exits 0 with a note where
# no GPU (or no Mitsuba CUDA variant) is available, 1 when the images differ beyond the
# tolerance.
#
#   scripts/gpu_check.sh [RESOLUTION]        (default 512)
#   GPU_VARIANT=llvm_ad_rgb scripts/gpu_check.sh 128   (a dry run of the script on the CPU)
#
# Tolerance: the two variants trace the same samples with the same seeds but intersect with
# different kernels (OptiX against Embree-like CPU code) and round differently, so the
# denoised 8-bit images must agree to PSNR >= 30 dB and a mean absolute difference <= 3
# levels (the same-variant images are bit-identical).
set -euo pipefail
cd "$(dirname "$0")/.."
RES=${1:-512}
PY=${PYTHON:-.venv/bin/python}
[ -x "$PY" ] || PY=python3
KNIGHT=${SMEAR_ASSETS:-../shared/assets}/KayKit_Knight/Knight.glb
if [ ! -f "$KNIGHT" ]; then
    echo "gpu_check: $KNIGHT not found (clone ../shared beside the project)"; exit 0
fi
GPU=${GPU_VARIANT:-cuda_ad_rgb}
if [ "$GPU" = cuda_ad_rgb ] && ! "$PY" - <<'EOF'
import sys
import mitsuba as mi
if "cuda_ad_rgb" not in mi.variants():
    print("gpu_check: this Mitsuba build has no cuda_ad_rgb variant"); sys.exit(1)
try:
    mi.set_variant("cuda_ad_rgb")
    mi.load_dict({"type": "scene"})
except Exception as err:  # no driver, no device
    print(f"gpu_check: no CUDA device answers ({type(err).__name__}: {err})"); sys.exit(1)
EOF
then
    exit 0
fi
T=$(mktemp -d)
trap 'rm -rf "$T"' EXIT
SMEAR=("$PY" -m harness.cli)
t0=$(date +%s.%N)
"${SMEAR[@]}" bake "$KNIGHT" --clip 2H_Melee_Attack_Spin --out "$T/bake" --no-ply
"${SMEAR[@]}" render "$T/bake" --frames 30:31 --res "$RES" --variant "$GPU" --no-video \
    --out "$T/gpu"
"${SMEAR[@]}" render "$T/bake" --frames 30:31 --res "$RES" --variant llvm_ad_rgb --no-video \
    --out "$T/llvm_ad_rgb"
"${SMEAR[@]}" render "$T/bake" --frames 24:36 --res "$RES" --variant "$GPU" --no-video \
    --out "$T/seq"
"$PY" - "$T" "$RES" "$t0" "$GPU" <<'EOF'
import json, math, sys, time
from pathlib import Path
import numpy as np
import OpenImageIO as oiio
T, res, t0, gpu = Path(sys.argv[1]), sys.argv[2], float(sys.argv[3]), sys.argv[4]
def png(v):
    img = oiio.ImageBuf(str(T / v / "frames" / "frame_0000.png"))
    return np.asarray(img.get_pixels(oiio.UINT8), dtype=np.float64)[..., :3]
a, b = png("gpu"), png("llvm_ad_rgb")
mse = float(((a - b) ** 2).mean())
psnr = math.inf if mse == 0 else 10 * math.log10(255.0**2 / mse)
mad = float(np.abs(a - b).mean())
seq = json.loads((T / "seq" / "manifest.json").read_text())
frames = seq["timings_s"]["frames"]
print(f"gpu_check: Knight frame 30 at {res}x{res}, default preset")
for v, folder in ((gpu, "gpu"), ("llvm_ad_rgb", "llvm_ad_rgb")):
    m = json.loads((T / folder / "manifest.json").read_text())
    t = m["timings_s"]
    print(f"  {v} ({m['variant']}): set-up {t['setup']:.2f} s, frame {t['frames'][0]:.2f} s")
print(f"  {gpu} vs llvm_ad_rgb: PSNR {psnr:.1f} dB, mean |diff| {mad:.2f} levels "
      "(tolerance >= 30 dB, <= 3)")
print(f"  {gpu} 12-frame sequence: first {frames[0]:.2f} s, then "
      f"{sum(frames[1:]) / (len(frames) - 1):.3f} s per frame")
print(f"  whole check: {time.time() - t0:.0f} s")
sys.exit(0 if psnr >= 30.0 and mad <= 3.0 else 1)
EOF
