"""The ν sweep of the geometry: how strongly must the regularizer weigh to change the maps?

For each isometric kind and weight ``nu`` (of the map ``iso.target`` names), the embedding is
trained or reused from the cache and its recorded geometry
(:mod:`dyne_torchrl.embedding.diagnostics`) becomes one row, beside the ``nu = 0`` row of the same
encoder and seed. :func:`acting_nu` names, per kind, the smallest ``nu`` at which the map's own
distortion is at most half its ``nu = 0`` value while the latent error stays acceptable.
"""

from __future__ import annotations

import csv
import math
import os
from collections.abc import Iterable, Sequence
from dataclasses import replace
from pathlib import Path
from typing import Any

import torch

from dyne_torchrl.checkpoint import atomic_file
from dyne_torchrl.embedding import StateEmbeddingSettings, train_or_load_embedding

#: The map whose ``nu`` a sweep varies, by ``iso.target`` (iso-enc, ``both``, varies ``nu_e``
#: and keeps the config's ``nu_d``).
SWEPT_MAP = {"decoder": "decoder", "encoder": "encoder", "both": "encoder"}
#: The columns of a row, after kind, target, nu and seed.
COLUMNS = (
    "data/iso",
    "data/log",
    "data/harmonic",
    "box/iso",
    "box/log",
    "data/cond_median",
    "data/cond_p90",
    "latent_error",
    "action_norm",
    "delta_action_mean",
    "delta_action_max",
    "prediction_mse",
)


def sweep_configs(
    base: StateEmbeddingSettings, kinds: Sequence[str], coeffs: Sequence[float], target: str
) -> Iterable[tuple[str | None, float, StateEmbeddingSettings]]:
    """``(kind, nu, config)``: the ``nu = 0`` config first, then every kind at every ``nu``."""
    if target not in SWEPT_MAP:
        raise ValueError(f"iso.target must be one of {sorted(SWEPT_MAP)}, got {target!r}.")
    iso = base.iso
    if iso is None:
        raise ValueError("The sweep needs an iso group to vary: pass iso=iso (or log, harmonic).")
    if any(nu < 0 or not math.isfinite(nu) for nu in coeffs):
        raise ValueError(f"Every nu must be finite and >= 0, got {list(coeffs)}.")
    # nu = 0 on the swept map: iso-enc keeps its decoder term (only nu_e is swept).
    zero = None if target != "both" else replace(iso, kind=kinds[0], target="decoder")
    yield None, 0.0, replace(base, iso=zero)
    for kind in kinds:
        for nu in coeffs:
            weight = {"encoder_coeff" if SWEPT_MAP[target] == "encoder" else "decoder_coeff": nu}
            yield kind, nu, replace(base, iso=replace(iso, kind=kind, target=target, **weight))


def geometry_rows(
    base: StateEmbeddingSettings,
    kinds: Sequence[str],
    coeffs: Sequence[float],
    target: str,
    cache_dir: str | os.PathLike,
    device: str | torch.device = "cpu",
) -> list[dict[str, Any]]:
    """One row per config of :func:`sweep_configs`: the geometry of the swept map."""
    rows = []
    for kind, nu, config in sweep_configs(base, kinds, coeffs, target):
        embedding = train_or_load_embedding(config, cache_dir, device)
        stage = SWEPT_MAP[target]
        figures = dict(embedding.geometry[stage])
        if stage == "encoder":
            # The encoder's cost is its prediction error (eq. 1), its decoder's the rest.
            decoder = embedding.geometry["decoder"]
            figures.update({key: decoder[key] for key in ("latent_error", "action_norm")})
        figures["prediction_mse"] = embedding.metrics["encoder"].get("prediction_mse", math.nan)
        rows.append(
            {
                "kind": kind or "none",
                "target": target,
                "nu": nu,
                "seed": config.seed,
                **{column: figures.get(column, math.nan) for column in COLUMNS},
            }
        )
    return rows


#: The latent error (whitened latent units) an acting ν may cost at most, and the fraction of
#: the ν = 0 distortion it must leave at most (:func:`acting_nu`).
MAX_LATENT_ERROR = 0.1
ACTING_FRACTION = 0.5


def own_measure(kind: str) -> str:
    """The column of a kind's own distortion on data (``relaxed`` is measured as ``iso``)."""
    return f"data/{'iso' if kind == 'relaxed' else kind}"


def acting_nu(
    rows: Sequence[dict[str, Any]], max_latent_error: float = MAX_LATENT_ERROR
) -> dict[str, float | None]:
    """Per kind, the smallest ``nu`` whose own data distortion (iso for ``iso``, ...) is at most
    :data:`ACTING_FRACTION` of the ``nu = 0`` row's with a latent error at most
    ``max_latent_error`` (in whitened latent units; None when no ``nu`` qualifies). Means over
    seeds. A ``ValueError`` when the rows have no ``nu = 0`` row to compare with."""
    means = mean_rows(rows)
    if ("none", 0.0) not in means:
        raise ValueError("The sweep's rows have no nu = 0 row (kind none) to compare with.")
    zero = means[("none", 0.0)]
    chosen: dict[str, float | None] = {}
    for kind in dict.fromkeys(row["kind"] for row in rows if row["kind"] != "none"):
        measure = own_measure(kind)
        chosen[kind] = next(
            (
                nu
                for (k, nu), row in sorted(means.items(), key=lambda item: item[0][1])
                if k == kind
                and row[measure] <= ACTING_FRACTION * zero[measure]
                and row["latent_error"] <= max_latent_error
            ),
            None,
        )
    return chosen


def mean_rows(rows: Sequence[dict[str, Any]]) -> dict[tuple[str, float], dict[str, float]]:
    """``{(kind, nu): {column: mean over the rows' seeds}}``, in the rows' order."""
    groups: dict[tuple[str, float], list[dict[str, Any]]] = {}
    for row in rows:
        groups.setdefault((row["kind"], row["nu"]), []).append(row)
    return {
        key: {column: sum(row[column] for row in group) / len(group) for column in COLUMNS}
        for key, group in groups.items()
    }


def markdown_table(rows: Sequence[dict[str, Any]]) -> str:
    """The rows as a markdown table (one line per kind, nu and seed)."""
    header = ["kind", "target", "nu", "seed", *COLUMNS]
    lines = ["| " + " | ".join(header) + " |", "|" + "---|" * len(header)]
    for row in rows:
        cells = [row["kind"], row["target"], f"{row['nu']:g}", str(row["seed"])]
        cells += [_number(row[column]) for column in COLUMNS]
        lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines)


def _number(value: float) -> str:
    if isinstance(value, float) and math.isnan(value):
        return "-"
    return f"{value:.4g}"


def write_rows(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """The rows as CSV, written atomically."""
    with atomic_file(path) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.DictWriter(handle, fieldnames=["kind", "target", "nu", "seed", *COLUMNS])
        writer.writeheader()
        writer.writerows(rows)


def plot_rows(rows: Sequence[dict[str, Any]], path: Path) -> None:
    """Distortion (each kind's own, on data) and latent error against nu, log-log, per kind."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    means = mean_rows(rows)
    zero = means[("none", 0.0)]
    kinds = list(dict.fromkeys(row["kind"] for row in rows if row["kind"] != "none"))
    # A decoder sweep shows how far the map moved; an encoder sweep (no nu = 0 decoder to
    # compare with) the encoder's own cost, its prediction error.
    moved = any(math.isfinite(row["delta_action_mean"]) for row in means.values())
    third = "delta_action_mean" if moved else "prediction_mse"
    figure, axes = plt.subplots(1, 3, figsize=(14, 4))
    for kind in kinds:
        points = sorted((nu, row) for (k, nu), row in means.items() if k == kind)
        nus = [nu for nu, _ in points]
        measure = f"data/{'iso' if kind == 'relaxed' else kind}"
        axes[0].plot(nus, [row[measure] / zero[measure] for _, row in points], "o-", label=kind)
        axes[1].plot(nus, [row["latent_error"] for _, row in points], "o-", label=kind)
        axes[2].plot(nus, [row[third] for _, row in points], "o-", label=kind)
    axes[0].axhline(0.5, color="grey", linestyle=":", label="half of nu = 0")
    axes[1].axhline(zero["latent_error"], color="grey", linestyle=":", label="nu = 0")
    if not moved:
        axes[2].axhline(zero[third], color="grey", linestyle=":", label="nu = 0")
    titles = (
        "own distortion / its nu = 0 value (data)",
        "latent error |w_hat - w|",
        "mean |a - a(nu=0)| over the latent box" if moved else "prediction MSE (eq. 1)",
    )
    for axis, title in zip(axes, titles, strict=True):
        axis.set_xscale("log")
        axis.set_yscale("log")
        axis.set_xlabel("nu")
        axis.set_title(title, fontsize=10)
        axis.legend(fontsize=8)
    figure.tight_layout()
    with atomic_file(path, ".tmp.png") as tmp:
        figure.savefig(tmp, dpi=110)
    plt.close(figure)
