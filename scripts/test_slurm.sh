#!/usr/bin/env bash
# The experiment grid on a real Slurm: installs Debian's Slurm and munge (scripts/setup.sh
# --slurm), starts munged, slurmctld and slurmd for one node on 127.0.0.1 in a temporary folder
# (nothing under /etc is touched), submits deploy/slurm/experiment.sbatch as a job array for a
# tiny experiment (1 task, 2 seeds, 2 methods, few steps), waits for the array and its merge job,
# and compares the merged results.csv byte for byte with the single-process `fpl experiment`.
# The daemons are stopped at the end, however it ends. If a daemon cannot start here, it says so
# and why, and runs the same sbatch script as separate local processes instead.
# FPL: the fpl binary (default: the dev build of scripts/check.sh's tests); FPL_SLURM_TIMEOUT:
# seconds the whole test may take (default 600).
set -euo pipefail
cd "$(dirname "$0")/.."
ROOT=$PWD
source scripts/env.sh
TARGET_DIR=${CARGO_TARGET_DIR:-$ROOT/target}
FPL=${FPL:-$TARGET_DIR/debug/fpl}
# Below check.sh's `timeout 600`, so that a stuck run prints its queue and logs before it is killed.
LIMIT=${FPL_SLURM_TIMEOUT:-540}
SHARDS=3
[[ -x "$FPL" ]] || { echo "test_slurm: no fpl binary at $FPL (build it first: cargo build -p fpl-app --bin fpl)" >&2; exit 1; }
say() { echo "test_slurm: $*"; }
deadline=$((SECONDS + LIMIT))
over() { ((SECONDS > deadline)); }

why=""
slurm_installed=1
scripts/setup.sh --slurm || { slurm_installed=0; why="scripts/setup.sh --slurm could not install Slurm and munge (see above)"; }

mkdir -p "$TARGET_DIR"
W=$(mktemp -d "$TARGET_DIR/slurm-test.XXXXXX")
chmod 700 "$W"
PIDS=()
job=""
cleanup() {
  local p t
  for p in "${PIDS[@]}"; do kill "$p" 2>/dev/null || true; done
  # Jobs first (their shards would go on writing into $W), then the daemons.
  if [[ -n "$job" ]] && command -v scancel >/dev/null; then
    # Every job of this user on the test's own cluster ($SLURM_CONF): the array and its merge job.
    scancel -u "$(id -un)" 2>/dev/null || true
    t=$((SECONDS + 30))
    while squeue -h 2>/dev/null | grep -q . && ((SECONDS < t)); do sleep 1; done
  fi
  for p in "$W"/*.pid; do [[ -f "$p" ]] && kill "$(cat "$p")" 2>/dev/null || true; done
  sleep 1
  rm -rf "$W"
}
trap cleanup EXIT

SETTINGS=(--task bimodal-square --seeds 2 --methods bc,fpl --demos 12 --pairs 10 --rollouts 2
  --eval-episodes 2 --policy-steps 40 --reward-epochs 2)

say "the single-process run (the reference)"
"$FPL" experiment "${SETTINGS[@]}" --out "$W/single" >"$W/single.log" 2>&1 \
  || { cat "$W/single.log"; exit 1; }

# --- the daemons --------------------------------------------------------------------------------
free_port() { python3 -c 'import socket; s=socket.socket(); s.bind(("127.0.0.1", 0)); print(s.getsockname()[1])'; }
start_slurm() {
  ((slurm_installed)) || return 1
  local node; node=$(hostname -s)
  mkdir -p "$W/munge" "$W/state" "$W/spool"
  chmod 700 "$W/munge"
  dd if=/dev/urandom of="$W/munge/munge.key" bs=1024 count=1 status=none
  chmod 400 "$W/munge/munge.key"
  if ! munged --force --key-file="$W/munge/munge.key" --socket="$W/munge/munge.socket" \
      --pid-file="$W/munge.pid" --log-file="$W/munge/munged.log" --seed-file="$W/munge/seed" 2>"$W/munged.err"; then
    why="munged did not start: $(tail -n 3 "$W/munged.err" "$W/munge/munged.log" 2>/dev/null | tr '\n' ' ')"
    return 1
  fi
  local cpus mem
  cpus=$((SHARDS * 2))
  mem=$(awk '/MemTotal/ {print int($2 / 1024 / 2)}' /proc/meminfo)
  cat >"$W/slurm.conf" <<CONF
ClusterName=fpltest
SlurmctldHost=$node(127.0.0.1)
SlurmctldPort=$(free_port)
SlurmdPort=$(free_port)
AuthType=auth/munge
CredType=cred/munge
AuthInfo=socket=$W/munge/munge.socket
SlurmUser=$(id -un)
SlurmdUser=root
StateSaveLocation=$W/state
SlurmdSpoolDir=$W/spool
SlurmctldPidFile=$W/slurmctld.pid
SlurmdPidFile=$W/slurmd.pid
SlurmctldLogFile=$W/slurmctld.log
SlurmdLogFile=$W/slurmd.log
ProctrackType=proctrack/linuxproc
TaskPlugin=task/none
SelectType=select/cons_tres
SelectTypeParameters=CR_Core_Memory
SchedulerType=sched/backfill
JobAcctGatherType=jobacct_gather/none
AccountingStorageType=accounting_storage/none
MpiDefault=none
ReturnToService=2
# The node advertises two CPUs per shard so the array runs at once, as on a cluster.
SlurmdParameters=config_overrides
NodeName=$node NodeAddr=127.0.0.1 CPUs=$cpus RealMemory=$mem State=UNKNOWN
PartitionName=fpl Nodes=$node Default=YES MaxTime=INFINITE State=UP
CONF
  export SLURM_CONF="$W/slurm.conf"
  if ! slurmctld -f "$SLURM_CONF" 2>"$W/slurmctld.err"; then
    why="slurmctld did not start: $(tail -n 5 "$W/slurmctld.err" "$W/slurmctld.log" 2>/dev/null | tr '\n' ' ')"
    return 1
  fi
  if ! slurmd -f "$SLURM_CONF" -N "$node" 2>"$W/slurmd.err"; then
    why="slurmd did not start: $(tail -n 5 "$W/slurmd.err" "$W/slurmd.log" 2>/dev/null | tr '\n' ' ')"
    return 1
  fi
  local t=$((SECONDS + 60))
  until sinfo -h -N -o '%T' 2>/dev/null | grep -qE '^idle'; do
    if ((SECONDS > t)); then
      why="the node did not become idle in 60 s: $(sinfo -h -N -o '%T %E' 2>&1 | head -n 2) $(tail -n 5 "$W/slurmd.log" "$W/slurmctld.log" 2>/dev/null | tr '\n' ' ')"
      return 1
    fi
    sleep 1
  done
}

OUT="$W/sharded"
"$FPL" experiment plan "${SETTINGS[@]}" --out "$OUT" >/dev/null
if start_slurm; then
  say "Slurm $(sinfo -V | cut -d' ' -f2) up on 127.0.0.1 (node $(hostname -s)); submitting a $SHARDS-task array"
  job=$(cd "$W" && FPL="$FPL" sbatch --parsable --array=0-$((SHARDS - 1)) "$ROOT/deploy/slurm/experiment.sbatch" "$OUT" "$SHARDS")
  say "job array $job submitted"
  # The array, then the merge job the first task submitted.
  # Done: the merge wrote the table and the queue is empty (a failing squeue is not "empty").
  until [[ -f "$OUT/table.md" ]] && queue=$(squeue -h -o '%i') && [[ -z "$queue" ]]; do
    if over; then
      squeue; tail -n 20 "$W"/fpl-experiment-*.out "$W/slurmctld.log" || true
      say "FAILED: the jobs did not finish within ${LIMIT} s"; exit 1
    fi
    sleep 2
  done
  mode="Slurm job array ($SHARDS tasks) and its dependent merge job"
  tail -n 3 "$W"/fpl-experiment-*-merge.out
else
  say "Slurm could not start on this machine: $why"
  say "running the same sbatch script as $SHARDS local processes instead"
  for k in $(seq 0 $((SHARDS - 1))); do
    SLURM_ARRAY_TASK_ID=$k FPL_NO_MERGE_JOB=1 FPL="$FPL" \
      bash deploy/slurm/experiment.sbatch "$OUT" "$SHARDS" >"$W/shard-$k.log" 2>&1 &
    PIDS+=($!)
  done
  for p in "${PIDS[@]}"; do wait "$p" || { cat "$W"/shard-*.log; say "FAILED: a shard failed"; exit 1; }; done
  PIDS=()
  "$FPL" experiment merge --out "$OUT" >/dev/null
  mode="$SHARDS local processes (no Slurm)"
fi

units=$(wc -l <"$OUT/units.jsonl")
[[ "$units" == 4 ]] || { say "FAILED: $units units computed, expected 4 (each once)"; exit 1; }
if cmp -s "$W/single/results.csv" "$OUT/results.csv"; then
  say "passed: results.csv of the $mode is byte-identical to the single process's ($(wc -l <"$OUT/results.csv") lines, $units units) in $SECONDS s"
else
  diff "$W/single/results.csv" "$OUT/results.csv" | head -n 20
  say "FAILED: the $mode gave another results.csv than the single process"; exit 1
fi
