#!/usr/bin/env bash
# The queued experiments, in order, each resumable: rerun this after an interruption.
#   cd /work/runs && nohup setsid ./run_all.sh > run_all.out 2>&1 < /dev/null &
set -uo pipefail
cd /work/runs
./sweep26.sh
STUDY_CODE=$(cat /work/runs/NEW_CODE) ./phase2.sh
CODE28=$(cat /work/runs/NEW_CODE) ./phase3.sh
