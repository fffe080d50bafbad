"""Runs of sweeps: find them in run directories, read and write them as curves files.

A run is a directory holding ``eval.csv`` (columns ``step,return``, see
:mod:`dyne_torchrl.checkpoint`) and Hydra's ``.hydra/config.yaml``, from which its variant is read
(:mod:`dyne_torchrl.results.variants`); a sweep directory is any tree of runs (a Hydra multirun,
or several).

A curves file (:func:`write_curves`, :func:`read_curves`) holds the same runs as a small CSV, one
row per run and evaluation step (:data:`CURVE_COLUMNS`), with the code revision the runs came from:
the committed source of the tables in ``docs/`` (:mod:`dyne_torchrl.results.report`). A run
directory's revision is the one its checkpoint records (:func:`recorded_revision`); a caller's
name for it (``plot.py --revision``) is used for runs that record none (made before the record
existed) and, for the others, only where it names what they record (a short hash): a run's
record always wins.
"""

from __future__ import annotations

import csv
import os
import re
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path

import numpy as np
import yaml
from omegaconf import OmegaConf
from omegaconf.errors import OmegaConfBaseException

from dyne_torchrl.checkpoint import (
    EVAL_LOG,
    CheckpointError,
    atomic_file,
    checkpoint_dir,
    read_eval_log,
    read_manifest,
)
from dyne_torchrl.config import ConfigError
from dyne_torchrl.config.naming import variant_name
from dyne_torchrl.results.anchors import PUBLISHED, AnchorError, is_seed_file, read_seed_curves
from dyne_torchrl.results.variants import ResultsError, env_order, variant_sort_key

#: The columns of a curves file, in order (:func:`write_curves`).
CURVE_COLUMNS = (
    "env",
    "variant",
    "seed",
    "decoder_seed",
    "revision",
    "embedding_steps",
    "learning_starts",
    "step",
    "return",
)


@dataclass(frozen=True)
class Run:
    """One run's evaluation curve and the variant it belongs to.

    ``decoder_seed``: the run's ``embedding.decoder_seed`` (None: the seed's own decoder).
    ``embedding_steps``: the random env steps its embedding's dataset took before RL (0 for TD3;
    None where its config does not say). ``learning_starts``: the raw step after which its agent
    updates (``agent.init_random_steps``): evaluations at or before it are of an untrained actor.
    ``revision``: the code revision it ran from, as its checkpoint or curves file records it (""
    where neither does; several, joined by "+", for a run resumed under other code).
    ``total_steps``: the raw steps its config asks for (None from a curves file, which
    :func:`write_curves` fills with finished runs only): a run whose last evaluation is short of
    it is still running, or was stopped.
    """

    path: Path
    env: str
    variant: str
    seed: int
    steps: np.ndarray
    returns: np.ndarray
    decoder_seed: int | None = None
    embedding_steps: int | None = 0
    learning_starts: int = 0
    revision: str = ""
    total_steps: int | None = None

    @property
    def finished(self) -> bool:
        """Whether the run reached its ``total_steps`` (always, where it is not known)."""
        return self.total_steps is None or int(self.steps[-1]) >= self.total_steps


def read_run(eval_file: Path) -> Run:
    """The run whose ``eval.csv`` is ``eval_file``, with its variant from ``.hydra/config.yaml``."""
    run_dir = eval_file.parent
    config_file = run_dir / ".hydra" / "config.yaml"
    if not config_file.is_file():
        raise ResultsError(
            f"{eval_file} has no {config_file.relative_to(run_dir)} beside it, so its variant "
            "is unknown. Point the plot at Hydra run directories."
        )
    try:
        config = OmegaConf.load(config_file)
    except (OSError, yaml.YAMLError) as err:
        raise ResultsError(f"{config_file} cannot be read ({err}).") from err

    def get(key: str, default=None):
        # Only the keys needed: others (e.g. cache_dir) interpolate Hydra's runtime, absent here.
        return OmegaConf.select(config, key, default=default)

    env, agent, seed = get("env.name"), get("agent.name"), get("seed")
    if env is None or agent is None or seed is None:
        raise ResultsError(
            f"{config_file} has no env.name, agent.name or seed: it is not a dyne_td3.py run."
        )
    decoder_seed = get("embedding.decoder_seed")
    decoder_seed = None if decoder_seed is None else int(decoder_seed)
    try:
        variant = variant_name(config)
    except ConfigError as err:
        raise ResultsError(f"{config_file}: {err}") from err
    try:
        history = np.array(read_eval_log(run_dir), dtype=float).reshape(-1, 2)
    except (KeyError, TypeError, ValueError, csv.Error) as err:
        raise ResultsError(
            f"{eval_file} is corrupt ({type(err).__name__}: {err}); expected rows of "
            "step,return under that header. Remove that run or run it again."
        ) from err
    if not len(history) or (np.diff(history[:, 0]) <= 0).any():
        raise ResultsError(
            f"{eval_file} is corrupt: it has no rows, or its steps do not increase. Remove that "
            "run or run it again."
        )
    return Run(
        run_dir,
        env,
        variant,
        int(seed),
        history[:, 0].astype(int),
        history[:, 1],
        decoder_seed=decoder_seed,
        embedding_steps=0 if agent == "td3" else embedding_steps(get),
        learning_starts=int(get("agent.init_random_steps", 0)),
        revision=recorded_revision(run_dir),
        total_steps=_total_steps(get, config_file),
    )


#: A part of a run whose code its checkpoint does not record (resumed from a checkpoint written
#: before the record, or run from code that is no checkout), in :attr:`Run.revision`.
UNKNOWN_PART = "?"


def recorded_revision(run_dir: Path) -> str:
    """The code revision ``run_dir``'s checkpoint records (``dyne_torchrl.provenance``): ""
    without a checkpoint or a record (a run from before it, or of unknown code throughout);
    the revisions of its parts joined by "+" when they differ, :data:`UNKNOWN_PART` for a part
    of unknown code. An unreadable manifest is a :class:`ResultsError`."""
    if checkpoint_dir(run_dir) is None:
        return ""
    try:  # the checkpoint's own reader, which checks the record's shape
        code = read_manifest(run_dir).get("code") or []
    except CheckpointError as err:
        raise ResultsError(f"{err} (The run's record of its code is lost with it.)") from err
    parts = [revision or UNKNOWN_PART for _, revision in code]
    if set(parts) <= {UNKNOWN_PART}:
        return ""
    return "+".join(dict.fromkeys(parts))


def _total_steps(get, config_file: Path) -> int | None:
    """A run's ``total_steps`` from its config (None if it has none), as a whole number."""
    try:
        value = get("total_steps")
        return None if value is None else int(float(value))
    except (OmegaConfBaseException, TypeError, ValueError) as err:  # unresolvable, or no number
        raise ResultsError(
            f"{config_file}: total_steps cannot be read as a number of steps ({err})."
        ) from err


def embedding_steps(get) -> int | None:
    """The random env steps of an embedding's dataset, from a run's config (``get(key)``):
    ``dataset_size`` windows, one every ``stride`` (default ``k``) steps: 100k windows of k = 4
    took 400k steps. Exact where the windows fill whole rounds of the batched data envs, as 10k,
    25k and 100k windows of the 100-step reacher tasks do; otherwise the last round's surplus and
    the steps an early episode end drops are not counted. None if the config does not say."""
    size, k = get("embedding.dataset_size"), get("embedding.k")
    if size is None or k is None:
        return None
    return int(size) * int(get("embedding.stride") or k)


def shifted(run: Run) -> Run:
    """``run`` against the env steps it used in all: its embedding's random steps first, so
    that a DynE curve starts at 400k and TD3's at 0 (interaction counted). Its learning start
    moves with its steps: the evaluation of its untrained actor stays unscored."""
    if run.embedding_steps is None:
        raise ResultsError(
            f"{run.path} ({run_label(run)}) does not say how many random steps its "
            "embedding took (no embedding.dataset_size or embedding.k in its config)."
        )
    return replace(
        run,
        steps=run.steps + run.embedding_steps,
        learning_starts=run.learning_starts + run.embedding_steps,
    )


def truncated(run: Run, until: int | None = None, since: int | None = None) -> Run:
    """``run`` with its evaluations at or after step ``since`` and at or before ``until`` only
    (``None``: no bound)."""
    keep = np.ones(len(run.steps), dtype=bool)
    if until is not None:
        keep &= run.steps <= until
    if since is not None:
        keep &= run.steps >= since
    return replace(run, steps=run.steps[keep], returns=run.returns[keep])


def run_label(run: Run) -> str:
    """How errors and tables name a run: ``DynE-TD3 (null) seed 3, decoder seed 2``."""
    draw = "" if run.decoder_seed is None else f", decoder seed {run.decoder_seed}"
    return f"{run.variant} seed {run.seed}{draw}"


def find_runs(sweep_dirs: Iterable[str | os.PathLike]) -> list[Run]:
    """Every run under the sweep directories; one run per environment, variant, seed and
    decoder seed."""
    sweep_dirs = [Path(d) for d in sweep_dirs]
    for sweep_dir in sweep_dirs:
        if not sweep_dir.is_dir():
            raise ResultsError(f"{sweep_dir} is not a directory.")
    # A set: a sweep directory given together with its parent must not count its runs twice.
    files = sorted({f.resolve() for d in sweep_dirs for f in d.rglob(EVAL_LOG)})
    if not files:
        raise ResultsError(f"No runs found: no {EVAL_LOG} under {', '.join(map(str, sweep_dirs))}.")
    return counted_once([read_run(eval_file) for eval_file in files])


def counted_once(runs: Sequence[Run]) -> list[Run]:
    """``runs``, refused if two are the same environment, variant, seed and decoder seed."""
    seen = {}
    for run in runs:
        key = run_key(run)
        if key in seen:
            raise ResultsError(
                f"{seen[key]} and {run.path} are both {run_label(run)} on {run.env}; a run must "
                "be counted once. Plot the sweeps that hold them separately."
            )
        seen[key] = run.path
    return list(runs)


def run_key(run: Run) -> tuple:
    """What makes a run one run of a file: its environment, variant, seed and decoder seed."""
    return (run.env, run.variant, run.seed, run.decoder_seed)


def write_curves(
    runs: Sequence[Run], path: str | os.PathLike, revision: str = "", merge: bool = False
) -> Path:
    """Write ``runs`` as a curves file (:data:`CURVE_COLUMNS`, one row per run and evaluation
    step, in table order); ``revision`` names the code of the runs that do not record one.
    ``merge``: keep the runs ``path`` already holds that are none of ``runs``
    (:func:`merged_runs`)."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    running = [f"{run_label(run)} ({run.path})" for run in runs if not run.finished]
    if running:
        raise ResultsError(
            f"{', '.join(running)} short of its total_steps: a curves file holds finished runs "
            "(plot.py --finished leaves the others out)."
        )
    require_revision(runs, revision)
    runs = [replace(run, revision=written_revision(run, revision)) for run in runs]
    if merge and path.exists():
        runs = merged_runs(runs, read_curves(path), path)
    with atomic_file(path, ".tmp.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(CURVE_COLUMNS)
        for run in sorted(runs, key=file_order):
            fixed = [
                run.env,
                run.variant,
                run.seed,
                "" if run.decoder_seed is None else run.decoder_seed,
                run.revision,
                "" if run.embedding_steps is None else run.embedding_steps,
                run.learning_starts,
            ]
            # repr of a float (csv writes it) reads back to the same float: tables regenerate.
            writer.writerows(
                [*fixed, int(s), float(r)] for s, r in zip(run.steps, run.returns, strict=True)
            )
    return path


def same_curve(run: Run, other: Run) -> bool:
    """Whether two runs evaluated at the same steps with the same returns, to the last bit."""
    return np.array_equal(run.steps, other.steps) and np.array_equal(
        run.returns, other.returns, equal_nan=True
    )


def merged_runs(runs: Sequence[Run], recorded: Sequence[Run], path: Path) -> list[Run]:
    """``runs`` and the ``recorded`` runs of the file ``path`` that none of them is: the runs a
    file keeps when their directories are gone (finished on another machine, their curves
    committed). A run in both must be the same run, its curve identical to the last bit (the
    same revision, steps and returns): else a :class:`ResultsError` naming it, before anything
    is written, for a run that does not reproduce its record is not the run the tables cite."""
    mine = {run_key(run): run for run in runs}
    for old in recorded:
        new = mine.get(run_key(old))
        if new is None:
            continue
        same = (new.revision, new.embedding_steps, new.learning_starts) == (
            old.revision,
            old.embedding_steps,
            old.learning_starts,
        ) and same_curve(new, old)
        if not same:
            raise ResultsError(
                f"{run_label(new)} ({new.path}) is not the run {path} records under that name: "
                "its revision, steps or returns differ. Find out why (other code or packages?) "
                f"before replacing it; to replace it, remove its rows from {path}."
            )
    return [*runs, *(old for old in recorded if run_key(old) not in mine)]


def file_order(run: Run) -> tuple:
    """The order of runs in a curves or geometry file: env, variant, seed, decoder seed."""
    draw = -1 if run.decoder_seed is None else run.decoder_seed
    return (env_order(run.env), variant_sort_key(run.variant), run.seed, draw)


def published_variants(runs: Sequence[Run], env: str | None = None) -> set[str]:
    """The variants of the published runs among ``runs`` (of ``env``, if given): other code on
    another task version, which no seed pairs with ours."""
    return {r.variant for r in runs if r.revision == PUBLISHED and env in (None, r.env)}


#: A whole commit hash, as git records it (a short name is a prefix of one).
COMMIT = re.compile(r"[0-9a-f]{40}")


def names_revision(recorded: str, name: str) -> bool:
    """Whether ``name`` (e.g. a short hash) names the ``recorded`` revision of a run or of one
    of its parts: a clean commit is named by a prefix of 7 or more digits; anything else (a
    dirty tree) only by itself; nothing is named by "" or names an unknown one."""
    if not recorded or not name or recorded == UNKNOWN_PART:
        return False
    short = len(name) >= 7 and COMMIT.fullmatch(recorded) is not None
    return recorded == name or (short and recorded.startswith(name.lower()))


def _unknown(run: Run) -> bool:
    """Whether some part of ``run`` ran code that nothing records."""
    return not run.revision or UNKNOWN_PART in run.revision.split("+")


def written_revision(run: Run, revision: str) -> str:
    """The revision a curves or geometry file gives ``run``: its record, each part that the
    caller's ``revision`` names written as that name (a short hash), each part of unknown code
    as ``revision`` (the caller's word, the only one there is)."""
    if not run.revision:
        return revision
    parts = [
        revision if part == UNKNOWN_PART or names_revision(part, revision) else part
        for part in run.revision.split("+")
    ]
    return "+".join(dict.fromkeys(part or UNKNOWN_PART for part in parts))


def require_revision(runs: Sequence[Run], revision: str) -> None:
    """A :class:`ResultsError` naming the runs with a part of unknown code when ``revision``
    does not name it (it names those parts only: a run's own record wins,
    :func:`written_revision`)."""
    if not revision and (missing := [run_label(run) for run in runs if _unknown(run)]):
        raise ResultsError(
            f"No code revision for {', '.join(missing)}: its checkpoint does not record the code "
            "of the whole run (a run from before the record, or from a tree that is no git "
            "checkout); name the commit the runs came from (--revision)."
        )


def read_rows(
    path: str | os.PathLike, columns: Sequence[str], what: str, fix: str = ""
) -> list[dict[str, str]]:
    """The rows of a CSV whose header must be ``columns`` (a ``what`` file), as dicts; an
    unreadable file or another header is a :class:`ResultsError` naming it (and ``fix``)."""
    path = Path(path)
    try:
        with open(path, newline="") as handle:
            reader = csv.DictReader(handle)
            if tuple(reader.fieldnames or ()) != tuple(columns):
                raise ResultsError(
                    f"{path} is not a {what} file: its header is not {','.join(columns)}"
                    f"{'; ' + fix if fix else ''}."
                )
            return list(reader)
    except OSError as err:
        raise ResultsError(f"Cannot read the {what} file {path} ({err}).") from err


def read_curves(path: str | os.PathLike) -> list[Run]:
    """The runs of a curves file (:func:`write_curves`), in its order."""
    rows = list(enumerate(read_rows(path, CURVE_COLUMNS, "curves"), start=2))
    path = Path(path)
    groups: dict[tuple, list[tuple[int, float]]] = {}
    for line, row in rows:
        try:
            key = (
                row["env"],
                row["variant"],
                int(row["seed"]),
                None if row["decoder_seed"] == "" else int(row["decoder_seed"]),
                row["revision"],
                None if row["embedding_steps"] == "" else int(row["embedding_steps"]),
                int(row["learning_starts"]),
            )
            point = (int(row["step"]), float(row["return"]))
        except (TypeError, ValueError) as err:
            raise ResultsError(f"{path}, line {line}: not a curves row ({err}).") from err
        groups.setdefault(key, []).append(point)
    runs = []
    for (env, variant, seed, draw, revision, embedded, starts), points in groups.items():
        steps, returns = (np.array(column) for column in zip(*points, strict=True))
        if (np.diff(steps) <= 0).any():
            raise ResultsError(f"{path}: the steps of {variant} seed {seed} do not increase.")
        runs.append(
            Run(
                path,
                env,
                variant,
                seed,
                steps.astype(int),
                returns.astype(float),
                decoder_seed=draw,
                embedding_steps=embedded,
                learning_starts=starts,
                revision=revision,
            )
        )
    if not runs:
        raise ResultsError(f"{path} has a header but no rows.")
    return counted_once(runs)


def _is_seed_file(path: Path) -> bool:
    try:
        return is_seed_file(path)
    except OSError as err:
        raise ResultsError(f"Cannot read the curves file {path} ({err}).") from err


def published_runs(path: str | os.PathLike) -> list[Run]:
    """The runs of a per-seed anchor file (:func:`~dyne_torchrl.results.anchors.read_seed_curves`),
    under the variant of its label and the revision ``published``; an unreadable file is a
    :class:`ResultsError`."""
    try:
        curves = read_seed_curves(path)
    except AnchorError as err:
        raise ResultsError(str(err)) from err
    return [
        Run(
            Path(path),
            env,
            label,
            seed,
            steps.astype(int),
            returns.astype(float),
            revision=PUBLISHED,
        )
        for (env, label, seed), (steps, returns) in curves.items()
    ]


def load_runs(sources: Iterable[str | os.PathLike], finished_only: bool = False) -> list[Run]:
    """The runs of ``sources``: curves files (``.csv``), per-seed anchor files (published runs,
    :func:`published_runs`) and sweep directories, each run once; ``finished_only``: without the
    runs short of their ``total_steps`` (a sweep in progress)."""
    sources = [Path(source) for source in sources]
    files = [source for source in sources if source.suffix == ".csv"]
    dirs = [source for source in sources if source.suffix != ".csv"]
    runs = [
        run
        for file in files
        for run in (published_runs(file) if _is_seed_file(file) else read_curves(file))
    ]
    runs = counted_once(runs + (find_runs(dirs) if dirs or not files else []))
    return [run for run in runs if run.finished] if finished_only else runs
