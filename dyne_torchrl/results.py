"""Learning curves of sweeps: find the runs, name them as the seed does, average, plot, tabulate.

A run is a directory holding ``eval.csv`` (columns ``step,return``, see
:mod:`dyne_torchrl.checkpoint`) and Hydra's ``.hydra/config.yaml``, from which its variant is read;
a sweep directory is any tree of runs (a Hydra multirun, or several). A curve is the mean return
across seeds with a percentile bootstrap interval over seeds, against raw env steps, as in the
seed's Fig. 4-5 ("each line is the average of 3 random seeds"); several runs of one seed (the
decoder redraws of the null, ``embedding.decoder_seed``) are averaged into that seed's curve first.

A curves file (:func:`write_curves`, :func:`read_curves`) holds the same runs as a small CSV, one
row per run and evaluation step (:data:`CURVE_COLUMNS`), with the code revision the runs came from:
the committed source of the tables in ``docs/`` (:mod:`dyne_torchrl.report`).
"""

from __future__ import annotations

import csv
import functools
import itertools
import os
from collections import defaultdict
from collections.abc import Iterable, Sequence
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import numpy as np
import yaml
from omegaconf import OmegaConf

from dyne_envs import TASKS
from dyne_torchrl.anchors import Anchor
from dyne_torchrl.checkpoint import EVAL_LOG, read_eval_log
from dyne_torchrl.envs.gym_tasks import GYM_TASKS

#: The steps of the results table by default: where SPEC §7 reads the DynE reference's curves.
DEFAULT_STEPS = (1000, 9000, 24000, 49000)

#: The seed's names of the regularizers (eq. 11-13), and IRVAE's relaxed distortion.
ISO_NAMES = {"iso": "iso", "log": "iso-log", "harmonic": "iso-harmonic", "relaxed": "relaxed"}
#: ``iso.target`` in a variant's name: the seed's Fig. 5 calls the regularizer on decoder and
#: encoder "iso-enc" ("additionally regularizes the encoder"); on the encoder alone is ours.
TARGET_NAMES = {"decoder": "", "both": "-enc", "encoder": "-enc-only"}
#: The note a variant name carries when its decoder alone is redrawn (``embedding.decoder_seed``):
#: at ν = 0 such runs are the null draws of the variant they redraw, e.g. ``DynE-TD3 (null)``.
NULL_NOTE = "null"
#: The note of a regularized variant whose decoder is redrawn: another draw of it, not a null.
REDRAWN_NOTE = "redrawn decoder"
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
#: Every variant name, in the order of legends and tables (and of their colors).
VARIANTS = (
    "TD3",
    "DynE-TD3",
    "DynE-SAC",
    *(
        f"{iso}{target}-TD3"
        for target, iso in itertools.product(TARGET_NAMES.values(), ISO_NAMES.values())
    ),
)


class ResultsError(RuntimeError):
    """The runs of a sweep cannot be read or combined."""


@dataclass(frozen=True)
class Run:
    """One run's evaluation curve and the variant it belongs to.

    ``decoder_seed``: the run's ``embedding.decoder_seed`` (None: the seed's own decoder).
    ``embedding_steps``: the random env steps its embedding's dataset took before RL (0 for TD3;
    None where its config does not say). ``learning_starts``: the raw step after which its agent
    updates (``agent.init_random_steps``): evaluations at or before it are of an untrained actor.
    ``revision``: the code revision it ran from, where a curves file records it ("" otherwise).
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


@dataclass(frozen=True)
class Curve:
    """Mean return across seeds and its confidence interval [low, high], at each evaluated step.

    ``seeds[j]`` is how many seeds were evaluated at ``steps[j]``: fewer than the variant's
    total where some runs are shorter (unfinished, or run with fewer steps).
    """

    env: str
    variant: str
    steps: np.ndarray
    mean: np.ndarray
    low: np.ndarray
    high: np.ndarray
    seeds: np.ndarray


#: The seed's Table 1 weights: a variant at other weights says which in its name.
PAPER_COEFFS = {"decoder": 1e-4, "encoder": 1e-3}


def variant_name(
    agent: str,
    iso_kind: str | None,
    iso_target: str = "decoder",
    coeffs: dict[str, float] | None = None,
    reduction: str = "mean",
    sac: dict[str, Any] | None = None,
    decoder_seed: int | None = None,
) -> str:
    """The seed's name of a variant: TD3, DynE-TD3, iso-TD3, iso-log-enc-TD3, ...

    A regularized variant away from the paper's weights (``coeffs``: ``{"decoder": nu_d,
    "encoder": nu_e}``, Table 1: 1e-4 and 1e-3) or with ``iso.reduction=sum`` carries them:
    ``iso-TD3 (ν_d=0.01)``, so that runs at the paper's and at other weights never mix. A DynE-SAC
    run away from ``conf/dyne_sac.yaml``'s ``alpha_init = 1`` or semi-MDP target (``sac``: its
    ``agent`` settings) says which too: ``DynE-SAC (α_0=0.05)``. A run whose decoder alone is
    redrawn (``decoder_seed`` set; TD3 has no decoder) is a null draw at ν = 0,
    ``DynE-TD3 (null)``, and another draw of its variant otherwise,
    ``iso-TD3 (ν_d=0.01, redrawn decoder)``.
    """
    name = _base_variant_name(agent, iso_kind, iso_target)
    notes = []
    if iso_kind is not None and agent != "td3":
        maps = {"decoder": ("decoder",), "both": ("encoder", "decoder"), "encoder": ("encoder",)}
        notes = [
            f"ν_{stage[0]}={value:g}"
            for stage, value in (coeffs or {}).items()
            if stage in maps[iso_target] and value != PAPER_COEFFS[stage]
        ]
        if reduction != "mean":
            notes.append(f"{reduction} over the batch")
    if agent == "dyne_sac" and sac:
        if float(sac.get("alpha_init", 1.0)) != 1.0:
            notes.append(f"α_0={float(sac['alpha_init']):g}")
        if sac.get("target") not in (None, "semi_mdp"):
            notes.append(f"{sac['target']} target")
    if decoder_seed is not None and agent != "td3":
        notes.append(NULL_NOTE if iso_kind is None else REDRAWN_NOTE)
    return with_notes(name, notes)


def with_notes(name: str, notes: Sequence[str]) -> str:
    """``name`` with ``notes`` added to its parenthesis: ``iso-TD3 (ν_d=0.01, redrawn decoder)``."""
    if not notes:
        return name
    base, _, inner = name.partition(" (")
    return f"{base} ({', '.join([*filter(None, [inner.rstrip(')')]), *notes])})"


def null_variant(variant: str) -> str:
    """The name of the null draws of ``variant``: ``DynE-TD3`` -> ``DynE-TD3 (null)``."""
    return with_notes(variant, [NULL_NOTE])


def variant_sort_key(variant: str) -> tuple[int, str]:
    """Table and legend order: the seed's variants in ``VARIANTS`` order, each kind's weights
    after its paper-weight run."""
    base = variant.split(" (")[0]
    return (VARIANTS.index(base) if base in VARIANTS else len(VARIANTS), variant)


def _base_variant_name(agent: str, iso_kind: str | None, iso_target: str) -> str:
    if agent == "td3":
        return "TD3"  # raw actions: the iso group does not apply
    algorithm = {"dyne_td3": "TD3", "dyne_sac": "SAC"}.get(agent)
    if algorithm is None:
        raise ResultsError(f"Unknown agent {agent!r}; expected td3, dyne_td3 or dyne_sac.")
    if iso_kind is None:
        return f"DynE-{algorithm}"
    if iso_kind not in ISO_NAMES or iso_target not in TARGET_NAMES:
        raise ResultsError(
            f"Unknown iso.kind {iso_kind!r} or iso.target {iso_target!r}; expected one of "
            f"{sorted(ISO_NAMES)} and one of {sorted(TARGET_NAMES)}."
        )
    return f"{ISO_NAMES[iso_kind]}{TARGET_NAMES[iso_target]}-{algorithm}"


def env_title(env: str) -> str:
    """The id of a task (``ReacherVertical-v2``, ``Hopper-v5``), or ``env`` itself if it is not
    ours."""
    if env in TASKS:
        return TASKS[env].gym_id
    return GYM_TASKS.get(env, env)


def env_order(env: str) -> tuple[int, str]:
    """Environments sort as ours in the registry's order (ReacherVertical first), others last."""
    return (list(TASKS).index(env) if env in TASKS else len(TASKS), env)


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
    coeffs = {
        stage: float(value)
        for stage in ("decoder", "encoder")
        if (value := get(f"iso.{stage}_coeff")) is not None
    }
    variant = variant_name(
        agent,
        get("iso.kind"),
        get("iso.target", "decoder"),
        coeffs,
        get("iso.reduction", "mean"),
        sac={"alpha_init": get("agent.alpha_init", 1.0), "target": get("agent.target")},
        decoder_seed=decoder_seed,
    )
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
    )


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
    that a DynE curve starts at 400k and TD3's at 0 (interaction counted)."""
    if run.embedding_steps is None:
        raise ResultsError(
            f"{run.path} ({run_label(run)}) does not say how many random steps its "
            "embedding took (no embedding.dataset_size or embedding.k in its config)."
        )
    return replace(run, steps=run.steps + run.embedding_steps)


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
        key = (run.env, run.variant, run.seed, run.decoder_seed)
        if key in seen:
            raise ResultsError(
                f"{seen[key]} and {run.path} are both {run_label(run)} on {run.env}; a run must "
                "be counted once. Plot the sweeps that hold them separately."
            )
        seen[key] = run.path
    return list(runs)


def write_curves(runs: Sequence[Run], path: str | os.PathLike, revision: str = "") -> Path:
    """Write ``runs`` as a curves file (:data:`CURVE_COLUMNS`, one row per run and evaluation
    step, in table order); ``revision`` names the code of the runs that do not record one."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    missing = [run_label(run) for run in runs if not (run.revision or revision)]
    if missing:
        raise ResultsError(
            f"No code revision for {', '.join(missing)}: a run directory does not record it; "
            "name the commit the runs came from (--revision)."
        )
    with open(path, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(CURVE_COLUMNS)
        for run in sorted(runs, key=_file_order):
            fixed = [
                run.env,
                run.variant,
                run.seed,
                "" if run.decoder_seed is None else run.decoder_seed,
                run.revision or revision,
                "" if run.embedding_steps is None else run.embedding_steps,
                run.learning_starts,
            ]
            # repr of a float (csv writes it) reads back to the same float: tables regenerate.
            writer.writerows(
                [*fixed, int(s), float(r)] for s, r in zip(run.steps, run.returns, strict=True)
            )
    return path


def _file_order(run: Run) -> tuple:
    draw = -1 if run.decoder_seed is None else run.decoder_seed
    return (env_order(run.env), variant_sort_key(run.variant), run.seed, draw)


def read_curves(path: str | os.PathLike) -> list[Run]:
    """The runs of a curves file (:func:`write_curves`), in its order."""
    path = Path(path)
    try:
        with open(path, newline="") as handle:
            reader = csv.DictReader(handle)
            if tuple(reader.fieldnames or ()) != CURVE_COLUMNS:
                raise ResultsError(
                    f"{path} is not a curves file: its header is not {','.join(CURVE_COLUMNS)}."
                )
            rows = list(enumerate(reader, start=2))
    except OSError as err:
        raise ResultsError(f"Cannot read the curves file {path} ({err}).") from err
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


def load_runs(sources: Iterable[str | os.PathLike]) -> list[Run]:
    """The runs of ``sources``: curves files (``.csv``) and sweep directories, each run once."""
    sources = [Path(source) for source in sources]
    files = [source for source in sources if source.suffix == ".csv"]
    dirs = [source for source in sources if source.suffix != ".csv"]
    runs = [run for file in files for run in read_curves(file)]
    return counted_once(runs + (find_runs(dirs) if dirs or not files else []))


def bootstrap_ci(
    values: np.ndarray, confidence: float = 0.95, resamples: int = 2000, seed: int = 0
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Mean over seeds and a percentile bootstrap confidence interval of it, at every step.

    Args:
        values: ``(seeds, steps)`` returns, NaN where a seed has no evaluation at a step (a
            shorter run); each step is resampled among the seeds evaluated there.
        confidence: the interval's coverage.
        resamples: bootstrap resamples of the seeds (all steps at once).
        seed: seeds the resampling, so a plot is the same each time it is drawn.

    Returns:
        ``mean``, ``low``, ``high`` and ``seeds`` (the seeds evaluated at each step).
    """
    values = np.asarray(values, dtype=float)
    counts = (~np.isnan(values)).sum(axis=0)
    if not counts.all():
        raise ValueError("Every step needs at least one seed's value.")
    # np.sort puts NaN last: each step's seeds come first and are drawn by an index < its count.
    packed = np.sort(values, axis=0)
    rng = np.random.default_rng(seed)
    draws = rng.integers(0, counts, size=(resamples, *values.shape))
    drawn = np.take_along_axis(packed[None], draws, axis=1)
    kept = np.arange(len(values))[:, None] < counts  # resample as many seeds as the step has
    means = np.where(kept, drawn, 0.0).sum(axis=1) / counts
    tail = (1 - confidence) / 2
    low, high = np.quantile(means, [tail, 1 - tail], axis=0)
    return np.nanmean(values, axis=0), low, high, counts


def seed_curves(members: Sequence[Run]) -> tuple[np.ndarray, np.ndarray]:
    """The evaluated steps of ``members`` (their union) and one row of returns per seed, NaN
    where a seed has no evaluation: the mean of that seed's runs where it has several."""
    steps = np.unique(np.concatenate([run.steps for run in members]))
    seeds = sorted({run.seed for run in members})
    total = np.zeros((len(seeds), len(steps)))
    count = np.zeros((len(seeds), len(steps)))
    for run in members:
        columns = np.searchsorted(steps, run.steps)
        total[seeds.index(run.seed), columns] += run.returns
        count[seeds.index(run.seed), columns] += 1
    return steps, np.where(count > 0, total / np.maximum(count, 1), np.nan)


def learning_curves(runs: Sequence[Run], confidence: float = 0.95, seed: int = 0) -> list[Curve]:
    """One curve per environment and variant, on the union of its seeds' evaluated steps; a
    seed with several runs (null draws) counts once, as their mean (:func:`seed_curves`)."""
    groups = defaultdict(list)
    for run in runs:
        groups[run.env, run.variant].append(run)
    curves = []
    for (env, variant), members in sorted(
        groups.items(), key=lambda item: (env_order(item[0][0]), variant_sort_key(item[0][1]))
    ):
        steps, values = seed_curves(members)
        stats = bootstrap_ci(values, confidence, seed=seed)
        curves.append(Curve(env, variant, steps.astype(int), *stats))
    return curves


def step_label(step: float, _position=None) -> str:
    """An axis label of a step count: ``0``, ``500``, ``50k``, ``1.5M``."""
    for scale, unit in ((1e6, "M"), (1e3, "k")):
        if abs(step) >= scale:
            return f"{step / scale:g}{unit}"
    return f"{step:g}"


def plot_curves(
    curves: Sequence[Curve],
    path: str | os.PathLike,
    confidence: float = 0.95,
    anchors: Sequence[Anchor] = (),
    xlabel: str = "environment steps",
) -> Path:
    """Draw the curves to a PNG: one panel per environment, one line per variant, CI shaded;
    each of ``anchors`` (published curves, :mod:`dyne_torchrl.anchors`) dashed in its panel,
    mean ± std shaded, over our runs' span only."""
    # matplotlib is an optional dependency (the "plot" extra); its object API needs no backend.
    from matplotlib import colormaps
    from matplotlib.figure import Figure
    from matplotlib.ticker import FuncFormatter

    envs = list(dict.fromkeys(curve.env for curve in curves))
    figure = Figure(figsize=(5.5 * len(envs), 4.0), layout="constrained")
    axes = figure.subplots(1, len(envs), squeeze=False)[0]
    # tab20 alternates dark and light shades of a hue: dark ones first keeps neighbours apart.
    palette = colormaps["tab20"].colors
    names = sorted({curve.variant for curve in curves}, key=variant_sort_key)
    colors = dict(zip(names, palette[0::2] + palette[1::2], strict=False))
    for ax, env in zip(axes, envs, strict=True):
        for curve in (c for c in curves if c.env == env):
            color = colors.get(curve.variant)
            ax.plot(curve.steps, curve.mean, color=color, label=curve.variant)
            ax.fill_between(curve.steps, curve.low, curve.high, color=color, alpha=0.2, lw=0)
        first = min(int(c.steps[0]) for c in curves if c.env == env)
        last = max(int(c.steps[-1]) for c in curves if c.env == env)
        for anchor, style in zip(
            (a.between(first, last) for a in anchors if a.env == env),
            ("--", ":", "-."),
            strict=False,
        ):
            label = f"{anchor.label}: mean ± std, {anchor.seeds} seeds"
            ax.plot(anchor.steps, anchor.mean, color="black", ls=style, lw=1, label=label)
            low, high = anchor.mean - anchor.std, anchor.mean + anchor.std
            ax.fill_between(anchor.steps, low, high, color="black", alpha=0.08, lw=0)
        ax.set(title=env_title(env), xlabel=xlabel, ylabel="evaluation return")
        # 50k, 1M: full step counts run into each other on a 200k or 1e6 axis.
        ax.xaxis.set_major_formatter(FuncFormatter(step_label))
        ax.grid(alpha=0.3)
        seeds = sorted({int(c.seeds.max()) for c in curves if c.env == env})
        # A percentile bootstrap of a mean over n seeds: with n = 3 it is about [min, max].
        ax.legend(
            fontsize="small",
            title=f"mean, {confidence:.0%} percentile bootstrap over n = "
            f"{'/'.join(map(str, seeds))} seeds",
        )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    return path


def few_seeds_caveat(counts: int | Iterable[int], interval: str, estimate: str) -> str:
    """What an interval over so few runs can say, for a table's caption; ``counts``: how many
    runs each row has (or one count).

    A bootstrap over n resampled runs cannot leave the runs' range, and with n <= 3 nearly every
    resample spans it: the interval is about [min, max], a spread, not a confidence interval.
    With a few more runs (5, 10) it is an n-run percentile interval, still narrower than a true
    confidence interval (percentile intervals under-cover at small n); from 30 runs on, no note.
    """
    counts = sorted({counts} if isinstance(counts, int) else set(counts))
    spread = [n for n in counts if 0 < n <= 3]
    rough = [n for n in counts if 3 < n < 30]
    notes = []
    if spread:
        notes.append(
            f"{_counted(spread)} {interval} is about [min, max] of the runs: their spread, not a "
            f"confidence in {estimate}."
        )
    if rough:
        notes.append(
            f"{_counted(rough)} {interval} is a {count_span(rough)}-run percentile-bootstrap "
            "interval, not a confidence interval: at so few runs it is narrower than one."
        )
    return " ".join(notes)


def count_span(counts: Iterable[int]) -> str:
    """``5``, or ``3-10`` where the counts differ."""
    counts = sorted(set(counts))
    return f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"


def _counted(counts: Sequence[int]) -> str:
    return f"Where a row has n = {count_span(counts)} {'run' if counts == [1] else 'runs'},"


def value_at(curve: Curve, step: int) -> tuple[int, float, float, int] | None:
    """``(evaluated step, mean, low, high, seeds)`` at the last evaluation at or before
    ``step``, or None if the curve starts later."""
    j = int(np.searchsorted(curve.steps, step, side="right")) - 1
    if j < 0:
        return None
    low, high = float(curve.low[j]), float(curve.high[j])
    return int(curve.steps[j]), float(curve.mean[j]), low, high, int(curve.seeds[j])


def _row(name: str, steps: Sequence[int], lookup, describe) -> str:
    """A table row: at each of ``steps``, ``describe(*lookup(step))`` (``lookup`` gives the
    evaluated step first; None: no evaluation yet) as ``(value, n)``, with n and that step."""
    cells = []
    for step in steps:
        found = lookup(step)
        if found is None:
            cells.append("-")
            continue
        value, n = describe(*found)
        where = "" if found[0] == step else f", at {found[0]}"
        cells.append(f"{value} (n={n}{where})")
    return f"| {name} | " + " | ".join(cells) + " |"


def markdown_table(
    curves: Sequence[Curve],
    steps: Sequence[int] = DEFAULT_STEPS,
    confidence: float = 0.95,
    anchors: Sequence[Anchor] = (),
) -> str:
    """A markdown table per environment: mean [bootstrap interval] (and seeds) at each step,
    then a row per anchor of that environment: its published mean ± std (seeds)."""
    counts = {int(curve.seeds.max()) for curve in curves if curve.seeds.size}
    lines = [
        f"Mean evaluation return over seeds [its {confidence:.0%} percentile-bootstrap interval "
        "over seeds], n = seeds (a seed's null draws count once, as their mean), at the last "
        "evaluation at or before each step (named when it is not that step). "
        + few_seeds_caveat(counts, "the interval", "the mean")
    ]
    for env in dict.fromkeys(curve.env for curve in curves):
        lines += ["", f"### {env_title(env)}", ""]
        lines.append("| variant | " + " | ".join(f"step {step}" for step in steps) + " |")
        lines.append("|---|" + "---|" * len(steps))
        for curve in (c for c in curves if c.env == env):
            lines.append(
                _row(
                    curve.variant,
                    steps,
                    functools.partial(value_at, curve),
                    lambda at, mean, low, high, seeds: (
                        f"{mean:.1f} [{low:.1f}, {high:.1f}]",
                        seeds,
                    ),
                )
            )
        for anchor in (a for a in anchors if a.env == env):
            lines.append(
                _row(
                    f"{anchor.label} (published, mean ± std)",
                    steps,
                    anchor.at,
                    lambda at, mean, std, n=anchor.seeds: (f"{mean:.1f} ± {std:.1f}", n),
                )
            )
    return "\n".join(lines) + "\n"
