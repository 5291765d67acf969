#!/usr/bin/env bash
# Configuration (d) at CPU scale on MoDem's demos (the demo-set comparison, results/demos; the 20K grid's cells are
# the other side): run_d.sh <worktree> <task> <seed> [agent_steps, default 20000]
# Resumable: resumes from checkpoints/last (with its buffer) if present, else starts fresh. Needs in-domain VIP weights
# trained on MoDem's demos at $DEMOS_ROOT/vip/<task>_modem (the sweep's recipe):
#   lerobot-gcvrl-train-vip --dataset.root datasets/gcvrl_adroit_<task>_modem --repo-id lerobot_gcvrl/gcvrl_adroit_<task>_modem \
#     --append-goal 5 --steps 250 [--synthetic-door 16] --output-dir $DEMOS_ROOT/vip/<task>_modem
set -u
# Linux groups processes by session (autogroup) and shares the CPU between groups first: plain nice acts only
# inside this run's own session (setsid), so the group itself is niced, and interactive work keeps its share.
echo 10 > /proc/self/autogroup 2>/dev/null || true
WT=$1; TASK=$2; SEED=$3; STEPS=${4:-20000}
ROOT=${DEMOS_ROOT:-/root/demos}
OUT=$ROOT/runs/d_modem/$TASK/seed_$SEED
NAME=gcvrl_adroit_${TASK}_modem
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1 PYTHONPATH=$WT
PY=${VENV_PYTHON:-$(cd "$(dirname "$0")/../.." && pwd)/.venv/bin/python}
cd "$WT"
if [ -f "$OUT/checkpoints/last/pretrained_model/train_config.json" ]; then
  exec nice -n 10 $PY -m lerobot_gcvrl.scripts.train --config_path "$OUT/checkpoints/last/pretrained_model/train_config.json" \
    --resume=true --online.agent_steps=$STEPS --online.save_every_min=10
fi
mkdir -p "$(dirname "$OUT")"
exec nice -n 10 $PY -m lerobot_gcvrl.scripts.train --config_path configs/$TASK/d_balanced_cpu.json --seed $SEED \
  --dataset.root=datasets/$NAME --dataset.repo_id=lerobot_gcvrl/$NAME --online.vip_path=$ROOT/vip/${TASK}_modem \
  --output_dir "$OUT" --online.agent_steps=$STEPS --online.save_every_min=10 --job_name=${TASK}_d_balanced_modem_s$SEED
