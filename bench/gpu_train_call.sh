#!/usr/bin/env bash
# The off-policy training call on one GPU (one device call of about 4 minutes): bench/train_call_ab.py, the state
# handed over as a pytree against flat buffers (the action drawn ahead is CPU-only, so "flat+ahead" is "flat" here),
# SAC at UTD 1 and DroQ at UTD 20. Device call: command `bash bench/gpu_train_call.sh`, carry [".whl"].
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
export JAX_PLATFORMS=cuda
timeout "${SAC_S:-120}" python3 bench/train_call_ab.py --algo sac --chunks 15 2>&1 | grep -v -i warn | tee "$OUT/train_call_sac.txt"
timeout "${DROQ_S:-120}" python3 bench/train_call_ab.py --algo droq --gradient-steps 20 --chunk 20 --chunks 15 2>&1 \
  | grep -v -i warn | tee "$OUT/train_call_droq.txt"
