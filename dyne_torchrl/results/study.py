"""An Optuna study of ν read back from its sweep directory: one row per trial, a CSV and a plot.

A study is a multirun of ``dyne_td3.py`` with ``hydra/sweeper=optuna_nu``
(``conf/hydra/sweeper/optuna_nu.yaml``): each trial is a run directory (``trial<n>`` with
``hydra.sweep.subdir=trial${hydra.job.num}``) holding Hydra's ``.hydra/`` files and ``eval.csv``,
and the sweep directory gets Optuna's ``optimization_results.yaml`` when the study ends.
:func:`read_study` lists every trial, finished or not, with the settings it ran and its score
computed as the objective computed it (:func:`dyne_torchrl.evaluation.learning_score` after the
run's ``agent.init_random_steps``), and checks the best of them against Optuna's own record.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import yaml
from omegaconf import OmegaConf

from dyne_torchrl.checkpoint import EVAL_LOG, atomic_file
from dyne_torchrl.config.naming import ISO_NAMES, TARGET_NAMES, variant_name
from dyne_torchrl.evaluation import learning_score
from dyne_torchrl.objectives.iso_settings import ISO_TARGETS
from dyne_torchrl.results.runs import read_rows, read_run, written_revision
from dyne_torchrl.results.variants import ResultsError

#: Optuna's record of the study's best trial, in the sweep directory (the Hydra sweeper's file).
OPTUNA_RESULTS = "optimization_results.yaml"

#: The columns of a study's CSV (:func:`write_study_csv`), in order.
STUDY_COLUMNS = (
    "trial",
    "status",
    "kind",
    "target",
    "nu_d",
    "nu_e",
    "seed",
    "total_steps",
    "evaluations",
    "score",
    "final_return",
    "revision",
    "run_dir",
)

#: What to point the reader at instead of a directory that is not a study.
SWEEP_FIX = "Give the hydra.sweep.dir of a `dyne_td3.py -m hydra/sweeper=optuna_nu` study."

#: The status of a trial that ran its whole budget and has a score.
COMPLETE = "complete"

#: How the status of a trial that did not finish begins (the rest says how far it got): it never
#: wrote an evaluation, or it stopped before its last one. Such a trial's study was still running.
NOT_STARTED, INCOMPLETE = "not started", "incomplete"

#: How the status of a trial that ran its whole budget without a score begins (no evaluation after
#: learning began: its budget ends before the agent's first update).
UNSCORED = "unscored"

#: The interval ν_d and ν_e are drawn from (conf/hydra/sweeper/optuna_nu.yaml), drawn whole.
NU_INTERVAL = (1e-5, 1.0)

#: Which coefficients a target's regularizer uses (ν_e means nothing to a decoder-only trial), ν_d
#: first: the maps of ``iso.target`` (``ISO_TARGETS``) in the order of the overrides.
TARGET_COEFFS = {
    target: tuple(m for m in ("decoder", "encoder") if m in maps)
    for target, maps in ISO_TARGETS.items()
}


@dataclass(frozen=True)
class Trial:
    """One trial of a study: the settings it ran, how far it got and its score.

    ``number``: Hydra's job number, the sweeper's trial index. ``kind``: ``iso.kind`` (``none``
    for no regularizer). ``evaluations``: the rows of its ``eval.csv`` (0 if it has none).
    ``score`` and ``final_return``: NaN unless ``status`` is :data:`COMPLETE`. ``run_dir``: its
    directory, relative to the sweep directory. ``revision``: the code revision it ran from, as
    its checkpoint records it or as :func:`read_study` was told ("" where neither says).
    """

    number: int
    status: str
    kind: str
    target: str
    nu_d: float
    nu_e: float
    seed: int
    total_steps: int
    evaluations: int
    score: float
    final_return: float
    run_dir: str
    revision: str = ""

    @property
    def complete(self) -> bool:
        return self.status == COMPLETE

    @property
    def ended(self) -> bool:
        """Whether the trial ran its whole budget (complete, or unscored): one that did not was
        read while its study ran."""
        return not self.status.startswith((NOT_STARTED, INCOMPLETE))

    def overrides(self) -> str:
        """The trial's settings as command-line overrides (``iso=log iso.target=both
        iso.decoder_coeff=0.0123 iso.encoder_coeff=0.0004``), the coefficients its target uses
        only, to 6 significant digits as in its variant name."""
        if self.kind == "none":
            return "iso=none"
        coeffs = {"decoder": self.nu_d, "encoder": self.nu_e}
        used = [f"iso.{map_}_coeff={coeffs[map_]:g}" for map_ in TARGET_COEFFS[self.target]]
        return " ".join([f"iso={self.kind}", f"iso.target={self.target}", *used])

    def variant(self) -> str:
        """The variant name of the trial's settings as DynE-TD3 runs them
        (:func:`~dyne_torchrl.config.naming.variant_name`): the name its reruns on the reported
        seeds carry in the curves files (with study.py's default ``--job-args``, which set
        nothing the name shows), e.g. ``iso-log-enc-TD3 (ν_d=0.0123, ν_e=0.0004)``. Named from
        ν as :meth:`overrides` writes it (6 significant digits), so that a ν a hair from Table
        1's, rerun at Table 1's, gets Table 1's name as its reruns do."""

        def written(value: float) -> float:
            return float(f"{value:g}")

        iso = {
            "kind": None if self.kind == "none" else self.kind,
            "target": self.target,
            "decoder_coeff": written(self.nu_d),
            "encoder_coeff": written(self.nu_e),
        }
        return variant_name({"agent": {"name": "dyne_td3"}, "iso": iso})


def read_study(sweep_dir: str | os.PathLike, revision: str = "") -> list[Trial]:
    """Every trial under ``sweep_dir`` (each directory with a ``.hydra/config.yaml``), in trial
    order; ``revision`` names the code of the trials whose checkpoints record none (a trial's own
    record wins, :func:`~dyne_torchrl.results.runs.written_revision`). A trial that did not finish
    is listed with a NaN score and a status saying how far it got. Raises :class:`ResultsError` if
    there is no trial, a file cannot be read, or the best score disagrees with ``sweep_dir``'s
    ``optimization_results.yaml``."""
    sweep_dir = Path(sweep_dir)
    if not sweep_dir.is_dir():
        raise ResultsError(f"{sweep_dir} is not a directory: give the study's hydra.sweep.dir.")
    configs = sweep_dir.rglob("config.yaml")
    run_dirs = sorted(config.parent.parent for config in configs if config.parent.name == ".hydra")
    if not run_dirs:
        raise ResultsError(
            f"{sweep_dir} holds no trial: no run directory with a .hydra/config.yaml under it. "
            + SWEEP_FIX
        )
    trials = sorted((read_trial(d, sweep_dir, revision) for d in run_dirs), key=_trial_order)
    numbers = [trial.number for trial in trials]
    if len(set(numbers)) < len(numbers):
        twice = sorted({n for n in numbers if numbers.count(n) > 1})
        raise ResultsError(
            f"{sweep_dir} holds several trials numbered {twice}: it holds more than one study. "
            "Give each study's own hydra.sweep.dir."
        )
    check_optuna_best(trials, sweep_dir)
    return trials


def _trial_order(trial: Trial) -> tuple[int, str]:
    return (trial.number, trial.run_dir)


def read_trial(run_dir: Path, sweep_dir: Path, revision: str = "") -> Trial:
    """The trial whose run directory is ``run_dir`` (see :func:`read_study`)."""
    config_file = run_dir / ".hydra" / "config.yaml"
    config, hydra = _load_yaml(config_file), _load_yaml(run_dir / ".hydra" / "hydra.yaml")

    def get(key: str, default=None):
        # Only the keys needed: others (cache_dir) interpolate Hydra's runtime, absent here.
        return OmegaConf.select(config, key, default=default)

    number = OmegaConf.select(hydra, "hydra.job.num")
    if number is None:
        raise ResultsError(
            f"{run_dir / '.hydra' / 'hydra.yaml'} has no hydra.job.num: {run_dir} is not a job "
            f"of a multirun. {SWEEP_FIX}"
        )
    keys = ("agent.name", "seed", "total_steps", "eval_every")
    missing = [key for key in keys if get(key) is None]
    if missing:
        raise ResultsError(
            f"{config_file} has no {', '.join(missing)}: {run_dir} is not a dyne_td3.py run. "
            + SWEEP_FIX
        )
    total_steps, every = int(get("total_steps")), int(get("eval_every"))
    expected = math.ceil(total_steps / every) + 1  # step 0, then one per segment
    evaluations, score, final, code = 0, math.nan, math.nan, revision
    if not (run_dir / EVAL_LOG).is_file():
        status = f"{NOT_STARTED}: no {EVAL_LOG}"
    else:
        run = read_run(run_dir / EVAL_LOG)  # refuses a corrupt eval.csv, naming it
        evaluations, code = len(run.steps), written_revision(run, revision)
        if evaluations < expected or run.steps[-1] < total_steps:
            status = f"{INCOMPLETE}: {evaluations} of {expected} evaluations"
        else:
            score = learning_score(run.steps, run.returns, run.learning_starts)
            if math.isnan(score):
                status = f"{UNSCORED}: no evaluation after step {run.learning_starts}"
            else:
                status, final = COMPLETE, float(run.returns[-1])
    return Trial(
        number=int(number),
        status=status,
        kind=get("iso.kind") or "none",
        target=str(get("iso.target", "decoder")),
        nu_d=float(get("iso.decoder_coeff", math.nan)),
        nu_e=float(get("iso.encoder_coeff", math.nan)),
        seed=int(get("seed")),
        total_steps=total_steps,
        evaluations=evaluations,
        score=score,
        final_return=final,
        run_dir=run_dir.relative_to(sweep_dir).as_posix(),
        revision=code,
    )


def _load_yaml(file: Path):
    if not file.is_file():
        raise ResultsError(
            f"{file} is missing: {file.parent.parent} is not a Hydra run directory. {SWEEP_FIX}"
        )
    try:
        return OmegaConf.load(file)
    except (OSError, yaml.YAMLError) as err:
        raise ResultsError(f"{file} cannot be read ({err}).") from err


def best_trial(trials: Sequence[Trial]) -> Trial | None:
    """The complete trial of the highest score (the first of equals, as Optuna's
    ``best_trial``), or None if none is complete."""
    complete = [trial for trial in trials if trial.complete]
    return max(complete, key=lambda trial: trial.score, default=None)


def check_optuna_best(trials: Sequence[Trial], sweep_dir: Path) -> None:
    """Raise :class:`ResultsError` unless the best score of ``trials`` is the ``best_value`` of
    ``sweep_dir``'s ``optimization_results.yaml`` (nothing to check if it has none yet)."""
    file = sweep_dir / OPTUNA_RESULTS
    if not file.is_file():
        return
    try:
        recorded = float(yaml.safe_load(file.read_text())["best_value"])
    except (OSError, yaml.YAMLError, KeyError, TypeError, ValueError) as err:
        raise ResultsError(
            f"{file} has no best_value that can be read ({type(err).__name__}: {err}); a "
            "single-objective Optuna sweeper writes one. Delete that file to list the trials."
        ) from err
    best = best_trial(trials)
    if best is None or not math.isclose(best.score, recorded, rel_tol=1e-9, abs_tol=1e-9):
        found = (
            "no trial is complete"
            if best is None
            else f"the best trial's eval.csv scores {best.score!r} (trial {best.number}, "
            f"{sweep_dir / best.run_dir})"
        )
        raise ResultsError(
            f"{file} records a best_value of {recorded!r}, but {found}: the trials under "
            f"{sweep_dir} are not the ones Optuna scored (a trial rerun or removed since, or "
            "trials of another study in the same directory). Give the study's own sweep "
            "directory, or run the study again."
        )


def write_study_csv(trials: Sequence[Trial], path: str | os.PathLike) -> Path:
    """Write ``trials`` to ``path`` (:data:`STUDY_COLUMNS`, one row per trial), atomically;
    a NaN (no score yet, or a coefficient the config lacks) is an empty cell."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)

    def cell(value):
        # repr of a float (csv writes it) reads back to the same float.
        return "" if isinstance(value, float) and math.isnan(value) else value

    with atomic_file(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(STUDY_COLUMNS)
        for trial in trials:
            row = {**vars(trial), "trial": trial.number}
            writer.writerow(cell(row[column]) for column in STUDY_COLUMNS)
    return path


def read_study_csv(path: str | os.PathLike) -> list[Trial]:
    """The trials of a study's CSV (:func:`write_study_csv`), in its order: the committed history
    that docs/ tables are made from. A row that does not read back is a :class:`ResultsError`
    naming its line: cells missing or extra, a number that is not one, an unknown kind or
    target, a complete trial without a score, final return or the ν its target uses (or another
    trial with a score), a trial number twice."""
    fix = "write it with `python sota_scripts/study.py SWEEP_DIR --out PATH`"
    trials: list[Trial] = []
    for line, row in enumerate(read_rows(path, STUDY_COLUMNS, "study", fix), start=2):
        where = f"{path}, line {line}"
        if None in row or None in row.values():
            raise ResultsError(f"{where}: {len(STUDY_COLUMNS)} cells expected; {fix}.")
        try:
            trial = Trial(
                number=int(row["trial"]),
                status=row["status"],
                kind=row["kind"],
                target=row["target"],
                **{key: float(row[key] or "nan") for key in ("nu_d", "nu_e", "final_return")},
                seed=int(row["seed"]),
                total_steps=int(row["total_steps"]),
                evaluations=int(row["evaluations"]),
                score=float(row["score"] or "nan"),
                run_dir=row["run_dir"],
                revision=row["revision"],
            )
        except (TypeError, ValueError) as err:
            raise ResultsError(f"{where}: {err}; {fix}.") from err
        if problem := _trial_problem(trial, trials):
            raise ResultsError(f"{where}: {problem}; {fix}.")
        trials.append(trial)
    if not trials:
        raise ResultsError(f"{path} lists no trial; {fix}.")
    return trials


#: What a trial ran (its settings as the sampler drew them) and what it gave: a trial replayed
#: on another machine must agree on the first, and once complete on the second, to the last bit.
TRIAL_SETTINGS = ("kind", "target", "nu_d", "nu_e", "seed", "total_steps")
TRIAL_RESULT = ("status", "evaluations", "score", "final_return", "revision")


def _differs(trial: Trial, other: Trial, fields: Sequence[str]) -> list[str]:
    """The ``fields`` in which two trials differ (NaN equal to NaN: an unused ν)."""

    def same(a, b) -> bool:
        nan = isinstance(a, float) and isinstance(b, float) and math.isnan(a) and math.isnan(b)
        return nan or a == b

    return [f for f in fields if not same(getattr(trial, f), getattr(other, f))]


def merged_ledger(
    trials: Sequence[Trial], ledger: Sequence[Trial], path: Path, sweep_dir: Path
) -> list[Trial]:
    """The ledger of a study in progress (``path``, a study CSV holding its complete trials):
    ``ledger``'s trials, and those of ``trials`` (read from ``sweep_dir``) that are complete and
    not in it yet, in trial order. The study replays its trials in order (a seeded sampler,
    exact runs), so a trial here that the ledger holds, finished or not, must have the settings
    it records (and, once it has evaluations, its code revision), and a complete one its result
    too, to the last bit: else a :class:`ResultsError` naming both before anything is written,
    since that study is not the one recorded. A trial of the ledger whose directory is gone (a
    new machine) stays; a ledger row that is not a complete trial is refused (no ledger is
    written with one)."""
    restore = f"restore {path} from git (git checkout -- {path}); do not write it anew"
    if unfinished := [trial.number for trial in ledger if not trial.complete]:
        raise ResultsError(
            f"{path} holds trials that are not complete ({unfinished}): it is not a ledger that "
            f"study.py --ledger wrote (a ledger holds complete trials only); {restore}."
        )
    recorded = {trial.number: trial for trial in ledger}
    for trial in trials:
        old = recorded.get(trial.number)
        if old is None:
            if trial.complete:
                recorded[trial.number] = trial
            continue
        fields = _differs(trial, old, TRIAL_SETTINGS)
        if trial.complete:
            fields += _differs(trial, old, TRIAL_RESULT)
        elif trial.evaluations:  # its eval.csv names its code: the wrong code shows early
            fields += _differs(trial, old, ("revision",))
        if fields:
            shown = "; ".join(
                f"{f} {getattr(trial, f)!r} here, {getattr(old, f)!r} recorded" for f in fields
            )
            raise ResultsError(
                f"trial {trial.number} ({Path(sweep_dir) / trial.run_dir}) is not the trial "
                f"{path} records ({shown}): this sweep replays another study (another sampler "
                "seed, search space or code revision), or the trial's run came out otherwise "
                "(other packages or another CPU?). Run the study from its recorded code and "
                "venv; move the ledger aside only to start a new study on purpose."
            )
    return sorted(recorded.values(), key=_trial_order)


def _trial_problem(trial: Trial, before: Sequence[Trial]) -> str:
    """What makes ``trial`` a row no study writes ("" if nothing)."""
    if trial.kind != "none" and trial.kind not in ISO_NAMES:
        return f"kind {trial.kind!r} is none of none, {', '.join(ISO_NAMES)}"
    if trial.target not in TARGET_COEFFS:
        return f"target {trial.target!r} is none of {', '.join(TARGET_COEFFS)}"
    if any(other.number == trial.number for other in before):
        return f"trial {trial.number} is listed twice (two studies in one file?)"
    numbers = {"score": trial.score, "final return": trial.final_return}
    if trial.kind != "none":
        numbers |= {
            f"nu_{map_[0]}": getattr(trial, f"nu_{map_[0]}") for map_ in TARGET_COEFFS[trial.target]
        }
    if trial.complete and (
        missing := [name for name, value in numbers.items() if not math.isfinite(value)]
    ):
        return f"a complete trial without a finite {', '.join(missing)}"
    if not trial.complete and not math.isnan(trial.score):
        return f"status {trial.status!r} with a score (only a complete trial has one)"
    return ""


def kind_order(kind: str) -> tuple[int, str]:
    """Tables and legends list the kinds as the seed does: iso, iso-log, iso-harmonic."""
    order = ("none", "iso", "log", "harmonic", "relaxed")
    return (order.index(kind) if kind in order else len(order), kind)


def markdown_table(trials: Sequence[Trial], top: int = 10) -> str:
    """The ``top`` complete trials by score as a markdown table, then what the others are."""
    done = sorted((t for t in trials if t.complete), key=lambda t: (-t.score, t.number))
    lines = [
        "| rank | trial | kind | target | ν_d | ν_e | score | final return |",
        "|---:|---:|---|---|---:|---:|---:|---:|",
    ]
    for rank, trial in enumerate(done[:top], start=1):
        nu_e = f"{trial.nu_e:.3g}" if "encoder" in TARGET_COEFFS.get(trial.target, ()) else "—"
        lines.append(
            f"| {rank} | {trial.number} | {trial.kind} | {trial.target} | {trial.nu_d:.3g} "
            f"| {nu_e} | {trial.score:.2f} | {trial.final_return:.2f} |"
        )
    seeds = ", ".join(map(str, sorted({trial.seed for trial in trials})))
    steps = ", ".join(map(str, sorted({trial.total_steps for trial in trials})))
    lines.append("")
    lines.append(
        f"{len(done)} of {len(trials)} trials complete (seed {seeds}, {steps} steps); score = "
        "mean evaluation return after learning begins, the objective the study maximized."
    )
    unfinished = [trial for trial in trials if not trial.complete]
    if unfinished:
        lines.append(
            "Not scored: "
            + "; ".join(f"trial {t.number} ({t.run_dir}): {t.status}" for t in unfinished)
            + "."
        )
    return "\n".join(lines)


def best_by_kind(trials: Sequence[Trial]) -> dict[str, Trial]:
    """The best complete trial of each kind, kinds in the order of the seed's figures."""
    kinds = sorted({trial.kind for trial in trials if trial.complete}, key=kind_order)
    return {kind: best_trial([t for t in trials if t.kind == kind]) for kind in kinds}


def tuned_label(trial: Trial, overall: Trial) -> str:
    """What a tuned configuration's claim says of it: "tuned iso-log-enc (study trial 7, best
    overall)", the seed's future work ("tune ν_e, ν_d for a fair evaluation")."""
    best = ", best overall" if trial is overall else ""
    return (
        f"tuned {ISO_NAMES[trial.kind]}{TARGET_NAMES[trial.target]} "
        f"(study trial {trial.number}{best})"
    )


def study_summary(trials: Sequence[Trial], top: int = 10) -> str:
    """The study as docs/ shows it: the ``top`` trials (:func:`markdown_table`), then the best
    of each kind with the variant name and overrides of its reruns on the reported seeds."""
    overall = best_trial(trials)
    if overall is None:
        return markdown_table(trials, top) + "\n"
    lines = [
        markdown_table(trials, top),
        "",
        "| best of | trial | score | rerun as | overrides |",
        "|---|---:|---:|---|---|",
    ]
    for kind, trial in best_by_kind(trials).items():
        name = "DynE-TD3 (no regularizer)" if kind == "none" else ISO_NAMES[kind]
        mark = " (best overall)" if trial is overall else ""
        lines.append(
            f"| {name}{mark} | {trial.number} | {trial.score:.2f} | {trial.variant()} "
            f"| `{trial.overrides()}` |"
        )
    return "\n".join(lines) + "\n"
