"""One verdict per claim of the seed: supported, not supported, or cannot tell at this n.

Each claim of the seed that RESULTS.md settles reads "variant X learns faster than DynE-TD3
(and TD3)" (Fig. 4 and 5). Its verdict is computed, not written: from X's effect against the
decoder-noise null of its seeds (:mod:`dyne_torchrl.decoder_null`: the effect, its interval, the
rank test) and, where a second baseline is named (``versus``, e.g. TD3), X's paired difference
to it over the shared seeds. The rule, in one place so that a verdict's words follow from its
numbers:

- against the null, with margin δ = the SD of a null draw minus the mean of its seed's other
  draws (:func:`~dyne_torchrl.decoder_null.null_spread`: what one redraw of the decoder moves a
  run's score by):

  - **supported** when the effect's interval lies above 0 and the rank test puts X above the
    null (one-sided p < :data:`ALPHA`);
  - **not supported** when the interval's upper end lies below δ: the runs exclude a gain as
    large as the one decoder noise alone makes (an effect below the null is a special case);
  - **cannot tell at this n** otherwise: the interval holds both no gain and a gain of δ;

- against ``versus``: supported when the paired difference's interval lies above 0, not supported
  when it lies at or below 0, cannot tell otherwise;
- the claim: supported when both parts are, not supported when either is not, else cannot tell;
  on fewer than :data:`MIN_SEEDS` seeds always "cannot tell at this n" (a percentile interval
  over 3 seeds is about their range, not a confidence interval).

δ is a choice, stated with every table: a gain smaller than what redrawing the decoder does is not
one a user of the method could see; with few seeds the interval is wide and the verdict is
"cannot tell".
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass

from dyne_torchrl.aggregates import CONFIDENCE, REPS, paired_difference
from dyne_torchrl.config.naming import null_variant
from dyne_torchrl.curve_table import few_seeds_caveat
from dyne_torchrl.decoder_null import (
    NullComparison,
    compare_with_null,
    null_scores,
    null_spread,
)
from dyne_torchrl.runs import Run
from dyne_torchrl.scores import run_score, score_description, scores_by_variant
from dyne_torchrl.variants import ResultsError, env_title

#: The rank test's level for "above the null".
ALPHA = 0.05
#: The fewest seeds a verdict other than "cannot tell" rests on.
MIN_SEEDS = 5
SUPPORTED, NOT_SUPPORTED, CANNOT_TELL = "supported", "not supported", "cannot tell at this n"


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


def null_part(comparison: NullComparison, margin: float) -> tuple[str, str]:
    """The verdict against the null and why (the module's rule)."""
    if comparison.low > 0 and comparison.p_above < ALPHA:
        return SUPPORTED, f"interval above 0, p above = {comparison.p_above:.3g}"
    if comparison.high < margin:
        where = "below the null" if comparison.high < 0 else f"upper end < δ = {margin:.2f}"
        return NOT_SUPPORTED, f"no gain as large as decoder noise, {where}"
    if comparison.low > 0:
        return CANNOT_TELL, f"interval above 0 but p above = {comparison.p_above:.3g}"
    return CANNOT_TELL, f"interval holds 0 and δ = {margin:.2f}"


def versus_part(low: float, high: float, versus: str) -> tuple[str, str]:
    """The verdict against a second baseline from the paired difference's interval."""
    if low > 0:
        return SUPPORTED, f"above {versus}"
    if high <= 0:
        return NOT_SUPPORTED, f"not above {versus}"
    return CANNOT_TELL, f"interval vs {versus} holds 0"


def combined(*words: str) -> str:
    """A claim's verdict from its parts: supported if all are, not supported if any is not."""
    if NOT_SUPPORTED in words:
        return NOT_SUPPORTED
    return SUPPORTED if all(word == SUPPORTED for word in words) else CANNOT_TELL


def margin_of(null: dict[int, dict[int | None, float]]) -> float | None:
    """δ: the SD of the null's leave-one-out differences; None below two such differences."""
    differences = null_spread(null)
    return float(differences.std(ddof=1)) if len(differences) >= 2 else None


def _cells(
    claim: Claim,
    comparison: NullComparison | None,
    margin: float | None,
    versus: tuple[float, float, float, int] | None,
    versus_name: str | None,
) -> tuple[list[str], int | None]:
    if comparison is None:
        # Not run yet, or no seed it shares with the null.
        dashes = ["-"] * (3 if versus_name else 2)
        return [claim.label, claim.variant, "0", *dashes, "no runs yet"], None
    n = len(comparison.ranks)
    parts = [
        null_part(comparison, margin)
        if margin is not None
        else (CANNOT_TELL, "no null spread yet (a seed needs 2 null draws)")
    ]
    cells = [
        claim.label,
        claim.variant,
        str(n),
        f"{comparison.effect:+.2f} [{comparison.low:+.2f}, {comparison.high:+.2f}]",
        f"{comparison.p_above:.3g}",
    ]
    if versus_name:
        if versus is None:
            parts.append((CANNOT_TELL, f"no {versus_name} run on its seeds"))
            cells.append("-")
        else:
            mean, low, high, shared = versus
            parts.append(versus_part(low, high, versus_name))
            cells.append(f"{mean:+.2f} [{low:+.2f}, {high:+.2f}] (n={shared})")
    if n < MIN_SEEDS:
        parts.append((CANNOT_TELL, f"{n} < {MIN_SEEDS} seeds"))
    word = combined(*(word for word, _ in parts)) if n >= MIN_SEEDS else CANNOT_TELL
    cells.append(f"**{word}**: {'; '.join(reason for _, reason in parts)}")
    return cells, n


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
    score = functools.partial(run_score, include_untrained=include_untrained)
    lines, counts = [], set()
    for env in dict.fromkeys(run.env for run in runs):
        null = null_scores(runs, env, baseline, score)
        if all(draw is None for draws in null.values() for draw in draws):
            continue  # no redrawn decoder: no null to judge against
        draws = {s: list(d.values()) for s, d in null.items()}
        scores = scores_by_variant(runs, env, score)
        margin = margin_of(null)
        paired = paired_difference(scores, versus, seed, reps) if versus else {}
        head = ["claim", "variant", "n", "effect vs null", "p above"]
        head += [f"Δ vs {versus}"] if versus else []
        lines += ["", f"### {env_title(env)}", "", "| " + " | ".join([*head, "verdict"]) + " |"]
        lines.append("|" + "---|" * (len(head) + 1))
        for claim in claims:
            values = scores.get(claim.variant, {})
            comparison = compare_with_null(values, draws, seed, reps) if values else None
            cells, n = _cells(claim, comparison, margin, paired.get(claim.variant), versus)
            counts |= {n} if n else set()
            lines.append("| " + " | ".join(cells) + " |")
        delta = "not yet measured" if margin is None else f"{margin:.2f}"
        lines += ["", f"δ (the null's per-draw SD) = {delta}."]
    if not lines:
        return ""
    against = (
        f"; Δ vs {versus}: paired difference over shared seeds, percentile bootstrap"
        if versus
        else ""
    )
    caption = (
        f"{score_description(include_untrained)}. A claim: the variant learns faster than "
        f"{baseline} (against its null: the {null_variant(baseline)} runs and {baseline}'s own, "
        f"ν = 0, the decoder alone redrawn){' and ' + versus if versus else ''}. Effect vs null: "
        f"mean over seeds of the score minus its seed's null mean, {CONFIDENCE:.0%} "
        f"percentile-bootstrap interval over seeds and null draws ({reps} resamples); p above: "
        f"the exact rank test's one-sided p{against}. Verdict (dyne_torchrl.verdicts): "
        f"supported when the interval lies above 0 and p < {ALPHA:g}; not supported when its "
        "upper end lies below δ, the null's per-draw SD (no gain as large as decoder noise "
        f"alone makes); otherwise, or on fewer than {MIN_SEEDS} seeds, cannot tell at this n"
        + (f"; against {versus} its interval must lie above 0 too" if versus else "")
        + ". "
        + few_seeds_caveat(counts, "each interval", "the effect")
    )
    return "\n".join([caption.rstrip(), *lines]) + "\n"
