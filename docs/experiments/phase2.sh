#!/usr/bin/env bash
# Issue 26, after sweep26.sh: iso-log-TD3 at the paper's ν (seeds 0-9, two lanes), then on two
# lanes (lanes.sh) the dataset-size ablation (DynE-TD3 with 10k and 25k windows, seeds 0-4,
# 50k steps), DynE-SAC on seeds 0-9 (25k steps, beside the sweep's DynE-TD3 runs cut at 25k) and
# TD3 to 150k on seeds 0-4 (from step 0: their first 50k steps are the sweep's runs, bit for bit;
# a copy of a 50k run continued would look finished at 50k until it resumed); then the ν study
# (Optuna, tuning seed 100, 25k steps, 30 trials): last, since its trials are not skipped on a
# new machine (a Hydra multirun) while the lanes' finished runs are.
# Resumable: rerun (resume=true on the same dirs; the study replays its trials exactly).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
OUT=$RUNS/null26
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache LOG=$OUT/driver.log
common=(env=reacher_vertical obs=state resume=true hydra/launcher=joblib hydra.launcher.n_jobs=2)
log() { echo "$(date -u +%FT%TZ) $*" >> "$LOG"; }

# First the last claim of the seed's Fig. 4 ("iso and iso-log-TD3 show faster learning"):
# iso-log-TD3 at the paper's ν_d on seeds 0-9, from the sweep's code, beside its other rows.
jobs=$OUT/isolog.jobs
for seed in 0 1 2 3 4 5 6 7 8 9; do
  echo "dyne_td3 $OUT/isolog_paper/seed$seed env=reacher_vertical obs=state agent=dyne_td3" \
       "iso=log total_steps=50000 seed=$seed"
done > "$jobs"
( . "$RUNS/venv/bin/activate" && cd "$RUNS/code_aa6f8c3" || exit 1
  log "start isolog lanes"
  "$RUNS/lanes.sh" "$jobs"
  rc=$?
  log "end isolog lanes rc=$rc (non-zero: a job failed, see its line above)" )

# The ablation, DynE-SAC and TD3's longer runs from the sweep's code.
jobs=$OUT/phase2.jobs
{ for size in 10000 25000; do for seed in 0 1 2 3 4; do
    echo "dyne_td3 $OUT/windows$size/seed$seed env=reacher_vertical obs=state agent=dyne_td3" \
         "iso=none total_steps=50000 embedding.dataset_size=$size seed=$seed"
  done; done
  for seed in 0 1 2 3 4 5 6 7 8 9; do
    echo "dyne_sac $OUT/dyne_sac/seed$seed env=reacher_vertical obs=state seed=$seed"
  done
  for seed in 0 1 2 3 4; do
    echo "dyne_td3 $OUT/td3_150k/seed$seed env=reacher_vertical obs=state agent=td3" \
         "total_steps=150000 seed=$seed"
  done; } > "$jobs"
( . "$RUNS/venv/bin/activate" && cd "$RUNS/code_aa6f8c3" || exit 1
  log "start phase2 lanes"
  "$RUNS/lanes.sh" "$jobs"
  rc=$?
  log "end phase2 lanes rc=$rc (non-zero: a job failed, see its line above)" )
# The study runs from the code that has its search space (iso.target in {decoder, both}).
# Once it has ended, its history is committed (docs/study/nu_study.csv, copied to COMMITTED_STUDY):
# then it is not run again (3-4 h on a new machine), and tuned26.sh reads that history where the
# trials are gone or unfinished here.
STUDY_CODE=${STUDY_CODE:?set STUDY_CODE to the frozen copy of the study commit}
committed_study=${COMMITTED_STUDY:-$RUNS/committed/nu_study.csv}
if [ -f "$committed_study" ]; then
  log "study: ended, its history in $committed_study; not run again"
else
  ( . "$RUNS/venv2/bin/activate" && cd "$STUDY_CODE" || exit 1
    log "start study ($STUDY_CODE)"
    python sota_scripts/dyne_td3.py -m "${common[@]}" hydra/sweeper=optuna_nu hydra.sweeper.n_jobs=2 \
      seed=100 total_steps=25000 "hydra.sweep.dir=$OUT/study" 'hydra.sweep.subdir=trial${hydra.job.num}' \
      >> "$OUT/study.log" 2>&1
    rc=$?
    log "end study rc=$rc" )
fi

log "phase2 done"
