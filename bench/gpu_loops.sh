#!/usr/bin/env bash
# sbx_fast's loop command buffers on the GPU (sbx_fast/common/loop_graphs.py): same parameters with and without,
# and the speed they buy, with JAX's default XLA flags (the library passes its option per program).
# PARTS (default "check speed"): check = bench/loop_graphs_check.py (option on vs SBX_FAST_GPU_LOOP_GRAPHS=0);
# speed = bench/sac_pendulum.py at UTD 1 (SBX vs sbx_fast; then sbx_fast with the option off) and
# bench/family_speed.py (SAC, DroQ at UTD 20, SBX vs sbx_fast); ppo = bench/mjx_training.py's PPO-vs-Brax part
# (PPO_TIMESTEPS env steps, default 1,474,560 = 180 iterations of 512 x 16).
# Device call: command `bash bench/gpu_loops.sh` (or `PARTS=ppo bash ...`), carry [".whl"].
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
export JAX_PLATFORMS=cuda
unset XLA_FLAGS
PARTS="${PARTS:-check speed}"
if [[ " $PARTS " == *" check "* ]]; then
  echo "== loop_graphs_check"
  timeout 200 python3 bench/loop_graphs_check.py --steps 500 2>&1 | tee "$OUT/loop_graphs_check.md" | grep -v "^\s*$" | tail -12
fi
if [[ " $PARTS " == *" speed "* ]]; then
  echo "== sac_pendulum UTD 1 (sbx_fast with its loop command buffers)"
  timeout 150 python3 bench/sac_pendulum.py --device cuda --libs sbx,sbx_fast --modes utd1 --repeats 1 --steps 3000 \
    --skip 100 --predict-calls 300 --out "$OUT/sac_utd1.md" > /tmp/sac_utd1.log 2>&1 || tail -5 /tmp/sac_utd1.log
  grep -E "steady env steps/s|predict\(\) p50" "$OUT/sac_utd1.md"
  echo "== sac_pendulum UTD 1, sbx_fast with SBX_FAST_GPU_LOOP_GRAPHS=0"
  SBX_FAST_GPU_LOOP_GRAPHS=0 timeout 90 python3 bench/sac_pendulum.py --device cuda --libs sbx_fast --modes utd1 --repeats 1 \
    --steps 3000 --skip 100 --predict-calls 300 --out "$OUT/sac_utd1_off.md" > /tmp/sac_utd1_off.log 2>&1 || tail -5 /tmp/sac_utd1_off.log
  grep -E "steady env steps/s" "$OUT/sac_utd1_off.md"
  echo "== family_speed UTD 20"
  TORCH_DEVICE=cuda timeout 120 python3 bench/family_speed.py --algos droq,sac --libs sbx_fast,sbx --utds 20 --chunks 3 \
    --out "$OUT/family_speed.md" > /tmp/family_speed.log 2>&1 || tail -5 /tmp/family_speed.log
  grep -E "^\| (sac|droq)" "$OUT/family_speed.md"
fi
if [[ " $PARTS " == *" ppo "* ]]; then
  echo "== mjx_training PPO vs Brax"
  timeout 400 python3 bench/mjx_training.py --gpu --parts ppo --timesteps "${PPO_TIMESTEPS:-1474560}" --seed "${PPO_SEED:-0}" \
    --out "$OUT/mjx_ppo.md" > /tmp/mjx_ppo.log 2>&1 || tail -20 /tmp/mjx_ppo.log
  grep -E "^\| ppo|PPO: sbx_fast" "$OUT/mjx_ppo.md"
fi
