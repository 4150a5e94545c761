#!/usr/bin/env bash
# The GPU check, one short script (<= 8 minutes on one GPU):
#   1. the CUDA and precision tests;
#   2. ms per gradient step on the device at batch 256 and 512, fp32 and bf16, eager and
#      compiled (SRCP(compile=True), compile time apart), with peak memory;
#   3. a 2,000-step pixel pretraining on a small dataset: steps/s and the time of 500k steps;
#   4. online collection with RND at URLB's sizes: ms per env step, the time of 1M/5M steps.
# Usage: bash benchmarks/gpu_check.sh [--device cuda|cpu] [--dry-run]
#   --dry-run: tiny sizes, to check the script itself on a CPU (`--device cpu --dry-run`).
set -euo pipefail
cd "$(dirname "$0")/.."
DEVICE=cuda
DRY=0
while [ $# -gt 0 ]; do
  case "$1" in
    --device) DEVICE="$2"; shift 2 ;;
    --dry-run) DRY=1; shift ;;
    *) echo "unknown argument $1" >&2; exit 2 ;;
  esac
done
if [ -z "${PY:-}" ]; then
  if [ -x .venv/bin/python ]; then PY=.venv/bin/python; else PY=python3; fi
fi
export MUJOCO_GL=${MUJOCO_GL:-egl}
OUT=${OUT:-bench_runs/gpu_check}
mkdir -p "$OUT"
if [ "$DRY" = 1 ]; then
  BATCHES="8 16"; STEPS=1; WARMUP=1; PRE_STEPS=5; PRE_BATCH=8; EPISODES=2; EP_STEPS=20
  COLLECT="--steps 20 --seed-steps 20"
else
  BATCHES="256 512"; STEPS=10; WARMUP=3; PRE_STEPS=2000; PRE_BATCH=512; EPISODES=20; EP_STEPS=250
  COLLECT="--steps 2000 --seed-steps 1000"
fi
echo "== 1/4 tests"
if [ "$DRY" = 1 ]; then
  $PY -m pytest -q tests/sb3/test_precision.py -k "close or finite"
else
  $PY -m pytest -q tests/sb3/test_srcp.py tests/sb3/test_precision.py tests/sb3/test_compile.py \
      -k "cuda or precision or bf16 or compile"
fi
echo "== 2/4 ms per gradient step on $DEVICE"
PRECISIONS="fp32 bf16"
# Compiling on a CPU takes minutes (inductor), so the dry run leaves it out.
if [ "$DRY" = 1 ]; then COMPILE=""; else COMPILE="--compile"; fi
$PY benchmarks/train_step.py --device "$DEVICE" --batch-sizes $BATCHES --methods srcp hilp \
    --precision $PRECISIONS $COMPILE --steps $STEPS --warmup $WARMUP --json "$OUT/train_step.json"
echo "== 3/4 ${PRE_STEPS}-step pixel pretraining on $DEVICE"
for P in $PRECISIONS; do
  $PY benchmarks/pretrain_speed.py --device "$DEVICE" --steps $PRE_STEPS --batch-size $PRE_BATCH \
      --precision "$P" --episodes $EPISODES --episode-steps $EP_STEPS --out "$OUT/pretrain" \
      | tee -a "$OUT/pretrain_speed.txt"
done
echo "== 4/4 online RND collection on $DEVICE"
$PY benchmarks/collect_speed.py --agent rnd --device "$DEVICE" $COLLECT \
    --json "$OUT/collect_speed.json" | tee "$OUT/collect_speed.txt"
echo "== done: $OUT"
