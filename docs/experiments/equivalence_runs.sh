#!/usr/bin/env bash
# Usage: VENV=/path/to/venv equivalence_runs.sh CODE_DIR OUT_DIR: tiny TD3, DynE-TD3 (default and
# iso-harmonic-enc) and DynE-SAC runs of the code in CODE_DIR (a checkout of any commit), to compare
# eval.csv and cache keys byte for byte between two commits: cmp A/td3/eval.csv B/td3/eval.csv, ...
set -euo pipefail
CODE=$1; OUT=$2
. "${VENV:-.venv}/bin/activate"  # a venv with this project installed (any commit)
export PYTHONPATH=$CODE MUJOCO_GL=egl OMP_NUM_THREADS=1
cd "$CODE"
TINY="embedding.dataset_size=500 embedding.data_envs=20 embedding.encoder_epochs=1 embedding.windows_per_epoch=256 embedding.decoder_epochs=1 embedding.decoder_steps_per_epoch=5 embedding.stats_batches=2"
AG="total_steps=600 eval_every=200 eval_episodes=2 device=cpu cache_dir=$OUT/cache"
python sota_scripts/dyne_td3.py agent=td3 $AG agent.init_random_steps=100 hydra.run.dir=$OUT/td3 > $OUT/td3.log 2>&1
python sota_scripts/dyne_td3.py agent=dyne_td3 $TINY $AG agent.init_random_steps=100 hydra.run.dir=$OUT/dyne > $OUT/dyne.log 2>&1
python sota_scripts/dyne_td3.py agent=dyne_td3 iso=harmonic iso.target=both $TINY $AG hydra.run.dir=$OUT/iso > $OUT/iso.log 2>&1
python sota_scripts/dyne_sac.py $TINY total_steps=600 eval_every=200 eval_episodes=2 device=cpu cache_dir=$OUT/cache hydra.run.dir=$OUT/sac > $OUT/sac.log 2>&1
echo done
