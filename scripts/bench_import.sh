#!/usr/bin/env bash
# `fpl import` and camera-frame reads on datasets of realistic size (issue 30), beside the Python
# readers in the same run: a 200-episode robomimic HDF5 file (23 low-dim values, an 84x84 gzip
# camera) and a 50-episode LeRobot v3.0 dataset (one 84x84 AV1 camera at 20 fps), both written by
# tests/fixtures/write_datasets.py --bench with h5py, pyarrow and the ffmpeg CLI.
#   import: wall time and peak memory (GNU time) of `fpl import`, against h5py / pyarrow reading
#   the same arrays into memory (what any Python loader of these files does first);
#   frames: `fpl bench frames` (open, play forward, scrub, step back), against the ffmpeg CLI
#   decoding the same videos end to end (ms per frame).
# Prints the BENCHMARKS.md section. Usage: scripts/bench_import.sh [FOLDER] (default target/bench-import).
set -euo pipefail
cd "$(dirname "$0")/.."
scripts/setup.sh >/dev/null
source scripts/env.sh
TARGET_DIR=${CARGO_TARGET_DIR:-$PWD/target}
FPL=${FPL:-$TARGET_DIR/debug/fpl}
[[ -x "$FPL" ]] || cargo build -p fpl-app --bin fpl
PY=.cache/py/bin/python
ROOT=${1:-$TARGET_DIR/bench-import}
rm -rf "$ROOT" && mkdir -p "$ROOT"
$PY tests/fixtures/write_datasets.py "$ROOT/data" --bench >/dev/null 2>&1
timed() { /usr/bin/time -f "%e %M" "$@" 2>&1 >/dev/null | tail -n1; } # "seconds maxrss_kb"
read -r rm_s rm_kb < <(timed "$FPL" import --from robomimic "$ROOT/data/robomimic_200.hdf5" --project "$ROOT/rm")
read -r lr_s lr_kb < <(timed "$FPL" import --from lerobot "$ROOT/data/lerobot_50" --project "$ROOT/lr")
read -r rm_ref_s rm_ref_kb < <(timed $PY -c '
import sys, h5py
with h5py.File(sys.argv[1]) as f:
    for d in f["data"].values():
        a = d["actions"][:]
        obs = [d["obs"][k][:] for k in ("object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")]
        nxt = [d["next_obs"][k][-1] for k in ("object", "robot0_eef_pos", "robot0_eef_quat", "robot0_gripper_qpos")]
' "$ROOT/data/robomimic_200.hdf5")
read -r lr_ref_s lr_ref_kb < <(timed $PY -c '
import glob, sys, pyarrow.parquet as pq
for f in sorted(glob.glob(sys.argv[1] + "/data/*/*.parquet")):
    t = pq.read_table(f)
    s = t.column("observation.state").to_numpy(zero_copy_only=False)
    a = t.column("action").to_numpy(zero_copy_only=False)
' "$ROOT/data/lerobot_50")
frames_rm=$("$FPL" bench frames --project "$ROOT/rm" --episodes 10)
frames_lr=$("$FPL" bench frames --project "$ROOT/lr" --episodes 10)
# ffmpeg decoding every video end to end, per frame.
ff_ms=$(python3 - "$ROOT/data/lerobot_50" <<'PY'
import glob, subprocess, sys, time
files = sorted(glob.glob(sys.argv[1] + "/videos/*/*/*.mp4"))
t = time.perf_counter()
for f in files:
    subprocess.run(["ffmpeg", "-loglevel", "error", "-threads", "1", "-i", f, "-f", "null", "-"], check=True)
print(f"{(time.perf_counter() - t) * 1e3 / 7500:.3f}")
PY
)
ratio() { python3 -c "print(f'{$1 / $2:.2f}')"; }
cat <<EOF
## Dataset import and camera frames (issue 30, $(date -u +%Y-%m-%d); \`scripts/bench_import.sh\`, not a \`scripts/bench.sh\` run)

Machine: $(nproc) cores, $(free -g | awk '/Mem:/ {print $2}') GiB, $(uname -sr); the dev build (\`$FPL\`), Python 3 with
$($PY -c 'import h5py, pyarrow; print(f"h5py {h5py.__version__}, pyarrow {pyarrow.__version__}")'), $(ffmpeg -version | head -n1 | cut -d' ' -f1-3).
Data: \`tests/fixtures/write_datasets.py --bench\` (200 robomimic demos of 150 steps, 23 low-dim
values, an 84x84 gzip camera; 50 LeRobot v3.0 episodes of 150 frames at 20 fps, one 84x84 AV1
camera at LeRobot's encoder settings, 10 episodes per file).

| import | \`fpl import\` s | peak MB | Python reader s | peak MB | time, ours / Python |
|---|---|---|---|---|---|
| robomimic, 200 demos (h5py reads the arrays) | $rm_s | $((rm_kb / 1024)) | $rm_ref_s | $((rm_ref_kb / 1024)) | $(ratio "$rm_s" "$rm_ref_s") |
| LeRobot v3.0, 50 episodes (pyarrow reads the columns) | $lr_s | $((lr_kb / 1024)) | $lr_ref_s | $((lr_ref_kb / 1024)) | $(ratio "$lr_s" "$lr_ref_s") |

\`fpl import\` also checks every value, probes every video's length and writes the project (one
safetensors file per episode, the index, \`dataset.json\`); the Python side only reads. Peak memory
is the process's max RSS, interpreter included.

Camera frames as the views read them (\`fpl bench frames --project P --episodes 10\`; goal: under
one frame time, 50 ms at 20 fps):

$frames_rm

$frames_lr

The ffmpeg CLI decoding the same 5 videos end to end on one thread: $ff_ms ms per frame (the
forward row above is ours per frame, with conversion to RGB).
EOF
