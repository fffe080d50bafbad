#!/usr/bin/env bash
# The committed curves, plots and tables from the runs under $RUNS, as far as they have got:
# each group's per-run curves to docs/curves/<group>.csv (plot.py --export, with the code revision
# the runs came from), the geometry of each DynE run's decoder to docs/curves/<group>_geometry.csv
# (--geometry; the artifacts the runs' logs name must be in the cache), for the gym groups the
# actions each run executed to docs/curves/<group>_actions.csv (--actions) and its plot to
# docs/<group>.png, then every marked table in docs/ from the
# curves files (tables.py). Run it from the repository root in the project's venv; groups without
# runs yet, or without a finished one, are skipped; runs in progress are left out (plot.py
# --finished names them). The files are merged into (--merge): a run whose directory is gone
# (finished on an earlier machine) keeps its committed rows, and a run here must reproduce its
# committed curve to the last bit. The runs that finished and that a curves file now holds are
# added to docs/experiments/finished.txt, which lanes.sh skips on a new machine; the ν study's
# complete trials to its ledger, docs/experiments/nu_study_ledger.csv (study.py --ledger), which
# its replay must match.
#   RUNS=$HOME/runs bash docs/experiments/refresh_docs.sh
set -euo pipefail
RUNS=${RUNS:?set RUNS, e.g. RUNS=$HOME/runs}
export MUJOCO_GL=egl
group() {  # name, revision, plot options (up to --), run dirs
  local name=$1 revision=$2; shift 2
  local options=()
  while [ "$1" != "--" ]; do options+=("$1"); shift; done; shift
  local dirs=()
  for dir in "$@"; do [ -e "$dir" ] && dirs+=("$dir"); done
  if [ ${#dirs[@]} -eq 0 ]; then echo "skip $name: no runs yet"; return; fi
  local said
  said=$(python sota_scripts/plot.py "${dirs[@]}" --out docs --name "$name" "${options[@]}" \
    --finished --merge --export "docs/curves/$name.csv" \
    --geometry "docs/curves/${name}_geometry.csv" --revision "$revision")  # its failure fails
  grep '^left out' <<< "$said" || true
  # Runs begun, none finished (and nothing committed): plot.py wrote nothing (its NOTHING_FINISHED).
  if grep -q '^no finished runs' <<< "$said"; then
    echo "skip $name: no finished runs yet"
    return
  fi
  echo "$name: ${#dirs[@]} sweeps -> docs/curves/$name{,_geometry}.csv, docs/$name.png"
}
# The runs of some variants of a committed curves file (a table's baselines, whose directories
# may be gone), as a curves file to plot beside new runs: source, out file, variants.
pick() {
  python - "$@" <<'PY'
import sys
from dyne_torchrl.results.runs import read_curves, write_curves
source, out, *variants = sys.argv[1:]
write_curves([run for run in read_curves(source) if run.variant in variants], out)
PY
}
picked=$(mktemp -d)
trap 'rm -rf "$picked"' EXIT
V=$RUNS/null26
# The ν study's history and plot, once it has ended (Optuna's record is written last; study.py
# checks the trials against it); RESULTS' study table and tuned claims read docs/study/.
# While it runs, its ledger: the trials complete by now recorded, so that a study replayed on a
# new machine (its trials are not skipped) is checked trial by trial against the record (a trial's
# settings as soon as it has started, its result once complete; a difference stops this script).
shopt -s nullglob
started=("$V"/study/trial*/.hydra/config.yaml)
shopt -u nullglob
if [ ${#started[@]} -gt 0 ]; then
  python sota_scripts/study.py "$V/study" --out "$picked/progress" --revision f8fa383 \
    --ledger docs/experiments/nu_study_ledger.csv | grep '^Ledger'
fi
if [ -f "$V/study/optimization_results.yaml" ]; then
  python sota_scripts/study.py "$V/study" --out docs/study/nu_study --revision f8fa383 > /dev/null
  echo "study: $V/study -> docs/study/nu_study.{csv,png}"
fi
# tuned_<kind>: the study's best of each kind rerun on seeds 0-9 (tuned26.sh), same code.
group vertical_null_50k aa6f8c3 --steps 1000,9000,15000,24000,49000,50000 -- \
  "$V/td3" "$V/dyne_td3" "$V/null" "$V/iso_paper" "$V/iso_acting" "$V/harmonic_acting" \
  "$V/isoenc_paper" "$V/isoenc_acting" "$V/isolog_paper" "$V"/tuned_*
# The same runs against all the env steps they used (the embedding's random steps first).
python sota_scripts/plot.py docs/curves/vertical_null_50k.csv --interaction --out docs \
  --name vertical_null_50k_interaction --steps 50000,400000,450000 > /dev/null
# These two only once their own runs exist (else they would plot the sweep's runs alone). In
# vertical_interaction's own .md the statistics keep the longest runs only (TD3 to 150k): its
# comparison at equal interaction is RESULTS' curves table at chosen steps.
# The sweep's DynE-TD3 (and TD3) runs come from its committed curves file: their directories
# are not needed (nor, on a new machine, here). The ablation takes DynE-TD3's null draws too:
# at equal RL steps each windows run is measured against its seed's null mean (issue 26 item 1).
if [ -d "$V/windows10000" ] || [ -f docs/curves/vertical_interaction.csv ]; then
  pick docs/curves/vertical_null_50k.csv "$picked/dyne.csv" DynE-TD3 "DynE-TD3 (null)"
  group vertical_interaction aa6f8c3 --interaction --baseline TD3 \
    --steps 40000,90000,100000,150000,400000,450000 -- \
    "$V/td3_150k" "$picked/dyne.csv" "$V/windows10000" "$V/windows25000"
fi
if [ -d "$V/dyne_sac" ] || [ -f docs/curves/vertical_sac_25k.csv ]; then
  pick docs/curves/vertical_null_50k.csv "$picked/baselines.csv" TD3 DynE-TD3
  group vertical_sac_25k aa6f8c3 --until 25000 --steps 1000,5000,9000,15000,20000,25000 -- \
    "$picked/baselines.csv" "$V/dyne_sac"
fi
G=$RUNS/gym28
# The gym groups also keep the raw actions each run executed (read back from its replay rows, a
# DynE run's decoded through its decoder) and its decoder's reach: how far from rest each acts.
# The factor group takes phase3.sh's diagnosis runs too (diag_halfcheetah_*: not the rule's).
group halfcheetah_factors f8fa383 --actions docs/curves/halfcheetah_factors_actions.csv \
  --baseline TD3 --steps 25000,50000,100000,150000,200000 --anchors docs/anchors/td3_tianshou2021.csv -- \
  "$G"/halfcheetah_* "$G"/diag_halfcheetah_*
# Sample accounting (issue 28 item 3): the same runs against every env step they used, the
# embedding's random steps first (400k at k = 4, 200k at k = 2): TD3's 200k end before any DynE
# run's RL begins. Only from a committed curves file (plot.py reads it alone).
interaction() {  # curves file name, steps
  [ -f "docs/curves/$1.csv" ] || return 0
  python sota_scripts/plot.py "docs/curves/$1.csv" --interaction --out docs \
    --name "$1_interaction" --steps "$2" > /dev/null
  echo "$1: docs/curves/$1.csv -> docs/$1_interaction.{md,png}"
}
interaction halfcheetah_factors 200000,300000,400000,600000
# The best combination and TD3 on the fresh seeds 3-5 (phase3.sh, by the rule of combine_factors.py).
group halfcheetah_fresh f8fa383 --actions docs/curves/halfcheetah_fresh_actions.csv \
  --baseline TD3 --steps 25000,50000,100000,150000,200000 --anchors docs/anchors/td3_tianshou2021.csv -- "$G/fresh"
group hopper_current f8fa383 --actions docs/curves/hopper_current_actions.csv \
  --baseline TD3 --steps 50000,100000,200000,300000 --anchors docs/anchors/td3_tianshou2021.csv -- "$G/hopper_current"
group hopper_paper_2018 f8fa383 --actions docs/curves/hopper_paper_2018_actions.csv \
  --baseline TD3 --steps 50000,100000,200000,300000 --anchors docs/anchors/td3_fujimoto2018.csv -- "$G/hopper_paper_2018"
interaction hopper_current 300000,400000,500000,700000
interaction hopper_paper_2018 300000,400000,500000,700000
finished=()
for folder in "$V" "$G"; do [ -d "$folder" ] && finished+=("$folder"); done
curves=()  # the curves files (not the geometry and actions files beside them)
for file in docs/curves/*.csv; do
  [[ $file == *_geometry.csv || $file == *_actions.csv ]] || curves+=("$file")
done
if [ ${#finished[@]} -gt 0 ]; then
  python sota_scripts/finished_runs.py "${finished[@]}" --root "$RUNS" \
    --curves "${curves[@]}" --into docs/experiments/finished.txt
fi
# Last, so that everything above is done when it fails: it exits 1 on a file under docs/ that no
# link from README.md or docs/RESULTS.md reaches, e.g. a new group's plot and curves file, until
# the section they belong to links them (then run tables.py again).
python sota_scripts/tables.py
