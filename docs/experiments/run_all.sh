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
# sweep26.sh is Hydra multiruns, which cannot skip a run: run it unless all its 100 runs are
# listed (7 variants x seeds 0-9, and the null's 3 decoder draws of each seed).
sweep26_listed() {
  local seed group draw
  for seed in 0 1 2 3 4 5 6 7 8 9; do
    for group in dyne_td3 td3 iso_paper iso_acting harmonic_acting isoenc_paper isoenc_acting; do
      grep -qxF "null26/$group/seed$seed" "$FINISHED" || return 1
    done
    for draw in 1 2 3; do grep -qxF "null26/null/seed${seed}_dseed$draw" "$FINISHED" || return 1; done
  done
}
sweep26_listed || ./sweep26.sh
STUDY_CODE=$(cat "$RUNS/NEW_CODE") ./phase2.sh
./tuned26.sh  # issue 26's tuned reruns before issue 28's long runs
CODE28=$(cat "$RUNS/NEW_CODE") ./phase3.sh
