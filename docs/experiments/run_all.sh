#!/usr/bin/env bash
# The queued experiments, in order, each resumable: rerun this after an interruption.
#   cd "$RUNS" && RUNS=$PWD nohup setsid ./run_all.sh > run_all.out 2>&1 < /dev/null &
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
export RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
cd "$RUNS"
./sweep26.sh
STUDY_CODE=$(cat "$RUNS/NEW_CODE") ./phase2.sh
./tuned26.sh  # issue 26's tuned reruns before issue 28's long runs
CODE28=$(cat "$RUNS/NEW_CODE") ./phase3.sh
