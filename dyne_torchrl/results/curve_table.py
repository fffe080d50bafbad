"""The markdown table of learning curves at chosen steps, and what an interval over few runs says.

:func:`few_seeds_caveat` is the note every table's caption carries (this one, the statistics
table of :mod:`dyne_torchrl.results.aggregates` and the null table of
:mod:`dyne_torchrl.results.decoder_null`).
"""

from __future__ import annotations

import functools
from collections.abc import Iterable, Sequence

from dyne_torchrl.results.anchors import Anchor
from dyne_torchrl.results.curves import Curve, step_label, value_at
from dyne_torchrl.results.variants import env_title

#: The steps of the results table by default: where SPEC §7 reads the DynE reference's curves.
DEFAULT_STEPS = (1000, 9000, 24000, 49000)


def few_seeds_caveat(counts: int | Iterable[int], interval: str, estimate: str) -> str:
    """What an interval over so few runs can say, for a table's caption; ``counts``: how many
    runs each row has (or one count).

    A bootstrap over n resampled runs cannot leave the runs' range, and with n <= 3 nearly every
    resample spans it: the interval is about [min, max], a spread, not a confidence interval.
    With a few more runs (5, 10) it is an n-run percentile interval, still narrower than a true
    confidence interval (percentile intervals under-cover at small n); from 30 runs on, no note.
    """
    counts = sorted({counts} if isinstance(counts, int) else set(counts))
    spread = [n for n in counts if 0 < n <= 3]
    rough = [n for n in counts if 3 < n < 30]
    notes = []
    if spread:
        notes.append(
            f"{_counted(spread)} {interval} is about [min, max] of the runs: their spread, not a "
            f"confidence in {estimate}."
        )
    if rough:
        notes.append(
            f"{_counted(rough)} {interval} is a {count_span(rough)}-run percentile-bootstrap "
            "interval, not a confidence interval: at so few runs it is narrower than one."
        )
    return " ".join(notes)


def count_span(counts: Iterable[int]) -> str:
    """``5``, or ``3-10`` where the counts differ."""
    counts = sorted(set(counts))
    return f"{counts[0]}" if len(counts) == 1 else f"{counts[0]}-{counts[-1]}"


def _counted(counts: Sequence[int]) -> str:
    return f"Where a row has n = {count_span(counts)} {'run' if counts == [1] else 'runs'},"


def _row(name: str, steps: Sequence[int], lookup, describe) -> str:
    """A table row: at each of ``steps``, ``describe(*lookup(step))`` (``lookup`` gives the
    evaluated step first; None: no evaluation yet) as ``(value, n)``, with n and that step."""
    cells = []
    for step in steps:
        found = lookup(step)
        if found is None:
            cells.append("-")
            continue
        value, n = describe(*found)
        where = "" if found[0] == step else f", at {found[0]}"
        cells.append(f"{value} (n={n}{where})")
    return f"| {name} | " + " | ".join(cells) + " |"


def markdown_table(
    curves: Sequence[Curve],
    steps: Sequence[int] = DEFAULT_STEPS,
    confidence: float = 0.95,
    anchors: Sequence[Anchor] = (),
) -> str:
    """A markdown table per environment: mean [bootstrap interval] (and seeds) at each step,
    then a row per anchor of that environment: its published mean ± std (seeds)."""
    counts = {int(curve.seeds.max()) for curve in curves if curve.seeds.size}
    lines = [
        f"Mean evaluation return over seeds [its {confidence:.0%} percentile-bootstrap interval "
        "over seeds], n = seeds (a seed's null draws count once, as their mean), at the last "
        "evaluation at or before each step (named when it is not that step). "
        + few_seeds_caveat(counts, "the interval", "the mean")
    ]
    for env in dict.fromkeys(curve.env for curve in curves):
        lines += ["", f"### {env_title(env)}", ""]
        lines.append("| variant | " + " | ".join(f"step {step}" for step in steps) + " |")
        lines.append("|---|" + "---|" * len(steps))
        for curve in (c for c in curves if c.env == env):
            lines.append(
                _row(
                    curve.variant,
                    steps,
                    functools.partial(value_at, curve),
                    lambda at, mean, low, high, seeds: (
                        f"{mean:.1f} [{low:.1f}, {high:.1f}]",
                        seeds,
                    ),
                )
            )
        for anchor in (a for a in anchors if a.env == env):
            lines.append(
                _row(
                    f"{anchor.label} (published, mean ± std)",
                    steps,
                    anchor.at,
                    lambda at, mean, std, n=anchor.seeds: (f"{mean:.1f} ± {std:.1f}", n),
                )
            )
        accounting = sample_accounting([c for c in curves if c.env == env])
        lines += ["", accounting] if accounting else []
    return "\n".join(lines) + "\n"


def sample_accounting(curves: Sequence[Curve]) -> str:
    """The line under a table that says how many random env steps each variant's embedding
    took before RL (steps above are RL steps), when any variant took some; '' otherwise."""
    if not any(curve.embedding_steps for curve in curves):
        return ""
    counts = [
        f"{curve.variant} {'unknown' if n is None else step_label(n)}"
        for curve in curves
        for n in [curve.embedding_steps]
    ]
    return (
        "Random env steps before the first RL step (the embedding's dataset, not on the x-axis "
        "above): " + "; ".join(counts) + "."
    )
