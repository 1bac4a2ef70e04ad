#!/usr/bin/env bash
# PPO on the MJX quadruped against Brax on one GPU (one device call of about 8 minutes): the mjx_training PPO part
# (env steps/s and return, both libraries), a profiler trace of one training epoch of each (bench/ppo_mjx_trace.py:
# kernels per iteration, stream busy time, largest ops), and the auto-reset's cost at PPO's 512 worlds x 16 steps
# (bench/auto_reset_cost.py). Device call: command `bash bench/gpu_ppo_mjx.sh`, carry [".whl"] (see gpu_all.sh).
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
export JAX_PLATFORMS=cuda
timeout "${PPO_S:-215}" python3 bench/mjx_training.py --gpu --parts ppo --budget-s 200 --out "$OUT/mjx_ppo_cuda.md" \
  2>&1 | tee "$OUT/mjx_ppo.log" | grep -v Warning | tail -5
timeout "${TRACE_S:-230}" python3 bench/ppo_mjx_trace.py --timeout 110 --out "$OUT/ppo_mjx_trace.md" 2>&1 | tail -100
timeout "${RESET_S:-90}" python3 bench/auto_reset_cost.py --n-envs 512 --steps 16 2>&1 | grep -v Warning \
  | tee "$OUT/auto_reset_cost_cuda.txt"
