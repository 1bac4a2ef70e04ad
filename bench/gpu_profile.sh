#!/usr/bin/env bash
# Where SAC's UTD-1 step goes on a GPU, and what XLA's command buffers (CUDA graphs) change (one device call of
# about 8 minutes): bench/step_overhead.py (phases of learn(), the training call alone, kernel counts) with the
# shipped training call and a static loop length, then again with command buffers extended to WHILE/CONDITIONAL
# and with them off; family_speed (SAC, DroQ at UTD 20, sbx_fast and SBX) with and without the extension.
# Device call: command `bash bench/gpu_profile.sh`, carry [".whl"] (see gpu_all.sh).
set -uo pipefail
source "$(dirname "$0")/gpu_setup.sh"
export JAX_PLATFORMS=cuda
CB_OFF="--xla_gpu_enable_command_buffer="
overhead() {  # name, timeout, XLA_FLAGS, step_overhead args...
  local name=$1 t=$2 flags=$3; shift 3
  echo "== step_overhead $name (XLA_FLAGS='$flags')" | tee -a "$OUT/step_overhead_cuda.log"
  XLA_FLAGS="$flags" timeout "$t" python3 bench/step_overhead.py --micro-calls 200 --out "$OUT/step_overhead_$name.jsonl" \
    "$@" 2>&1 | grep -v Warning | tee -a "$OUT/step_overhead_cuda.log"
}
family() {  # name, timeout, XLA_FLAGS
  echo "== family_speed $1 (XLA_FLAGS='$3')" | tee -a "$OUT/family_speed_cuda.log"
  XLA_FLAGS="$3" TORCH_DEVICE=cuda timeout "$2" python3 bench/family_speed.py --algos droq,sac --libs sbx_fast,sbx \
    --utds 20 --chunks 2 --out "$OUT/family_speed_$1.md" 2>&1 | tee -a "$OUT/family_speed_cuda.log"
}
overhead default "${T1:-150}" "" --steps 500 --utds 1,20 --variants as_shipped,static_steps
overhead cb_ext "${T2:-100}" "$CB_EXT" --steps 500 --utds 1,20 --variants as_shipped
family default "${T3:-90}" ""
family cb_ext "${T4:-90}" "$CB_EXT"
overhead cb_off "${T5:-50}" "$CB_OFF" --steps 500 --utds 1 --variants as_shipped
