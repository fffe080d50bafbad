"""HalfCheetah's best combination (issue 28), chosen by the rule fixed before its factor runs ended.

The factor runs change DynE-TD3 one setting at a time (``docs/experiments/phase3.sh``: latent
size, plan length, random behaviour, latent box) on seeds 0-2. The rule, written down in
``docs/experiments/README.md`` before any of them had ended, so that the factor runs choose the
combination and fresh seeds test it:

- a factor joins when its paired Δ score since 100k against DynE-TD3 is positive: the mean over
  the shared seeds of its run's score minus DynE-TD3's
  (:func:`~dyne_torchrl.results.aggregates.paired_difference` of
  :func:`~dyne_torchrl.results.scores.run_score`);
- of alternatives (latent 12 and 24) only the higher-scoring one can join (a tie, which the
  rule did not foresee, goes to the one listed first, the smaller latent);
- the latent is capped at k x A, no compression (the most an action sequence of k steps of A
  numbers needs), so with k = 2 joining a latent of 24 becomes 12;
- no factor with a positive mean: no combination.

:func:`choose_combination` applies it to the factors' scores (:func:`factor_deltas`);
``sota_scripts/combine_factors.py`` reads the factor runs' curves, prints the decision
(:func:`decision_table`, also a ``kind=combination`` table of docs/) and writes the combination's
and TD3's runs on the fresh seeds as a job file for ``docs/experiments/lanes.sh``.
"""

from __future__ import annotations

from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

from dyne_torchrl.config.naming import EMBEDDING_DEFAULTS
from dyne_torchrl.results.aggregates import paired_difference
from dyne_torchrl.results.runs import Run, truncated
from dyne_torchrl.results.scores import scores_by_variant
from dyne_torchrl.results.variants import ResultsError

#: The rule's window: scores from this step on, where DynE-TD3 plateaus (RESULTS §8).
SINCE = 100_000
#: The seeds the factors ran on (``phase3.sh``) and the fresh seeds that test the combination.
FACTOR_SEEDS = (0, 1, 2)
FRESH_SEEDS = (3, 4, 5)
#: The factor runs' budget (raw env steps): a run short of it does not count.
FACTOR_STEPS = 200_000


@dataclass(frozen=True)
class Factor:
    """One change from DynE-TD3's default.

    Attributes:
        name: the factor's run group (``halfcheetah_<name>`` in ``phase3.sh``).
        variant: the name its runs get (:func:`~dyne_torchrl.config.naming.variant_name`).
        settings: its Hydra overrides, ``{key: value}``.
        alternatives: factors that share a non-empty word are alternatives (at most one joins).
    """

    name: str
    variant: str
    settings: Mapping[str, object]
    alternatives: str = ""


#: HalfCheetah-v5's action size A (the latent cap k x A).
HALFCHEETAH_ACTION_DIM = 6

#: The factors of ``phase3.sh``, beside DynE-TD3 and TD3 there.
HALFCHEETAH_FACTORS = (
    Factor("latent12", "DynE-TD3 (d_z=12)", {"embedding.embed_dim": 12}, "latent"),
    Factor("latent24", "DynE-TD3 (d_z=24)", {"embedding.embed_dim": 24}, "latent"),
    Factor("k2", "DynE-TD3 (k=2)", {"embedding.k": 2}),
    Factor("ou", "DynE-TD3 (OU data)", {"embedding.behaviour": "ou"}),
    Factor("quantile_box", "DynE-TD3 (quantile box q=0.99)", {"agent.latent_box": "quantile"}),
)


@dataclass(frozen=True)
class Combination:
    """What the rule chose: the joining factors and their merged settings (latent capped).

    Attributes:
        deltas: each factor's paired Δ score against the baseline, ``(mean, low, high, n)``.
        joined: the factors that join, in the factors' order (empty: no combination).
        settings: their merged overrides, the latent capped at k x A.
        capped: the latent size before the cap, when the cap changed it.
    """

    deltas: Mapping[str, tuple[float, float, float, int]]
    joined: tuple[Factor, ...]
    settings: Mapping[str, object] = field(default_factory=dict)
    capped: int | None = None

    def overrides(self) -> str:
        """The settings as ``dyne_td3.py`` overrides, ``key=value`` separated by spaces."""
        return " ".join(f"{key}={value}" for key, value in self.settings.items())


def choose_combination(
    deltas: Mapping[str, tuple[float, float, float, int]],
    factors: Sequence[Factor] = HALFCHEETAH_FACTORS,
    action_dim: int = HALFCHEETAH_ACTION_DIM,
) -> Combination:
    """The rule (module docstring) on ``deltas``, ``{variant: (mean Δ, low, high, n)}`` per
    factor's variant; an error naming a factor that has no Δ (its runs are missing)."""
    missing = [factor.variant for factor in factors if factor.variant not in deltas]
    if missing:
        raise ResultsError(
            f"No paired Δ for {', '.join(missing)}: the rule needs every factor's runs "
            "(let phase3.sh finish, then export them again)."
        )
    best_of: dict[str, Factor] = {}
    for factor in factors:
        group = factor.alternatives or factor.name
        if group not in best_of or deltas[factor.variant][0] > deltas[best_of[group].variant][0]:
            best_of[group] = factor
    joined = tuple(
        factor
        for factor in factors
        if best_of.get(factor.alternatives or factor.name) is factor
        and deltas[factor.variant][0] > 0
    )
    settings: dict[str, object] = {}
    for factor in joined:
        settings.update(factor.settings)
    capped = None
    if "embedding.embed_dim" in settings:
        most = int(settings.get("embedding.k", EMBEDDING_DEFAULTS["k"])) * action_dim
        if int(settings["embedding.embed_dim"]) > most:
            capped, settings["embedding.embed_dim"] = int(settings["embedding.embed_dim"]), most
    return Combination(dict(deltas), joined, settings, capped)


def factor_deltas(
    runs: Sequence[Run],
    env: str = "halfcheetah",
    seeds: Sequence[int] = FACTOR_SEEDS,
    factors: Sequence[Factor] = HALFCHEETAH_FACTORS,
    baseline: str = "DynE-TD3",
    since: int = SINCE,
    budget: int = FACTOR_STEPS,
) -> dict[str, tuple[float, float, float, int]]:
    """Each factor's paired Δ score since ``since`` against ``baseline`` on ``seeds``, from the
    runs of ``env`` that reached ``budget``; an error unless the baseline and every factor have
    such a run on each of ``seeds`` (a decision on a partial set, or on runs all cut at one
    step, would not be the rule's)."""
    full = [run for run in runs if run.env == env and run.steps[-1] >= budget]
    window = [kept for kept in (truncated(run, since=since) for run in full) if len(kept.steps)]
    scores = scores_by_variant(window, env)
    needed = [baseline, *(factor.variant for factor in factors)]
    short = [
        f"{variant} (seeds {sorted(scores[variant])})" if variant in scores else f"{variant} (none)"
        for variant in needed
        if not set(seeds) <= set(scores.get(variant, {}))
    ]
    if short:
        raise ResultsError(
            f"The rule needs runs of seeds {list(seeds)} of {env} to step {budget}; short: "
            f"{', '.join(short)}. The runs that reached it: {', '.join(scores) or 'none'}."
        )
    on_seeds = {variant: {s: scores[variant][s] for s in seeds} for variant in needed}
    return paired_difference(on_seeds, baseline)


def decision_table(
    combination: Combination, factors: Sequence[Factor] = HALFCHEETAH_FACTORS
) -> str:
    """The decision as markdown: each factor's paired Δ and whether it joins, then the
    combination (or that there is none)."""
    joined = {factor.name for factor in combination.joined}
    lines = [
        f"Paired Δ score since {SINCE // 1000}k against DynE-TD3 (mean over shared seeds, "
        "percentile-bootstrap interval); a factor joins when the mean is positive, the better "
        "of alternatives only, the latent capped at k x A.",
        "",
        "| factor | variant | n | paired Δ score | joins |",
        "|---|---|---|---|---|",
    ]
    for factor in factors:
        mean, low, high, n = combination.deltas[factor.variant]
        lines.append(
            f"| {factor.name} | {factor.variant} | {n} | {mean:+.2f} [{low:+.2f}, {high:+.2f}] | "
            f"{'yes' if factor.name in joined else 'no'} |"
        )
    lines.append("")
    if not combination.joined:
        lines.append("No factor has a positive mean: no combination is run.")
    else:
        note = ""
        if combination.capped is not None:
            latent = combination.settings["embedding.embed_dim"]
            note = f" (latent {combination.capped} capped at k x A = {latent})"
        lines.append(f"Combination: {combination.overrides()}{note}.")
    return "\n".join(lines) + "\n"
