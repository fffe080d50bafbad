"""Learning curves and a results table of one or more sweeps, as in the seed's Fig. 4-5.

    python sota_scripts/plot.py multirun/2026-01-01_12-00-00
    python sota_scripts/plot.py SWEEP [SWEEP ...] --out results --steps 1000,9000,24000,49000
    python sota_scripts/plot.py SWEEP --export docs/curves/vertical_50k.csv --revision aa6f8c3

Every run under the sweep directories (a directory with ``eval.csv`` and ``.hydra/config.yaml``)
counts once; a curves file (``.csv``, written by ``--export``) stands for the runs it holds.
Runs are grouped by environment and variant (TD3, DynE-TD3, its null draws ``DynE-TD3 (null)``
from ``embedding.decoder_seed``, iso-TD3, iso-log-TD3, iso-harmonic-TD3, relaxed-TD3, and ``-enc``
for ``iso.target=both``; DynE-SAC from ``dyne_sac.py``). ``--until STEP`` keeps the evaluations up
to STEP (e.g. 25k-step DynE-SAC runs beside 50k-step DynE-TD3 runs), ``--since STEP`` those from
STEP on (the score of a late window, e.g. ``--since 250001 --until 300000``). Writes
``<name>.png`` (mean and 95% percentile bootstrap over seeds, one panel per environment) and
``<name>.md`` (the table at ``--steps``, then rliable's IQM, mean and P(X > ``--baseline``) of
each variant's score, its mean return after learning begins, with the step-0 return apart, and the
effects against the baseline's null where there are null draws; see
:mod:`dyne_torchrl.results.aggregates` and :mod:`dyne_torchrl.results.decoder_null`) and
``<name>-profiles.png`` (performance profiles) into ``--out`` (default: the first sweep directory),
and prints the table. ``--include-step0`` scores every evaluation, step 0 included, as the tables
before issue 26; ``--interaction`` puts the embedding's random steps on the x-axis (DynE curves
start at 400k, TD3's at 0); it moves the curves only: ``--since``/``--until`` and the scores still
count RL steps (a marked ``statistics`` table with ``interaction=true`` scores at equal
interaction, :mod:`dyne_torchrl.results.report`).
``--anchors FILE`` (repeatable) draws and tabulates published curves beside the runs of their
task, e.g. ``docs/anchors/td3_fujimoto2018.csv`` (TD3's own HalfCheetah and Hopper curves; the
format: :mod:`dyne_torchrl.results.anchors`). ``--export FILE`` also writes the runs' curves to a
curves file (one row per run and evaluation step), the source of the tables in ``docs/``
(``sota_scripts/tables.py``), with the code revision each run's checkpoint records
(``--revision`` names the runs that record none, or is the short name of what they record).
``--geometry FILE`` writes the geometry of the decoder each DynE run used (from the artifact its log
names; a run read from a curves file has none: an error, or with ``--merge`` left out) and of the
encoder that decoder was trained on (:mod:`dyne_torchrl.results.run_geometry`). ``--actions FILE``
writes the raw actions each run executed (from its replay rows; a DynE run's decoded through its
decoder) and how far that decoder reaches (:mod:`dyne_torchrl.results.executed_actions`), run
directories only as ``--geometry``. ``--finished`` leaves out (and names) the runs short of their
``total_steps``, so that a sweep in progress exports and plots its finished runs only; when none has
finished (and no committed file is merged into), it writes nothing and says so. ``--merge`` makes
``--export``, ``--geometry`` and ``--actions`` add to the files instead of replacing them: the runs
a file holds that are none of the runs given stay (runs that finished on another machine, whose
directories are gone but whose curves are committed), and a run in both must be the same run (its
curve identical to the last bit, its decoder the same artifact); the plot and table are then of
every run the curves file holds.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dyne_torchrl.results.anchors import AnchorError, read_anchors
from dyne_torchrl.results.curve_table import DEFAULT_STEPS
from dyne_torchrl.results.executed_actions import write_actions
from dyne_torchrl.results.report import summarize_runs
from dyne_torchrl.results.run_geometry import write_geometry
from dyne_torchrl.results.runs import load_runs, read_curves, write_curves
from dyne_torchrl.results.variants import ResultsError


def step(text: str) -> int:
    try:
        return int(float(text))  # float: accepts 5e4
    except ValueError as err:
        raise argparse.ArgumentTypeError(f"expected a step count, got {text!r}") from err


def step_list(text: str) -> list[int]:
    try:
        return [step(item) for item in text.split(",")]
    except argparse.ArgumentTypeError as err:
        raise argparse.ArgumentTypeError(f"expected comma-separated steps, got {text!r}") from err


#: How plot.py --finished begins the line saying it wrote nothing (refresh_docs.sh skips on it).
NOTHING_FINISHED = "no finished runs"


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "sweep_dirs", nargs="+", type=Path, help="directories holding runs, or curves files"
    )
    parser.add_argument("--out", type=Path, help="output directory (default: the first sweep)")
    parser.add_argument(
        "--steps",
        type=step_list,
        default=",".join(map(str, DEFAULT_STEPS)),
        help="table steps, comma-separated (default: %(default)s)",
    )
    parser.add_argument("--name", default="curves", help="file name of the PNG and the table")
    parser.add_argument(
        "--baseline", default="DynE-TD3", help="variant the others are compared with"
    )
    parser.add_argument(
        "--reps", type=int, default=2000, help="bootstrap resamples (default: %(default)s)"
    )
    parser.add_argument(
        "--until",
        type=step,
        help="count only evaluations at or before this step (compare runs of different lengths)",
    )
    parser.add_argument(
        "--anchors",
        type=Path,
        action="append",
        default=[],
        help="a CSV of published curves to draw beside the runs (repeatable)",
    )
    parser.add_argument(
        "--since",
        type=step,
        help="count only evaluations at or after this step (a late window's score)",
    )
    parser.add_argument(
        "--include-step0",
        action="store_true",
        help="score every evaluation, step 0 included (the tables before issue 26)",
    )
    parser.add_argument(
        "--interaction",
        action="store_true",
        help="curves against all env steps: DynE runs start after their embedding's random steps",
    )
    parser.add_argument("--export", type=Path, help="also write the runs' curves to this CSV")
    parser.add_argument(
        "--geometry",
        type=Path,
        help="also write the geometry of each DynE run's decoder (and its encoder) to this CSV",
    )
    parser.add_argument(
        "--actions",
        type=Path,
        help="also write the raw actions each run executed and its decoder's reach to this CSV",
    )
    parser.add_argument(
        "--finished",
        action="store_true",
        help="leave out runs short of their total_steps (a sweep in progress), naming them",
    )
    parser.add_argument(
        "--merge",
        action="store_true",
        help="--export/--geometry/--actions keep the runs the file holds that are none of these "
        "(finished on another machine); a run in both must be the same run",
    )
    parser.add_argument(
        "--revision",
        default="",
        help="the code revision of runs that record none (or its short name); --export, --geometry",
    )
    args = parser.parse_args(argv)
    out = args.out or (
        args.sweep_dirs[0].parent if args.sweep_dirs[0].suffix == ".csv" else args.sweep_dirs[0]
    )
    try:
        anchors = [anchor for path in args.anchors for anchor in read_anchors(path)]
        # Read once: a sweep still running must give the curves, geometry and tables one state.
        runs = load_runs(args.sweep_dirs)
        if args.finished:
            for run in (r for r in runs if not r.finished):
                at = f"at {run.steps[-1]} of {run.total_steps}"
                print(f"left out, in progress: {run.path} ({at})")
            runs = [run for run in runs if run.finished]
            committed = args.merge and args.export is not None and args.export.is_file()
            if not runs and not committed:  # a group whose runs have only begun: nothing to say
                print(f"{NOTHING_FINISHED}: no run has reached its total_steps, nothing written")
                return
        if args.export is not None:
            exported = write_curves(runs, args.export, args.revision, merge=args.merge)
        # With --merge, a run read from a curves file (no log, no replay rows) keeps the rows
        # written beside its own curves; without it, write_geometry and write_actions refuse it.
        measured = runs
        if args.merge:
            measured = [run for run in runs if run.path.suffix != ".csv"]
        for kind, file, write in (
            ("geometry", args.geometry, write_geometry),
            ("actions", args.actions, write_actions),
        ):
            if file is None:
                continue
            if skipped := len(runs) - len(measured):
                print(f"{kind}: {skipped} runs from curves files left out (no run directory)")
            print(f"Wrote {write(measured, file, args.revision, merge=args.merge)}")
        if args.merge and args.export is not None:
            runs = read_curves(exported)  # the plot and table: every run the file now holds
        png, table = summarize_runs(
            runs,
            out,
            args.steps,
            args.name,
            baseline=args.baseline,
            reps=args.reps,
            until=args.until,
            since=args.since,
            anchors=anchors,
            include_untrained=args.include_step0,
            interaction=args.interaction,
        )
    except (AnchorError, ResultsError) as err:
        raise SystemExit(f"error: {err}") from err
    print(table.read_text())
    print(f"Wrote {png} and {table}" + (f", and {exported}" if args.export else ""))


if __name__ == "__main__":
    main()
