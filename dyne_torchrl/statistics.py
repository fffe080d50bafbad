"""Statistics that can carry a claim about few-seed RL runs, with the field's library, rliable.

Agarwal et al., "Deep RL at the Edge of the Statistical Precipice" (NeurIPS 2021): aggregate runs
by their interquartile mean (IQM) and mean with stratified-bootstrap confidence intervals, compare
two variants by the probability of improvement ``P(X > Y)`` (the probability that a run of X beats
a run of Y, a Mann-Whitney statistic) with its CI, and show the whole distribution as a
performance profile. ``rliable`` is part of the ``plot`` extra.

The score of a run is its mean evaluation return over its evaluations after learning begins (the
area under its learning curve divided by its length), the sample-efficiency measure behind "learns
faster"; the final return is reported beside it. The evaluation at step 0 (and any other before
the agent's first update, ``agent.init_random_steps``) is the untrained actor through the
variant's decoder: mostly noise (issue 26: 23 and 50 points apart between two decoders on one
seed, 0.4-1.0 of a 51-evaluation score), so it is reported apart, not scored;
``include_untrained=True`` scores every evaluation, as the tables before issue 26 did.

Every run of this project is evaluated on the same episodes at each step (``dyne_td3.py``'s
``EVAL_SEED + step``), and runs of one seed share their dataset (and, for DynE variants, their
encoder), so variants are also compared seed by seed: the mean paired difference with a
percentile bootstrap over seeds, and against the decoder-noise null.

The decoder-noise null: on one seed every DynE variant shares its dataset, its encoder and its
evaluation episodes, but its decoder, and the RL run trained through it, is one draw among many:
DynE-TD3 runs that differ in the decoder's init and minibatch order alone
(``embedding.decoder_seed``, the ``(null)`` runs of :func:`dyne_torchrl.results.variant_name`)
score apart by as much as the regularizers' effects (issue 26). Those runs at ν = 0 are a seed's
null. DynE-TD3's own run (no decoder seed) is one more draw of it, its decoder drawn from the
seed's stream where the others draw from ``(seed, decoder_seed)``, and it counts in the null by
default (``include_baseline``): it is the same experiment, and a variant is then measured against
every ν = 0 decoder of its seed.

For a seed s with null scores ``n_s1 .. n_sm`` and a variant's score ``x_s``:

- effect: the mean over seeds of ``x_s - mean_j n_sj``;
- its interval: a percentile bootstrap that resamples the seeds and, within each resampled seed,
  its m null draws, so that it carries the variant's spread across seeds and the null mean's own;
- rank: ``1 + #(n_sj < x_s) + #(n_sj = x_s) / 2``, 1 below every null draw, m + 1 above all;
- rank test: were the variant one more null draw, its rank would be uniform on 1 .. m + 1 on each
  seed, independently across seeds; the exact distribution of the sum of the ranks gives the
  one-sided p-values of "above the null" and "below the null";
- the null's own spread: each null draw scored as a variant against the other draws of its seed
  (leave one out), the size of effect decoder noise alone produces.
"""

from __future__ import annotations

import functools
import os
from collections.abc import Iterator, Mapping, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyne_torchrl.results import (
    ResultsError,
    Run,
    bootstrap_ci,
    count_span,
    env_title,
    few_seeds_caveat,
    null_variant,
    run_label,
    variant_sort_key,
)

#: Bootstrap resamples of every interval by default (rliable's recommended minimum; its
#: bootstrap is a Python loop, about 1.5 ms a resample for P(X > Y) of 5 runs each here).
REPS = 2000
#: Coverage of every interval.
CONFIDENCE = 0.95


def learning_score(steps: np.ndarray, returns: np.ndarray, learning_starts: int = 0) -> float:
    """Mean of ``returns`` over the evaluations at ``steps`` after ``learning_starts`` (the raw
    step after which the agent updates); NaN if there is none."""
    keep = np.asarray(steps) > learning_starts
    return float(np.asarray(returns)[keep].mean()) if keep.any() else float("nan")


def run_score(run: Run, until: int | None = None, include_untrained: bool = False) -> float:
    """The run's score: its mean evaluation return after learning begins (at or before
    ``until``); ``include_untrained``: over every evaluation, step 0 included."""
    keep = run.steps <= (run.steps[-1] if until is None else until)
    starts = -1 if include_untrained else run.learning_starts
    score = learning_score(run.steps[keep], run.returns[keep], starts)
    if np.isnan(score):
        raise ResultsError(
            f"{run_label(run)} on {run.env} ({run.path}) has no evaluation after learning begins "
            f"(step {run.learning_starts}) to score."
        )
    return score


def step0_return(run: Run) -> float:
    """The return of the untrained actor, evaluated at step 0 (NaN if the run has none there)."""
    return float(run.returns[0]) if run.steps[0] == 0 else float("nan")


def final_return(run: Run) -> float:
    return float(run.returns[-1])


def complete_runs(runs: Sequence[Run], env: str) -> tuple[list[Run], list[Run]]:
    """The runs of ``env`` that reached its longest run's last step, and the others (unfinished,
    or shorter by design): scores over different spans of training are not comparable."""
    mine = [run for run in runs if run.env == env]
    last = max((int(run.steps[-1]) for run in mine), default=None)
    return [r for r in mine if r.steps[-1] == last], [r for r in mine if r.steps[-1] != last]


def scores_by_variant(
    runs: Sequence[Run], env: str, score=run_score
) -> dict[str, dict[int, float]]:
    """``{variant: {seed: score}}`` for the complete runs of ``env`` (:func:`complete_runs`),
    variants in table order; a seed with several runs of a variant (the null's decoder draws)
    scores their mean."""
    draws: dict[str, dict[int, list[float]]] = {}
    complete, _ = complete_runs(runs, env)
    for run in sorted(complete, key=lambda r: (variant_sort_key(r.variant), r.seed)):
        draws.setdefault(run.variant, {}).setdefault(run.seed, []).append(score(run))
    return {
        variant: {seed: float(np.mean(values)) for seed, values in seeds.items()}
        for variant, seeds in draws.items()
    }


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
        with seeded_global_rng(seed):
            points, intervals = library.get_interval_estimates(
                matrices, aggregate, reps=reps, confidence_interval_size=CONFIDENCE
            )
        for variant in matrices:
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
    if not pairs:
        return {}
    with seeded_global_rng(seed):
        points, intervals = library.get_interval_estimates(
            pairs,
            metrics.probability_of_improvement,
            reps=reps,
            confidence_interval_size=CONFIDENCE,
        )
    return {
        variant: (float(points[variant]), *map(float, np.ravel(intervals[variant])))
        for variant in pairs
    }


def paired_difference(
    scores: dict[str, dict[int, float]], baseline: str, seed: int = 0, reps: int = REPS
) -> dict[str, tuple[float, float, float, int]]:
    """``{variant: (mean of X_s - baseline_s over shared seeds s, low, high, n)}``: a
    percentile bootstrap over the shared seeds (with n = 3 it spans about [min, max])."""
    rng = np.random.default_rng(seed)
    out = {}
    for variant, values in scores.items():
        shared = sorted(set(values) & set(scores.get(baseline, {})))
        if variant == baseline or not shared:
            continue
        diff = np.array([values[s] - scores[baseline][s] for s in shared])
        means = diff[rng.integers(0, len(diff), size=(reps, len(diff)))].mean(1)
        tail = (1 - CONFIDENCE) / 2
        low, high = np.quantile(means, [tail, 1 - tail])
        out[variant] = (float(diff.mean()), float(low), float(high), len(shared))
    return out


def _interval(point: float, low: float, high: float, digits: int = 2) -> str:
    return f"{point:.{digits}f} [{low:.{digits}f}, {high:.{digits}f}]"


def score_description(include_untrained: bool = False) -> str:
    """What a table's score is, for its caption."""
    if include_untrained:
        return (
            "Score = mean evaluation return over all evaluations of a run, the untrained "
            "actor's at step 0 included (as the tables before issue 26)"
        )
    return (
        "Score = mean evaluation return over the evaluations of a run after learning begins "
        "(from its first evaluation after the agent's first update; step 0 is reported apart)"
    )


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
) -> str:
    """Markdown tables per environment: each variant's score (:func:`run_score`) as IQM and
    mean with 95% stratified-bootstrap intervals, its final return's IQM, P(X > baseline), the
    paired difference to the baseline, and apart from the score its mean step-0 return."""
    score = functools.partial(run_score, include_untrained=include_untrained)
    envs = dict.fromkeys(r.env for r in runs)
    scores_of = {env: scores_by_variant(runs, env, score) for env in envs}
    # The caption's caveat follows the runs the tables use (scores_by_variant's complete runs).
    counts = {len(seeds) for table in scores_of.values() for seeds in table.values()}
    lines = [
        f"{score_description(include_untrained)}; higher is better. IQM and mean across seeds "
        f"with {CONFIDENCE:.0%} stratified-bootstrap intervals (rliable, {reps} resamples; a "
        f"seed's null draws count once, as their mean); P(X > {baseline}): probability of "
        f"improvement with its interval; paired Δ: mean over shared seeds of X - {baseline} with "
        "a percentile-bootstrap interval over seeds (same seeds = same dataset and evaluation "
        "episodes); step-0 return: the untrained actor's, mean with a percentile-bootstrap "
        "interval over seeds. " + few_seeds_caveat(counts, "each interval", "the estimate")
    ]
    for env, scores in scores_of.items():
        finals = scores_by_variant(runs, env, score=final_return)
        estimates = interval_estimates(scores, seed, reps)
        final_estimates = interval_estimates(finals, seed, reps)
        improvement = probability_of_improvement(scores, baseline, seed, reps)
        paired = paired_difference(scores, baseline, seed, reps)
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


#: ``{seed: {decoder seed (None: the baseline's own decoder): score}}``.
Null = dict[int, dict[int | None, float]]


@dataclass(frozen=True)
class NullComparison:
    """A variant against the null of its seeds: the effect, its interval, the variant's rank
    among each seed's null draws (``sizes``: how many), and the rank test's one-sided p-values."""

    effect: float
    low: float
    high: float
    ranks: dict[int, float]
    sizes: dict[int, int]
    p_above: float
    p_below: float


def null_scores(
    runs: Sequence[Run],
    env: str,
    baseline: str = "DynE-TD3",
    score=run_score,
    include_baseline: bool = True,
) -> Null:
    """The scores of the null draws of ``baseline`` on ``env``, by seed and decoder seed: its
    ``(null)`` runs and, with ``include_baseline``, its own run (complete runs only)."""
    members = {null_variant(baseline), *([baseline] if include_baseline else [])}
    complete, _ = complete_runs(runs, env)
    null: Null = {}
    for run in sorted(complete, key=lambda r: (r.seed, _draw_order(r.decoder_seed))):
        if run.variant in members:
            null.setdefault(run.seed, {})[run.decoder_seed] = score(run)
    return null


def _draw_order(decoder_seed: int | None) -> int:
    return -1 if decoder_seed is None else decoder_seed


def _shared(values: Mapping[int, float], null: Mapping[int, Sequence[float]]) -> list[int]:
    return sorted(seed for seed in values if len(null.get(seed, ())))


def effect(values: Mapping[int, float], null: Mapping[int, Sequence[float]]) -> float:
    """Mean over the shared seeds of the variant's score minus its seed's null mean."""
    return float(np.mean([values[s] - np.mean(null[s]) for s in _shared(values, null)]))


def effect_interval(
    values: Mapping[int, float],
    null: Mapping[int, Sequence[float]],
    seed: int = 0,
    reps: int = REPS,
    confidence: float = CONFIDENCE,
) -> tuple[float, float]:
    """A percentile bootstrap of :func:`effect`: each resample draws the seeds with replacement
    and, for each drawn seed, as many null draws as it has, with replacement."""
    shared = _shared(values, null)
    scores = np.array([values[s] for s in shared])
    sizes = np.array([len(null[s]) for s in shared])
    padded = np.zeros((len(shared), sizes.max()))
    for row, s in zip(padded, shared, strict=True):
        row[: len(null[s])] = null[s]
    rng = np.random.default_rng(seed)
    picked = rng.integers(0, len(shared), size=(reps, len(shared)))
    drawn_sizes = sizes[picked]
    # floor(u * m) is uniform on 0 .. m - 1: a seed's own draws, however many it has.
    draws = (rng.random((reps, len(shared), sizes.max())) * drawn_sizes[..., None]).astype(int)
    kept = np.arange(sizes.max()) < drawn_sizes[..., None]
    drawn = np.where(kept, padded[picked[..., None], draws], 0.0)
    effects = (scores[picked] - drawn.sum(-1) / drawn_sizes).mean(-1)
    tail = (1 - confidence) / 2
    low, high = np.quantile(effects, [tail, 1 - tail])
    return float(low), float(high)


def null_ranks(
    values: Mapping[int, float], null: Mapping[int, Sequence[float]]
) -> dict[int, float]:
    """``{seed: rank}`` of the variant's score among its seed's null draws: 1 + those below it
    + half those equal to it."""
    ranks = {}
    for s in _shared(values, null):
        draws = np.asarray(null[s])
        ranks[s] = 1 + float((draws < values[s]).sum()) + 0.5 * float((draws == values[s]).sum())
    return ranks


def rank_test(ranks: Mapping[int, float], sizes: Mapping[int, int]) -> tuple[float, float]:
    """``(P(R >= r), P(R <= r))``: the one-sided p-values of the observed sum r of ``ranks``
    when each seed's rank is uniform on 1 .. sizes[seed] + 1, independently (the variant one
    more null draw). Exact: the distribution of R, in half ranks, is a convolution."""
    pmf = np.ones(1)
    for s in ranks:
        uniform = np.zeros(2 * sizes[s] + 3)
        uniform[2::2] = 1 / (sizes[s] + 1)  # ranks 1 .. m + 1 in half units: 2, 4, .., 2m + 2
        pmf = np.convolve(pmf, uniform)
    observed = round(2 * sum(ranks.values()))
    return min(1.0, float(pmf[observed:].sum())), min(1.0, float(pmf[: observed + 1].sum()))


def compare_with_null(
    values: Mapping[int, float],
    null: Mapping[int, Sequence[float]],
    seed: int = 0,
    reps: int = REPS,
) -> NullComparison | None:
    """A variant's scores by seed against the null's draws by seed; None if no seed has both."""
    if not _shared(values, null):
        return None
    ranks = null_ranks(values, null)
    sizes = {s: len(null[s]) for s in ranks}
    return NullComparison(
        effect(values, null),
        *effect_interval(values, null, seed, reps),
        ranks,
        sizes,
        *rank_test(ranks, sizes),
    )


def leave_one_out(null: Null, draw: int | None) -> tuple[dict[int, float], dict[int, list[float]]]:
    """Null draw ``draw`` of each seed that has it and another, and those other draws: the null
    draw as a variant against the rest of its seed's null."""
    seeds = [s for s, draws in null.items() if draw in draws and len(draws) > 1]
    values = {s: null[s][draw] for s in seeds}
    return values, {s: [v for d, v in null[s].items() if d != draw] for s in seeds}


def null_spread(null: Null) -> np.ndarray:
    """Every null draw minus the mean of the other draws of its seed (seeds with two or more)."""
    return np.array(
        [
            value - np.mean([other for d, other in draws.items() if d != draw])
            for draws in null.values()
            if len(draws) > 1
            for draw, value in draws.items()
        ]
    )


def spread_sentence(null: Null) -> str:
    """The null's own spread in words, for a caption: what decoder noise alone produces."""
    differences = null_spread(null)
    if len(differences) < 2:
        return "The null's own spread needs a seed with 2 or more null draws."
    seeds = sum(len(draws) > 1 for draws in null.values())
    sd = float(differences.std(ddof=1))
    return (
        f"Decoder noise alone: a null draw minus the mean of its seed's other draws has SD "
        f"{sd:.2f} (largest {np.abs(differences).max():.2f}; {len(differences)} draws on "
        f"{seeds} seeds); a mean of n = {seeds} such differences, one per seed, has SD about "
        f"{sd / np.sqrt(seeds):.2f}: effects of that size are what decoder noise alone gives."
    )


def _draw_name(baseline: str, draw: int | None) -> str:
    if draw is None:
        return f"{baseline}, its own decoder (a null draw, against the others)"
    return f"null draw, decoder seed {draw} (against the others)"


def null_rows(
    runs: Sequence[Run],
    env: str,
    null: Null,
    baseline: str,
    score,
    members: set[str],
    seed: int,
    reps: int,
) -> list[tuple[str, NullComparison, float]]:
    """``(name, comparison, mean score over its seeds)`` of every variant of ``env`` outside
    the null, then of every null draw against the others of its seed."""
    draws = {s: list(d.values()) for s, d in null.items()}
    rows = []
    for variant, values in scores_by_variant(runs, env, score).items():
        if variant not in members and (found := compare_with_null(values, draws, seed, reps)):
            rows.append((variant, found, float(np.mean([values[s] for s in found.ranks]))))
    for draw in sorted({d for ds in null.values() for d in ds}, key=_draw_order):
        values, others = leave_one_out(null, draw)
        if found := compare_with_null(values, others, seed, reps):
            rows.append((_draw_name(baseline, draw), found, float(np.mean([*values.values()]))))
    return rows


def _markdown_row(name: str, comparison: NullComparison, mean: float) -> str:
    ranks = " ".join(f"{s}:{r:g}" for s, r in comparison.ranks.items())
    tops = count_span([m + 1 for m in comparison.sizes.values()])
    cells = [
        name,
        str(len(comparison.ranks)),
        f"{mean:.2f}",
        f"{comparison.effect:.2f} [{comparison.low:.2f}, {comparison.high:.2f}]",
        f"{ranks} (of {tops})",
        f"{comparison.p_above:.3g} / {comparison.p_below:.3g}",
    ]
    return "| " + " | ".join(cells) + " |"


def null_table(
    runs: Sequence[Run],
    baseline: str = "DynE-TD3",
    include_baseline: bool = True,
    seed: int = 0,
    reps: int = REPS,
    include_untrained: bool = False,
) -> str:
    """Markdown tables per environment with null draws of ``baseline``: each other variant's
    effect against the null, its interval, ranks and rank test, then each null draw against
    the others (the null's own spread) and the spread in words; "" if no run is a null draw."""
    score = functools.partial(run_score, include_untrained=include_untrained)
    members = {null_variant(baseline), *([baseline] if include_baseline else [])}
    lines, counts = [], set()
    for env in dict.fromkeys(run.env for run in runs):
        null = null_scores(runs, env, baseline, score, include_baseline)
        if all(draw is None for draws in null.values() for draw in draws):
            continue  # no redrawn decoder: the baseline alone is no null
        rows = null_rows(runs, env, null, baseline, score, members, seed, reps)
        counts |= {len(comparison.ranks) for _, comparison, _ in rows}
        lines += ["", f"### {env_title(env)}", ""]
        lines.append(
            "| variant | n | score mean | effect vs null | rank on each seed (seed:rank) | "
            "p above / below |"
        )
        lines.append("|---|---|---|---|---|---|")
        lines += [_markdown_row(*row) for row in rows]
        sizes = count_span([len(d) for d in null.values()])
        lines += ["", f"Null: {sizes} draws per seed. " + spread_sentence(null)]
    if not lines:
        return ""
    own = f" and {baseline}'s own run (one more draw)" if include_baseline else ""
    caption = (
        f"{score_description(include_untrained)}. Null of a seed: its {null_variant(baseline)} "
        f"runs (ν = 0, the decoder alone redrawn by embedding.decoder_seed){own}. Effect: the "
        "mean over seeds of a variant's score minus its seed's null mean, with a "
        f"{CONFIDENCE:.0%} percentile-bootstrap interval over seeds that resamples each seed's "
        f"null draws too ({reps} resamples). Rank: the variant's run among its seed's m null "
        "runs, 1 = below all, m + 1 = above all. p: exact rank test of the sum of the ranks "
        "against the variant being one more null draw, one-sided for above / below the null. "
        + few_seeds_caveat(counts, "each interval", "the effect")
    )
    return "\n".join([caption, *lines]) + "\n"
