#!/usr/bin/env bash
# What CI runs after setup, fastest first: fmt, the layering rule, clippy (native and wasm32),
# tests, the wasm check, the web build and its browser test.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
step() { echo; echo "==> $*"; }

step "cargo fmt --check"
cargo fmt --all -- --check
step "fpl-core must not depend on GUI crates"
scripts/check_core_deps.sh
step "fpl-core's top-level modules form a DAG (no import cycle)"
python3 scripts/check_core_dag.py
step "clippy (native, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings
step "clippy (wasm32: fpl-web and the fpl-app parts it shares, -D warnings)"
cargo clippy -p fpl-web --target wasm32-unknown-unknown -- -D warnings
step "tests"
cargo test --workspace
step "fpl-core and fpl-web for wasm32-unknown-unknown (default features off)"
cargo check -p fpl-core --no-default-features --target wasm32-unknown-unknown
cargo check -p fpl-web --target wasm32-unknown-unknown
step "web build and browser test (headless Chromium)"
scripts/test_web.sh
echo; echo "check: all passed"
