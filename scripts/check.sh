#!/usr/bin/env bash
# What CI runs after setup, fastest first: fmt, the layering rules, then the native tests and the
# web build, each compiled by clippy-driver with -D warnings (`lint_while_building` in env.sh): the
# clippy of every native target and of fpl-web on wasm32 happen inside those two builds, so the
# dependency tree is compiled once per target instead of once more in check mode.
# FPL_TIMINGS=1 adds cargo's --timings (HTML reports in $CARGO_TARGET_DIR/cargo-timings/).
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
start=$SECONDS
step() { echo; echo "==> [$(( (SECONDS - start) / 60 )) min] $*"; }
timings=(); [[ "${FPL_TIMINGS:-0}" == 1 ]] && timings=(--timings)

step "cargo fmt --check"
cargo fmt --all -- --check
step "fpl-core must not depend on GUI crates"
scripts/check_core_deps.sh
step "fpl-core's top-level modules form a DAG (no import cycle)"
python3 scripts/check_core_dag.py
step "the workbench's GUI code imports nothing from the CLI"
python3 scripts/check_app_layers.py
lint_while_building
step "tests (native), compiled with clippy -D warnings on every target"
cargo test "${timings[@]}" --workspace
step "the experiment on a one-node Slurm (scripts/test_slurm.sh; 10 min limit)"
timeout 600 scripts/test_slurm.sh
step "web build (wasm32: clippy -D warnings on fpl-web as it compiles) and browser test (headless Chromium)"
FPL_CARGO_ARGS="${timings[*]}" scripts/test_web.sh
echo; echo "check: all passed in $(( (SECONDS - start) / 60 )) min $(( (SECONDS - start) % 60 )) s"
