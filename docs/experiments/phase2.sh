#!/usr/bin/env bash
# Issue 26, after sweep26.sh: the ν study (Optuna, tuning seed 100, 25k steps, 30 trials), the
# dataset-size ablation (DynE-TD3 with 10k and 25k windows, seeds 0-4, 50k steps) and TD3 to
# 150k on seeds 0-4 (the sweep's 50k runs continued exactly: total_steps is resume-free).
# Resumable: rerun (resume=true on the same dirs; the study replays its trials exactly).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
OUT=$RUNS/null26
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache
common=(env=reacher_vertical obs=state resume=true hydra/launcher=joblib hydra.launcher.n_jobs=2)
log() { echo "$(date -u +%FT%TZ) $*" >> "$OUT/driver.log"; }

# The study runs from the code that has its search space (iso.target in {decoder, both}).
STUDY_CODE=${STUDY_CODE:?set STUDY_CODE to the frozen copy of the study commit}
( . $RUNS/venv2/bin/activate; cd "$STUDY_CODE"
  log "start study ($STUDY_CODE)"
  python sota_scripts/dyne_td3.py -m "${common[@]}" hydra/sweeper=optuna_nu hydra.sweeper.n_jobs=2 \
    seed=100 total_steps=25000 "hydra.sweep.dir=$OUT/study" 'hydra.sweep.subdir=trial${hydra.job.num}' \
    >> "$OUT/study.log" 2>&1
  log "end study rc=$?" )

# The ablation and TD3's longer runs from the sweep's code.
( . $RUNS/venv/bin/activate; cd $RUNS/code_aa6f8c3
  for size in 10000 25000; do
    log "start windows$size"
    python sota_scripts/dyne_td3.py -m "${common[@]}" agent=dyne_td3 iso=none total_steps=50000 \
      embedding.dataset_size=$size seed=0,1,2,3,4 "hydra.sweep.dir=$OUT/windows$size" \
      'hydra.sweep.subdir=seed${seed}' >> "$OUT/windows$size.log" 2>&1
    log "end windows$size rc=$?"
  done
  mkdir -p "$OUT/td3_150k"
  for seed in 0 1 2 3 4; do  # copies of the 50k runs, continued (the originals stay at 50k)
    [ -d "$OUT/td3_150k/seed$seed" ] || cp -a "$OUT/td3/seed$seed" "$OUT/td3_150k/seed$seed"
  done
  log "start td3_150k"
  python sota_scripts/dyne_td3.py -m "${common[@]}" agent=td3 total_steps=150000 seed=0,1,2,3,4 \
    "hydra.sweep.dir=$OUT/td3_150k" 'hydra.sweep.subdir=seed${seed}' >> "$OUT/td3_150k.log" 2>&1
  log "end td3_150k rc=$?" )
log "phase2 done"
