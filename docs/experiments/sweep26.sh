#!/usr/bin/env bash
# Issue 26: ReacherVertical from states, 50k steps, 10 seeds, every variant and the nu = 0 null,
# from the frozen main commit aa6f8c3. Resumable: rerun this script (resume=true on the same dirs).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
CODE=$RUNS/code_aa6f8c3
OUT=$RUNS/null26
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache
. $RUNS/venv/bin/activate
cd "$CODE"
SEEDS=${SEEDS:-0,1,2,3,4,5,6,7,8,9}
common=(env=reacher_vertical obs=state total_steps=50000 resume=true
        hydra/launcher=joblib hydra.launcher.n_jobs=2)
sweep() {  # name, overrides...
  local name=$1; shift
  echo "$(date -u +%FT%TZ) start $name" >> "$OUT/driver.log"
  python sota_scripts/dyne_td3.py -m "${common[@]}" "$@" \
    "hydra.sweep.dir=$OUT/$name" >> "$OUT/$name.log" 2>&1
  echo "$(date -u +%FT%TZ) end $name rc=$?" >> "$OUT/driver.log"
}
mkdir -p "$OUT"
sweep dyne_td3 agent=dyne_td3 iso=none "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
sweep null agent=dyne_td3 iso=none "seed=$SEEDS" embedding.decoder_seed=1,2,3 \
  'hydra.sweep.subdir=seed${seed}_dseed${embedding.decoder_seed}'
sweep td3 agent=td3 "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
sweep iso_paper agent=dyne_td3 iso=iso "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
sweep iso_acting agent=dyne_td3 iso=iso iso.decoder_coeff=0.01 "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
sweep harmonic_acting agent=dyne_td3 iso=harmonic iso.decoder_coeff=0.1 "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
sweep isoenc_paper agent=dyne_td3 iso=iso iso.target=both "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
sweep isoenc_acting agent=dyne_td3 iso=iso iso.target=both iso.encoder_coeff=0.01 "seed=$SEEDS" 'hydra.sweep.subdir=seed${seed}'
echo "$(date -u +%FT%TZ) all done" >> "$OUT/driver.log"
