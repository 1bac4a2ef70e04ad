#!/usr/bin/env bash
# PPO on the MJX quadruped against Brax on one GPU (one device call of about 6 minutes): the mjx_training PPO part
# (env steps/s and return, both libraries; CHUNK = sbx_fast's device_chunk_iterations, default 1, 15 = Brax's
# epoch at these sizes) and a profiler trace of two iterations of each (bench/ppo_mjx_trace.py: kernels per
# iteration, stream busy time, largest ops; TRACE_S=1 skips it). Device call: command `bash bench/gpu_ppo_mjx.sh`
# or `CHUNK=15 bash bench/gpu_ppo_mjx.sh`, carry [".whl"] (see gpu_all.sh). Call 21 ran an earlier form of it,
# which also timed bench/auto_reset_cost.py --n-envs 512 --steps 16.
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
export JAX_PLATFORMS=cuda
CHUNK="${CHUNK:-1}"
timeout "${PPO_S:-215}" python3 bench/mjx_training.py --gpu --parts ppo --budget-s 200 --ppo-chunk-iterations "$CHUNK" \
  --out "$OUT/mjx_ppo_cuda_chunk$CHUNK.md" 2>&1 | tee "$OUT/mjx_ppo_chunk$CHUNK.log" | grep -v -i warp | tail -5
timeout "${TRACE_S:-250}" python3 bench/ppo_mjx_trace.py --window 2 --timeout 120 --out "$OUT/ppo_mjx_trace.md" 2>&1 \
  | grep -v -i warp | tail -100
