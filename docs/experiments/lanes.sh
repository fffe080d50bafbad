#!/usr/bin/env bash
# Runs the jobs of a file on two lanes (one per core), each line "SCRIPT RUN_DIR OVERRIDES...":
# sota_scripts/SCRIPT.py resume=true hydra.run.dir=RUN_DIR OVERRIDES, its output in RUN_DIR.log,
# from the current directory (a frozen code copy, its venv active). A lane takes the next job as
# soon as its own ends: a Hydra multirun of 3 or 5 seeds on 2 joblib workers leaves a core idle
# for the odd seed's whole run (7 factors x 3 seeds: 14 rounds there, 11 here). Resumable: rerun
# it, a finished run resumes at its last step and exits. A job line is split on whitespace and
# passed as it is (no quotes, no expansion): overrides and paths must hold no spaces. Set
# OMP_NUM_THREADS=1 (as the phase drivers do), else each lane's torch takes every core. Exits
# non-zero when any job failed; each job's status is in the log. FINISHED=FILE (optional): a list
# of runs that finished on an earlier machine (sota_scripts/finished_runs.py, paths relative to
# $RUNS; docs/experiments/finished.txt): a job of a listed run whose directory is not here is
# skipped and logged, its curves being committed already (plot.py --export --merge keeps them);
# to run a listed run again on purpose, remove its line from the list first.
#   OMP_NUM_THREADS=1 LOG=$OUT/driver.log [FINISHED=FILE RUNS=DIR] ./lanes.sh JOBFILE [LANES]
set -uo pipefail
JOBS=${1:?usage: LOG=FILE lanes.sh JOBFILE [LANES]}
LANES=${2:-2}
export LOG=${LOG:?set LOG to the driver log}
export FINISHED=${FINISHED:-}
if [ -n "$FINISHED" ]; then
  [ -f "$FINISHED" ] || { echo "FINISHED=$FINISHED: no such file" >&2; exit 2; }
  export RUNS=${RUNS:?set RUNS: the paths of FINISHED are relative to it}
fi
run_one() {
  local words
  read -ra words <<< "$1"
  local script=${words[0]} dir=${words[1]}
  if [ -n "$FINISHED" ] && [ ! -e "$dir" ] && grep -qxF "${dir#"$RUNS"/}" "$FINISHED"; then
    echo "$(date -u +%FT%TZ) skip $dir: finished on an earlier machine ($FINISHED)" >> "$LOG"
    return 0
  fi
  mkdir -p "$(dirname "$dir")"
  echo "$(date -u +%FT%TZ) start $dir" >> "$LOG"
  python "sota_scripts/$script.py" resume=true "hydra.run.dir=$dir" "${words[@]:2}" \
    >> "$dir.log" 2>&1
  local rc=$?  # before any other command (a $(date) would reset it)
  echo "$(date -u +%FT%TZ) end $dir rc=$rc" >> "$LOG"
  return $rc
}
export -f run_one
grep -v -e '^[[:space:]]*#' -e '^[[:space:]]*$' "$JOBS" \
  | xargs -d '\n' -P "$LANES" -I{} bash -c 'run_one "$1"' _ {}
