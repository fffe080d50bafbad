"""One verdict per claim of the seed: supported, not supported, or cannot tell at this n.

Each claim of the seed that RESULTS.md settles reads "variant X learns faster than DynE-TD3
(and TD3)" (Fig. 4 and 5). Its verdict is computed, not written: from X's effect against the
decoder-noise null of its seeds (:mod:`dyne_torchrl.results.decoder_null`: the effect, its
interval, the rank test) and, where a second baseline is named (``versus``, e.g. TD3), X's paired
difference to it over the shared seeds. The rule, in one place so that a verdict's words follow
from its numbers, applied in this order to the numbers as the table prints them (2 decimals):

- against the null, with δ = the SD of one run's score under decoder noise alone
  (:func:`~dyne_torchrl.results.decoder_null.decoder_noise_sd`, the null draws' pooled
  within-seed SD):

  1. **supported** when the effect's interval lies above 0 and the rank test puts X above the
     null at level :data:`ALPHA` for the whole table: its one-sided p, Holm-adjusted over the
     table's claims (:func:`holm_adjusted`), is below ALPHA; a gain, however small (the reason
     says when it is smaller than δ);
  2. **not supported** when rule 1 did not apply and the interval's upper end lies below δ:
     the runs exclude a gain as large as the noise of one redrawn decoder;
  3. **cannot tell at this n** otherwise: the interval holds 0 and reaches δ.

- against ``versus``: supported when the paired difference's interval lies above 0, not supported
  when its upper end is at or below 0, cannot tell otherwise;
- the claim: supported when both parts are, not supported when either is not, else cannot tell;
  on fewer than :data:`MIN_SEEDS` seeds (in either part) always "cannot tell at this n": a
  percentile interval over 3 seeds is about their range, not a confidence interval.

A claim that two variants are no different (Fig. 5: "iso and iso-enc seem no different";
:func:`equivalence_table`) is judged on the paired difference of their scores over the seeds
they share, against the same δ: **supported** when its interval lies inside (-δ, δ) (no
difference as large as one redrawn decoder's noise), **not supported** when it lies at or beyond
δ on one side (the runs exclude a difference smaller than that noise: the mirror of rule 2),
**cannot tell at this n** otherwise, and always below :data:`MIN_SEEDS` shared seeds. δ is the
margin, not the noise of the difference: each seed's difference of two single runs carries about
√2 δ of decoder noise alone (more where a variant also trains its own encoder, as iso-enc does),
so at 5-10 seeds an interval inside ±δ needs a mean difference well under δ.

The table settles several claims at once; without Holm's correction one of 6-10 claims would
pass rule 1 by chance far more often than 1 time in 20 when none holds. The family is every claim
the table lists, fixed by the marker (and the study's claims, which join together once the study
has ended), so that rows without runs do not make the correction stricter: they count as p = 1,
as does a claim whose runs share no seed with the null. Other rows' p still move a claim's Holm
p as they fill in, as Holm's step-down does. This table-wide control covers the null part, the
comparison the seed's claims turn on; the part against ``versus`` is each claim's own 95%
interval, uncorrected (against TD3 every DynE decoder's margin is many times its interval).

δ is a choice, stated with every table, and an estimate from the null's draws: with few draws
it moves between refreshes of the table, and so can a verdict that rests on it (rule 2). Percentile
intervals at 5-10 seeds are narrower than a confidence interval, which makes rules 1 and 2 easier
to meet than their words suggest: read the verdicts with their n.
"""

from __future__ import annotations

import functools
from collections.abc import Iterator, Sequence
from dataclasses import dataclass

from dyne_torchrl.config.naming import null_variant
from dyne_torchrl.results.aggregates import CONFIDENCE, REPS, paired_difference
from dyne_torchrl.results.curve_table import few_seeds_caveat
from dyne_torchrl.results.decoder_null import (
    Null,
    NullComparison,
    compare_with_null,
    decoder_noise_sd,
    draw_lists,
    has_redraws,
    null_scores,
)
from dyne_torchrl.results.runs import Run, published_variants
from dyne_torchrl.results.scores import run_score, score_description, scores_by_variant
from dyne_torchrl.results.study import Trial, best_by_kind, best_trial, tuned_label
from dyne_torchrl.results.variants import ResultsError, env_title

#: The rank test's level for "above the null".
ALPHA = 0.05
#: The fewest seeds a verdict other than "cannot tell" rests on.
MIN_SEEDS = 5
#: The decimals the table prints effects, intervals and δ with, and the rule compares them at.
DECIMALS = 2
SUPPORTED, NOT_SUPPORTED, CANNOT_TELL = "supported", "not supported", "cannot tell at this n"


@dataclass(frozen=True)
class SameClaim:
    """A claim of the seed that ``variant`` and ``other`` learn alike (Fig. 5: "iso and iso-enc
    seem no different"); ``label`` says where the seed makes it."""

    variant: str
    other: str
    label: str


@dataclass(frozen=True)
class Claim:
    """A claim of the seed: ``variant`` learns faster than the baseline; ``label`` says where
    the seed makes it (e.g. "Fig. 5, iso-enc at the paper's ν_e")."""

    variant: str
    label: str


def parse_claims(text: str) -> list[Claim]:
    """``"VARIANT: LABEL; VARIANT: LABEL"`` (a marker's ``claims=``) as claims, in order."""
    claims = []
    for item in filter(str.strip, text.split(";")):
        variant, colon, label = item.partition(": ")
        if not colon or not variant.strip() or not label.strip():
            raise ResultsError(
                f"claims: {item.strip()!r} is not 'VARIANT: LABEL' (claims are separated by ';')."
            )
        claims.append(Claim(variant.strip(), label.strip()))
    if not claims:
        raise ResultsError('claims: none given; write claims="VARIANT: LABEL; ...".')
    return claims


def parse_same_claims(text: str) -> list[SameClaim]:
    """``"VARIANT ~ OTHER: LABEL; ..."`` (a marker's ``pairs=``) as claims of no difference."""
    claims = []
    for item in filter(str.strip, text.split(";")):
        pair, colon, label = item.partition(": ")
        variant, tilde, other = pair.partition(" ~ ")
        if not (colon and tilde and variant.strip() and other.strip() and label.strip()):
            raise ResultsError(
                f"pairs: {item.strip()!r} is not 'VARIANT ~ OTHER: LABEL' (pairs are separated "
                "by ';')."
            )
        claims.append(SameClaim(variant.strip(), other.strip(), label.strip()))
    if not claims:
        raise ResultsError('pairs: none given; write pairs="VARIANT ~ OTHER: LABEL; ...".')
    return claims


def tuned_claims(trials: Sequence[Trial]) -> list[Claim]:
    """The claims of the seed's future work ("tune ν_e, ν_d for a fair evaluation") that a ν
    study makes: the best complete trial of each regularized kind, by the variant name its
    reruns on the reported seeds carry (:meth:`~dyne_torchrl.results.study.Trial.variant`), so that
    no tuned ν is typed into a marker. None before a trial is complete."""
    overall = best_trial(trials)
    return [
        Claim(trial.variant(), tuned_label(trial, overall))
        for kind, trial in best_by_kind(trials).items()
        if kind != "none"
    ]


def holm_adjusted(p_values: Sequence[float]) -> list[float]:
    """Holm's step-down adjustment of m p-values, in their order: with ``p_(1) <= ... <=
    p_(m)`` sorted, ``p~_(i) = max_{j <= i} min(1, (m - j + 1) p_(j))``. Rejecting where
    ``p~ < alpha`` keeps the chance of any false rejection among the m at most alpha, whatever
    the tests' dependence (Holm 1979)."""
    m = len(p_values)
    adjusted, running = [1.0] * m, 0.0
    for rank, index in enumerate(sorted(range(m), key=lambda i: p_values[i])):
        running = max(running, min(1.0, (m - rank) * p_values[index]))
        adjusted[index] = running
    return adjusted


def _shown(value: float) -> float:
    return round(value, DECIMALS)


def null_part(comparison: NullComparison, margin: float | None, p_holm: float) -> tuple[str, str]:
    """The verdict against the null and why (rules 1-3 of the module), ``margin`` = δ (None:
    not yet measured, so only rule 1 can decide), ``p_holm`` the rank test's p above the null
    after Holm's adjustment over the table's claims."""
    low, high = _shown(comparison.low), _shown(comparison.high)
    if low > 0 and p_holm < ALPHA:
        small = margin is not None and high < _shown(margin)
        size = f", smaller than δ = {margin:.{DECIMALS}f}" if small else ""
        return SUPPORTED, f"interval above 0, Holm p = {p_holm:.3g}{size}"
    if margin is None:
        return CANNOT_TELL, "no δ yet (the null needs 2 or more draws on some seed)"
    if high < _shown(margin):
        where = "below the null" if high < 0 else f"upper end < δ = {margin:.{DECIMALS}f}"
        return NOT_SUPPORTED, f"no gain as large as one redrawn decoder's noise, {where}"
    if low > 0:
        return CANNOT_TELL, f"interval above 0 but Holm p = {p_holm:.3g}"
    return CANNOT_TELL, f"interval holds 0 and reaches δ = {margin:.{DECIMALS}f}"


def versus_part(low: float, high: float, versus: str) -> tuple[str, str]:
    """The verdict against a second baseline from the paired difference's interval."""
    if _shown(low) > 0:
        return SUPPORTED, f"above {versus}"
    if _shown(high) <= 0:
        return NOT_SUPPORTED, f"not above {versus}"
    return CANNOT_TELL, f"interval vs {versus} holds 0"


def same_part(low: float, high: float, margin: float | None) -> tuple[str, str]:
    """The verdict on "no different" from the paired difference's interval and δ (the module's
    rule, on the printed numbers)."""
    low, high = _shown(low), _shown(high)
    if margin is None:
        return CANNOT_TELL, "no δ yet (the null needs 2 or more draws on some seed)"
    bound = _shown(margin)
    if -bound < low and high < bound:
        return SUPPORTED, f"interval inside ±δ = ±{margin:.{DECIMALS}f}"
    if low >= bound or high <= -bound:
        return NOT_SUPPORTED, f"interval at or beyond ±δ = ±{margin:.{DECIMALS}f}: they differ"
    return (
        CANNOT_TELL,
        f"interval reaches ±δ = ±{margin:.{DECIMALS}f} and holds smaller differences",
    )


def combined(*words: str) -> str:
    """A claim's verdict from its parts: supported if all are, not supported if any is not."""
    if NOT_SUPPORTED in words:
        return NOT_SUPPORTED
    return SUPPORTED if all(word == SUPPORTED for word in words) else CANNOT_TELL


def _cells(
    claim: Claim,
    comparison: NullComparison | None,
    p_holm: float,
    margin: float | None,
    versus: tuple[float, float, float, int] | None,
    versus_name: str | None,
    has_runs: bool,
) -> tuple[list[str], int | None]:
    if comparison is None:
        dashes = ["-"] * (4 if versus_name else 3)
        why = "no seed it shares with the null yet" if has_runs else "no runs yet"
        return [claim.label, claim.variant, "0", *dashes, why], None
    n = len(comparison.ranks)
    parts = [null_part(comparison, margin, p_holm)]
    cells = [
        claim.label,
        claim.variant,
        str(n),
        f"{comparison.effect:+.2f} [{comparison.low:+.2f}, {comparison.high:+.2f}]",
        f"{comparison.p_above:.3g}",
        f"{p_holm:.3g}",
    ]
    fewest = n
    if versus_name:
        if versus is None:
            parts.append((CANNOT_TELL, f"no {versus_name} run on its seeds"))
            cells.append("-")
        else:
            mean, low, high, shared = versus
            parts.append(versus_part(low, high, versus_name))
            cells.append(f"{mean:+.2f} [{low:+.2f}, {high:+.2f}] (n={shared})")
            fewest = min(fewest, shared)
    if fewest < MIN_SEEDS:
        parts.append((CANNOT_TELL, f"{fewest} < {MIN_SEEDS} seeds"))
        word = CANNOT_TELL
    else:
        word = combined(*(word for word, _ in parts))
    cells.append(f"**{word}**: {'; '.join(reason for _, reason in parts)}")
    return cells, n


def _check_claims(claims: Sequence[Claim], runs: Sequence[Run], baseline: str, versus) -> None:
    published = published_variants(runs)
    for claim in claims:
        if claim.variant in (baseline, null_variant(baseline)):
            raise ResultsError(
                f"claims: {claim.variant} is the null itself; a claim names another variant."
            )
        if claim.variant in published:
            raise ResultsError(f"claims: {claim.variant} is a published run, with no null.")
    if versus in published:
        raise ResultsError(f"versus: {versus} is a published run, which pairs with no seed.")


def _judged_envs(
    runs: Sequence[Run], baseline: str, include_untrained: bool
) -> Iterator[tuple[str, Null, dict[str, dict[int, float]], float | None]]:
    """``(env, null, scores by variant, δ)`` for each environment of ``runs`` (in their order)
    where ``baseline`` has null draws: the environments a verdict can be given on."""
    score = functools.partial(run_score, include_untrained=include_untrained)
    for env in dict.fromkeys(run.env for run in runs):
        null = null_scores(runs, env, baseline, score)
        if has_redraws(null):
            yield env, null, scores_by_variant(runs, env, score), decoder_noise_sd(null)


def verdict_table(
    runs: Sequence[Run],
    claims: str | Sequence[Claim],
    baseline: str = "DynE-TD3",
    versus: str | None = None,
    seed: int = 0,
    reps: int = REPS,
    include_untrained: bool = False,
) -> str:
    """Markdown tables per environment with null draws of ``baseline``: one row per claim, its
    effect against the null with interval and rank test, its paired difference to ``versus``
    and the verdict by the module's rule."""
    claims = parse_claims(claims) if isinstance(claims, str) else list(claims)
    if not claims:
        raise ResultsError("claims: none given (a study's claims need a complete trial of a kind).")
    _check_claims(claims, runs, baseline, versus)
    lines, counts = [], set()
    for env, null, scores, margin in _judged_envs(runs, baseline, include_untrained):
        draws = draw_lists(null)
        paired = paired_difference(scores, versus, seed, reps) if versus else {}
        head = ["claim", "variant", "n", "effect vs null", "p above", "Holm p"]
        head += [f"Δ vs {versus}"] if versus else []
        lines += ["", f"### {env_title(env)}", "", "| " + " | ".join([*head, "verdict"]) + " |"]
        lines.append("|" + "---|" * (len(head) + 1))
        comparisons = [
            compare_with_null(values, draws, seed, reps) if values else None
            for values in (scores.get(claim.variant, {}) for claim in claims)
        ]
        family = holm_adjusted([c.p_above if c else 1.0 for c in comparisons])
        for claim, comparison, p_holm in zip(claims, comparisons, family, strict=True):
            cells, n = _cells(
                claim,
                comparison,
                p_holm,
                margin,
                paired.get(claim.variant),
                versus,
                bool(scores.get(claim.variant)),
            )
            counts |= {n} if n else set()
            lines.append("| " + " | ".join(cells) + " |")
        redrawn = [d for d in null.values() if len(d) > 1]  # seeds that measure the noise
        delta = "not yet measured" if margin is None else f"{margin:.{DECIMALS}f}"
        lines += [
            "",
            f"δ (one run's score under decoder noise alone: the pooled within-seed SD of "
            f"{sum(map(len, redrawn))} null draws on {len(redrawn)} seeds) = {delta}.",
        ]
    if not lines:
        return ""
    against = (
        f"; Δ vs {versus}: paired difference over shared seeds, percentile bootstrap"
        if versus
        else ""
    )
    holm_scope = f"; it covers the null part, not the part against {versus}" if versus else ""
    versus_rule = (
        f" Against {versus} the paired interval must lie above 0 for support; an upper end at "
        "or below 0 makes the claim not supported."
        if versus
        else ""
    )
    caption = (
        f"{score_description(include_untrained)}. A claim: the variant learns faster than "
        f"{baseline} (against its null: the {null_variant(baseline)} runs and {baseline}'s own, "
        f"ν = 0, the decoder alone redrawn){' and ' + versus if versus else ''}. Effect vs null: "
        f"mean over seeds of the score minus its seed's null mean, {CONFIDENCE:.0%} "
        f"percentile-bootstrap interval over seeds and null draws ({reps} resamples); p above: "
        f"the exact rank test's one-sided p; Holm p: that p after Holm's step-down adjustment "
        f"over the table's {len(claims)} claims (claims without runs on the null's seeds "
        f"count as p = 1{holm_scope}){against}. "
        f"Verdict (dyne_torchrl.results.verdicts), in this order on the printed numbers: "
        f"supported when the interval lies above 0 and Holm p < {ALPHA:g}; not supported when "
        f"its upper end lies below δ, one run's decoder noise (the runs exclude a gain that "
        f"large); otherwise cannot tell at this n, and always below {MIN_SEEDS} seeds."
        f"{versus_rule} "
        "δ is estimated from the null's draws; percentile "
        "intervals at so few seeds are narrower than confidence intervals. "
        + few_seeds_caveat(counts, "each interval", "the effect")
    )
    return "\n".join([caption.rstrip(), *lines]) + "\n"


def equivalence_table(
    runs: Sequence[Run],
    pairs: str | Sequence[SameClaim],
    baseline: str = "DynE-TD3",
    seed: int = 0,
    reps: int = REPS,
    include_untrained: bool = False,
) -> str:
    """Markdown tables per environment with null draws of ``baseline``: one row per claim that
    two variants learn alike, their paired score difference over shared seeds and the verdict
    against δ, ``baseline``'s decoder noise (the module's rule)."""
    pairs = parse_same_claims(pairs) if isinstance(pairs, str) else list(pairs)
    if not pairs:
        raise ResultsError("pairs: none given.")
    published = published_variants(runs)
    for pair in pairs:
        if pair.variant == pair.other:
            raise ResultsError(f"pairs: {pair.variant} ~ {pair.other} names one variant twice.")
        for name in (pair.variant, pair.other):
            if name == null_variant(baseline):  # a mean of draws, against one run's δ
                raise ResultsError(f"pairs: {name} is the null itself; name {baseline} instead.")
            if name in published:
                raise ResultsError(f"pairs: {name} is a published run, which pairs with no seed.")
    lines, counts = [], set()
    for env, _, scores, margin in _judged_envs(runs, baseline, include_untrained):
        lines += ["", f"### {env_title(env)}", ""]
        lines += ["| claim | variants | n | Δ score (paired) | verdict |", "|---|---|---|---|---|"]
        for pair in pairs:
            both = {v: scores[v] for v in (pair.variant, pair.other) if v in scores}
            difference = paired_difference(both, pair.other, seed, reps).get(pair.variant)
            names = f"{pair.variant} − {pair.other}"
            if difference is None:
                missing = [v for v in (pair.variant, pair.other) if v not in both]
                why = f"no runs of {' or '.join(missing)} yet" if missing else "no shared seed yet"
                lines.append(f"| {pair.label} | {names} | 0 | - | {why} |")
                continue
            mean, low, high, n = difference
            word, reason = same_part(low, high, margin)
            if n < MIN_SEEDS:
                word, reason = CANNOT_TELL, f"{reason}; {n} < {MIN_SEEDS} seeds"
            counts.add(n)
            cell = f"{mean:+.2f} [{low:+.2f}, {high:+.2f}]"
            lines.append(f"| {pair.label} | {names} | {n} | {cell} | **{word}**: {reason} |")
        delta = "not yet measured" if margin is None else f"{margin:.{DECIMALS}f}"
        lines += ["", f"δ ({baseline}'s decoder noise, as in the verdict table) = {delta}."]
    if not lines:
        return ""
    caption = (
        f"{score_description(include_untrained)}. A claim: the two variants learn alike. "
        f"Δ score: mean over the seeds they share of the first's score minus the second's, "
        f"{CONFIDENCE:.0%} percentile-bootstrap interval over those seeds ({reps} resamples). "
        "Verdict (dyne_torchrl.results.verdicts), on the printed numbers: supported when the "
        "interval lies inside (-δ, δ), δ = one run's score SD under decoder noise alone; not "
        "supported when it lies at or beyond ±δ on one side (the runs exclude a difference "
        "smaller than δ); otherwise cannot tell at this n, and always below "
        f"{MIN_SEEDS} shared seeds. δ is the margin, not the noise of the difference: each "
        "seed's difference of two single runs carries about √2 δ of decoder noise alone, more "
        "for a variant that trains its own encoder (iso-enc), so at 5-10 seeds an interval "
        "inside ±δ needs a mean difference well under δ. "
        + few_seeds_caveat(counts, "each interval", "the difference")
    )
    return "\n".join([caption.rstrip(), *lines]) + "\n"
