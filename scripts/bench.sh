#!/usr/bin/env bash
# Runs the benchmarks in one go and writes BENCHMARKS.md (machine, command, date, medians,
# spreads, and ratios to anchors measured in the same run).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh >/dev/null
source scripts/env.sh
cargo build --release -q -p fpl-app --bin fpl
target_dir=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
FPL="$target_dir/release/fpl"
out=BENCHMARKS.md
{
  echo "# Benchmarks"
  echo
  echo "Written by \`scripts/bench.sh\` on $(date -u +%Y-%m-%d) — $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(free -g | awk '/Mem:/{print $2}') GiB, $(uname -sr); release build."
  echo "Every ratio compares two figures measured in the same run on the same machine."
  echo
  echo "Command: \`fpl bench sim --task bimodal-square --steps 4000 --demos 200 --repeats 5\`"
  echo
  "$FPL" bench sim --task bimodal-square --steps 4000 --demos 200 --repeats 5
  echo
  echo "Command: \`fpl bench sim --task object-rearrangement --steps 4000 --demos 300 --repeats 5\`"
  echo
  "$FPL" bench sim --task object-rearrangement --steps 4000 --demos 300 --repeats 5
  echo
  echo "Command: \`fpl bench reward --epochs 20\`"
  echo
  "$FPL" bench reward --epochs 20
  echo
  echo "Command: \`fpl bench policy --steps 500 --episodes 10\` (2 threads), then the same with \`RAYON_NUM_THREADS=1 --steps 100\` for one core"
  echo
  "$FPL" bench policy --steps 500 --episodes 10
  echo
  RAYON_NUM_THREADS=1 "$FPL" bench policy --steps 100 --episodes 5 | sed 's/^### Policy/### Policy, one thread/'
  echo
  echo "Command: \`fpl bench gui --frames 600 --episodes 300\`"
  echo
  echo '```'
  "$FPL" bench gui --frames 600 --episodes 300
  echo '```'
  echo
  echo "The env figure is \`Task::step\` (gripper interpolation over 25 substeps, grasp logic, events,"
  echo "observation) on the task's model; the bare figure is 25 \`mj_step\` calls per control step on"
  echo "the same compiled model after the same reset, without any of our code. Goal: env/bare >= 0.9."
} >"$out.tmp"
mv "$out.tmp" "$out"
cat "$out"
