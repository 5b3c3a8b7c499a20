"""Mutation testing of the deformation core on demand: ``python scripts/mutants.py``.

Each mutant below is one small, realistic bug in ``smear/`` (a sign, an index, a clamp, a
seed, a normalization). For each, the script copies ``smear/`` into a temporary folder,
applies the mutant there (the repository is never modified), and runs the fast tests that
do not need ``../shared`` with the mutated package first on ``PYTHONPATH``; a mutant is
*killed* when a test fails. It prints one line per mutant (killed or SURVIVED, and the
first failing test) and exits 1 if any survives.

    python scripts/mutants.py                  # all mutants
    python scripts/mutants.py noise_seed ...   # some, by name
    python scripts/mutants.py --list           # names and descriptions

The README's testing section lists the mutants and the test that kills each.
"""

from __future__ import annotations

import argparse
import os
import re
import shutil
import subprocess
import sys
import tempfile
from pathlib import Path
from typing import NamedTuple

REPO = Path(__file__).resolve().parents[1]
#: The tests run against every mutant: the core's own, none needing ../shared.
TESTS = [
    "tests/test_mutants.py",
    "tests/test_weights.py",
    "tests/test_stylize.py",
    "tests/test_trajectory.py",
    "tests/test_ribbon.py",
    "tests/test_effects.py",
    "tests/test_camera_space.py",
]


class Mutant(NamedTuple):
    name: str
    file: str  # under smear/
    old: str  # the exact text replaced (must occur once)
    new: str
    what: str


MUTANTS = [
    Mutant(
        "noise_seed",
        "stylize.py",
        "np.random.SeedSequence(self.seed)",
        "np.random.SeedSequence(0)",
        "the noise style ignores its seed",
    ),
    Mutant(
        "speed_per_frame",
        "stylize.py",
        "peak = float(s.max())\n            gain = self.alpha / peak if peak > 0 else 0.0",
        "peak = s.max(axis=1, keepdims=True)\n            gain = self.alpha / peak",
        "speed normalized per frame instead of over the animation",
    ),
    Mutant(
        "smooth_end_clamp",
        "weights.py",
        "D[min(f + j, T - 1)]",
        "D[min(f + j, T - 2)]",
        "the smoothing window clamped one frame short of the last",
    ),
    Mutant(
        "smooth_start_clamp",
        "weights.py",
        "D[max(f - j, 0)]",
        "D[max(f - j, 1)]",
        "the smoothing window clamped one frame after the first",
    ),
    Mutant(
        "smooth_kernel",
        "weights.py",
        "w = (1.0 - (j / (k + 1)) ** 2) ** 2",
        "w = 1.0 - (j / (k + 1)) ** 2",
        "Eq. (4)'s kernel without its square",
    ),
    Mutant(
        "bone_axis_sign",
        "weights.py",
        "n_hat = _unit(v_hat - vb[..., None] * b, EPS)",
        "n_hat = _unit(v_hat + vb[..., None] * b, EPS)",
        "Eq. (1): the bone axis added instead of removed",
    ),
    Mutant(
        "collinearity",
        "weights.py",
        "omega = 1.0 - vb**2 if collinearity",
        "omega = 1.0 - abs(vb) if collinearity",
        "Eq. (3): |b.v| instead of its square",
    ),
    Mutant(
        "plane_offset_sign",
        "weights.py",
        "D -= planes.offsets[t0:t1, :, None]  # Eq. (2)",
        "D += planes.offsets[t0:t1, :, None]  # Eq. (2)",
        "Eq. (2): the plane offset added (dense path)",
    ),
    Mutant(
        "pair_peak_abs",
        "weights.py",
        "peak = np.maximum.reduceat(np.abs(D), starts, axis=1)",
        "peak = np.maximum.reduceat(D, starts, axis=1)",
        "Eq. (3) on (vertex, bone) pairs: the largest signed distance, not magnitude",
    ),
    Mutant(
        "central_velocity",
        "velocity.py",
        "V[1:-1] *= 0.5 * fps",
        "V[1:-1] *= fps",
        "central differences without the 1/2",
    ),
    Mutant(
        "clamp_swapped",
        "stylize.py",
        'if self.keep == "past":\n            return np.minimum(beta, 0.0, out=beta)',
        'if self.keep == "past":\n            return np.maximum(beta, 0.0, out=beta)',
        "the past clamp keeps the future",
    ),
    Mutant(
        "stepped_frames",
        "stylize.py",
        "kept = offset + every * np.floor_divide(f - offset, every)",
        "kept = offset + every * np.floor_divide(f - offset + 1, every)",
        "stepped timing holds the next kept frame",
    ),
    Mutant(
        "worley_max",
        "noise.py",
        "np.minimum(best, d2, out=best)",
        "np.maximum(best, d2, out=best)",
        "Worley F1 takes the farthest feature point",
    ),
    Mutant(
        "phantom_frame",
        "trajectory.py",
        "return np.asarray((1.0 + a) * X[e] - a * X[inner], dtype=np.float64)",
        "return np.asarray(X[e], dtype=np.float64)",
        "Eq. (6)'s phantom frames repeat the end frame instead of extrapolating",
    ),
    Mutant(
        "ribbon_blend",
        "ribbon.py",
        "np.multiply(x, -il[:, None], out=w0)\n            w0 += 1.0",
        "np.multiply(x, il[:, None], out=w0)",
        "ribbon weights: the head/tail blend reversed along the bone",
    ),
    Mutant(
        "ribbon_forward_end",
        "ribbon.py",
        "out[-1] = P[-1] - P[-2]",
        "out[-1] = 0.0",
        "ribbon joint velocity zero at the last frame",
    ),
    Mutant(
        "camera_inverse",
        "camera.py",
        "np.linalg.inv(",
        "np.transpose(",
        "camera space by the transpose of the camera matrix (ignores its translation)",
    ),
]


#: The unmutated package, run first: the tests must pass on it.
BASELINE = Mutant("baseline", "__init__.py", "", "", "no change")


def _run_one(m: Mutant, tests: list[str]) -> tuple[bool, str]:
    src = REPO / "smear" / m.file
    text = src.read_text()
    if m is not BASELINE and text.count(m.old) != 1:
        raise SystemExit(f"mutant {m.name}: the text to replace occurs {text.count(m.old)} times")
    with tempfile.TemporaryDirectory() as tmp:
        shutil.copytree(REPO / "smear", Path(tmp) / "smear")
        if m is not BASELINE:
            (Path(tmp) / "smear" / m.file).write_text(text.replace(m.old, m.new))
        env = {**os.environ, "PYTHONPATH": tmp + os.pathsep + os.environ.get("PYTHONPATH", "")}
        env["SMEAR_ASSETS"] = str(Path(tmp) / "no-assets")  # tests that need them skip
        cmd = [sys.executable, "-m", "pytest", "-q", "-x", "-p", "no:cacheprovider"]
        cmd += [str(REPO / t) for t in tests]
        # run from the temporary folder: `python -m` puts the current folder first on
        # sys.path, so the mutated smear/ shadows the repository's
        done = subprocess.run(cmd, cwd=tmp, env=env, capture_output=True, text=True)
    failed = [f.split("/tests/")[-1] for f in re.findall(r"^FAILED (\S+)", done.stdout, re.M)]
    if done.returncode == 0:
        return False, ""
    return True, failed[0] if failed else f"pytest exit {done.returncode}"


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("names", nargs="*", help="mutants to run (default: all)")
    ap.add_argument("--list", action="store_true", help="list the mutants and exit")
    args = ap.parse_args(argv)
    chosen = [m for m in MUTANTS if not args.names or m.name in args.names]
    if args.list:
        for m in MUTANTS:
            print(f"{m.name:<20} smear/{m.file:<14} {m.what}")
        return 0
    unknown = set(args.names) - {m.name for m in MUTANTS}
    if unknown:
        raise SystemExit(f"unknown mutants: {', '.join(sorted(unknown))}")
    broken, by = _run_one(BASELINE, TESTS)
    if broken:
        print(f"the tests fail without any mutant ({by}): fix them first")
        return 2
    survived = 0
    for m in chosen:
        killed, by = _run_one(m, TESTS)
        survived += not killed
        print(f"{m.name:<20} {'killed by ' + by if killed else 'SURVIVED'}", flush=True)
    print(f"{len(chosen) - survived}/{len(chosen)} mutants killed")
    return 1 if survived else 0


if __name__ == "__main__":
    sys.exit(main())
