"""The variants against the decoder-noise null, drawn: per seed, how far each run scored from its
seed's null (:mod:`dyne_torchrl.results.decoder_null`).

One panel per environment with null draws, one row per variant: a dot per seed at the variant's
score minus its seed's null mean, the effect (their mean) with its interval, and as the first
rows each null draw against the other draws of its seed, so that a variant's spread reads against
what redrawing the decoder alone does. The band is ±δ, one run's score under decoder noise alone
(:func:`~dyne_torchrl.results.decoder_null.decoder_noise_sd`).
"""

from __future__ import annotations

import functools
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dyne_torchrl.checkpoint import atomic_file
from dyne_torchrl.config.naming import null_variant
from dyne_torchrl.results.aggregates import REPS
from dyne_torchrl.results.decoder_null import (
    decoder_noise_sd,
    draw_rows,
    has_redraws,
    null_scores,
    variant_rows,
)
from dyne_torchrl.results.runs import Run
from dyne_torchrl.results.scores import run_score
from dyne_torchrl.results.variants import env_title


def effect_rows(
    runs: Sequence[Run],
    env: str,
    baseline: str = "DynE-TD3",
    score=run_score,
    seed: int = 0,
    reps: int = REPS,
) -> list[tuple[str, list[float], float, float, float]]:
    """``(name, per-seed effects, effect, low, high)``: each null draw against the other draws
    of its seed, then each variant against its seed's null (published runs left out): the rows
    of the null table (:mod:`dyne_torchrl.results.decoder_null`), draws first."""
    null = null_scores(runs, env, baseline, score)
    members = {baseline, null_variant(baseline)}
    rows = [
        (f"{baseline}, own decoder" if draw is None else f"null, decoder seed {draw}", found)
        for draw, found, _ in draw_rows(null, seed, reps)
    ]
    rows += [
        (name, found)
        for name, found, _ in variant_rows(runs, env, null, score, members, seed, reps)
    ]
    return [(name, [*c.differences.values()], c.effect, c.low, c.high) for name, c in rows]


def plot_null_effects(
    runs: Sequence[Run],
    path: str | os.PathLike,
    baseline: str = "DynE-TD3",
    include_untrained: bool = False,
    seed: int = 0,
    reps: int = REPS,
) -> Path | None:
    """Draw the effects against the null to a PNG; None (and no file) if no environment has a
    redrawn decoder."""
    # matplotlib is an optional dependency (the "plot" extra); its object API needs no backend.
    from matplotlib.figure import Figure

    score = functools.partial(run_score, include_untrained=include_untrained)
    envs = [
        env
        for env in dict.fromkeys(run.env for run in runs)
        if has_redraws(null_scores(runs, env, baseline, score))
    ]
    if not envs:
        return None
    panels = {env: effect_rows(runs, env, baseline, score, seed, reps) for env in envs}
    tallest = max(len(rows) for rows in panels.values())
    figure = Figure(figsize=(7.0 * len(envs), 1.2 + 0.45 * tallest), layout="constrained")
    axes = figure.subplots(1, len(envs), squeeze=False)[0]
    for ax, (env, rows) in zip(axes, panels.items(), strict=True):
        if (delta := decoder_noise_sd(null_scores(runs, env, baseline, score))) is not None:
            ax.axvspan(-delta, delta, color="0.85", lw=0, label=f"±δ = {delta:.2f}")
        ax.axvline(0.0, color="0.4", lw=0.8)
        for y, (name, per_seed, effect, low, high) in enumerate(rows):
            null_row = name.startswith(("null,", f"{baseline},"))
            color = "0.45" if null_row else "C0"
            jitter = np.linspace(-0.12, 0.12, len(per_seed)) if len(per_seed) > 1 else [0.0]
            ax.scatter(per_seed, y + np.asarray(jitter), s=12, color=color, alpha=0.7, zorder=2)
            ax.plot([low, high], [y, y], color="black", lw=1.6, zorder=3)
            ax.scatter([effect], [y], marker="D", s=28, color="black", zorder=4)
        ax.set_yticks(range(len(rows)), [f"{name} (n={len(values)})" for name, values, *_ in rows])
        ax.invert_yaxis()
        ax.set(
            title=env_title(env),
            xlabel="score minus the seed's null mean\n(dots: seeds; ◆, bar: effect, 95% interval)",
        )
        ax.grid(axis="x", alpha=0.3)
        ax.legend(fontsize="small", loc="upper left", bbox_to_anchor=(1.0, 1.0))
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, ".tmp.png") as tmp:
        figure.savefig(tmp, dpi=120)
    return path
