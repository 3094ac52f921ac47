#!/usr/bin/env bash
# What CI runs after setup, fastest first: fmt, the layering rule, clippy, tests, the wasm check.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
step() { echo; echo "==> $*"; }

step "cargo fmt --check"
cargo fmt --all -- --check
step "fpl-core must not depend on GUI crates"
scripts/check_core_deps.sh
step "clippy (native, -D warnings)"
cargo clippy --workspace --all-targets -- -D warnings
step "tests"
cargo test --workspace
step "fpl-core and fpl-web for wasm32-unknown-unknown (default features off)"
cargo check -p fpl-core --no-default-features --target wasm32-unknown-unknown
cargo check -p fpl-web --target wasm32-unknown-unknown
echo; echo "check: all passed"
