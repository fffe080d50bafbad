"""HalfCheetah's best combination from its factor runs, by the rule fixed before they ended.

    python sota_scripts/combine_factors.py docs/curves/halfcheetah_factors.csv
    python sota_scripts/combine_factors.py $RUNS/gym28/best/halfcheetah_factors.csv \
        --jobs $RUNS/gym28/best/fresh.jobs --runs-dir $RUNS/gym28/fresh

Reads the factor runs' curves (``plot.py --export`` of ``phase3.sh``'s HalfCheetah runs), scores
each factor against DynE-TD3 on seeds 0-2 since 100k (runs that reached 200k only) and applies
the rule of ``dyne_torchrl.results.combination`` (a factor with a positive mean paired Δ joins;
the better of the latent sizes; the latent capped at k x A); prints each factor's Δ, whether it
joins and the combination. ``--jobs FILE --runs-dir DIR`` also writes the combination's and
TD3's runs on the fresh seeds 3-5 (200k steps; ``DIR/combination/seed<s>``, ``DIR/td3/seed<s>``)
as a job file for ``docs/experiments/lanes.sh``; with no combination the file is written empty
(nothing to run).
An incomplete factor set or bad input exits with status 2 before anything is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dyne_torchrl.checkpoint import atomic_file
from dyne_torchrl.results.combination import (
    FRESH_SEEDS,
    Combination,
    choose_combination,
    decision_table,
    factor_deltas,
)
from dyne_torchrl.results.runs import load_runs
from dyne_torchrl.results.variants import ResultsError

#: The fresh runs' task and budget: the factor runs'.
JOB_ARGS = "env=halfcheetah total_steps=200000"


def fresh_jobs(combination: Combination, runs_dir: Path, job_args: str = JOB_ARGS) -> list[str]:
    """The job lines (``lanes.sh``: script, run dir, overrides) of the combination and TD3 on
    every fresh seed; none when no factor joined."""
    if not combination.joined:
        return []
    agents = {"combination": f"agent=dyne_td3 {combination.overrides()}", "td3": "agent=td3"}
    return [
        f"dyne_td3 {runs_dir / name / f'seed{seed}'} {job_args} {overrides} seed={seed}"
        for seed in FRESH_SEEDS
        for name, overrides in agents.items()
    ]


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("curves", type=Path, nargs="+", help="curves CSVs of the factor runs")
    parser.add_argument("--jobs", type=Path, help="write the fresh runs as a lanes.sh job file")
    parser.add_argument("--runs-dir", type=Path, help="where the fresh runs go (with --jobs)")
    args = parser.parse_args(argv)
    if (args.jobs is None) != (args.runs_dir is None):
        parser.error("--jobs and --runs-dir go together")
    try:
        runs = load_runs(args.curves)
        combination = choose_combination(factor_deltas(runs))
    except ResultsError as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from err
    print(decision_table(combination))
    if args.jobs is not None:
        lines = fresh_jobs(combination, args.runs_dir)
        args.jobs.parent.mkdir(parents=True, exist_ok=True)
        with atomic_file(args.jobs) as tmp:
            tmp.write_text("".join(f"{line}\n" for line in lines))
        print(f"Wrote {len(lines)} runs (seeds {list(FRESH_SEEDS)}) to {args.jobs}")


if __name__ == "__main__":
    main()
