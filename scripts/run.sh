#!/usr/bin/env bash
# The README's run command: setup if needed, build the workbench, open it. Extra arguments go to
# `fpl` (e.g. scripts/run.sh version).
# It builds the dev profile, the one scripts/test.sh builds, so after the tests nothing is compiled
# again, and a first build compiles the dependencies without optimisation (the numeric crates and
# fpl-core at opt-level 3, the UI crates at 2: Cargo.toml): about 7 minutes on 2 cores instead of
# 31 for a release build. FPL_RELEASE=1 builds and runs the release binary instead.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh
source scripts/env.sh
target_dir=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
profile=(); dir=debug
[[ "${FPL_RELEASE:-0}" == 1 ]] && profile=(--release) && dir=release
if [[ ! -x "$target_dir/$dir/fpl" ]]; then
  if [[ $dir == release ]]; then guess="about 31 minutes"; else guess="about 7 minutes"; fi
  echo "run: first build of the workbench into $target_dir/$dir ($guess on 2 cores; later runs start at once)"
fi
start=$SECONDS
cargo build "${profile[@]}" -p fpl-app --bin fpl
(( SECONDS - start > 20 )) && echo "run: built in $(( (SECONDS - start) / 60 )) min $(( (SECONDS - start) % 60 )) s"
exec "$target_dir/$dir/fpl" "$@"
