#!/usr/bin/env bash
# Vendor jsPsych for the browser experiments (`smear stimuli ... --experiment`, issue 14).
#
#   bash scripts/fetch_jspsych.sh          fetch the pinned packages (skips when up to date)
#   bash scripts/fetch_jspsych.sh --force  fetch again
#
# Downloads the pinned npm packages with `npm pack` (npm checks each tarball against the
# registry's integrity hash; this script checks it again against the sha512 pinned below,
# so a re-published version is refused), and copies the browser builds that
# harness/workflows/experiment.py needs into harness/web/vendor/ (git-ignored), with
# VERSIONS.json naming each package, its version, license (MIT for all) and integrity.
set -euo pipefail
cd "$(dirname "$0")/.."
DEST=harness/web/vendor
FORCE=${1:-}

# package@version  sha512 integrity (from `npm view PKG@VERSION dist.integrity`)
PINS=(
  "jspsych@8.3.0 sha512-UrwSVG14v8oRX6WFQ1L6uuGT0G7KgRDSH48iKIVIQI+yMRGAlvg+tEUNFKe/1xZxgk3kZiZ5xP0AnpPqPj1zkg=="
  "@jspsych/plugin-html-keyboard-response@2.2.0 sha512-xuNbZH4QNuERMIg2+tHZ0KDpn/TZFXjmUa23zSl2iEmNGp1DNMhOZGlzR4lyavcFeq5qudpr3ZS4AlrlMS0Gdg=="
)

stamp=$(printf '%s\n' "${PINS[@]}" | sha256sum | cut -c1-16)
if [ "$FORCE" != --force ] && [ -f "$DEST/VERSIONS.json" ] && grep -q "\"pins\": \"$stamp\"" "$DEST/VERSIONS.json"; then
  echo "fetch_jspsych: $DEST is up to date"
  exit 0
fi
if ! command -v npm >/dev/null 2>&1; then
  echo "fetch_jspsych: npm not found (apt-get install npm, or install Node.js)" >&2
  exit 1
fi

work=$(mktemp -d)
trap 'rm -rf "$work"' EXIT
stage="$work/vendor"
mkdir -p "$stage"
entries=()
for pin in "${PINS[@]}"; do
  spec=${pin% *}
  want=${pin#* }
  tgz=$(cd "$work" && npm pack --silent "$spec" | tail -n 1)
  got="sha512-$(openssl dgst -sha512 -binary "$work/$tgz" | base64 -w0)"
  if [ "$got" != "$want" ]; then
    echo "fetch_jspsych: $spec: integrity $got, pinned $want" >&2
    exit 1
  fi
  name=${spec%@*}
  short=${name#@jspsych/}
  mkdir -p "$work/$short"
  tar xzf "$work/$tgz" -C "$work/$short"
  pkg="$work/$short/package"
  if [ "$short" = jspsych ]; then
    cp "$pkg/dist/index.browser.min.js" "$stage/jspsych.js"
    cp "$pkg/css/jspsych.css" "$stage/jspsych.css"
  else
    cp "$pkg/dist/index.browser.min.js" "$stage/$short.js"
  fi
  license=$(sed -n 's/^ *"license": *"\([^"]*\)".*/\1/p' "$pkg/package.json" | head -n 1)
  entries+=("    \"$name\": {\"version\": \"${spec##*@}\", \"license\": \"$license\", \"integrity\": \"$want\"}")
done
{
  echo "{"
  echo "  \"pins\": \"$stamp\","
  echo "  \"packages\": {"
  (IFS=$'\n'; echo "${entries[*]}" | sed '$!s/$/,/')
  echo "  }"
  echo "}"
} >"$stage/VERSIONS.json"
rm -rf "$DEST"
mkdir -p "$(dirname "$DEST")"
mv "$stage" "$DEST"
echo "fetch_jspsych: vendored $(ls "$DEST" | tr '\n' ' ')into $DEST"
