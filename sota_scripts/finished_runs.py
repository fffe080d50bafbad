"""The finished runs under a folder whose curves are committed, as a list that survives the
machine they ran on.

    python sota_scripts/finished_runs.py $RUNS/null26 $RUNS/gym28 --root $RUNS \
        --curves docs/curves/*.csv --into docs/experiments/finished.txt

Every run directory (``eval.csv`` beside ``.hydra/config.yaml``) under the given folders whose
last evaluation reached its ``total_steps`` and that one of the ``--curves`` files holds, its
curve identical to the last bit (``plot.py --export`` wrote it: the run is safe to lose), as a
path relative to ``--root``, one a line, sorted. ``--into FILE`` adds them to the list FILE
already holds (nothing is dropped: a run listed there finished on a machine whose folders are
gone, its curves committed by ``plot.py --export --merge``) and writes it atomically; without it
they are printed. ``docs/experiments/lanes.sh`` skips the jobs of a list's runs whose
directories are not here (``FINISHED=FILE``), so that a driver restarted on a new machine does
not run again what the committed curves already hold; to run a listed run again on purpose,
remove its line from the list (and its rows from its curves file). A corrupt run or curves
file, or a run outside ``--root``, exits with status 2 before anything is written.
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path

from dyne_torchrl.checkpoint import EVAL_LOG, atomic_file
from dyne_torchrl.results.runs import Run, load_runs, read_run, run_key, same_curve
from dyne_torchrl.results.variants import ResultsError


def committed(run: Run, curves: dict[tuple, list[Run]]) -> bool:
    """Whether a curves file holds ``run`` (by its key), with the same curve to the last bit
    (a key can name runs of two files: TD3 to 50k in one, to 150k in another)."""
    return any(same_curve(held, run) for held in curves.get(run_key(run), []))


def finished_runs(folders: list[Path], root: Path, curves: dict[tuple, list[Run]]) -> list[str]:
    """The finished runs under ``folders`` that ``curves`` (runs by key) holds, relative to
    ``root``, sorted (each once)."""
    root = root.resolve()
    found = set()
    for folder in folders:
        for eval_file in folder.rglob(EVAL_LOG):
            run = read_run(eval_file)
            if not run.finished or not committed(run, curves):
                continue
            try:
                found.add(str(run.path.resolve().relative_to(root)))
            except ValueError as err:
                raise ResultsError(f"{run.path} is not under --root {root}.") from err
    return sorted(found)


def read_list(path: Path) -> list[str]:
    """The runs a list file names (blank lines and ``#`` comments aside); none if it is absent."""
    if not path.exists():
        return []
    lines = (line.strip() for line in path.read_text().splitlines())
    return [line for line in lines if line and not line.startswith("#")]


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("folders", nargs="+", type=Path, help="folders holding runs")
    parser.add_argument("--root", type=Path, required=True, help="paths are relative to this")
    parser.add_argument(
        "--curves",
        type=Path,
        nargs="+",
        required=True,
        help="the committed curves files: only the runs they hold are listed",
    )
    parser.add_argument("--into", type=Path, help="add them to this list file (atomically)")
    args = parser.parse_args(argv)
    try:
        missing = [str(folder) for folder in args.folders if not folder.is_dir()]
        if missing:
            raise ResultsError(f"{', '.join(missing)}: no such folder.")
        # Each file on its own: the same run may sit in two files (a table's baselines).
        curves: dict[tuple, list[Run]] = {}
        for run in (run for path in args.curves for run in load_runs([path])):
            curves.setdefault(run_key(run), []).append(run)
        runs = finished_runs(args.folders, args.root, curves)
    except ResultsError as err:
        print(f"error: {err}", file=sys.stderr)
        return 2
    if args.into is None:
        print("\n".join(runs))
        return 0
    before = set(read_list(args.into))
    listed = sorted(before | set(runs))
    with atomic_file(args.into, ".tmp.txt") as tmp:
        tmp.write_text(
            "# Runs that finished (sota_scripts/finished_runs.py), relative to $RUNS; lanes.sh\n"
            "# skips those whose directories are gone (FINISHED=this file).\n"
            + "".join(f"{run}\n" for run in listed)
        )
    print(f"{args.into}: {len(listed)} runs ({len(listed) - len(before)} new)")
    return 0


if __name__ == "__main__":
    sys.exit(main())
