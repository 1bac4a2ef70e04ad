#!/usr/bin/env bash
# The shortest useful GPU pass (one device call of about 8 minutes): SAC sbx_fast/SB3/SBX at UTD 1 and 20 (short
# runs), DroQ and SAC at UTD 20 vs SBX, where one host-driver step goes (bench/step_overhead.py), and the device
# driver with one env vs SBX's host loop. Device call: command `bash bench/gpu_short.sh`, carry [".whl"] (see
# gpu_all.sh). Each step has its own timeout (knobs below; `timeout 0` would mean none, so use 1 to skip a step).
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
SKIP_INSTALL=1 EQUIV=0 REPEATS=1 BUDGET_S=250 timeout "${SAC_S:-290}" bash bench/gpu_run.sh --steps 2500 \
  --steps-utd20 1300 --predict-calls 500
JAX_PLATFORMS=cuda TORCH_DEVICE=cuda timeout "${FAMILY_S:-80}" python3 bench/family_speed.py --algos "${FAMILY_ALGOS:-droq,sac}" \
  --libs sbx_fast,sbx --utds 20 --chunks 3 --out "$OUT/family_speed_cuda.md" 2>&1 | tee "$OUT/family_speed_cuda.log"
JAX_PLATFORMS=cuda timeout "${OVERHEAD_S:-90}" python3 bench/step_overhead.py --steps 600 --variants as_shipped,separate_args \
  --out "$OUT/step_overhead_cuda.jsonl" 2>&1 | grep -v Warning | tee "$OUT/step_overhead_cuda.log"
JAX_PLATFORMS=cuda timeout "${DEVICE_S:-60}" python3 bench/device_driver.py --n-envs 1 --vec-steps 1000 --host-steps 600 \
  --seeds 1 16 2>  --seeds 16 2>&11 | tee "$OUT/device_driver_cuda.log"
