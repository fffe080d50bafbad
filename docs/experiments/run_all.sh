#!/usr/bin/env bash
# The queued experiments, in order, each resumable: rerun this after an interruption.
#   cd "$RUNS" && RUNS=$PWD nohup setsid ./run_all.sh > run_all.out 2>&1 < /dev/null &
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
export RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
# The runs that finished on earlier machines (docs/experiments/finished.txt, copied here with the
# drivers): lanes.sh skips those whose directories are gone, their curves being committed.
export FINISHED=${FINISHED:-$RUNS/finished.txt}
[ -f "$FINISHED" ] || { echo "FINISHED=$FINISHED: no such file (copy docs/experiments/finished.txt)"; exit 2; }
cd "$RUNS"
# sweep26.sh is Hydra multiruns, which cannot skip a run: run it unless its last run is listed
# (its sweeps run in order, so every earlier run had finished).
grep -qxF null26/isoenc_acting/seed9 "$FINISHED" || ./sweep26.sh
STUDY_CODE=$(cat "$RUNS/NEW_CODE") ./phase2.sh
./tuned26.sh  # issue 26's tuned reruns before issue 28's long runs
CODE28=$(cat "$RUNS/NEW_CODE") ./phase3.sh
