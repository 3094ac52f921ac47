#!/usr/bin/env bash
# The README's run command: setup if needed, build the release binary, open the workbench.
# Extra arguments go to `fpl` (e.g. scripts/run.sh version).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
cargo build --release -p fpl-app --bin fpl
target_dir=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
exec "$target_dir/release/fpl" "$@"
