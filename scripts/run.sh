#!/usr/bin/env bash
# One-command set-up and run on a fresh Debian/Ubuntu machine with Python 3.11+.
#
#   bash scripts/run.sh demo    install, then run the main job (smear demo) on the built-ins
#   bash scripts/run.sh test    install, then run ruff, mypy, the tests and the render regression
#
# Creates (or reuses) the virtual environment .venv in the repository; installs libLLVM 19
# with apt-get when possible (Mitsuba's llvm_ad_rgb variant needs libLLVM >= 17).
set -euo pipefail
cd "$(dirname "$0")/.."
mode="${1:-demo}"
shift || true

PY="${PYTHON:-python3}"

have_root_apt() { command -v apt-get >/dev/null 2>&1 && [ "$(id -u)" = 0 ]; }

apt_install() {
  have_root_apt || return 1
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null 2>&1 && return 0
  apt-get update -qq >/dev/null 2>&1 || true
  DEBIAN_FRONTEND=noninteractive apt-get install -y -qq "$@" >/dev/null 2>&1
}

# libLLVM >= 17 for Mitsuba's LLVM backend; the project falls back to scalar_rgb without it.
if ! ls /usr/lib/*/libLLVM*.so* 2>/dev/null | grep -Eq 'libLLVM(-|\.so\.)(1[7-9]|[2-9][0-9])'; then
  apt_install libllvm19 || echo "note: could not install libllvm19; rendering will fall back to scalar_rgb" >&2
fi

if ! "$PY" -c 'import sys; sys.exit(sys.version_info < (3, 11))'; then
  echo "error: Python 3.11 or newer is needed ($PY is $("$PY" --version 2>&1))" >&2
  exit 1
fi
if [ ! -x .venv/bin/python ]; then
  if ! "$PY" -m venv .venv 2>/dev/null; then
    rm -rf .venv
    ver=$("$PY" -c 'import sys; print(f"{sys.version_info[0]}.{sys.version_info[1]}")')
    apt_install "python${ver}-venv" || apt_install python3-venv || true
    "$PY" -m venv .venv
  fi
fi
.venv/bin/python -m pip install -q --upgrade pip >/dev/null
.venv/bin/python -m pip install -q -e '.[test]'
# jsPsych for the browser experiment (smear stimuli --experiment), from the npm registry
command -v npm >/dev/null 2>&1 || apt_install npm || true
bash scripts/fetch_jspsych.sh || echo "note: could not vendor jsPsych (needs npm); the browser experiment and its tests are skipped" >&2

case "$mode" in
  demo)
    exec .venv/bin/smear demo "$@"
    ;;
  test)
    # headless Chromium drives the experiment page in the tests (skipped without it)
    command -v chromium >/dev/null 2>&1 || apt_install chromium || echo "note: no chromium; the headless experiment tests are skipped" >&2
    .venv/bin/ruff check .
    .venv/bin/ruff format --check .
    .venv/bin/mypy
    report=$(mktemp)
    set +e
    .venv/bin/python -m pytest -q -m "slow or not slow" --junitxml="$report" "$@"
    status=$?
    set -e
    # Exit non-zero when tests failed, and also when none ran (all skipped or none found).
    ran=$(.venv/bin/python - "$report" <<'PY'
import sys, xml.etree.ElementTree as ET
try:
    root = ET.parse(sys.argv[1]).getroot()
except (OSError, ET.ParseError):
    print(0); sys.exit()
suites = [root] if root.tag == "testsuite" else list(root.iter("testsuite"))
print(sum(int(s.get("tests", 0)) - int(s.get("skipped", 0)) for s in suites))
PY
)
    rm -f "$report"
    if [ "$status" -ne 0 ]; then exit "$status"; fi
    if [ "${ran:-0}" -le 0 ]; then echo "error: no test ran" >&2; exit 1; fi
    # The nightly CPU render regression against its goldens (exit 1 on any regression).
    regress_out=$(mktemp -d)
    .venv/bin/smear regress --out "$regress_out"
    rm -rf "$regress_out"
    ;;
  *)
    echo "usage: bash scripts/run.sh demo|test [args]" >&2
    exit 2
    ;;
esac
