"""The history of an Optuna study of ν (``hydra/sweeper=optuna_nu``): a CSV, a plot, the best.

    python sota_scripts/study.py multirun/nu_study --out docs/study/nu_study
    python sota_scripts/study.py SWEEP_DIR --out docs/study/nu_study --revision aa6f8c3
    python sota_scripts/study.py docs/study/nu_study.csv --jobs tuned.jobs --runs-dir DIR

Reads every trial under SWEEP_DIR (the study's ``hydra.sweep.dir``;
``dyne_torchrl.results.study``), its settings and its score as the study computed it (the mean
evaluation return after learning begins), unfinished trials listed with their status; writes
``<out>.csv`` (one row per trial) and ``<out>.png`` (score by trial with the running best, and
against ν_d and ν_e) and prints the top trials by score as a markdown table, then the best
configuration overall and the best of each kind as overrides for ``dyne_td3.py``. The CSV names
each trial's code revision as its checkpoint records it; ``--revision`` names trials that record
none (or is its short name). ``--jobs FILE --runs-dir DIR`` also writes the reruns of the best of
each kind (the best overall among them; none for ``iso=none``, DynE-TD3 itself) on the reported
seeds as a job file for ``docs/experiments/lanes.sh``, one run a line in
``DIR/tuned_<kind>/seed<s>``, with ``--job-args`` (the sweep's budget) after the trial's settings.
``--ledger FILE`` keeps the record of a study in progress: the trials complete by then are added
to FILE (a study CSV of complete trials, committed as the study runs), and a trial that FILE holds
must replay with its recorded settings (and code revision) and, once complete, its recorded result
(status, evaluations, score, final return), to the last bit
(``dyne_torchrl.results.study.merged_ledger``); trials whose directories are gone stay. With it,
no complete trial yet is not an error. In place of SWEEP_DIR, a study CSV that this script
wrote (``docs/study/nu_study.csv``): the ended study read back from its history, e.g. for the
reruns' job file on a machine that no longer holds the trials; then the CSV and plot are written
only with ``--out``, and ``--ledger`` and ``--revision`` have no use (the CSV records each trial's
revision). Bad input exits with status 2.

    python sota_scripts/study.py $RUNS/null26/study --out docs/study/nu_study --revision f8fa383 \
        --jobs $RUNS/null26/tuned.jobs --runs-dir $RUNS/null26
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dyne_torchrl.results.study import (
    Trial,
    best_by_kind,
    best_trial,
    markdown_table,
    merged_ledger,
    read_study,
    read_study_csv,
    write_study_csv,
)
from dyne_torchrl.results.study_plot import plot_study
from dyne_torchrl.results.variants import ResultsError

#: The seeds of the reported runs (issue 26: 10 seeds, none a trial used): a configuration tuned
#: on the tuning seed is rerun on these, beside DynE-TD3 and its null draws on the same seeds.
REPORTED_SEEDS = "0,1,2,3,4,5,6,7,8,9"
#: The reruns' budget and task: the sweep's (issue 26: ReacherVertical from states, 50k steps).
JOB_ARGS = "env=reacher_vertical obs=state agent=dyne_td3 total_steps=50000"


def rerun_jobs(best: dict, runs_dir: Path, job_args: str = JOB_ARGS) -> list[str]:
    """The job lines (``lanes.sh``: script, run dir, overrides) that rerun the best trial of
    each regularized kind on every reported seed."""
    return [
        f"dyne_td3 {runs_dir / f'tuned_{kind}' / f'seed{seed}'} {job_args} "
        f"{trial.overrides()} seed={seed}"
        for kind, trial in best.items()
        if kind != "none"
        for seed in REPORTED_SEEDS.split(",")
    ]


def ended_history(path: Path) -> list[Trial]:
    """The trials of an ended study's CSV (``write_study_csv``'s), refused when it was written
    while the study ran (a trial not started or cut short: its best is not the study's)."""
    trials = read_study_csv(path)
    running = [t for t in trials if not t.ended]
    if running:
        raise ResultsError(
            f"{path} was written while its study ran ("
            + "; ".join(f"trial {t.number}: {t.status}" for t in running)
            + "): write it again from the sweep directory once the study has ended "
            "(its optimization_results.yaml written)."
        )
    if best_trial(trials) is None:
        raise ResultsError(f"{path} holds no complete trial: it is not an ended study's history.")
    return trials


def record_ledger(trials, ledger: Path, sweep_dir: Path) -> None:
    """Add the complete ``trials`` to the study ledger ``ledger`` (see the module's docstring)."""
    try:
        recorded = read_study_csv(ledger) if ledger.is_file() else []
    except ResultsError as err:  # its own fix would write a new file, dropping lost trials
        raise ResultsError(
            f"{err} As a ledger, restore {ledger} from git (git checkout -- {ledger}) instead: "
            "written anew it would lose the trials whose directories are gone."
        ) from err
    merged = merged_ledger(trials, recorded, ledger, sweep_dir)
    if merged:
        write_study_csv(merged, ledger)
    print(f"Ledger {ledger}: {len(merged)} complete trials ({len(merged) - len(recorded)} new)")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "sweep_dir",
        type=Path,
        help="the study's hydra.sweep.dir, or a study CSV this script wrote (the ended study)",
    )
    parser.add_argument(
        "--out",
        type=Path,
        help="path of the CSV and PNG, without suffix (default: SWEEP_DIR/nu_study; none for a "
        "study CSV)",
    )
    parser.add_argument("--top", type=int, default=10, help="rows of the table (%(default)s)")
    parser.add_argument("--revision", default="", help="the code revision of the trials")
    parser.add_argument("--jobs", type=Path, help="write the best's reruns as a lanes.sh job file")
    parser.add_argument("--runs-dir", type=Path, help="where the reruns go (with --jobs)")
    parser.add_argument(
        "--ledger", type=Path, help="a study CSV that records the complete trials as they end"
    )
    parser.add_argument(
        "--job-args",
        default=JOB_ARGS,
        help="overrides of every rerun after the trial's (default: %(default)s)",
    )
    args = parser.parse_args(argv)
    if (args.jobs is None) != (args.runs_dir is None):
        parser.error("--jobs and --runs-dir go together")
    # A file is the history of an ended study: read back as it was written, never rewritten.
    from_csv = args.sweep_dir.is_file()
    if args.sweep_dir.suffix == ".csv" and not from_csv:
        parser.error(f"{args.sweep_dir}: no such study CSV (study.py writes one with --out)")
    if from_csv and args.ledger is not None:
        parser.error("--ledger records a study as it runs: give its sweep directory, not a CSV")
    if from_csv and args.revision:
        parser.error("--revision names the trials of a sweep directory; a study CSV records each")
    out = args.out or (None if from_csv else args.sweep_dir / "nu_study")
    if out is not None and out.with_name(out.name + ".csv").resolve() == args.sweep_dir.resolve():
        parser.error(f"--out {out} would write over its input {args.sweep_dir}: name another path")
    try:
        trials = (
            ended_history(args.sweep_dir) if from_csv else read_study(args.sweep_dir, args.revision)
        )
        if args.ledger is not None:
            record_ledger(trials, args.ledger, args.sweep_dir)
        best = best_trial(trials)
        if best is None and args.ledger is not None:
            print(f"No trial under {args.sweep_dir} is complete yet: nothing else to write.")
            return
        if best is None:
            raise ResultsError(
                f"No trial under {args.sweep_dir} is complete yet ("
                + "; ".join(f"trial {t.number}: {t.status}" for t in trials)
                + "): wait for the first to finish (each trial's dyne_td3.log shows its progress)."
            )
        if out is not None:
            csv_file = write_study_csv(trials, out.with_name(out.name + ".csv"))
            png = plot_study(trials, out.with_name(out.name + ".png"))
    except ResultsError as err:
        print(f"error: {err}", file=sys.stderr)
        raise SystemExit(2) from err
    print(markdown_table(trials, args.top))
    print(f"\nBest overall (trial {best.number}, score {best.score:.2f}): {best.overrides()}")
    for kind, trial in best_by_kind(trials).items():
        print(
            f"Best of iso={kind} (trial {trial.number}, score {trial.score:.2f}): "
            f"{trial.overrides()}"
        )
    print(
        "\nA trial is one run of one seed: rerun the best on the reported seeds before reading "
        f"anything into it, e.g.\n  python sota_scripts/dyne_td3.py -m {best.overrides()} "
        f"seed={REPORTED_SEEDS}"
    )
    if out is not None:
        print(f"\nWrote {csv_file} and {png}")
    if args.jobs is not None:
        lines = rerun_jobs(best_by_kind(trials), args.runs_dir, args.job_args)
        args.jobs.parent.mkdir(parents=True, exist_ok=True)
        args.jobs.write_text("".join(f"{line}\n" for line in lines))
        print(f"Wrote {len(lines)} reruns to {args.jobs}")


if __name__ == "__main__":
    main()
