#!/usr/bin/env bash
# Resumable fidelity run (results/fidelity): run_one.sh <worktree> <variant> <task> <seed> <agent_steps> [--flags...]
# Fresh if the run has no checkpoint, else resumes from checkpoints/last (with its buffer). Runs the code of a pinned
# worktree (git worktree add /root/fidelity/wt_<commit> <commit>) with the checkout's .venv, at nice 10, into
# $FIDELITY_ROOT/runs/<variant>/<task>/seed_<n> (default /root/fidelity). CONFIG=<name> picks configs/dmc/<name>.json
# (default: the task's). TRAIN=<script> runs that script instead of lerobot_gcvrl.scripts.train (same flags), e.g.
# TRAIN=benchmarks/fidelity/train_bf16_rounding.py for the bf16 A/B on a CPU without native bf16.
# Gather with: lerobot-gcvrl-fidelity --runs $FIDELITY_ROOT/runs/<variant> --out results/fidelity
set -u
# Linux groups processes by session (autogroup) and shares the CPU between groups first: plain nice acts only
# inside this run's own session (setsid), so the group itself is niced, and interactive work keeps its share.
echo 10 > /proc/self/autogroup 2>/dev/null || true
WT=$1; VARIANT=$2; TASK=$3; SEED=$4; STEPS=$5; shift 5
ROOT=${FIDELITY_ROOT:-/root/fidelity}
OUT=$ROOT/runs/$VARIANT/$TASK/seed_$SEED
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1 PYTHONPATH=$WT
PY=${VENV_PYTHON:-$(cd "$(dirname "$0")/../.." && pwd)/.venv/bin/python}  # the checkout's venv (run this copy)
cd "$WT"
if [ -n "${TRAIN:-}" ]; then ENTRY=("$TRAIN"); else ENTRY=(-m lerobot_gcvrl.scripts.train); fi
if [ -f "$OUT/checkpoints/last/pretrained_model/train_config.json" ]; then
  exec nice -n 10 $PY "${ENTRY[@]}" --config_path "$OUT/checkpoints/last/pretrained_model/train_config.json" \
    --resume=true --online.agent_steps=$STEPS "$@"
else
  [ -d "$OUT" ] && mv "$OUT" "$OUT.failed.$(date +%s)"
  mkdir -p "$(dirname "$OUT")"
  exec nice -n 10 $PY "${ENTRY[@]}" --config_path configs/dmc/${CONFIG:-$TASK}.json --seed $SEED \
    --output_dir "$OUT" --online.agent_steps=$STEPS "$@"
fi
