#!/usr/bin/env bash
# chain.sh <run-dir to wait for> "WT VARIANT TASK SEED STEPS [CONFIG]|..." : once that run has finished (summary.json
# written and no process on it), the items run one after another through run_one.sh (beside this script).
set -u
WAIT=$1; shift
while [ ! -f "$WAIT/summary.json" ] || pgrep -f "output_dir $WAIT " >/dev/null || pgrep -f "$WAIT/checkpoints" >/dev/null; do sleep 30; done
IFS='|' read -ra ITEMS <<< "$*"
for item in "${ITEMS[@]}"; do
  read -r WT VARIANT TASK SEED STEPS CONFIG <<< "$item"
  LOG=${FIDELITY_ROOT:-/root/fidelity}/${VARIANT}_${TASK}_s${SEED}.log
  CONFIG=${CONFIG:-$TASK} "$(dirname "$0")/run_one.sh" "$WT" "$VARIANT" "$TASK" "$SEED" "$STEPS" >> "$LOG" 2>&1 < /dev/null
done
