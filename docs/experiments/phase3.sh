#!/usr/bin/env bash
# Issue 28, after phase2.sh: HalfCheetah-v5, one factor at a time from DynE's default (3 seeds,
# 200k steps, each decoder's geometry in its artifact), beside TD3; then Hopper-v5's matched
# baselines (current and paper_2018 TD3 settings, TD3 and DynE-TD3, 4 seeds, 300k steps). Two
# lanes (lanes.sh), factors first.
# Resumable: rerun (resume=true on the same dirs).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
OUT=$RUNS/gym28
CODE=${CODE28:?set CODE28 to the frozen copy of the commit with the factor settings}
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache LOG=$OUT/driver.log
mkdir -p "$OUT"
jobs=$OUT/phase3.jobs
{ while read -r name overrides; do for seed in 0 1 2; do
    echo "dyne_td3 $OUT/halfcheetah_$name/seed$seed env=halfcheetah total_steps=200000 seed=$seed" \
         "$overrides"
  done; done <<'FACTORS'
td3 agent=td3
dyne agent=dyne_td3
latent12 agent=dyne_td3 embedding.embed_dim=12
latent24 agent=dyne_td3 embedding.embed_dim=24
k2 agent=dyne_td3 embedding.k=2
ou agent=dyne_td3 embedding.behaviour=ou
quantile_box agent=dyne_td3 agent.latent_box=quantile
FACTORS
  for profile in current paper_2018; do for agent in td3 dyne_td3; do for seed in 0 1 2 3; do
    echo "dyne_td3 $OUT/hopper_$profile/$agent/seed$seed env=hopper env/td3=$profile" \
         "total_steps=300000 agent=$agent seed=$seed"
  done; done; done; } > "$jobs"
. "$RUNS/venv2/bin/activate" && cd "$CODE" || exit 1
echo "$(date -u +%FT%TZ) start phase3 lanes ($CODE)" >> "$LOG"
"$RUNS/lanes.sh" "$jobs"
rc=$?
echo "$(date -u +%FT%TZ) phase3 done rc=$rc (non-zero: a job failed, see its line above)" >> "$LOG"
