"""Reproduce the seed's Fig. 4 or Fig. 5: the Hydra multiruns, then the plot and the table.

    python sota_scripts/reproduce.py --figure 4 --budget quick --launcher joblib
    python sota_scripts/reproduce.py --figure 5 --budget paper --launcher submitit_slurm \\
        --dry-run -- hydra.launcher.partition=gpu

Fig. 4: iso-TD3, iso-log-TD3 and iso-harmonic-TD3 (the regularizer on the decoder) against
DynE-TD3 and TD3. Fig. 5: iso-TD3 against iso-enc-TD3 (``iso.target=both``: the encoder is
regularized too), DynE-TD3 and TD3. Budgets: ``paper`` is 3 seeds of ReacherVertical for 5e4 env
steps and ReacherTurn for 1e6, from states (SPEC §5); ``quick`` is 3 seeds of ReacherVertical for
2.5e4 steps, a few hours on a 2-core machine.

``--null-draws N`` adds the decoder-noise null every DynE comparison is measured against (issue
26): DynE-TD3 at ν = 0 with its decoder alone redrawn by ``embedding.decoder_seed=1..N`` on every
seed, tabulated as effects against that null (``dyne_torchrl.results.decoder_null.null_table``).

The commands (printed by ``--dry-run``, a shell script that does the same) run from the
repository root; TD3 ignores the iso group, so it has its own multirun rather than one run per iso
value. Every multirun gets its own sweep directory under ``--out``, which then holds
``figure<N>.png`` and ``figure<N>.md``. Arguments after ``--`` are Hydra overrides appended to
every command (they win over the budget's, e.g. ``hydra.launcher.timeout_min=600``).
"""

from __future__ import annotations

import argparse
import os
import shlex
import subprocess
import sys
from collections.abc import Callable
from pathlib import Path
from typing import NamedTuple

from dyne_torchrl.results.curve_table import DEFAULT_STEPS
from dyne_torchrl.results.report import summarize

ROOT = Path(__file__).resolve().parents[1]
SCRIPT = "sota_scripts/dyne_td3.py"


class Budget(NamedTuple):
    """Raw env steps per environment, evaluation period, table steps, and the wall-clock limit
    of one run under submitit (whose default, 60 minutes, would kill most runs)."""

    total_steps: dict[str, int]
    eval_every: int
    table_steps: tuple[int, ...]
    timeout_min: int


BUDGETS = {
    "paper": Budget(
        {"reacher_vertical": 50_000, "reacher_turn": 1_000_000},
        eval_every=1000,
        table_steps=(*DEFAULT_STEPS, 499_000, 999_000),
        timeout_min=3 * 24 * 60,
    ),
    "quick": Budget(
        {"reacher_vertical": 25_000},
        eval_every=1000,
        table_steps=(1000, 9000, 24000),
        timeout_min=12 * 60,
    ),
}

#: The multiruns of each figure: a sweep directory name and the overrides that pick the variants.
FIGURES = {
    4: {
        "td3": ["agent=td3"],
        "dyne_td3": ["agent=dyne_td3", "iso=none,iso,log,harmonic"],
    },
    5: {
        "td3": ["agent=td3"],
        "dyne_td3": ["agent=dyne_td3", "iso=none,iso"],
        # A multirun of its own: iso.target is not swept together with the decoder variants.
        "dyne_td3-iso_enc": ["agent=dyne_td3", "iso=iso", "iso.target=both"],
    },
}

#: The multirun of the null draws: DynE-TD3 at ν = 0, decoder seeds 1..N (``null_overrides``).
NULL_SWEEP = "dyne_td3-null"


def null_overrides(draws: int) -> list[str]:
    """The overrides of ``draws`` null draws a seed; each in its own directory (the default
    subdirectory names the seed only)."""
    return [
        "agent=dyne_td3",
        "iso=none",
        "embedding.decoder_seed=" + ",".join(map(str, range(1, draws + 1))),
        "hydra.sweep.subdir=seed${seed}_dseed${embedding.decoder_seed}",
    ]


#: Launchers that run several jobs on this machine at once: one thread each avoids
#: oversubscribing its cores.
PARALLEL_LAUNCHERS = ("joblib", "submitit_local")


def launcher_overrides(launcher: str, n_jobs: int, budget: Budget) -> list[str]:
    if launcher == "basic":
        return []
    overrides = [f"hydra/launcher={launcher}"]
    if launcher == "joblib":
        overrides.append(f"hydra.launcher.n_jobs={n_jobs}")
    else:
        overrides.append(f"hydra.launcher.timeout_min={budget.timeout_min}")
    return overrides


def commands(
    figure: int,
    budget: Budget,
    launcher: str,
    n_jobs: int,
    seeds: int,
    out: Path,
    resume: bool,
    overrides: list[str],
    null_draws: int = 0,
) -> list[list[str]]:
    """The multirun command lines (``python`` standing for this interpreter)."""
    lines = []
    sweeps = dict(FIGURES[figure])
    if null_draws:
        sweeps[NULL_SWEEP] = null_overrides(null_draws)
    for env, total_steps in budget.total_steps.items():
        for name, variant in sweeps.items():
            lines.append(
                [
                    "python",
                    SCRIPT,
                    "-m",
                    f"env={env}",
                    *variant,
                    # Last, so that it varies fastest: parallel jobs then differ in seed and
                    # train their embeddings at once instead of waiting on one another's.
                    "seed=" + ",".join(map(str, range(seeds))),
                    f"total_steps={total_steps}",
                    f"eval_every={budget.eval_every}",
                    *(["resume=true"] if resume else []),
                    f"hydra.sweep.dir={out / f'{env}-{name}'}",
                    *launcher_overrides(launcher, n_jobs, budget),
                    *overrides,
                ]
            )
    return lines


def run_commands(
    lines: list[list[str]],
    env: dict[str, str],
    prefix: list[str],
    concurrent: bool,
    start: Callable[..., subprocess.Popen] = subprocess.Popen,
) -> None:
    """Run the multiruns from the repository root, one after another or all at once.

    ``start(args, cwd=..., env=...)`` starts one multirun and returns a handle with ``wait()``
    and ``returncode`` (``subprocess.Popen`` unless a caller, e.g. a test, passes its own).
    """
    started = []
    for line in lines:
        print(shlex.join(prefix + line), flush=True)
        started.append(start([sys.executable, *line[1:]], cwd=ROOT, env=env))
        if not concurrent and started[-1].wait():
            break
    for process, line in zip(started, lines, strict=False):
        if process.wait():
            raise SystemExit(
                f"error: this multirun failed (exit status {process.returncode}): "
                + shlex.join(line)
            )


def main(
    argv: list[str] | None = None, start: Callable[..., subprocess.Popen] = subprocess.Popen
) -> None:
    """The command line; ``start`` launches each multirun (see :func:`run_commands`)."""
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "--figure",
        type=int,
        choices=sorted(FIGURES),
        required=True,
        help="4: iso, iso-log, iso-harmonic on the decoder; 5: iso against iso-enc",
    )
    parser.add_argument(
        "--budget",
        choices=sorted(BUDGETS),
        default="quick",
        help="paper: ReacherVertical 5e4 and ReacherTurn 1e6 steps; quick (default): "
        "ReacherVertical 2.5e4 steps",
    )
    parser.add_argument(
        "--launcher",
        choices=["basic", "joblib", "submitit_local", "submitit_slurm"],
        default="basic",
        help="Hydra launcher: one run at a time, joblib processes, or submitit jobs "
        "(submitit_local starts every job of a multirun at once)",
    )
    parser.add_argument("--n-jobs", type=int, default=2, help="parallel joblib jobs")
    parser.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (default: 3)")
    parser.add_argument(
        "--null-draws",
        type=int,
        default=0,
        help="DynE-TD3 runs at nu = 0 a seed whose decoder alone is redrawn: the null the "
        "variants are measured against (issue 26 asks for 3 or more; default: none)",
    )
    parser.add_argument(
        "--out", type=Path, help="output directory (default: multirun/figure<N>-<budget>)"
    )
    parser.add_argument(
        "--resume", action="store_true", help="continue the unfinished runs of an earlier call"
    )
    parser.add_argument("--dry-run", action="store_true", help="print the commands, run nothing")
    parser.add_argument("overrides", nargs="*", help="Hydra overrides for every run (after --)")
    args = parser.parse_args(argv)
    if args.seeds < 1 or args.n_jobs < 1 or args.null_draws < 0:
        parser.error("--seeds and --n-jobs must be at least 1, --null-draws at least 0")

    budget = BUDGETS[args.budget]
    name = f"figure{args.figure}"
    out = (args.out or ROOT / "multirun" / f"{name}-{args.budget}").resolve()
    lines = commands(
        args.figure,
        budget,
        args.launcher,
        args.n_jobs,
        args.seeds,
        out,
        args.resume,
        args.overrides,
        args.null_draws,
    )
    env, prefix = dict(os.environ), []
    if args.launcher in PARALLEL_LAUNCHERS:
        env["OMP_NUM_THREADS"] = "1"
        prefix = ["OMP_NUM_THREADS=1"]
    if args.dry_run:
        for line in lines:
            print(shlex.join(prefix + line))
        steps = ",".join(map(str, budget.table_steps))
        print(
            shlex.join(
                ["python", "sota_scripts/plot.py", str(out), "--steps", steps, "--name", name]
            )
        )
        return
    # A submitit_slurm multirun only waits on its cluster jobs: submit all of them at once.
    run_commands(lines, env, prefix, concurrent=args.launcher == "submitit_slurm", start=start)
    png, table = summarize([out], out, budget.table_steps, name)
    print(table.read_text())
    print(f"Wrote {png} and {table}")


if __name__ == "__main__":
    main()
