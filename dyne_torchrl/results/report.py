"""The documents a set of runs makes: curves, tables and statistics, and the tables in docs/.

:func:`summarize` writes what ``sota_scripts/plot.py`` and ``reproduce.py`` make of runs: their
learning curves and table (:mod:`dyne_torchrl.results.curves`,
:mod:`dyne_torchrl.results.curve_table`) beside rliable's aggregate statistics and performance
profiles (:mod:`dyne_torchrl.results.aggregates`) and, where the runs hold null draws, their
effects against the decoder-noise null (:mod:`dyne_torchrl.results.decoder_null`) and the verdicts
on the seed's claims (:mod:`dyne_torchrl.results.verdicts`); the ν sweep's geometry
(:mod:`dyne_torchrl.results.sweep_table`), the geometry of the decoders runs acted through
(:mod:`dyne_torchrl.results.run_geometry`) and the raw actions runs executed
(:mod:`dyne_torchrl.results.executed_actions`).

A markdown file's generated tables sit between markers that say how to make them::

    <!-- table:vertical_null kind=null source=curves/vertical_50k.csv reps=2000 -->
    ...the generated table...
    <!-- /table:vertical_null -->

``source`` names curves files (comma-separated, relative to the markdown file);
:func:`regenerate` recomputes every marked table from them (``sota_scripts/tables.py``), so that
no number in a table is typed by hand and a test can check that none drifted. The options of each
kind are those of :data:`TABLE_OPTIONS` (booleans ``true``/``false``, steps comma-separated).
"""

from __future__ import annotations

import functools
import os
import re
import shlex
from collections.abc import Callable, Iterable, Sequence
from pathlib import Path

from dyne_torchrl.checkpoint import atomic_file
from dyne_torchrl.results.aggregates import REPS, plot_performance_profiles, statistics_table
from dyne_torchrl.results.anchors import Anchor, anchors_for, read_anchors
from dyne_torchrl.results.combination import choose_combination, decision_table, factor_deltas
from dyne_torchrl.results.curve_table import DEFAULT_STEPS, markdown_table
from dyne_torchrl.results.curves import learning_curves, plot_curves
from dyne_torchrl.results.decoder_null import null_table
from dyne_torchrl.results.executed_actions import actions_table, read_actions
from dyne_torchrl.results.null_plot import plot_null_effects
from dyne_torchrl.results.run_geometry import DEFAULT_FIGURES, geometry_table, read_geometry
from dyne_torchrl.results.runs import Run, load_runs, shifted, truncated
from dyne_torchrl.results.scores import run_score
from dyne_torchrl.results.study import read_study_csv, study_summary
from dyne_torchrl.results.sweep_table import read_sweep, sweep_table
from dyne_torchrl.results.variants import ResultsError, variant_sort_key
from dyne_torchrl.results.verdicts import (
    equivalence_table,
    parse_claims,
    tuned_claims,
    verdict_table,
)

#: The x-axis label of curves whose DynE runs start after their embedding's random steps.
INTERACTION_LABEL = "environment steps, the embedding's random steps included"
#: What such curves and their table measure, for its caption.
INTERACTION_NOTE = (
    "Steps count every env step a run used: a DynE run's curve starts after its embedding's "
    "random steps (embedding.dataset_size x k, e.g. 100k windows x 4 = 400k), TD3's at 0; the "
    "curves compare interaction with the environment, not RL steps. "
)

#: What scores at equal interaction measure, for a statistics table's caption.
INTERACTION_SCORES = (
    "At equal interaction: steps count every env step a run used (a DynE run's embedding's "
    "random steps first), since= and until= included, so that each score is over the same span "
    "of interaction for every run. "
)


def windowed(runs: Sequence[Run], until: int | None, since: int | None) -> list[Run]:
    """The runs' evaluations from ``since`` to ``until``
    (:func:`~dyne_torchrl.results.runs.truncated`), runs with none left out; an error if no run
    has one."""
    if until is None and since is None:
        return list(runs)
    kept = [run for run in (truncated(run, until, since) for run in runs) if len(run.steps)]
    if not kept:
        raise ResultsError(
            f"No run has an evaluation from step {since or 0} to {until or 'its end'}; "
            "widen --since/--until."
        )
    return kept


def span_note(since: int | None, until: int | None) -> str:
    """``, evaluations from step 1000 to 25000`` (or nothing), for a table's header."""
    if since is not None and until is not None:
        return f", evaluations from step {since} to {until}"
    if since is not None:
        return f", evaluations from step {since}"
    return "" if until is None else f", evaluations up to step {until}"


def revisions_note(runs: Sequence[Run]) -> str:
    """`` (code revision aa6f8c3)``: the revisions curves files record, or nothing."""
    revisions = sorted({run.revision for run in runs if run.revision})
    if not revisions:
        return ""
    return f" (code revision{'s' if len(revisions) > 1 else ''} {', '.join(revisions)})"


def summarize(
    sources: Iterable[str | os.PathLike], *args, finished_only: bool = False, **kwargs
) -> tuple[Path, Path]:
    """:func:`summarize_runs` of the runs of ``sources`` (sweep directories or curves files);
    ``finished_only``: without the runs short of their ``total_steps`` (a sweep in progress)."""
    return summarize_runs(load_runs(sources, finished_only), *args, **kwargs)


def summarize_runs(
    runs: Sequence[Run],
    out_dir: str | os.PathLike,
    steps: Sequence[int] = DEFAULT_STEPS,
    name: str = "curves",
    baseline: str = "DynE-TD3",
    reps: int | None = None,
    until: int | None = None,
    since: int | None = None,
    anchors: Sequence[Anchor] = (),
    include_untrained: bool = False,
    interaction: bool = False,
) -> tuple[Path, Path]:
    """Plot ``runs`` to
    ``<out_dir>/<name>.png``, their performance profiles to ``<name>-profiles.png``, and
    tabulate them in ``<out_dir>/<name>.md``; return the curves' PNG and the table's path.

    The table holds the curves at ``steps``, rliable's aggregate statistics against
    ``baseline`` (:mod:`dyne_torchrl.results.aggregates`, ``reps`` bootstrap resamples, default its
    ``REPS``) and, where the runs hold null draws of ``baseline``, their effects against that
    null (:func:`~dyne_torchrl.results.decoder_null.null_table`). ``until``: only the evaluations
    at or before that step count, so that runs of different lengths compare over a common span;
    ``since``: only those at or after it (a late window's score, less noisy than the last
    evaluation). ``include_untrained``: score every evaluation, step 0 included (the tables
    before issue 26).
    ``interaction``: curves against all the env steps a run used, its embedding's random steps
    first (the scores do not depend on it). ``anchors``: published curves drawn and tabulated
    beside the runs of their environment (an :class:`~dyne_torchrl.results.anchors.AnchorError` if
    none is for the runs' environments)."""
    reps = REPS if reps is None else reps
    runs = windowed(runs, until, since)
    anchors = anchors_for(anchors, {run.env for run in runs})
    curves = learning_curves([shifted(run) for run in runs] if interaction else runs)
    xlabel = INTERACTION_LABEL if interaction else "environment steps"
    png = plot_curves(curves, Path(out_dir) / f"{name}.png", anchors=anchors, xlabel=xlabel)
    score = functools.partial(run_score, include_untrained=include_untrained)
    profiles = Path(out_dir) / f"{name}-profiles.png"
    plot_performance_profiles(runs, profiles, reps, score=score)
    table = Path(out_dir) / f"{name}.md"
    header = (
        f"![learning curves]({png.name})\n\n{len(runs)} runs{revisions_note(runs)}"
        f"{span_note(since, until)}.\n\n{INTERACTION_NOTE if interaction else ''}"
    )
    stats = f"\n## Aggregate statistics\n\n![performance profiles]({profiles.name})\n\n"
    text = header + markdown_table(curves, steps, anchors=anchors) + stats
    text += statistics_table(runs, baseline, reps=reps, include_untrained=include_untrained)
    if nulls := null_table(runs, baseline, reps=reps, include_untrained=include_untrained):
        effects = plot_null_effects(
            runs, Path(out_dir) / f"{name}-null.png", baseline, include_untrained, reps=reps
        )
        drawn = f"![effects against the null]({effects.name})\n\n" if effects else ""
        text += f"\n## Against the decoder-noise null\n\n{drawn}{nulls}"
    with atomic_file(table, ".tmp.md") as tmp:
        tmp.write_text(text)
    return png, table


def _flag(text: str) -> bool:
    if text not in ("true", "false"):
        raise ValueError(f"expected true or false, got {text!r}")
    return text == "true"


def _steps(text: str) -> list[int]:
    return [int(float(item)) for item in text.split(",")]


#: How each marker option is read.
OPTION_TYPES: dict[str, Callable[[str], object]] = {
    "source": str,
    "env": str,
    "steps": _steps,
    "since": lambda text: _steps(text)[0],
    "until": lambda text: _steps(text)[0],
    "interaction": _flag,
    "anchors": str,
    "baseline": str,
    "reps": int,
    "seed": int,
    "include_untrained": _flag,
    "include_baseline": _flag,
    "claims": str,
    "pairs": str,
    "study": str,
    "top": int,
    "versus": str,
    "figures": lambda text: text.split(","),
    # Variant names hold commas and spaces (``iso-TD3 (ν_d=0.01)``), so they are ;-separated.
    "variants": lambda text: [name.strip() for name in text.split(";") if name.strip()],
}
_COMMON = ("source", "env", "variants", "since", "until")
#: The options each kind of marked table takes (``source`` is required).
TABLE_OPTIONS = {
    "curves": (*_COMMON, "steps", "interaction", "anchors"),
    "statistics": (*_COMMON, "baseline", "reps", "seed", "include_untrained", "interaction"),
    "null": (*_COMMON, "baseline", "reps", "seed", "include_untrained", "include_baseline"),
    "verdict": (
        *_COMMON,
        "claims",
        "study",
        "baseline",
        "versus",
        "reps",
        "seed",
        "include_untrained",
    ),
    "equivalence": (*_COMMON, "pairs", "baseline", "reps", "seed", "include_untrained"),
    "sweep": ("source",),  # a ν sweep's CSV (sota_scripts/nu_sweep.py), not a curves file
    "geometry": ("source", "env", "figures"),  # a geometry file (plot.py --geometry)
    "actions": ("source", "env"),  # an actions file (plot.py --actions)
    "study": ("source", "top"),  # a ν study's CSV (sota_scripts/study.py)
    # HalfCheetah's factor runs and the best combination their rule chose (combine_factors.py).
    "combination": ("source",),
}

OPENING = re.compile(r"<!-- table:([\w.-]+)")
MARKED_TABLE = re.compile(
    r"<!-- table:(?P<name>[\w.-]+)(?P<options>[^\n]*?) -->\n(?P<body>.*?)<!-- /table:(?P=name) -->",
    re.DOTALL,
)


def marker_options(name: str, text: str) -> dict[str, object]:
    """The options of a marker's ``key=value`` words, read and checked against its kind."""
    try:
        words = dict(word.partition("=")[::2] for word in shlex.split(text))
    except ValueError as err:  # an unclosed quote
        raise ResultsError(f"table {name}: {err}.") from err
    kind = words.pop("kind", None)
    if kind not in TABLE_OPTIONS:
        raise ResultsError(f"table {name}: kind must be one of {', '.join(TABLE_OPTIONS)}.")
    unknown = sorted(set(words) - set(TABLE_OPTIONS[kind]))
    if unknown or "source" not in words:
        others = ", ".join(TABLE_OPTIONS[kind][1:])
        raise ResultsError(
            f"table {name}: a {kind} table takes source= {'and ' + others if others else 'only'}"
            f"{'; not ' + ', '.join(unknown) if unknown else ''}."
        )
    if kind == "equivalence" and "pairs" not in words:
        raise ResultsError(
            f'table {name}: an equivalence table needs pairs="VARIANT ~ OTHER: LABEL; ...".'
        )
    if kind == "verdict" and not {"claims", "study"} & set(words):
        raise ResultsError(
            f'table {name}: a verdict table needs claims="VARIANT: LABEL; ..." or study=CSV (the '
            "best of each kind of a ν study) or both."
        )
    try:
        options = {key: OPTION_TYPES[key](value) for key, value in words.items()}
    except ValueError as err:
        raise ResultsError(f"table {name}: {err}.") from err
    return {"kind": kind, **options}


def runs_of_variants(
    runs: Sequence[Run], variants: Sequence[str], sources: Sequence[str]
) -> list[Run]:
    """The runs of ``variants`` alone (a marker's ``variants=``: one curves file, several
    tables of parts of it); a name that no run has is an error, not an empty row."""
    held = {run.variant for run in runs}
    if missing := [name for name in variants if name not in held]:
        raise ResultsError(
            f"variants={';'.join(missing)}: no such variant in {', '.join(sources)}; it holds "
            f"{'; '.join(sorted(held, key=variant_sort_key))} (names are ;-separated)."
        )
    return [run for run in runs if run.variant in variants]


def marked_table(options: dict[str, object], base: Path) -> str:
    """The text of a marked table: the runs of its curves files (relative to ``base``), then
    the table its kind makes of them."""
    options = dict(options)
    kind, sources = options.pop("kind"), str(options.pop("source")).split(",")
    if kind == "sweep":
        rows = [row for source in sources for row in read_sweep(base / source)]
        return f"From {', '.join(sources)}. " + sweep_table(rows)
    if kind == "study":
        trials = [trial for source in sources for trial in read_study_csv(base / source)]
        # The summary opens with its table, which markdown renders only from a line of its own.
        return f"From {', '.join(sources)}.\n\n" + study_summary(trials, options.get("top", 10))
    if kind == "geometry":
        rows = [row for source in sources for row in read_geometry(base / source)]
        if (env := options.pop("env", None)) is not None:
            rows = [row for row in rows if row["env"] == env]
        return f"From {', '.join(sources)}: {len(rows)} decoders. " + geometry_table(
            rows, options.get("figures", DEFAULT_FIGURES)
        )
    if kind == "actions":
        rows = [row for source in sources for row in read_actions(base / source)]
        if (env := options.pop("env", None)) is not None:
            rows = [row for row in rows if row["env"] == env]
        return f"From {', '.join(sources)}: {len(rows)} runs. " + actions_table(rows)
    runs = load_runs([base / source for source in sources])
    if (env := options.pop("env", None)) is not None:
        runs = [run for run in runs if run.env == env]
    if (variants := options.pop("variants", None)) is not None:
        runs = runs_of_variants(runs, variants, sources)
    # At equal interaction since= and until= count env steps too, the embedding's included.
    if interaction := options.pop("interaction", False):
        runs = [shifted(run) for run in runs]
    since, until = options.pop("since", None), options.pop("until", None)
    runs = windowed(runs, until, since)
    header = f"From {', '.join(sources)}: {len(runs)} runs{revisions_note(runs)}.\n\n"
    if kind == "curves":
        anchors = read_anchors(base / options["anchors"]) if "anchors" in options else []
        curves = learning_curves(runs)
        table = markdown_table(
            curves,
            options.get("steps", DEFAULT_STEPS),
            anchors=anchors_for(anchors, {run.env for run in runs}),
        )
        return header + (INTERACTION_NOTE if interaction else "") + table
    if kind == "statistics":
        if interaction:  # the span in words: the caption's scores are over it
            span = span_note(since, until)
            header += INTERACTION_SCORES + (f"Scores over{span[1:]}. " if span else "")
        return header + statistics_table(runs, interaction=interaction, **options)
    if kind == "combination":
        deltas = factor_deltas(runs)
        return header + decision_table(choose_combination(deltas))
    if kind == "verdict":
        claims = parse_claims(str(options.pop("claims"))) if "claims" in options else []
        if (study := options.pop("study", None)) is not None:
            claims += tuned_claims(read_study_csv(base / study))
        return header + verdict_table(runs, claims, **options)
    if kind == "equivalence":
        return header + equivalence_table(runs, str(options.pop("pairs")), **options)
    return header + null_table(runs, **options)


def regenerate(text: str, base: Path) -> str:
    """``text`` with every marked table made again from its curves files (relative to
    ``base``, the markdown file's folder)."""
    unclosed = sorted(set(OPENING.findall(text)) - set(marked_tables(text)))
    if unclosed:
        raise ResultsError(
            f"table {', '.join(unclosed)}: no closing <!-- /table:NAME --> after its marker."
        )

    def table(match: re.Match) -> str:
        options = marker_options(match["name"], match["options"])
        opening = f"<!-- table:{match['name']}{match['options']} -->"
        return f"{opening}\n\n{marked_table(options, base)}\n<!-- /table:{match['name']} -->"

    return MARKED_TABLE.sub(table, text)


_NUMBER = r"(?<![\w.+-])[+-]?\d[\d.]*(?:e[+-]?\d+)?"
#: An interval as the tables print one: ``+0.28 [-0.07, +0.63]``, ``13.6 [10.4, 15.6]`` (in prose
#: it may wrap at a space).
INTERVAL = re.compile(rf"{_NUMBER}\s+\[{_NUMBER},\s+{_NUMBER}\]")


def _intervals(text: str) -> set[str]:
    """The intervals of ``text``, each as one string with single spaces, no leading + (the
    statistics tables print none) and ASCII minus signs."""
    text = text.replace("\u2212", "-")
    return {" ".join(cited.replace("+", "").split()) for cited in INTERVAL.findall(text)}


def stale_intervals(text: str) -> list[tuple[str, str]]:
    """``(section heading, interval)`` for each interval cited in the prose of a section (a
    ``## `` heading and what follows it) that has a marked table, but printed in none of the
    text's marked tables: a number typed from an older version of a table, which a change of
    the runs left behind. Sections without a marked table (copied tables, history) are not
    checked; nor is which row an interval is cited for."""
    printed = set().union(*(_intervals(match["body"]) for match in MARKED_TABLE.finditer(text)))
    stale = []
    for section in re.split(r"\n(?=## )", text):
        if not MARKED_TABLE.search(section):
            continue
        heading = section.lstrip("\n").split("\n", 1)[0]
        stale += [(heading, cited) for cited in sorted(_intervals(MARKED_TABLE.sub("", section)))
                  if cited not in printed]  # fmt: skip
    return stale


def marked_tables(text: str) -> list[str]:
    """The names of the marked tables of a markdown text."""
    return [match["name"] for match in MARKED_TABLE.finditer(text)]


def update_tables(paths: Iterable[str | os.PathLike], check: bool = False) -> list[Path]:
    """Regenerate the marked tables of the markdown files ``paths`` in place (``check``: only
    compare); return the files whose tables were (or, checking, would be) different."""
    changed = []
    for path in map(Path, paths):
        text = path.read_text()
        try:
            new = regenerate(text, path.parent)
        except ResultsError as err:
            raise ResultsError(f"{path}: {err}") from err
        if new != text:
            changed.append(path)
            if not check:
                with atomic_file(path, ".tmp.md") as tmp:
                    tmp.write_text(new)
    return changed
