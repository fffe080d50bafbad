"""Learning curves of runs: the mean over seeds with a bootstrap interval, and their plot.

A curve is the mean return across seeds with a percentile bootstrap interval over seeds, against
raw env steps, as in the seed's Fig. 4-5 ("each line is the average of 3 random seeds"); several
runs of one seed (the decoder redraws of the null, ``embedding.decoder_seed``) are averaged into
that seed's curve first.
"""

from __future__ import annotations

import os
from collections import defaultdict
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from dyne_torchrl.results.anchors import Anchor
from dyne_torchrl.results.runs import Run
from dyne_torchrl.results.variants import env_order, env_title, variant_sort_key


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
    #: The random env steps of the variant's embedding dataset before RL (0 for TD3; None when
    #: its runs do not say or differ): what a curve against RL steps leaves out.
    embedding_steps: int | None = None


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
        random_steps = {run.embedding_steps for run in members}
        embedding_steps = random_steps.pop() if len(random_steps) == 1 else None
        curves.append(Curve(env, variant, steps.astype(int), *stats, embedding_steps))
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
    each of ``anchors`` (published curves, :mod:`dyne_torchrl.results.anchors`) dashed in its panel,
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


def value_at(curve: Curve, step: int) -> tuple[int, float, float, int] | None:
    """``(evaluated step, mean, low, high, seeds)`` at the last evaluation at or before
    ``step``, or None if the curve starts later."""
    j = int(np.searchsorted(curve.steps, step, side="right")) - 1
    if j < 0:
        return None
    low, high = float(curve.low[j]), float(curve.high[j])
    return int(curve.steps[j]), float(curve.mean[j]), low, high, int(curve.seeds[j])
