#!/usr/bin/env bash
# Runs the benchmarks in one go and writes BENCHMARKS.md: machine, command, date, load, each
# figure's median and spread, and its ratio to an anchor measured in the same run:
#   simulator vs a bare mj_step loop (ours) and vs robosuite's NutAssemblySquare (Python);
#   reward-model and policy training vs PyTorch CPU on the same networks, batches and threads,
#   after checking both compute the same loss on the same batch (before and after one AdamW step);
#   policy chunk latency; text-encoder embeddings/s vs PyTorch on the same MiniLM files;
#   workbench frame times; peak memory (max RSS) of every command.
# Not run by CI (too heavy). The anchors' Python side (robosuite, MuJoCo, PyTorch CPU,
# transformers) is installed here, into .cache/bench-venv, on first use.
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh >/dev/null
source scripts/env.sh
ROOT=$PWD
VENV="$ROOT/.cache/bench-venv"
PY="$VENV/bin/python"
VENV_STAMP="$VENV/bench.ok"
VENV_VERSION=1
say() { echo "bench: $*" >&2; }

# --- the experiment's figures (section 5) ------------------------------------------------------
# experiment_vars DIR: exp_dir, exp_wall, exp_source from an experiment folder's wall_time.jsonl.
experiment_vars() {
  exp_dir=$1
  if [[ -n "$exp_dir" && ! -f "$exp_dir/wall_time.jsonl" ]]; then echo "bench: $exp_dir has no wall_time.jsonl (not an experiment folder)" >&2; exit 1; fi
  if [[ -n "$exp_dir" ]]; then
    # The wall time of a run from scratch: the sum over invocations (a resumed run continues one).
    exp_wall=$(python3 -c 'import json,sys; print(format(sum(json.loads(l)["wall_seconds"] for l in open(sys.argv[1])) / 60, ".1f"))' "$exp_dir/wall_time.jsonl")
    if [[ "$exp_dir" == "${work:-}/experiment" ]]; then exp_source="timed in this run"; else exp_source="reported from \`$exp_dir\`, an earlier run, not timed by this invocation"; fi
  else
    exp_wall="not run (see below)"
  fi
}
exp_row() { echo "| \`fpl experiment --task all --seeds 3\` wall time, min | $exp_wall | | | <= 30 |"; }
experiment_section() {
  if [[ -n "$exp_dir" ]]; then
    echo "Command: \`fpl experiment --task all --seeds 3 --jobs 2 --out DIR\`; $exp_source."
    echo "Invocations (\`DIR/wall_time.jsonl\`; a resumed run adds a line):"
    echo
    echo "| started (UTC) | wall, min | units computed / total | jobs |"
    echo "|---|---|---|---|"
    python3 - "$exp_dir/wall_time.jsonl" <<'EOF2'
import datetime, json, sys
for line in open(sys.argv[1]):
    d = json.loads(line)
    t = datetime.datetime.fromtimestamp(d["started_unix_ms"] / 1000, datetime.timezone.utc)
    print(f"| {t:%Y-%m-%d %H:%M} | {d['wall_seconds'] / 60:.1f} | {d['units_computed']} / {d['units_total']} | {d['jobs']} |")
EOF2
    echo
    sed -n '/^Time by phase/,$p' "$exp_dir/table.md"
  else
    echo "Not run by this invocation: it takes over an hour here. \`BENCH_EXPERIMENT=1 scripts/bench.sh\` times it;"
    echo "\`BENCH_EXPERIMENT_DIR=DIR scripts/bench.sh\` reports an earlier run's folder. RESULTS.md has the last full run."
  fi

}
# BENCH_EXPERIMENT_ONLY=DIR: rewrite only the experiment row and section of BENCHMARKS.md from an
# experiment folder (the rest of the file, and its machine line, stay as the last full run wrote them).
if [[ -n "${BENCH_EXPERIMENT_ONLY:-}" ]]; then
  experiment_vars "$BENCH_EXPERIMENT_ONLY"
  experiment_section >"BENCHMARKS.md.section"
  python3 - BENCHMARKS.md "BENCHMARKS.md.section" "$(exp_row)" <<'EOF3'
import re, sys
path, sec_path, row = sys.argv[1:]
text = open(path).read()
sec = open(sec_path).read()
text = re.sub(r"^\| `fpl experiment --task all --seeds 3` wall time.*$", lambda m: row, text, count=1, flags=re.M)
a = text.index("## Experiment wall time\n")
b = text.index("\n## ", a + 1)
text = text[:a] + "## Experiment wall time\n\n" + sec + text[b:]
open(path, "w").write(text)
EOF3
  rm -f "BENCHMARKS.md.section"
  exit 0
fi

# --- the anchors' Python environment ----------------------------------------------------------
# PyTorch: PyPI only has the CUDA build of torch for Linux x86_64 (the CPU-only wheels live on
# PyTorch's own index, which this machine cannot reach). Installed with --no-deps it does not
# import (libtorch_python.so links libtorch_cuda.so, which needs libcudart/libcublas/libcudnn),
# so it comes with its nvidia-* wheels (about 6 GB in the venv, once); it runs on the CPU here.
# mujoco 3.3.7: robosuite 1.5.2 breaks on newer bindings (joint-type enum comparisons).
if [[ ! -f "$VENV_STAMP" || "$(cat "$VENV_STAMP")" != "$VENV_VERSION" ]]; then
  say "installing the anchors' Python environment into $VENV (PyPI; several GB on first run)"
  python3 -m venv "$VENV"
  "$VENV/bin/pip" install -q --disable-pip-version-check \
    torch==2.15.0 numpy safetensors robosuite==1.5.2 mujoco==3.3.7 transformers==5.27.1 tokenizers
  echo "$VENV_VERSION" >"$VENV_STAMP"
fi
[[ "${BENCH_SETUP_ONLY:-0}" == 1 ]] && exit 0

# fig FILE PATTERN: the median column of the Markdown table row matching PATTERN.
fig() { grep -m1 -F "$2" "$1" | awk -F'|' '{gsub(/ /, "", $3); print $3}'; }
load() { cut -d' ' -f1-3 /proc/loadavg; }

if [[ -n "${BENCH_REPORT_ONLY:-}" ]]; then
  # Re-renders BENCHMARKS.md from the outputs kept by an earlier run (BENCH_KEEP=1).
  work=$BENCH_REPORT_ONLY
  loads=("$(cat "$work/loads.txt")")
  samples=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["samples"])' "$work/policy/expected.json")
else
# The encoder's second reference (candle-transformers' BertModel, a feature the default build leaves out).
say "encoder vs candle-transformers' BertModel (cargo test -p fpl-core --features candle-bert)"
cargo test -q -p fpl-core --features candle-bert --test encoder_smoke matches_candle_bert >&2
cargo build --release -q -p fpl-app --bin fpl
target_dir=$(cargo metadata --format-version 1 --no-deps | python3 -c 'import json,sys; print(json.load(sys.stdin)["target_directory"])')
FPL="$target_dir/release/fpl"
work=$(mktemp -d "${TMPDIR:-/tmp}/fpl-bench.XXXXXX")
if [[ "${BENCH_KEEP:-0}" != 1 ]]; then trap 'rm -rf "$work"' EXIT; else say "keeping outputs in $work"; fi
export HF_HUB_OFFLINE=1 TRANSFORMERS_OFFLINE=1 TOKENIZERS_PARALLELISM=false

# run NAME CMD...: runs CMD with its max RSS recorded under NAME (GNU time), stdout to $work/NAME.out.
run() {
  local name=$1; shift
  say "$name: $*"
  /usr/bin/time -f '%M %e' -o "$work/$name.rss" "$@" >"$work/$name.out" 2> >(grep -v -E 'WARNING|INFO|UNEXPECTED|can be ignored' >&2)
  echo "$name $(cat "$work/$name.rss")" >>"$work/memory.txt"
}

loads=("start: $(load)")
# 1. Simulator: ours, bare mj_step, robosuite.
run sim_square "$FPL" bench sim --task bimodal-square --steps 4000 --demos 200 --repeats 5
run sim_rearrange "$FPL" bench sim --task object-rearrangement --steps 4000 --demos 300 --repeats 5
run robosuite "$PY" benches/reference/robosuite_square.py --steps 1000 --repeats 3
loads+=("after simulator: $(load)")
# 2. Reward model (2 threads both sides), policy (1 and 2 threads both sides).
run reward "$FPL" bench reward --epochs 20 --export "$work/reward"
run reward_torch "$PY" benches/reference/reward_torch.py "$work/reward" --threads 2 --steps 60
run policy "$FPL" bench policy --steps 500 --episodes 10 --export "$work/policy"
run policy_1t env RAYON_NUM_THREADS=1 "$FPL" bench policy --steps 300 --episodes 5
run policy_check "$PY" benches/reference/policy_torch.py --check "$work/policy"
samples=$(python3 -c 'import json,sys; print(json.load(open(sys.argv[1]))["samples"])' "$work/policy/expected.json")
run policy_torch_2t "$PY" benches/reference/policy_torch.py --threads 2 --steps 300 --samples "$samples"
run policy_torch_1t "$PY" benches/reference/policy_torch.py --threads 1 --steps 300 --samples "$samples"
loads+=("after training: $(load)")
# 4. Text encoder, one thread both sides, on the same 80 axis phrasings.
python3 - "$work/texts.txt" <<'EOF'
import itertools, sys
a = ["speed", "how fast it finishes", "placed it gently", "right peg", "left peg", "smoothness", "quickly",
     "careful release", "bread first", "can placed", "dropped from high", "how quickly it finishes",
     "precision", "efficiency", "safety", "did not knock anything over"]
b = ["", " overall", " at the end", " during transport", " of the gripper"]
open(sys.argv[1], "w").write("\n".join(x + y for x, y in itertools.product(a, b)) + "\n")
EOF
run encoder env RAYON_NUM_THREADS=1 "$FPL" bench encoder --texts "$work/texts.txt" --batch 32 --repeats 5 --out "$work/emb.json"
run encoder_torch "$PY" benches/reference/encoder_torch.py --model .cache/minilm --texts "$work/texts.txt" --check "$work/emb.json" --threads 1
# 6. Workbench frames.
run gui "$FPL" bench gui --frames 600 --episodes 300
run serve "$FPL" bench serve --episodes 300 --clients 8 --seconds 10
run serve-faults "$FPL" bench serve-faults --clients 16 --seconds 60 --idle 1000 --kills 2
# Camera frames for browser annotators: the 50-episode LeRobot dataset of the import benchmark
# (tests/fixtures/write_datasets.py --bench: 150 frames of an 84 x 84 AV1 camera each).
"$ROOT/.cache/py/bin/python" tests/fixtures/write_datasets.py "$work/datasets" --bench >/dev/null 2>&1
run serve-frames "$FPL" bench serve --frames "$work/datasets/lerobot_50" --clients 4 --seconds 10
# 5. The whole experiment: over an hour on this machine, so only on request (BENCH_EXPERIMENT=1);
# BENCH_EXPERIMENT_DIR=DIR instead reports an earlier run's folder without timing anything here.
if [[ "${BENCH_EXPERIMENT:-0}" == 1 ]]; then
  run experiment "$FPL" experiment --task all --seeds 3 --jobs 2 --out "$work/experiment"
  BENCH_EXPERIMENT_DIR="$work/experiment"
fi
loads+=("end: $(load)")

echo "${loads[*]}" >"$work/loads.txt"
fi

# --- checks: both sides computed the same thing --------------------------------------------------
python3 - "$work" <<'EOF'
import json, sys
w = sys.argv[1]
j = lambda n: json.loads(open(f"{w}/{n}.out").read().strip().splitlines()[-1])
bad = []
if not j("policy_check")["ok"]: bad.append(f"policy loss differs from PyTorch's: {j('policy_check')}")
if not j("reward_torch")["ok"]: bad.append(f"reward loss differs from PyTorch's: {j('reward_torch')}")
if not j("encoder_torch")["ok"]: bad.append(f"embeddings differ from PyTorch's: {j('encoder_torch')}")
r = j("robosuite")
if r["substeps"] != 25 or any(p != r["control_steps"] * 25 for p in r["physics_steps_per_repeat"]):
    bad.append(f"robosuite did not run 25 physics steps per control step: {r}")
if bad:
    sys.exit("bench: CHECK FAILED:\n" + "\n".join(bad))
EOF

# --- BENCHMARKS.md ----------------------------------------------------------------------------
out=BENCHMARKS.md
ratio() { python3 -c "import sys; print(f'{float(sys.argv[1]) / float(sys.argv[2]):.2f}')" "$1" "$2"; }
jf() { python3 -c "import json,sys; d=json.loads(open(sys.argv[1]).read().strip().splitlines()[-1]); print(eval(sys.argv[2], {}, d))" "$work/$1.out" "$2"; }
ours_sim=$(fig "$work/sim_square.out" "env control steps/s")
ours_bare=$(fig "$work/sim_square.out" "bare \`mj_step\` loop")
rs_env=$(jf robosuite 'f"{env_median:.1f}"')
rs_spread=$(jf robosuite 'f"{env_min:.1f}..{env_max:.1f}"')
rs_bare=$(jf robosuite 'f"{bare_median:.0f}"')
rs_bare_spread=$(jf robosuite 'f"{bare_min:.0f}..{bare_max:.0f}"')
pol2=$(fig "$work/policy.out" "training steps/s")
pol1=$(fig "$work/policy_1t.out" "training steps/s")
pt2=$(jf policy_torch_2t 'f"{median:.1f}"'); pt2s=$(jf policy_torch_2t 'f"{min:.1f}..{max:.1f}"')
pt1=$(jf policy_torch_1t 'f"{median:.1f}"'); pt1s=$(jf policy_torch_1t 'f"{min:.1f}..{max:.1f}"')
rw_ours=$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(format(d["rate"], ".1f"))' "$work/reward/expected.json")
rw_ours_s=$(python3 -c 'import json,sys; d=json.load(open(sys.argv[1])); print(format(d["min"], ".1f") + ".." + format(d["max"], ".1f"))' "$work/reward/expected.json")
rw_t=$(jf reward_torch 'f"{rate:.1f}"'); rw_ts=$(jf reward_torch 'f"{min:.1f}..{max:.1f}"')
enc=$(jf encoder 'f"{rate:.1f}"'); encs=$(jf encoder 'f"{min:.1f}..{max:.1f}"'); enc1=$(jf encoder 'f"{single_ms:.2f}"')
enct=$(jf encoder_torch 'f"{rate:.1f}"'); encts=$(jf encoder_torch 'f"{min:.1f}..{max:.1f}"'); enct1=$(jf encoder_torch 'f"{single_ms:.2f}"')
experiment_vars "${BENCH_EXPERIMENT_DIR:-}"
{
  echo "# Benchmarks"
  echo
  echo "Written by \`scripts/bench.sh\` on $(date -u '+%Y-%m-%d %H:%M UTC') — $(nproc) cores, $(grep -m1 'model name' /proc/cpuinfo | cut -d: -f2 | sed 's/^ //'), $(free -g | awk '/Mem:/{print $2}') GiB, $(uname -sr); release build, commit $(git rev-parse --short HEAD)$(git diff --quiet || echo ' (+ local changes)')."
  echo "Every ratio compares two figures measured in the same run on the same machine. Load average (1, 5, 15 min) during the run: ${loads[*]}"
  echo "(the machine is shared: other jobs' load makes both sides of a ratio slower, not always equally)."
  echo "Anchors: PyTorch $(jf policy_torch_1t 'torch') (PyPI's build, on the CPU), robosuite $(jf robosuite 'robosuite') with MuJoCo $(jf robosuite 'mujoco') (ours: MuJoCo 3.17.0 through mujoco-rs)."
  echo
  echo "## Summary"
  echo
  echo "| figure | ours | anchor | ratio | goal |"
  echo "|---|---|---|---|---|"
  echo "| Bimodal Square env control steps/s vs bare \`mj_step\` loop, same MJCF | $ours_sim | $ours_bare | $(ratio "$ours_sim" "$ours_bare") | >= 0.9 |"
  echo "| Bimodal Square env control steps/s vs robosuite NutAssemblySquare (Python) | $ours_sim | $rs_env | $(ratio "$ours_sim" "$rs_env") | >= 20 |"
  echo "| reward-model optimizer steps/s, fixed batches, 2 threads, vs PyTorch | $rw_ours | $rw_t | $(ratio "$rw_ours" "$rw_t") | >= 1.5 |"
  echo "| policy training steps/s (batch 256), 1 thread, vs PyTorch | $pol1 | $pt1 | $(ratio "$pol1" "$pt1") | >= 1.5 |"
  echo "| policy training steps/s (batch 256), 2 threads, vs PyTorch | $pol2 | $pt2 | $(ratio "$pol2" "$pt2") | >= 1.5 |"
  echo "| policy chunk inference (10 Euler steps), ms | $(fig "$work/policy.out" "chunk inference") | | | <= 2 |"
  echo "| MiniLM embeddings/s (batches of 32, 1 thread) vs PyTorch + transformers | $enc | $enct | $(ratio "$enc" "$enct") | |"
  exp_row
  echo
  echo "## Checks (both sides computed the same thing; the script stops before writing this file otherwise)"
  echo
  echo "- Policy: our initial weights and one batch of 256 real samples, exported; loss before / after one AdamW step (lr 0.01): ours $(jf policy_check 'f"{ours_loss0:.6f} / {ours_loss1:.6f}"'), PyTorch $(jf policy_check 'f"{loss0:.6f} / {loss1:.6f}"') (relative differences $(jf policy_check 'f"{rel0:.1e} / {rel1:.1e}"'); $(jf policy_check 'params') parameters both)."
  echo "- Reward model: our initial weights and the first epoch's batches, exported; BT loss on batch 0 before / after one AdamW step: ours $(jf reward_torch 'f"{ours_loss0:.6f} / {ours_loss1:.6f}"'), PyTorch $(jf reward_torch 'f"{loss0:.6f} / {loss1:.6f}"') (relative $(jf reward_torch 'f"{rel0:.1e} / {rel1:.1e}"'); $(jf reward_torch 'params') parameters both)."
  echo "- Text encoder: smallest cosine between our first 8 embeddings and PyTorch's: $(jf encoder_torch 'f"{min_cosine:.6f}"')."
  echo "- Simulator: robosuite ran $(jf robosuite 'substeps') physics steps (dt $(jf robosuite 'timestep') s) per control step at 20 Hz, $(jf robosuite 'physics_steps_per_repeat') per repeat of $(jf robosuite 'control_steps') control steps; ours 25 per control step, 100000 per repeat of 4000."
  echo
  echo "## Simulator"
  echo
  echo "Command: \`fpl bench sim --task bimodal-square --steps 4000 --demos 200 --repeats 5\`"
  echo
  cat "$work/sim_square.out"
  echo
  echo "Command: \`benches/reference/robosuite_square.py --steps 1000 --repeats 3\` (robosuite NutAssemblySquare, Panda, OSC_POSE, 20 Hz, no rendering, no camera obs; fixed action)"
  echo
  echo "| figure | median | spread (min..max) |"
  echo "|---|---|---|"
  echo "| robosuite \`env.step\` control steps/s (25 physics steps each) | $rs_env | $rs_spread |"
  echo "| bare \`mujoco.mj_step\` loop on robosuite's compiled model (nq $(jf robosuite 'nq'), $(jf robosuite 'ngeom') geoms), control-step equivalents/s | $rs_bare | $rs_bare_spread |"
  echo "| ours / robosuite (env) | $(ratio "$ours_sim" "$rs_env") | |"
  echo
  echo "robosuite's model is a Panda arm (7 joints, meshes) where ours is a floating gripper, so its bare"
  echo "\`mj_step\` is slower too; most of its env step is Python (controller, observables) on top of that."
  echo
  echo "Command: \`fpl bench sim --task object-rearrangement --steps 4000 --demos 300 --repeats 5\`"
  echo
  cat "$work/sim_rearrange.out"
  echo
  echo "The env figure is \`Task::step\` (gripper interpolation over 25 substeps, grasp logic, events,"
  echo "observation) on the task's model; the bare figure is 25 \`mj_step\` calls per control step on"
  echo "the same compiled model after the same reset, without any of our code. Goal: env/bare >= 0.9."
  echo
  echo "## Reward model"
  echo
  echo "Command: \`fpl bench reward --epochs 20 --export DIR\` (2 threads), then \`benches/reference/reward_torch.py DIR --threads 2 --steps 60\`"
  echo
  cat "$work/reward.out"
  echo
  echo "| figure, fixed batches (same weights, same batches, same AdamW) | median | spread (min..max of 10-step windows) |"
  echo "|---|---|---|"
  echo "| ours (hand-written step, `reward::step`), optimizer steps/s | $rw_ours | $rw_ours_s |"
  echo "| PyTorch CPU, optimizer steps/s | $rw_t | $rw_ts |"
  echo "| ratio ours / PyTorch | $(ratio "$rw_ours" "$rw_t") | |"
  echo
  echo "## Policy"
  echo
  echo "Command: \`fpl bench policy --steps 500 --episodes 10 --export DIR\` (2 threads), \`RAYON_NUM_THREADS=1 fpl bench policy --steps 300 --episodes 5\`, then \`benches/reference/policy_torch.py --check DIR\` and \`policy_torch.py --threads N --steps 300 --samples $samples\`"
  echo
  cat "$work/policy.out"
  echo
  sed 's/^### Policy/### Policy, one thread/' "$work/policy_1t.out"
  echo
  echo "| PyTorch CPU, same network, batch 256, AdamW (fused) + EMA, vectorised batch assembly (no hand perturbation) | median | spread (min..max of 50-step windows) |"
  echo "|---|---|---|"
  echo "| training steps/s, 1 thread | $pt1 | $pt1s |"
  echo "| training steps/s, 2 threads | $pt2 | $pt2s |"
  echo "| ratio ours / PyTorch, 1 thread | $(ratio "$pol1" "$pt1") | |"
  echo "| ratio ours / PyTorch, 2 threads | $(ratio "$pol2" "$pt2") | |"
  echo
  echo "## Text encoder (all-MiniLM-L6-v2)"
  echo
  echo "Command: \`RAYON_NUM_THREADS=1 fpl bench encoder --texts FILE --batch 32 --repeats 5\`, then \`benches/reference/encoder_torch.py --model .cache/minilm --texts FILE --threads 1\` (80 axis phrasings, 5 repeats)"
  echo
  echo "| figure | ours (candle) | PyTorch + transformers | ratio |"
  echo "|---|---|---|---|"
  echo "| embeddings/s, batches of 32 | $enc ($encs) | $enct ($encts) | $(ratio "$enc" "$enct") |"
  echo "| one text, ms | $enc1 | $enct1 | $(ratio "$enct1" "$enc1") |"
  echo
  echo "## Experiment wall time"
  echo
  experiment_section
  echo
  echo "## Workbench frames"
  echo
  echo "Command: \`fpl bench gui --frames 600 --episodes 300\`"
  echo
  echo '```'
  cat "$work/gui.out"
  echo '```'
  echo
  echo "## Annotation server"
  echo
  echo "Command: \`fpl bench serve --episodes 300 --clients 8 --seconds 10\`"
  echo
  cat "$work/serve.out"
  echo
  echo "Command: \`fpl bench serve-faults --clients 16 --seconds 60 --idle 1000 --kills 2\`"
  echo
  cat "$work/serve-faults.out"
  echo
  echo "Goal: others' requests answered within 1 s at p99 while the idle connections are held, no acknowledged"
  echo "label lost or doubled over the kills. A shorter run of the same is a test:"
  echo "\`app/tests/cli_serve.rs::under_load_idle_flood_and_two_kills_no_acknowledged_label_is_lost_or_doubled\`."
  echo "Earlier runs on the dev build and what each change cost: benches/NOTES.md."
  echo
  echo "### Camera frames for browser annotators"
  echo
  echo "Command: \`fpl bench serve --frames DATASET --clients 4 --seconds 10\` on \`lerobot_50\` of"
  echo "\`tests/fixtures/write_datasets.py --bench\` (its frames are flat colours and gradients)."
  echo
  cat "$work/serve-frames.out"
  echo
  echo "Goals: each frame under 50 ms at p95 with 4 annotators, playing at the recording's rate (both episodes of"
  echo "a pair, 2 x fps frames/s per annotator); the static bundle of 50 episodes of 150 frames under 20 MB. A real"
  echo "camera's frames compress less than either picture above: the bundle's size grows with them."
  echo
  echo "## Peak memory (max RSS of each command, GNU time)"
  echo
  echo "| command | max RSS, MiB | wall, s |"
  echo "|---|---|---|"
  awk '{printf "| %s | %.0f | %s |\n", $1, $2 / 1024, $3}' "$work/memory.txt"
  echo
  echo "How each figure got where it is (what dominated, what was changed, by how much): benches/NOTES.md."
} >"$out.tmp"
# The web build's figures come from scripts/test_web.sh (a browser run), not from this script:
# keep that section of the previous file.
# Sections measured by other commands say so in their heading ("not a `scripts/bench.sh` run"):
# keep those that sit before it too.
if [[ -f "$out" ]]; then
  python3 - "$out" >>"$out.tmp" <<'PY'
import re, sys
text = open(sys.argv[1]).read()
web = text.find("\n### Web build")
head = text if web < 0 else text[:web]
for part in re.split(r"(?m)^(?=## )", head):
    if part.startswith("## ") and "not a `scripts/bench.sh` run" in part.splitlines()[0]:
        print("\n" + part.rstrip("\n"))
PY
fi
if [[ -f "$out" ]] && grep -q '^### Web build' "$out"; then
  { echo; sed -n '/^### Web build/,$p' "$out"; } >>"$out.tmp"
fi
mv "$out.tmp" "$out"
cat "$out"
