#!/usr/bin/env bash
# Issue 28, after phase2.sh: HalfCheetah-v5, one factor at a time from DynE's default (3 seeds,
# 200k steps, each decoder's geometry in its artifact), beside TD3; then Hopper-v5's matched
# baselines (current and paper_2018 TD3 settings, TD3 and DynE-TD3, 4 seeds, 300k steps).
# Resumable: rerun (resume=true on the same dirs).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
OUT=$RUNS/gym28
CODE=${CODE28:?set CODE28 to the frozen copy of the commit with the factor settings}
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache
. $RUNS/venv2/bin/activate
cd "$CODE"
mkdir -p "$OUT"
log() { echo "$(date -u +%FT%TZ) $*" >> "$OUT/driver.log"; }
L=(resume=true hydra/launcher=joblib hydra.launcher.n_jobs=2)
cheetah() {  # name, overrides...
  local name=$1; shift
  log "start $name"
  python sota_scripts/dyne_td3.py -m env=halfcheetah total_steps=200000 seed=0,1,2 "${L[@]}" "$@" \
    'hydra.sweep.subdir=seed${seed}' \
    "hydra.sweep.dir=$OUT/halfcheetah_$name" >> "$OUT/halfcheetah_$name.log" 2>&1
  log "end $name rc=$?"
}
cheetah td3 agent=td3
cheetah dyne agent=dyne_td3
cheetah latent12 agent=dyne_td3 embedding.embed_dim=12
cheetah latent24 agent=dyne_td3 embedding.embed_dim=24
cheetah k2 agent=dyne_td3 embedding.k=2
cheetah ou agent=dyne_td3 embedding.behaviour=ou
cheetah quantile_box agent=dyne_td3 agent.latent_box=quantile
for profile in current paper_2018; do
  log "start hopper $profile"
  python sota_scripts/dyne_td3.py -m env=hopper env/td3=$profile total_steps=300000 \
    agent=td3,dyne_td3 seed=0,1,2,3 "${L[@]}" 'hydra.sweep.subdir=${agent.name}/seed${seed}' \
    "hydra.sweep.dir=$OUT/hopper_$profile" >> "$OUT/hopper_$profile.log" 2>&1
  log "end hopper $profile rc=$?"
done
log "phase3 done"
