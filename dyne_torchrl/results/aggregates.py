"""rliable's aggregates of run scores, the statistics table and performance profiles.

Statistics that can carry a claim about few-seed RL runs, with the field's library, rliable:
Agarwal et al., "Deep RL at the Edge of the Statistical Precipice" (NeurIPS 2021): aggregate runs
by their interquartile mean (IQM) and mean with stratified-bootstrap confidence intervals, compare
two variants by the probability of improvement ``P(X > Y)`` (the probability that a run of X beats
a run of Y, a Mann-Whitney statistic) with its CI, and show the whole distribution as a
performance profile. ``rliable`` is part of the ``plot`` extra. A run's score is
:func:`dyne_torchrl.results.scores.run_score`.

Every run of this project is evaluated on the same episodes at each step (``dyne_td3.py``'s
``EVAL_SEED + step``), and runs of one seed share their dataset (and, for DynE variants, their
encoder), so variants are also compared seed by seed: the mean paired difference with a
percentile bootstrap over seeds, and against the decoder-noise null
(:mod:`dyne_torchrl.results.decoder_null`).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from pathlib import Path

import numpy as np

from dyne_torchrl.results.anchors import PUBLISHED
from dyne_torchrl.results.curve_table import few_seeds_caveat
from dyne_torchrl.results.curves import bootstrap_ci
from dyne_torchrl.results.runs import Run, published_variants, run_label
from dyne_torchrl.results.scores import (
    complete_runs,
    final_return,
    run_score,
    score_description,
    scores_by_variant,
    step0_return,
)
from dyne_torchrl.results.variants import env_title

#: Bootstrap resamples of every interval by default (rliable's recommended minimum; its
#: bootstrap is a Python loop, about 1.5 ms a resample for P(X > Y) of 5 runs each here).
REPS = 2000


#: Coverage of every interval.
CONFIDENCE = 0.95


@contextmanager
def seeded_global_rng(seed: int) -> Iterator[None]:
    """NumPy's global generator seeded with ``seed`` inside, restored after.

    rliable's stratified bootstraps draw their indices from the global generator
    (``np.random.choice``): the ``random_state`` they take is handed to ``arch``, which never
    draws with it. Without this its intervals change from one call to the next.
    """
    state = np.random.get_state()  # noqa: NPY002
    np.random.seed(seed)  # noqa: NPY002
    try:
        yield
    finally:
        np.random.set_state(state)  # noqa: NPY002


def _rliable():
    try:
        from rliable import library, metrics
    except ImportError as err:
        raise ImportError(
            "The statistics need rliable: pip install -e '.[plot]' (it is in the plot extra)."
        ) from err
    return library, metrics


def interval_estimates(
    scores: dict[str, dict[int, float]], seed: int = 0, reps: int = REPS
) -> dict[str, dict[str, tuple[float, float, float]]]:
    """``{variant: {"IQM" | "mean": (point, low, high)}}`` with rliable's stratified bootstrap."""
    library, metrics = _rliable()
    matrices = {v: np.array(list(s.values()), dtype=float)[:, None] for v, s in scores.items()}
    aggregates = {
        "IQM": lambda x: np.array([metrics.aggregate_iqm(x)]),
        "mean": lambda x: np.array([metrics.aggregate_mean(x)]),
    }
    out: dict[str, dict[str, tuple[float, float, float]]] = {v: {} for v in matrices}
    for name, aggregate in aggregates.items():
        for variant, matrix in matrices.items():
            # One variant per call, each from the same seeded stream: its interval does not
            # depend on which other variants the table holds, so a number cited from it in
            # docs holds when a variant joins.
            with seeded_global_rng(seed):
                points, intervals = library.get_interval_estimates(
                    {variant: matrix}, aggregate, reps=reps, confidence_interval_size=CONFIDENCE
                )
            low, high = intervals[variant][:, 0]
            out[variant][name] = (float(points[variant][0]), float(low), float(high))
    return out


def probability_of_improvement(
    scores: dict[str, dict[int, float]], baseline: str, seed: int = 0, reps: int = REPS
) -> dict[str, tuple[float, float, float]]:
    """``{variant: (P(variant > baseline), low, high)}`` for every other variant (rliable)."""
    library, metrics = _rliable()
    if baseline not in scores:
        return {}
    base = np.array(list(scores[baseline].values()), dtype=float)[:, None]
    pairs = {
        variant: (np.array(list(s.values()), dtype=float)[:, None], base)
        for variant, s in scores.items()
        if variant != baseline
    }
    out = {}
    for variant, pair in pairs.items():
        with seeded_global_rng(seed):  # one pair per call, as in interval_estimates
            points, intervals = library.get_interval_estimates(
                {variant: pair},
                metrics.probability_of_improvement,
                reps=reps,
                confidence_interval_size=CONFIDENCE,
            )
        out[variant] = (float(points[variant]), *map(float, np.ravel(intervals[variant])))
    return out


def paired_difference(
    scores: dict[str, dict[int, float]], baseline: str, seed: int = 0, reps: int = REPS
) -> dict[str, tuple[float, float, float, int]]:
    """``{variant: (mean of X_s - baseline_s over shared seeds s, low, high, n)}``: a
    percentile bootstrap over the shared seeds (with n = 3 it spans about [min, max]); each
    variant's from its own generator seeded with ``seed``, so that it does not depend on the
    other variants of ``scores``."""
    out = {}
    for variant, values in scores.items():
        shared = sorted(set(values) & set(scores.get(baseline, {})))
        if variant == baseline or not shared:
            continue
        rng = np.random.default_rng(seed)
        diff = np.array([values[s] - scores[baseline][s] for s in shared])
        means = diff[rng.integers(0, len(diff), size=(reps, len(diff)))].mean(1)
        tail = (1 - CONFIDENCE) / 2
        low, high = np.quantile(means, [tail, 1 - tail])
        out[variant] = (float(diff.mean()), float(low), float(high), len(shared))
    return out


def _interval(point: float, low: float, high: float, digits: int = 2) -> str:
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def step0_cell(runs: Sequence[Run], env: str, variant: str) -> str:
    """The mean step-0 return of ``variant``'s complete runs of ``env`` with a percentile
    bootstrap over seeds; "-" where a run has no evaluation at step 0."""
    values = scores_by_variant(runs, env, score=step0_return)[variant]
    values = np.array(list(values.values()))
    if np.isnan(values).any():
        return "-"
    mean, low, high, _ = bootstrap_ci(values[:, None], CONFIDENCE, resamples=REPS)
    return _interval(mean[0], low[0], high[0], digits=1)


def statistics_table(
    runs: Sequence[Run],
    baseline: str = "DynE-TD3",
    seed: int = 0,
    reps: int = REPS,
    include_untrained: bool = False,
    interaction: bool = False,
) -> str:
    """Markdown tables per environment: each variant's score (:func:`run_score`) as IQM and
    mean with 95% stratified-bootstrap intervals, its final return's IQM, P(X > baseline), the
    paired difference to the baseline, and apart from the score its mean step-0 return.
    ``interaction``: the runs are at equal interaction (:func:`~dyne_torchrl.results.runs.shifted`),
    which the caption says of the pairs and of the step-0 column."""
    score = functools.partial(run_score, include_untrained=include_untrained)
    envs = dict.fromkeys(r.env for r in runs)
    scores_of = {env: scores_by_variant(runs, env, score) for env in envs}
    # The caption's caveat follows the runs the tables use (scores_by_variant's complete runs).
    counts = {len(seeds) for table in scores_of.values() for seeds in table.values()}
    pairs, step0 = "same seeds = same dataset and evaluation episodes", ""
    if interaction:  # the episodes are seeded by the RL step, which differs at one env step
        pairs = "a pair shares its seed, not its evaluation episodes, at equal interaction"
        step0 = " (at env step 0: TD3's only; a DynE run's untrained actor acts later)"
    lines = [
        f"{score_description(include_untrained)}; higher is better. IQM and mean across seeds "
        f"with {CONFIDENCE:.0%} stratified-bootstrap intervals (rliable, {reps} resamples; a "
        f"seed's null draws count once, as their mean); P(X > {baseline}): probability of "
        f"improvement with its interval; paired Δ: mean over shared seeds of X - {baseline} with "
        f"a percentile-bootstrap interval over seeds ({pairs}); step-0 return: the untrained "
        f"actor's, mean with a percentile-bootstrap interval over seeds{step0}. "
        + few_seeds_caveat(counts, "each interval", "the estimate")
    ]
    if any(run.revision == PUBLISHED for run in runs):
        lines[0] += (
            " Published runs (per-seed anchor files) are other code on another task version: "
            "compared by IQM and P(X > Y), never paired; they record no learning start, so "
            "their score counts every evaluation after step 0 (compare over a window that "
            "starts after every run's learning start, since=)."
        )
    for env, scores in scores_of.items():
        finals = scores_by_variant(runs, env, score=final_return)
        estimates = interval_estimates(scores, seed, reps)
        final_estimates = interval_estimates(finals, seed, reps)
        improvement = probability_of_improvement(scores, baseline, seed, reps)
        # Published runs share no dataset or episodes with ours, or a seed number's meaning with
        # another publication's: no pairs with them (P(X > Y) and the IQMs still compare).
        published = published_variants(runs, env)
        paired = {} if baseline in published else paired_difference(scores, baseline, seed, reps)
        paired = {variant: d for variant, d in paired.items() if variant not in published}
        lines += ["", f"### {env_title(env)}", ""]
        _, left_out = complete_runs(runs, env)
        if left_out:
            names = ", ".join(f"{run_label(r)} (to {r.steps[-1]})" for r in left_out)
            lines += [f"Left out, shorter than the others: {names}.", ""]
        lines.append(
            f"| variant | n | score IQM | score mean | final return IQM | P(X > {baseline}) | "
            "paired Δ score | step-0 return |"
        )
        lines.append("|---|---|---|---|---|---|---|---|")
        for variant in scores:
            p = improvement.get(variant)
            d = paired.get(variant)
            cells = [
                variant,
                str(len(scores[variant])),
                _interval(*estimates[variant]["IQM"]),
                _interval(*estimates[variant]["mean"]),
                _interval(*final_estimates[variant]["IQM"]),
                "-" if p is None else _interval(*p),
                "-" if d is None else _interval(*d[:3]) + f" (n={d[3]})",
                step0_cell(runs, env, variant),
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def plot_performance_profiles(
    runs: Sequence[Run], path: str | os.PathLike, reps: int = REPS, score=run_score
) -> Path:
    """Performance profiles of the run scores (the fraction of runs scoring above tau), one
    panel per environment, with rliable's stratified-bootstrap bands."""
    library, _ = _rliable()
    from matplotlib import colormaps
    from matplotlib.figure import Figure

    envs = list(dict.fromkeys(run.env for run in runs))
    figure = Figure(figsize=(5.5 * len(envs), 4.0), layout="constrained")
    axes = figure.subplots(1, len(envs), squeeze=False)[0]
    palette = colormaps["tab10"].colors
    for ax, env in zip(axes, envs, strict=True):
        scores = scores_by_variant(runs, env, score)
        matrices = {v: np.array(list(s.values()), dtype=float)[:, None] for v, s in scores.items()}
        every = np.concatenate([m.ravel() for m in matrices.values()])
        taus = np.linspace(every.min(), every.max(), 101)
        # rliable draws these bands from NumPy's global generator (it takes no random_state).
        with seeded_global_rng(0):
            profiles, bands = library.create_performance_profile(matrices, taus, reps=reps)
        for color, variant in zip(palette, matrices, strict=False):
            ax.plot(
                taus, profiles[variant], color=color, label=f"{variant} (n={len(scores[variant])})"
            )
            ax.fill_between(taus, *bands[variant], color=color, alpha=0.15, lw=0)
        ax.set(
            title=env_title(env),
            xlabel="score τ (a run's mean evaluation return, as the table's)",
            ylabel="fraction of runs with score > τ",
        )
        ax.grid(alpha=0.3)
        ax.legend(fontsize="small", title="95% stratified-bootstrap bands")
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    figure.savefig(path, dpi=120)
    return path
