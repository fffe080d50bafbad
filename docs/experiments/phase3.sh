#!/usr/bin/env bash
# Issue 28, after phase2.sh: HalfCheetah-v5, one factor at a time from DynE's default (3 seeds,
# 200k steps, each decoder's geometry in its artifact), beside TD3, then a diagnosis outside the
# rule (the decoder without its norm term, eta=0); then the best combination by the rule fixed in
# README.md before these runs ended (combine_factors.py: it and TD3 on the fresh seeds 3-5); then
# Hopper-v5's matched baselines (current and paper_2018 TD3 settings, TD3 and DynE-TD3, 4 seeds,
# 300k steps). Two lanes (lanes.sh), factors first: they decide what follows.
# The runs come from CODE28; the rule's script from TOOLS28, a frozen checkout of a main commit
# that has it, run with venv2's packages.
# Resumable: rerun (resume=true on the same dirs; the rule decides again from the same runs).
set -uo pipefail
# RUNS: the folder outside the repository that holds the frozen code copies, venvs, cache, outputs.
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
OUT=$RUNS/gym28
CODE=${CODE28:?set CODE28 to the frozen copy of the commit with the factor settings}
TOOLS=${TOOLS28:-$RUNS/code_tools28}
export OMP_NUM_THREADS=1 MUJOCO_GL=egl DYNE_CACHE=$RUNS/cache LOG=$OUT/driver.log
log() { echo "$(date -u +%FT%TZ) $*" >> "$LOG"; }
mkdir -p "$OUT"
factors=$OUT/phase3.jobs
while read -r name overrides; do for seed in 0 1 2; do
  echo "dyne_td3 $OUT/halfcheetah_$name/seed$seed env=halfcheetah total_steps=200000 seed=$seed" \
       "$overrides"
done; done > "$factors" <<'FACTORS'
td3 agent=td3
dyne agent=dyne_td3
latent12 agent=dyne_td3 embedding.embed_dim=12
latent24 agent=dyne_td3 embedding.embed_dim=24
k2 agent=dyne_td3 embedding.k=2
ou agent=dyne_td3 embedding.behaviour=ou
quantile_box agent=dyne_td3 agent.latent_box=quantile
FACTORS
# A diagnosis added on 2026-12-18, after the rule was fixed and before its factors had all ended,
# so not one of its candidates: the decoder without eq. 3's norm term (embedding.eta=0; its
# decoders, trained first with train_embedding.py, give back the data's action magnitude, the
# default's a third of it). In the factor lanes, after them; outside the halfcheetah_* glob that
# the rule reads (an older naming would file it under DynE-TD3).
for seed in 0 1 2; do
  echo "dyne_td3 $OUT/diag_halfcheetah_eta0/seed$seed env=halfcheetah total_steps=200000" \
       "seed=$seed agent=dyne_td3 embedding.eta=0"
done >> "$factors"
hopper=$OUT/hopper.jobs
for profile in current paper_2018; do for agent in td3 dyne_td3; do for seed in 0 1 2 3; do
  echo "dyne_td3 $OUT/hopper_$profile/$agent/seed$seed env=hopper env/td3=$profile" \
       "total_steps=300000 agent=$agent seed=$seed"
done; done; done > "$hopper"
. "$RUNS/venv2/bin/activate" && cd "$CODE" || exit 1
log "start phase3 factor lanes ($CODE)"
"$RUNS/lanes.sh" "$factors"
log "end phase3 factor lanes rc=$? (non-zero: a job failed, see its line above)"
# The rule on every factor run (an unfinished or missing one stops it, naming the run: then no
# combination runs until a rerun of this driver has finished them); its files in $OUT/best/, not
# beside the run groups (their glob would read the curves file back as runs). PYTHONPATH first:
# the frozen checkout's package, not the one venv2 installed.
# A rerun appends its decision (from the same runs, the same) to the log, under its date. plot.py's
# statistics are since 100k, so that its paired Δ column is the one the rule reads.
# The factor runs that finished on an earlier machine (skipped by lanes.sh) are in the committed
# curves file, COMMITTED28 (docs/curves/halfcheetah_factors.csv, copied here): the export merges
# into it (a run here must reproduce its committed curve).
best=$OUT/best
mkdir -p "$best"
committed=${COMMITTED28:-$RUNS/committed/halfcheetah_factors.csv}
if [ -f "$committed" ] && [ ! -f "$best/halfcheetah_factors.csv" ]; then
  cp "$committed" "$best/halfcheetah_factors.csv"
fi
echo "== $(date -u +%FT%TZ)" >> "$best/decision.log"
shopt -s nullglob
factor_dirs=("$OUT"/halfcheetah_*)  # none here (all finished elsewhere): the merged file alone
shopt -u nullglob
[ ${#factor_dirs[@]} -gt 0 ] || factor_dirs=("$best/halfcheetah_factors.csv")
if PYTHONPATH=$TOOLS python "$TOOLS/sota_scripts/plot.py" "${factor_dirs[@]}" --out "$best" \
     --name halfcheetah_factors --steps 50000,100000,150000,200000 --since 100000 \
     --revision f8fa383 --merge --export "$best/halfcheetah_factors.csv" \
     >> "$best/decision.log" 2>&1 &&
   PYTHONPATH=$TOOLS python "$TOOLS/sota_scripts/combine_factors.py" \
     "$best/halfcheetah_factors.csv" --jobs "$best/fresh.jobs" --runs-dir "$OUT/fresh" \
     >> "$best/decision.log" 2>&1; then
  if [ -s "$best/fresh.jobs" ]; then
    log "start best-combination lanes ($(wc -l < "$best/fresh.jobs") runs; $best/decision.log)"
    "$RUNS/lanes.sh" "$best/fresh.jobs"
    log "end best-combination lanes rc=$? (non-zero: a job failed, see its line above)"
  else
    log "best combination: no factor has a positive mean, none is run ($best/decision.log)"
  fi
else
  log "best combination: the rule did not run, see $best/decision.log"
fi
log "start phase3 Hopper lanes ($CODE)"
"$RUNS/lanes.sh" "$hopper"
log "end phase3 Hopper lanes rc=$? (non-zero: a job failed, see its line above); phase3 done"
