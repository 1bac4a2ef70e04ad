#!/usr/bin/env bash
# Does the training program's CUDA graph get re-recorded every env step, and is it the metrics that move?
# PARTS (default "overhead vlog"): overhead = bench/step_overhead.py at UTD 1 with the VARIANTS, under JAX's
# default XLA flags and with command buffers extended to loops (CB_EXT); vlog = the same variants with XLA's
# command-buffer log on, summarized by bench/command_buffer_log.py; speed = bench/sac_pendulum.py (UTD 1, SBX vs
# sbx_fast) and bench/family_speed.py (SAC, DroQ at UTD 20), each under both flag sets.
# Device call: command `bash bench/gpu_cmdbuf.sh` (or `PARTS=... VARIANTS=... bash ...`), carry [".whl"].
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
export JAX_PLATFORMS=cuda
VARIANTS="${VARIANTS:-as_shipped,metrics_device,metrics_dropped}"
PARTS="${PARTS:-overhead vlog}"
flags_of() { [ "$1" = cb_ext ] && echo "$CB_EXT" || echo ""; }
brief() {  # the lines of a step_overhead JSONL file that matter here
  python3 - "$1" <<'PY'
import json, sys
for line in open(sys.argv[1]):
    r = json.loads(line)
    if "variant" in r:
        p = r["p50_us_per_call"]
        print(f"  {r['variant']:>16} utd{r['utd']}: {r['env_steps_per_s']:.0f} env/s; p50 dispatch "
              f"{p.get('train: compiled call dispatch')} us, _sample_action {p.get('_sample_action')} us, "
              f"train {p.get('train')} us; alone {r['train_call_alone_us_p50']}")
PY
}
if [[ " $PARTS " == *" overhead "* ]]; then
  for name in default cb_ext; do
    echo "== step_overhead $name"
    XLA_FLAGS="$(flags_of $name)" timeout 150 python3 bench/step_overhead.py --micro-calls 50 --steps 500 --utds 1 \
      --variants "$VARIANTS" --out "$OUT/cmdbuf_$name.jsonl" > "/tmp/cmdbuf_$name.log" 2>&1
    brief "$OUT/cmdbuf_$name.jsonl"
  done
fi
if [[ " $PARTS " == *" vlog "* ]]; then
  for name in default cb_ext; do
    for v in ${VARIANTS//,/ }; do
      echo "== command-buffer log $name $v"
      XLA_FLAGS="$(flags_of $name)" TF_CPP_MIN_LOG_LEVEL=0 TF_CPP_VMODULE=command_buffer_thunk=3 timeout 60 \
        python3 bench/step_overhead.py --micro-calls 5 --steps 200 --utds 1 --variants "$v" > /dev/null 2> "/tmp/vlog_$v.log"
      python3 bench/command_buffer_log.py "/tmp/vlog_$v.log" | tee -a "$OUT/vlog_$name.txt"
    done
  done
fi
if [[ " $PARTS " == *" speed "* ]]; then
  for name in default cb_ext; do
    echo "== sac_pendulum $name"
    XLA_FLAGS="$(flags_of $name)" timeout 150 python3 bench/sac_pendulum.py --device cuda --libs sbx,sbx_fast --modes utd1 \
      --repeats 1 --steps 3000 --skip 100 --predict-calls 300 --out "$OUT/sac_utd1_$name.md" > "/tmp/sac_utd1_$name.log" 2>&1 || tail -5 "/tmp/sac_utd1_$name.log"
    grep -E "steady env steps/s|predict\(\) p50" "$OUT/sac_utd1_$name.md"
  done
  for name in default cb_ext; do
    echo "== family_speed $name"
    XLA_FLAGS="$(flags_of $name)" TORCH_DEVICE=cuda timeout 100 python3 bench/family_speed.py --algos droq,sac \
      --libs sbx_fast,sbx --utds 20 --chunks 2 --out "$OUT/family_speed_$name.md" > "/tmp/family_speed_$name.log" 2>&1 || tail -5 "/tmp/family_speed_$name.log"
    grep -E "^\| (sac|droq)" "$OUT/family_speed_$name.md"
  done
fi
