#!/usr/bin/env bash
# The browser test of the web build: builds it (scripts/build_web.sh: the wasm, the page and the
# example bundle), then drives headless Debian Chromium through wasm/tests/browser_test.mjs
# (playwright-core). Screenshots: $CARGO_TARGET_DIR/web-screenshots/web_*.png (the git tree is never
# written; screenshots/web_*.png are copies for the README). Timings: $CARGO_TARGET_DIR/web-dist/report.json.
# A missing target, tool or browser is a failure with its message, never a skip.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
die() { echo "test_web: ERROR: $*" >&2; exit 1; }

TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
[[ -x /usr/bin/chromium ]] || die "/usr/bin/chromium is missing (scripts/setup.sh installs the Debian package chromium)"
[[ -d node_modules/playwright-core ]] || die "node_modules/playwright-core is missing (scripts/setup.sh runs npm ci)"
command -v node >/dev/null || die "node is missing"
scripts/build_web.sh
mkdir -p "$TARGET_DIR/web-screenshots"
FPL_SCREENSHOTS="$TARGET_DIR/web-screenshots" \
FPL_WEB_DIST="$TARGET_DIR/web-dist" \
FPL_BIN="$TARGET_DIR/debug/fpl" \
FPL_WEB_EXAMPLE="$TARGET_DIR/web-example/bimodal-square-example" \
FPL_WEB_REPORT="$TARGET_DIR/web-dist/report.json" \
  node wasm/tests/browser_test.mjs
FPL_SCREENSHOTS="$TARGET_DIR/web-screenshots" \
FPL_WEB_DIST="$TARGET_DIR/web-dist" \
FPL_BIN="$TARGET_DIR/debug/fpl" \
  node wasm/tests/serve_test.mjs
# An imported LeRobot dataset with camera video (tests/fixtures/write_datasets.py, the Python
# environment scripts/setup.sh makes), labelled in two browsers with the frames from the server.
FIXTURES="$TARGET_DIR/web-fixtures"
rm -rf "$FIXTURES"
"${FPL_CACHE_DIR:-.cache}/py/bin/python" tests/fixtures/write_datasets.py "$FIXTURES" >"$FIXTURES.log" 2>&1 \
  || { cat "$FIXTURES.log" >&2; die "tests/fixtures/write_datasets.py failed (scripts/setup.sh makes its Python environment)"; }
FPL_SCREENSHOTS="$TARGET_DIR/web-screenshots" \
FPL_WEB_DIST="$TARGET_DIR/web-dist" \
FPL_BIN="$TARGET_DIR/debug/fpl" \
FPL_DATASET_FIXTURES="$FIXTURES" \
  node wasm/tests/serve_frames_test.mjs
