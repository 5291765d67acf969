#!/usr/bin/env bash
# BC-only run of the demo-set comparison (results/demos): run_bc.sh <worktree> <task> <set: shipped|modem> <seed>
# Configuration (b)'s CPU config with --online.agent_steps=0: phase 1 on the set's 5 demos (the config's BC steps),
# then 20 held-out episodes of the BC prior. Runs the code of a pinned worktree with the checkout's venv at nice 10,
# into $DEMOS_ROOT/runs/bc/<task>/<set>/seed_<n> (default /root/demos). A finished run (summary.json) is skipped.
set -u
# Linux groups processes by session (autogroup) and shares the CPU between groups first: plain nice acts only
# inside this run's own session (setsid), so the group itself is niced, and interactive work keeps its share.
echo 10 > /proc/self/autogroup 2>/dev/null || true
WT=$1; TASK=$2; SET=$3; SEED=$4
ROOT=${DEMOS_ROOT:-/root/demos}
OUT=$ROOT/runs/bc/$TASK/$SET/seed_$SEED
[ -f "$OUT/summary.json" ] && { echo "done already: $OUT"; exit 0; }
[ -d "$OUT" ] && mv "$OUT" "$OUT.failed.$(date +%s)"
mkdir -p "$(dirname "$OUT")"
case $SET in
  shipped) NAME=gcvrl_adroit_$TASK ;;
  modem) NAME=gcvrl_adroit_${TASK}_modem ;;
  *) echo "unknown demo set $SET (shipped|modem)"; exit 2 ;;
esac
export OMP_NUM_THREADS=1 MKL_NUM_THREADS=1 MUJOCO_GL=egl HF_HUB_OFFLINE=1 PYTHONPATH=$WT
PY=${VENV_PYTHON:-$(cd "$(dirname "$0")/../.." && pwd)/.venv/bin/python}
cd "$WT"
exec nice -n 10 $PY -m lerobot_gcvrl.scripts.train --config_path configs/$TASK/b_bc_cpu.json --seed $SEED \
  --dataset.root=datasets/$NAME --dataset.repo_id=lerobot_gcvrl/$NAME --output_dir "$OUT" \
  --online.agent_steps=0 --online.eval_episodes=20 --online.eval_videos=2 --job_name=bc_${TASK}_${SET}_s$SEED
