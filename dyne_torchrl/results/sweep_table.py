"""The ν sweep's geometry as a document table: a committed sweep CSV to markdown, acting ν in bold.

``sota_scripts/nu_sweep.py`` writes one row per kind, ν and seed
(:mod:`dyne_torchrl.embedding.nu_sweep`); RESULTS.md §1-2 show those rows as marked tables
(``kind=sweep``, :mod:`dyne_torchrl.results.report`), so that no figure of the geometry is typed by
hand. A decoder sweep (``target=decoder``) shows each kind's distortions on data (eq. 11-13), the
condition number, the cost and how far the map moved; an encoder sweep (``encoder`` or ``both``,
iso-enc) the encoder's distortions and its prediction error (eq. 1). The acting ν of each kind
(:func:`~dyne_torchrl.embedding.nu_sweep.acting_nu`: its own distortion halved at an acceptable
latent error) is in bold, with the figure that decides it; Table 1's ν is marked "(paper)".
Several seeds of one row are averaged.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Sequence
from pathlib import Path
from typing import Any

from dyne_torchrl.config.naming import PAPER_COEFFS
from dyne_torchrl.embedding.nu_sweep import (
    ACTING_FRACTION,
    COLUMNS,
    MAX_LATENT_ERROR,
    SWEPT_MAP,
    acting_nu,
    mean_rows,
    own_measure,
)
from dyne_torchrl.results.variants import ResultsError

#: The kinds' names in the seed's words.
KIND_NAMES = {"none": "none", "iso": "iso", "log": "iso-log", "harmonic": "iso-harmonic"}
#: (heading, column) of a decoder sweep's table, after kind and ν_d.
DECODER_COLUMNS = (
    ("iso (data)", "data/iso"),
    ("iso-log (data)", "data/log"),
    ("harmonic (data)", "data/harmonic"),
    ("cond. median", "data/cond_median"),
    ("latent error", "latent_error"),
    ("action norm", "action_norm"),
)
#: (heading, column) of an encoder sweep's table, after ν_e.
ENCODER_COLUMNS = (
    ("encoder iso (data)", "data/iso"),
    ("encoder iso-log (data)", "data/log"),
    ("encoder harmonic (data)", "data/harmonic"),
    ("encoder iso (box)", "box/iso"),
    ("prediction MSE (eq. 1)", "prediction_mse"),
    ("decoder latent error", "latent_error"),
)


def read_sweep(path: str | os.PathLike) -> list[dict[str, Any]]:
    """The rows of a sweep CSV (``nu_sweep.write_rows``), numbers as floats; a missing or
    malformed file is a :class:`ResultsError` naming it."""
    path = Path(path)
    try:
        with open(path, newline="") as handle:
            rows = list(csv.DictReader(handle))
    except OSError as err:
        raise ResultsError(f"Cannot read the sweep file {path} ({err}).") from err
    needed = {"kind", "target", "nu", "seed", *COLUMNS}
    if not rows or needed - set(rows[0]):
        missing = sorted(needed - set(rows[0])) if rows else ["every row"]
        raise ResultsError(
            f"{path} is not a ν sweep's CSV (missing {', '.join(missing)}); write it with "
            "sota_scripts/nu_sweep.py."
        )
    try:
        return [
            {
                **row,
                "nu": float(row["nu"]),
                "seed": int(row["seed"]),
                **{column: float(row[column]) for column in COLUMNS},
            }
            for row in rows
        ]
    except ValueError as err:
        raise ResultsError(f"{path} has a value that is not a number ({err}).") from err


#: Significant digits by column (3 elsewhere): the prediction error moves in its 5th digit.
DIGITS = {"prediction_mse": 6}


def _number(value: float, significant: int = 3) -> str:
    """``value`` to ``significant`` digits, in fixed notation from 1e-4 to 1e4."""
    if math.isnan(value):
        return "-"
    if value == 0:
        return "0"
    if 1e-4 <= abs(value) < 1e4:
        decimals = max(0, significant - 1 - math.floor(math.log10(abs(value))))
        return f"{value:.{decimals}f}"
    return f"{value:.{significant - 1}e}"


def _nu(value: float, stage: str) -> str:
    """ν as the paper writes it (1e-4, 0.1, 1), "(paper)" at Table 1's."""
    if 0 < value < 0.1:
        exponent = math.floor(math.log10(value) + 1e-9)
        text = f"{value / 10**exponent:.3g}e{exponent}"
    else:
        text = f"{value:g}"
    return f"{text} (paper)" if value == PAPER_COEFFS[stage] else text


def sweep_table(rows: Sequence[dict[str, Any]]) -> str:
    """A sweep's rows as one markdown table (means over seeds), the acting ν of each kind in
    bold with the distortion that makes it act."""
    targets = {row["target"] for row in rows}
    if len(targets) != 1:
        raise ResultsError(f"A sweep table holds one target; the rows have {sorted(targets)}.")
    stage = SWEPT_MAP[targets.pop()]
    try:
        acting = acting_nu(rows)
    except ValueError as err:
        raise ResultsError(f"{err} Write the sweep with sota_scripts/nu_sweep.py.") from err
    columns = DECODER_COLUMNS if stage == "decoder" else ENCODER_COLUMNS
    head = ["kind", f"ν_{stage[0]}", *(heading for heading, _ in columns)]
    if stage == "decoder":
        head.append("mean / max \\|Δa\\|")
    lines = ["| " + " | ".join(head) + " |", "|" + "---|" * len(head)]
    for (kind, nu), row in mean_rows(rows).items():
        bold = kind != "none" and acting.get(kind) == nu
        own = own_measure(kind)

        def cell(column: str, value: float, bold=bold, own=own) -> str:
            text = _number(value, DIGITS.get(column, 3))
            return f"**{text}**" if bold and column == own else text

        cells = [KIND_NAMES.get(kind, kind), f"**{_nu(nu, stage)}**" if bold else _nu(nu, stage)]
        cells += [cell(column, row[column]) for _, column in columns]
        if stage == "decoder":
            moved = (row["delta_action_mean"], row["delta_action_max"])
            cells.append("-" if math.isnan(moved[0]) else " / ".join(map(_number, moved)))
        lines.append("| " + " | ".join(cells) + " |")
    return _note(rows) + "\n\n" + "\n".join(lines) + "\n"


def _note(rows: Sequence[dict[str, Any]]) -> str:
    seeds = sorted({row["seed"] for row in rows})
    per_row: dict[tuple[str, float], set[int]] = {}
    for row in rows:
        per_row.setdefault((row["kind"], row["nu"]), set()).add(row["seed"])
    if len(seeds) == 1:
        which = f"Seed {seeds[0]}"
    elif all(found == set(seeds) for found in per_row.values()):
        which = f"Seeds {', '.join(map(str, seeds))} (means)"
    else:
        which = f"Seeds {', '.join(map(str, seeds))} (means over the seeds each row has)"
    return (
        f"{which}; bold: the acting ν of each kind, the smallest that leaves at most "
        f"{ACTING_FRACTION:g} of its own ν = 0 distortion on data at a latent error <= "
        f"{MAX_LATENT_ERROR:g}, and that distortion."
    )
