"""The plot of an Optuna study of ν (:mod:`dyne_torchrl.results.study`): score by trial, by
ν_d and ν_e."""

from __future__ import annotations

import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np

from dyne_torchrl.checkpoint import atomic_file
from dyne_torchrl.results.study import NU_INTERVAL, TARGET_COEFFS, Trial, kind_order
from dyne_torchrl.results.variants import ResultsError


def plot_study(trials: Sequence[Trial], path: str | os.PathLike) -> Path:
    """Draw the study to a PNG: the score of each complete trial in trial order with the running
    best, and the scores against ν_d and against ν_e (target=both trials: the others ignore it)
    on log axes; color by kind, marker by target."""
    # matplotlib is an optional dependency (the "plot" extra); its object API needs no backend.
    from matplotlib.figure import Figure
    from matplotlib.lines import Line2D
    from matplotlib.ticker import MaxNLocator

    done = [trial for trial in trials if trial.complete]
    if not done:
        raise ResultsError("No complete trial to plot: every trial is still running or failed.")
    kinds = list(dict.fromkeys(sorted((t.kind for t in trials), key=kind_order)))
    colors = {kind: f"C{index}" for index, kind in enumerate(kinds)}
    markers = {"decoder": "o", "both": "^", "encoder": "s"}
    figure = Figure(figsize=(15.0, 4.2), layout="constrained")
    by_trial, by_nu_d, by_nu_e = figure.subplots(1, 3, sharey=True)

    def scatter(ax, x, shown):
        for trial in shown:
            ax.scatter(
                x(trial),
                trial.score,
                color=colors[trial.kind],
                marker=markers.get(trial.target, "x"),
                edgecolors="black",
                linewidths=0.4,
                zorder=3,
            )

    scatter(by_trial, lambda trial: trial.number, done)
    numbers = [trial.number for trial in done]
    running = np.maximum.accumulate([trial.score for trial in done])
    by_trial.step(numbers, running, where="post", color="black", lw=1, label="best so far")
    left_out = len(trials) - len(done)
    note = f" ({left_out} unfinished not shown)" if left_out else ""
    by_trial.set(title=f"score by trial{note}", xlabel="trial", ylabel="score")
    scatter(by_nu_d, lambda trial: trial.nu_d, done)
    by_nu_d.set(title="score against ν_d", xlabel="ν_d (iso.decoder_coeff)", xscale="log")
    with_nu_e = [trial for trial in done if "encoder" in TARGET_COEFFS.get(trial.target, ())]
    scatter(by_nu_e, lambda trial: trial.nu_e, with_nu_e)
    title = "score against ν_e, " + ("encoder regularized" if with_nu_e else "no trial uses it")
    by_nu_e.set(title=title, xlabel="ν_e (iso.encoder_coeff)", xscale="log")
    handles = [
        Line2D([], [], ls="", marker="o", color=colors[kind], label=f"iso={kind}") for kind in kinds
    ]
    handles += [
        Line2D(
            [], [], ls="", marker=markers.get(target, "x"), color="gray", label=f"target={target}"
        )
        for target in dict.fromkeys(trial.target for trial in trials)
    ]
    handles.append(Line2D([], [], color="black", lw=1, label="best so far"))
    figure.legend(handles=handles, loc="outside right upper", fontsize="small")
    by_trial.xaxis.set_major_locator(MaxNLocator(integer=True))
    for ax, values in ((by_nu_d, [t.nu_d for t in done]), (by_nu_e, [t.nu_e for t in with_nu_e])):
        low, high = min([*values, NU_INTERVAL[0]]), max([*values, NU_INTERVAL[1]])
        ax.set_xlim(low / 2, high * 2)  # the whole interval: where the sampler did not look too
    for ax in (by_trial, by_nu_d, by_nu_e):
        ax.grid(alpha=0.3)
    seeds = sorted({trial.seed for trial in trials})
    steps = sorted({trial.total_steps for trial in trials})
    figure.suptitle(
        f"ν study: {len(done)} of {len(trials)} trials complete, seed "
        f"{', '.join(map(str, seeds))}, {', '.join(map(str, steps))} steps; score = mean "
        "evaluation return after learning begins"
    )
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, ".tmp.png") as tmp:
        figure.savefig(tmp, dpi=110)
    return path
