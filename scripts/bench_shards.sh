#!/usr/bin/env bash
# The experiment as 1, 2 and 4 local shard processes (`fpl experiment run-unit --shard K/N`), each
# with its share of the cores as numeric threads (RAYON_NUM_THREADS = cores / N, at least 1), as a
# cluster job's --cpus-per-task gives it: wall time, job-seconds (summed unit wall seconds) and
# CPU-seconds per shard count, the merged results.csv compared across counts, and the per-unit
# cost table (CPU seconds, peak memory) of the one-process run, where each unit had the process
# to itself. Usage: scripts/bench_shards.sh [FOLDER]; FPL_BENCH_SHARDS (default "1 2 4") and
# FPL_BENCH_SETTINGS (default below: both tasks, 3 seeds, every method, 1000 policy steps, 20
# evaluation episodes, 50 Filtered BC rollouts) change the run.
set -euo pipefail
cd "$(dirname "$0")/.."
source scripts/env.sh
# The dev build (fpl-core and the numeric crates are at opt-level 3 in it, as in release).
TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
FPL=${FPL:-$TARGET_DIR/debug/fpl}
[[ -x "$FPL" ]] || cargo build -p fpl-app --bin fpl
ROOT=${1:-$TARGET_DIR/bench-shards}
read -r -a SETTINGS <<<"${FPL_BENCH_SETTINGS:---task all --seeds 3 --policy-steps 1000 --eval-episodes 20 --rollouts 50}"
CORES=$(nproc)
mkdir -p "$ROOT"
echo "bench_shards: $FPL, settings: ${SETTINGS[*]}, $CORES cores, into $ROOT"
for n in ${FPL_BENCH_SHARDS:-1 2 4}; do
  out="$ROOT/shards-$n"
  rm -rf "$out"
  "$FPL" experiment plan "${SETTINGS[@]}" --out "$out" >/dev/null
  threads=$((CORES / n)); ((threads >= 1)) || threads=1
  start=$(date +%s.%N)
  pids=()
  for k in $(seq 0 $((n - 1))); do
    RAYON_NUM_THREADS=$threads "$FPL" experiment run-unit --out "$out" --shard "$k/$n" >"$out.shard-$k.log" 2>&1 &
    pids+=($!)
  done
  for p in "${pids[@]}"; do wait "$p" || { tail "$out".shard-*.log; exit 1; }; done
  end=$(date +%s.%N)
  "$FPL" experiment merge --out "$out" >/dev/null
  echo "$start $end $threads" >"$out.time"
  echo "bench_shards: $n shard(s) done in $(python3 -c "print(f'{$end - $start:.0f}')") s"
done

python3 - "$ROOT" ${FPL_BENCH_SHARDS:-1 2 4} <<'PY'
import json, sys, collections, filecmp, os
root, counts = sys.argv[1], sys.argv[2:]
def units(n):
    return [json.loads(l) for l in open(f"{root}/shards-{n}/units.jsonl")]
base = None
print("\n| shard processes | numeric threads each | wall s | job-seconds | CPU-seconds | results.csv |")
print("|---|---|---|---|---|---|")
for n in counts:
    start, end, threads = open(f"{root}/shards-{n}.time").read().split()
    u = units(n)
    same = "reference" if base is None else ("identical" if filecmp.cmp(f"{root}/shards-{base}/results.csv", f"{root}/shards-{n}/results.csv", shallow=False) else "DIFFERENT")
    base = base or n
    cpu = sum(x["cpu_seconds"] or 0 for x in u)
    print(f"| {n} | {threads} | {float(end) - float(start):.0f} | {sum(x['wall_seconds'] for x in u):.0f} | {cpu:.0f} | {same} |")
# Per unit kind, from the first count's run (one unit at a time per process).
n = counts[0]
stages = collections.defaultdict(list)
for l in open(f"{root}/shards-{n}/stages.jsonl"):
    s = json.loads(l)
    stages[s["stage"].split("/")[-1] if "/policies/" not in s["stage"] else "bc policy"].append(s["seconds"])
kinds = collections.defaultdict(list)
for x in units(n):
    task, _, method = x["unit"].split("/")
    kinds[(task, method)].append(x)
print(f"\nPer unit ({n} shard process(es); a unit's numbers include the shared stages it built first)\n")
print("| task | method | units | wall s (mean) | CPU s (mean) | CPU s (max) | peak RSS MiB (max) |")
print("|---|---|---|---|---|---|---|")
for (task, method), xs in kinds.items():
    w = sum(x["wall_seconds"] for x in xs) / len(xs)
    c = [x["cpu_seconds"] for x in xs if x["cpu_seconds"] is not None]
    m = [x["peak_rss_mib"] for x in xs if x["peak_rss_mib"] is not None]
    print(f"| {task} | {method} | {len(xs)} | {w:.0f} | {sum(c)/max(len(c),1):.0f} | {max(c, default=0):.0f} | {max(m, default=0):.0f} |")
print("\nShared stages (seconds to build, mean over seeds and tasks)\n")
print("| stage | built | seconds (mean) |")
print("|---|---|---|")
for k, v in stages.items():
    print(f"| {k} | {len(v)} | {sum(v)/len(v):.0f} |")
PY
