"""What a run scores: its mean evaluation return once learning begins; scores by variant and seed.

The score of a run is its mean evaluation return over its evaluations after learning begins (the
area under its learning curve divided by its length), the sample-efficiency measure behind "learns
faster"; the final return is reported beside it. The evaluation at step 0 (and any other before
the agent's first update, ``agent.init_random_steps``) is the untrained actor through the
variant's decoder: mostly noise (issue 26: 23 and 50 points apart between two decoders on one
seed, 0.4-1.0 of a 51-evaluation score), so it is reported apart, not scored;
``include_untrained=True`` scores every evaluation, as the tables before issue 26 did.
"""

from __future__ import annotations

from collections.abc import Sequence

import numpy as np

from dyne_torchrl.evaluation import learning_score
from dyne_torchrl.results.runs import Run, run_label
from dyne_torchrl.results.variants import ResultsError, variant_sort_key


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
