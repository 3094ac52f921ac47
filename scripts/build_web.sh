#!/usr/bin/env bash
# Builds the web workbench (wasm/) into $CARGO_TARGET_DIR/web-dist/ (default target/web-dist/): fpl_web.js,
# fpl_web_bg.wasm, index.html, and example.fplweb, the bundle of a small generated Bimodal Square
# project (8 demos, 12 oracle-labelled pairs, a small reward model) that the page opens with
# "Open the example project". Serve the folder with any static server, e.g.
#   python3 -m http.server --bind 127.0.0.1 8080 --directory target/web-dist
# Fails with a message (never skips) if the wasm32 target or wasm-bindgen-cli is missing.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
die() { echo "build_web: ERROR: $*" >&2; exit 1; }
say() { echo "build_web: $*"; }

TARGET_DIR=${CARGO_TARGET_DIR:-target}
OUT="$TARGET_DIR/web-dist" # not $TARGET_DIR/web: cargo keeps the web profile's host artifacts there
EXAMPLE="$TARGET_DIR/web-example/bimodal-square-example"

rustup target list --installed 2>/dev/null | grep -q '^wasm32-unknown-unknown$' \
  || die "the Rust target wasm32-unknown-unknown is not installed (scripts/setup.sh installs it: rustup target add wasm32-unknown-unknown)"
want=$(grep -A1 '^name = "wasm-bindgen"$' Cargo.lock | sed -n 's/^version = "\(.*\)"$/\1/p')
have=$(wasm-bindgen --version 2>/dev/null || true)
[[ "$have" == "wasm-bindgen $want" ]] \
  || die "wasm-bindgen-cli $want (the wasm-bindgen version in Cargo.lock) is needed, found '${have:-none}' (scripts/setup.sh installs it)"

# FPL_CARGO_ARGS: extra cargo arguments from scripts/check.sh (e.g. --timings).
read -r -a extra <<<"${FPL_CARGO_ARGS:-}"
say "cargo build -p fpl-web --target wasm32-unknown-unknown --profile web"
cargo build "${extra[@]}" -p fpl-web --target wasm32-unknown-unknown --profile web
rm -rf "$OUT" && mkdir -p "$OUT"
wasm-bindgen --target web --no-typescript --out-dir "$OUT" "$TARGET_DIR/wasm32-unknown-unknown/web/fpl_web.wasm"
cp wasm/index.html "$OUT/index.html"

# The example project: generated once (seeded), then bundled.
cargo build "${extra[@]}" -p fpl-app --bin fpl
FPL="$TARGET_DIR/debug/fpl"
if [[ ! -f "$EXAMPLE/episodes/index.json" || ! -d "$EXAMPLE/models" ]]; then
  say "generating the example project in $EXAMPLE"
  rm -rf "$EXAMPLE"
  "$FPL" demos --task bimodal-square --n 8 --seed 5 --project "$EXAMPLE" >/dev/null
  "$FPL" annotate --oracle --pairs 12 --seed 1 --project "$EXAMPLE" >/dev/null
  "$FPL" axes --project "$EXAMPLE" --confirm >/dev/null
  "$FPL" reward train --project "$EXAMPLE" --epochs 3 --stride 16 >/dev/null
fi
"$FPL" export-web --project "$EXAMPLE" --out "$OUT/example.fplweb"
wasm_bytes=$(stat -c %s "$OUT/fpl_web_bg.wasm")
say "built $OUT: fpl_web_bg.wasm $wasm_bytes bytes ($(awk "BEGIN{printf \"%.1f\", $wasm_bytes/1048576}") MiB), example.fplweb $(stat -c %s "$OUT/example.fplweb") bytes"
