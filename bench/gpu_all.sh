#!/usr/bin/env bash
# Everything the GPU machine measures, in ONE device call of at most 10 minutes (machines are scarce; each start
# costs minutes):
#   1. bench/sac_pendulum.py: SAC on Pendulum-v1 at UTD 1, sbx_fast vs SB3 (torch CUDA) vs SBX, predict() latency
#   2. bench/family_speed.py: SAC and DroQ at UTD 20, sbx_fast vs SBX (chunks alternating in one process)
#   3. bench/mjx_training.py --gpu: the MJX quadruped: PPO and SAC vs Brax's agents, 1 vs 16 seeds
# Device call:   command: bash bench/gpu_all.sh     carry: [".whl"]     timeout_s: 600
# .whl/ holds the wheels of bench/README.md. Results land in $OUT. Each step has its own time limit (knobs
# SAC_S, FAMILY_S, MJX_S; note `timeout 0` means no limit: use 1 to skip a step).
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
SKIP_INSTALL=1 EQUIV=0 REPEATS=1 BUDGET_S=120 timeout "${SAC_S:-140}" bash bench/gpu_run.sh --modes utd1 --steps 2000 \
  --predict-calls 300
JAX_PLATFORMS=cuda TORCH_DEVICE=cuda timeout "${FAMILY_S:-70}" python3 bench/family_speed.py --algos droq,sac \
  --libs sbx_fast,sbx --utds 20 --chunks 3 --out "$OUT/family_speed_cuda.md" 2>&1 | tee "$OUT/family_speed_cuda.log"
JAX_PLATFORMS=cuda timeout "${MJX_S:-345}" python3 bench/mjx_training.py --gpu --parts seeds,ppo,sac --budget-s "${MJX_BUDGET_S:-330}" \
  --out "$OUT/mjx_training_cuda.md" 2>&1 | grep -v Warning | tee "$OUT/mjx_training_cuda.log"
