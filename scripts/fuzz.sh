#!/usr/bin/env bash
# The reliability proof at full size (CI runs the same tests smaller, through scripts/test.sh):
# 100 000 mutated inputs per reader (episode files, the episode index, the preference store, reward
# and policy folders with their weights, the web bundle, robomimic and LeRobot imports, dataset.json), 200 SIGKILL rounds of the store, the full-disk test. Prints
# each target's line (cases, refused, panics, slowest input) for RELIABILITY.md.
#   scripts/fuzz.sh              everything
#   FPL_FUZZ_CASES=20000 scripts/fuzz.sh   fewer cases
set -euo pipefail
cd "$(dirname "$0")/.."
export CARGO_TARGET_DIR="${CARGO_TARGET_DIR:-$HOME/.cache/fpl-target}"
scripts/setup.sh >/dev/null
source scripts/env.sh
export FPL_FUZZ_CASES="${FPL_FUZZ_CASES:-100000}"
export FPL_CRASH_ROUNDS="${FPL_CRASH_ROUNDS:-200}"
export RUST_BACKTRACE=0
echo "fuzz: $FPL_FUZZ_CASES cases per target, $FPL_CRASH_ROUNDS kill rounds ($(nproc) cores, $(date -u +%FT%TZ))"
run() { cargo test -q "$@" -- --nocapture --test-threads 1 2>&1 | grep -oE 'fuzz [a-z-]+: .*|[0-9]+ rounds.*|test result.*|panicked.*|FAILED.*' ; }
run -p fpl-tests --test fuzz_readers
run -p fpl-app --test fuzz_bundle
run -p fpl-app --test fuzz_imports
run -p fpl-tests --test store_crash
