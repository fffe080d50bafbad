"""Variants against the decoder-noise null: effects, their intervals, ranks, the rank test.

The decoder-noise null: on one seed every DynE variant shares its dataset, its encoder and its
evaluation episodes, but its decoder, and the RL run trained through it, is one draw among many:
DynE-TD3 runs that differ in the decoder's init and minibatch order alone
(``embedding.decoder_seed``, the ``(null)`` runs of :func:`dyne_torchrl.config.naming.variant_name`)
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
from collections.abc import Mapping, Sequence
from dataclasses import dataclass

import numpy as np

from dyne_torchrl.config.naming import null_variant
from dyne_torchrl.results.aggregates import CONFIDENCE, REPS
from dyne_torchrl.results.curve_table import count_span, few_seeds_caveat
from dyne_torchrl.results.runs import Run, published_variants
from dyne_torchrl.results.scores import (
    complete_runs,
    run_score,
    score_description,
    scores_by_variant,
)
from dyne_torchrl.results.variants import env_title

#: ``{seed: {decoder seed (None: the baseline's own decoder): score}}``.
Null = dict[int, dict[int | None, float]]


@dataclass(frozen=True)
class NullComparison:
    """A variant against the null of its seeds: the effect, its interval, the variant's rank
    among each seed's null draws (``sizes``: how many), the rank test's one-sided p-values, and
    per seed the score minus that seed's null mean (``differences``, whose mean is ``effect``)."""

    effect: float
    low: float
    high: float
    ranks: dict[int, float]
    sizes: dict[int, int]
    p_above: float
    p_below: float
    differences: dict[int, float]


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
    for run in sorted(complete, key=lambda r: (r.seed, draw_order(r.decoder_seed))):
        if run.variant in members:
            null.setdefault(run.seed, {})[run.decoder_seed] = score(run)
    return null


def draw_order(decoder_seed: int | None) -> int:
    """The order of null draws: the baseline's own decoder first, then by decoder seed."""
    return -1 if decoder_seed is None else decoder_seed


def _shared(values: Mapping[int, float], null: Mapping[int, Sequence[float]]) -> list[int]:
    return sorted(seed for seed in values if len(null.get(seed, ())))


def differences(
    values: Mapping[int, float], null: Mapping[int, Sequence[float]]
) -> dict[int, float]:
    """``{seed: score minus the seed's null mean}`` over the shared seeds."""
    return {s: float(values[s] - np.mean(null[s])) for s in _shared(values, null)}


def effect(values: Mapping[int, float], null: Mapping[int, Sequence[float]]) -> float:
    """Mean over the shared seeds of the variant's score minus its seed's null mean."""
    return float(np.mean([*differences(values, null).values()]))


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
        differences(values, null),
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


def decoder_noise_sd(null: Null) -> float | None:
    """The SD of one run's score under decoder noise alone: the null draws' pooled within-seed
    SD, ``sqrt(sum_s sum_j (n_sj - mean_s)^2 / sum_s (m_s - 1))`` (None below 2 degrees of
    freedom). Unlike :func:`null_spread`'s leave-one-out differences it does not grow as a seed
    has fewer draws."""
    dof = sum(len(draws) - 1 for draws in null.values())
    if dof < 2:
        return None
    squares = sum(
        float(((np.array(list(draws.values())) - np.mean(list(draws.values()))) ** 2).sum())
        for draws in null.values()
    )
    return float(np.sqrt(squares / dof))


def has_redraws(null: Null) -> bool:
    """Whether any null draw redrew the decoder (the baseline's own run alone is no null)."""
    return any(draw is not None for draws in null.values() for draw in draws)


def draw_lists(null: Null) -> dict[int, list[float]]:
    """``{seed: [scores of its null draws]}``: the null as :func:`compare_with_null` takes it."""
    return {s: list(draws.values()) for s, draws in null.items()}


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
        + (
            ""
            if (pooled := decoder_noise_sd(null)) is None
            else f" One run's score under decoder noise alone has SD {pooled:.2f} (the draws' "
            "pooled within-seed SD)."
        )
    )


def _draw_name(baseline: str, draw: int | None) -> str:
    if draw is None:
        return f"{baseline}, its own decoder (a null draw, against the others)"
    return f"null draw, decoder seed {draw} (against the others)"


def variant_rows(
    runs: Sequence[Run],
    env: str,
    null: Null,
    score,
    members: set[str],
    seed: int = 0,
    reps: int = REPS,
) -> list[tuple[str, NullComparison, float]]:
    """``(variant, comparison, mean score over its seeds)`` of every variant of ``env`` outside
    the null (``members``) and the published runs, against ``null``."""
    draws = draw_lists(null)
    # Published runs share no seed's dataset or decoder: they are not compared by seed.
    published = published_variants(runs, env)
    rows = []
    for variant, values in scores_by_variant(runs, env, score).items():
        if variant in members | published:
            continue
        if found := compare_with_null(values, draws, seed, reps):
            rows.append((variant, found, float(np.mean([values[s] for s in found.ranks]))))
    return rows


def draw_rows(
    null: Null, seed: int = 0, reps: int = REPS
) -> list[tuple[int | None, NullComparison, float]]:
    """``(decoder seed, comparison, mean score)`` of every null draw against the other draws of
    its seed (leave one out): the size of effect decoder noise alone produces."""
    rows = []
    for draw in sorted({d for ds in null.values() for d in ds}, key=draw_order):
        values, others = leave_one_out(null, draw)
        if found := compare_with_null(values, others, seed, reps):
            rows.append((draw, found, float(np.mean([*values.values()]))))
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
        if not has_redraws(null):
            continue
        rows = variant_rows(runs, env, null, score, members, seed, reps)
        rows += [(_draw_name(baseline, d), c, m) for d, c, m in draw_rows(null, seed, reps)]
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
