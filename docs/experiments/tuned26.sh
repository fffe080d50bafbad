#!/usr/bin/env bash
# Issue 26, after phase2.sh's study: the best configuration of each kind (study.py --jobs) rerun on
# the reported seeds 0-9, which no trial used, from the sweep's code (aa6f8c3), so that they sit
# beside DynE-TD3 and its null on those seeds; two lanes. From the study's trials, its history and
# plot also go to $OUT/nu_study.{csv,png} (refresh_docs.sh writes docs/study/). study.py comes from a frozen
# checkout of a main commit that has --jobs and reads a study CSV ($RUNS/code_tools), run with
# venv2's packages.
# Resumable: rerun (the job file is written again from the same study, the runs resume).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
OUT=$RUNS/null26
TOOLS=${TOOLS:-$RUNS/code_tools}
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache LOG=$OUT/driver.log
log() { echo "$(date -u +%FT%TZ) $*" >> "$LOG"; }
# The ended study's trials (Optuna's record written last), or where they are not here (it ended
# on an earlier machine: phase2.sh does not run it again) its committed history, COMMITTED_STUDY:
# the same best of each kind, the same jobs. With neither, study.py says what is missing.
committed_study=${COMMITTED_STUDY:-$RUNS/committed/nu_study.csv}
if [ ! -f "$OUT/study/optimization_results.yaml" ] && [ -f "$committed_study" ]; then
  study=("$committed_study")
else
  study=("$OUT/study" --out "$OUT/nu_study" --revision f8fa383)
fi
( . "$RUNS/venv2/bin/activate" || exit 1
  # PYTHONPATH first: the frozen checkout's package, not the one venv2 installed.
  PYTHONPATH=$TOOLS python "$TOOLS/sota_scripts/study.py" "${study[@]}" \
    --jobs "$OUT/tuned.jobs" --runs-dir "$OUT" >> "$OUT/tuned.log" 2>&1 ) || {
  log "tuned: study.py failed, see $OUT/tuned.log"; exit 1; }
( . "$RUNS/venv/bin/activate" && cd "$RUNS/code_aa6f8c3" || exit 1
  log "start tuned lanes ($(wc -l < "$OUT/tuned.jobs") runs)"
  "$RUNS/lanes.sh" "$OUT/tuned.jobs"
  rc=$?
  log "end tuned lanes rc=$rc (non-zero: a job failed, see its line above)" )
