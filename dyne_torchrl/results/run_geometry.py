"""The geometry of the decoder each run acted through, kept beside its curves in docs/.

A DynE run logs the decoder artifact it used ("Reusing decoder PATH" or "Building decoder PATH",
:mod:`dyne_torchrl.cache`), and that artifact records the decoder's geometry (``geometry.json``,
:mod:`dyne_torchrl.embedding.diagnostics`: eq. 11-13's distortions and the pullback's condition
numbers on the data's latents and on the latent box, the latent error, and for a regularized
decoder how far it moved from the seed's ν = 0 one). The cache lives outside the repository, so
``plot.py --geometry FILE`` copies those figures into a committed geometry file (one row per run)
and marked ``kind=geometry`` tables (:mod:`dyne_torchrl.results.report`) show them per variant
beside its curves: what each variant's regularizer did to the map it learnt through. The artifact's
files are checked against its manifest's checksums before its figures are read.

Beside the decoder's, a row keeps the geometry of the encoder that decoder was trained on
(``encoder/*``: eq. 11-13 and the condition number of the encoder mean on the data's windows, as
the encoder artifact records them): what iso-enc (``iso.target=both``) did to the map the latents
come from. That encoder is the artifact of the key the decoder's own key holds, found by
:func:`dyne_torchrl.cache.artifact_path` (not by the run's log) and checked to be that key's.
A row also names the latent metric its decoder's figures are in (``latent_metric``: the one it
was trained in, ``iso.latent_metric``): iso-enc's decoder is measured in raw latents, every other
one in whitened latents, and the two are not one scale.

A null draw (``embedding.decoder_seed`` at ν = 0) records no move; its |Δa| is measured here,
against its seed's own DynE-TD3 decoder on the same box sample
(:func:`~dyne_torchrl.embedding.diagnostics.box_sample`): how far redrawing the decoder alone
moves the map, the yardstick for a regularized decoder's |Δa|.

The box a decoder records is ``agent.latent_box=max``'s, ``[-max_e, max_e]^d``; a run whose actor
acts in the data's quantile box (``agent.latent_box=quantile``) gets its ``actor_box/*`` figures
measured here on that box (the same unit sample, scaled), the others copy the recorded box's.
"""

from __future__ import annotations

import csv
import json
import math
import os
import re
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from omegaconf import OmegaConf

from dyne_torchrl.cache import (
    MANIFEST,
    ArtifactError,
    artifact_path,
    read_manifest,
    verify_checksums,
)
from dyne_torchrl.checkpoint import atomic_file
from dyne_torchrl.embedding.artifact import GEOMETRY
from dyne_torchrl.objectives.iso_settings import IsoSettings, latent_metric_of
from dyne_torchrl.results.runs import (
    Run,
    file_order,
    read_rows,
    require_revision,
    run_label,
    written_revision,
)
from dyne_torchrl.results.variants import ResultsError, env_order, env_title, variant_sort_key

#: The decoder figures a geometry file keeps (a decoder's ``geometry.json`` keys).
FIGURES = (
    "data/iso",
    "data/log",
    "data/harmonic",
    "data/cond_median",
    "box/iso",
    "box/cond_median",
    "actor_box/iso",
    "actor_box/cond_median",
    "latent_error",
    "action_norm",
    "delta_action_mean",
    "delta_action_max",
)
#: The encoder figures a geometry file keeps (an encoder's ``geometry.json`` keys, prefixed).
ENCODER_FIGURES = (
    "encoder/data/iso",
    "encoder/data/log",
    "encoder/data/harmonic",
    "encoder/data/cond_median",
)
#: A geometry file's columns: the run, its decoder artifact and the latent metric of its figures,
#: :data:`FIGURES`, then the encoder artifact the decoder was trained on and
#: :data:`ENCODER_FIGURES`.
COLUMNS = (
    "env",
    "variant",
    "seed",
    "decoder_seed",
    "revision",
    "artifact",
    "latent_metric",
    *FIGURES,
    "encoder_artifact",
    *ENCODER_FIGURES,
)
#: Headings of the figures in a table.
HEADINGS = {
    "data/iso": "iso distortion, data (eq. 11)",
    "data/log": "iso-log, data (eq. 12)",
    "data/harmonic": "Tr M, data (eq. 13; d = isometry)",
    "data/cond_median": "cond. median, data",
    "box/iso": "iso distortion, box",
    "box/cond_median": "cond. median, box",
    "actor_box/iso": "iso distortion, actor's box",
    "actor_box/cond_median": "cond. median, actor's box",
    "latent_error": "latent error",
    "action_norm": "action norm",
    "delta_action_mean": "mean \\|Δa\\| vs ν_d = 0",
    "delta_action_max": "max \\|Δa\\| vs ν_d = 0",
    "encoder/data/iso": "encoder iso distortion, data (eq. 11)",
    "encoder/data/log": "encoder iso-log, data (eq. 12)",
    "encoder/data/harmonic": "encoder Tr M, data (eq. 13; d = co-isometry)",
    "encoder/data/cond_median": "encoder cond. median, data",
}
#: The decoder figures that depend on the latent metric they are measured in.
METRIC_FIGURES = tuple(name for name in FIGURES if name.startswith(("data/", "box/", "actor_box/")))
#: The figures a table shows unless told otherwise.
DEFAULT_FIGURES = (
    "data/iso",
    "data/cond_median",
    "actor_box/iso",
    "actor_box/cond_median",
    "data/harmonic",
    "delta_action_mean",
)
_DECODER_LINE = re.compile(r"\] - (?:Reusing|Building) decoder (\S+)\s*$")


def logged_decoders(run: Run) -> list[Path]:
    """The distinct decoder artifacts the run's logs name, in the order first named."""
    found: dict[Path, None] = {}
    for log in sorted(Path(run.path).glob("*.log")):
        for line in log.read_text(errors="replace").splitlines():
            if match := _DECODER_LINE.search(line):
                found.setdefault(Path(match[1]))
    return list(found)


def _wanted_key(run: Run) -> tuple:
    """What the decoder key of the run's own decoder says: its regularizer (kind and ν_d, None
    at ν_d = 0) and its decoder seed, from the run's saved config."""
    config = OmegaConf.load(Path(run.path) / ".hydra" / "config.yaml")
    kind = OmegaConf.select(config, "iso.kind")
    target = OmegaConf.select(config, "iso.target", default="decoder")
    iso = None if kind is None or target == "encoder" else kind
    coeff = None if iso is None else float(OmegaConf.select(config, "iso.decoder_coeff"))
    return iso, coeff, OmegaConf.select(config, "embedding.decoder_seed")


def _artifact_key(artifact: Path) -> tuple:
    try:
        key = json.loads((artifact / MANIFEST).read_text())["key"]
    except (OSError, ValueError, KeyError) as err:
        raise ResultsError(
            f"The decoder artifact {artifact} has no readable manifest ({err}): the artifact a "
            "run's log names is missing or changed; restore it at that path, or leave "
            "--geometry out."
        ) from err
    iso = key.get("iso")
    coeff = None if iso is None else float(iso["decoder_coeff"])
    return (None if iso is None else iso["kind"]), coeff, key["decoder"].get("decoder_seed")


def decoder_artifact(run: Run) -> Path | None:
    """The decoder artifact the run acted through, or None for a run that logged none (a
    raw-action agent). A run's log can name several: a regularized run builds its decoder and
    then loads the ν = 0 decoder it measures |Δa| against; the run's own is the one whose key
    holds the run's regularizer and decoder seed. None or several matching is an error."""
    logged = logged_decoders(run)
    if not logged:
        return None
    wanted = _wanted_key(run)
    matching = [artifact for artifact in logged if _artifact_key(artifact) == wanted]
    if len(matching) != 1:
        raise ResultsError(
            f"{run_label(run)} ({run.path}): {len(matching)} of the decoders its log names "
            f"({', '.join(a.name for a in logged)}) hold its settings (iso, ν_d, decoder seed "
            f"= {wanted}); expected one."
        )
    return matching[0]


def _recorded_geometry(artifact: Path, what: str) -> dict[str, object]:
    """An artifact's ``geometry.json`` after its files are checked against its manifest ({} for
    an artifact made before artifacts recorded their geometry)."""
    try:
        manifest = json.loads((artifact / MANIFEST).read_text())
        verify_checksums(artifact, manifest)
        file = artifact / GEOMETRY
        return json.loads(file.read_text()) if file.exists() else {}
    except (OSError, ValueError, ArtifactError) as err:
        raise ResultsError(
            f"Cannot read the geometry of the {what} artifact {artifact} ({err}): the artifact "
            "a run used is missing or changed; restore it at that path, or leave --geometry out."
        ) from err


def decoder_figures(artifact: Path) -> dict[str, float]:
    """The decoder's recorded geometry, after its files are checked against its manifest."""
    geometry = _recorded_geometry(artifact, "decoder")
    return {name: float(geometry.get(name, math.nan)) for name in FIGURES}


def decoder_latent_metric(decoder: Path) -> str:
    """``"whitened"`` or ``"raw"``: the latent metric the decoder was trained and measured in,
    from the settings its artifact saved (``iso.latent_metric``, ``auto`` resolved)."""
    return latent_metric_of(IsoSettings.coerce(OmegaConf.load(decoder / "config.yaml").get("iso")))


def encoder_artifact(decoder: Path) -> Path | None:
    """The encoder artifact the decoder was trained on: the one of the encoder key its own key
    holds, in the same cache, its manifest checked to be that key's; None for a decoder whose
    key names no encoder (SA-DynE's, from pixels, names its model: its encoder's figures are
    not read here). An encoder missing from the cache, or another one at its path, is an error:
    its figures would be lost or wrong without a word."""
    key = json.loads((decoder / MANIFEST).read_text())["key"]
    if "encoder" not in key:
        return None
    path = artifact_path(decoder.parent, "encoder", key["encoder"])
    if not path.is_dir():
        raise ResultsError(
            f"The decoder artifact {decoder} was trained on the encoder {path.name}, which is not "
            f"in {decoder.parent}: restore it there, or leave --geometry out."
        )
    try:
        read_manifest(path, "encoder", key["encoder"])
    except ArtifactError as err:
        raise ResultsError(f"The encoder of the decoder artifact {decoder}: {err}") from err
    return path


def encoder_figures(artifact: Path | None) -> dict[str, float]:
    """:data:`ENCODER_FIGURES` of an encoder artifact (checked), NaN without one."""
    geometry = {} if artifact is None else _recorded_geometry(artifact, "encoder")
    return {
        name: float(geometry.get(name.removeprefix("encoder/"), math.nan))
        for name in ENCODER_FIGURES
    }


def load_decoder(artifact: Path):
    """The decoder of an artifact, on the CPU, from its settings and state dict, after its files
    are checked against its manifest."""
    # Imported here: the tables read geometry files and need no torch.
    from dyne_torchrl.embedding.artifact import load_decoder_artifact

    try:
        manifest = json.loads((artifact / MANIFEST).read_text())
        verify_checksums(artifact, manifest)
    except (OSError, ValueError, ArtifactError) as err:
        raise ResultsError(
            f"Cannot read the decoder artifact {artifact} ({err}): the artifact a run used is "
            "missing or changed; restore it at that path."
        ) from err
    # The artifact's saved settings hold the k, hidden and dec_layers the loader reads.
    settings = OmegaConf.load(artifact / "config.yaml")
    decoder, _, _ = load_decoder_artifact(artifact, manifest, settings, "cpu")
    return decoder


def redraw_delta(artifact: Path, reference: Path) -> tuple[float, float]:
    """Mean and max ``|d(w) - d_0(w)|`` over the reference decoder's box sample: how far the
    decoder of ``artifact`` is from ``reference``'s (both checked against their manifests)."""
    import torch

    from dyne_torchrl.embedding.diagnostics import box_sample

    decoder, base = load_decoder(artifact), load_decoder(reference)
    with torch.no_grad():
        box = box_sample(base.embed_dim, base.max_embedding, torch.device("cpu"))
        delta = (decoder.module(box) - base.module(box)).abs()
    return float(delta.mean()), float(delta.max())


def actor_box(run: Run, artifact: Path, decoder):
    """The box the run's actor acted in (``agent.latent_box``; the quantile box's table read from
    the decoder's artifact into ``decoder``), a
    :class:`~dyne_torchrl.modules.latent_box.LatentBox`."""
    import torch

    from dyne_torchrl.embedding.artifact import LATENT_QUANTILES
    from dyne_torchrl.modules.latent_box import LatentBox

    config = OmegaConf.load(Path(run.path) / ".hydra" / "config.yaml")
    kind = OmegaConf.select(config, "agent.latent_box", default="max")
    if kind == "quantile":
        if not (artifact / LATENT_QUANTILES).is_file():
            raise ResultsError(
                f"{run_label(run)} acts in the quantile box, but its decoder {artifact} stores "
                f"no {LATENT_QUANTILES} (an artifact older than the setting): its box is not "
                "known here."
            )
        table = torch.load(artifact / LATENT_QUANTILES, weights_only=True)
        decoder.latent_quantiles.copy_(table)
    quantile = float(OmegaConf.select(config, "agent.latent_quantile", default=0.99))
    return LatentBox.from_decoder(decoder, kind, quantile)


def actor_box_figures(run: Run, artifact: Path, figures: dict[str, float]) -> dict[str, float]:
    """``actor_box/iso`` and ``actor_box/cond_median``: the decoder's distortion and median
    condition number on the box the run's actor acts in (the recorded box's for
    ``agent.latent_box=max``)."""
    config = OmegaConf.load(Path(run.path) / ".hydra" / "config.yaml")
    if OmegaConf.select(config, "agent.latent_box", default="max") != "quantile":
        return {
            "actor_box/iso": figures["box/iso"],
            "actor_box/cond_median": figures["box/cond_median"],
        }
    import torch

    from dyne_torchrl.embedding.diagnostics import box_sample, map_figures
    from dyne_torchrl.embedding.stages import latent_metric_matrix

    decoder = load_decoder(artifact)
    box = actor_box(run, artifact, decoder)
    with torch.no_grad():
        points = box_sample(decoder.embed_dim, box.half_width, torch.device("cpu"), box.center)
    # In the metric of the decoder's recorded figures, so that the row's figures are one scale.
    metric = latent_metric_matrix(decoder_latent_metric(artifact), decoder)
    found = map_figures(decoder, {"actor_box": points}, metric_in=metric)
    return {name: found[name] for name in ("actor_box/iso", "actor_box/cond_median")}


def write_geometry(
    runs: Sequence[Run],
    path: str | os.PathLike,
    revision: str = "",
    baseline: str = "DynE-TD3",
    merge: bool = False,
) -> Path:
    """The decoder geometry of every DynE run among ``runs`` as a geometry file (atomically),
    a null draw's |Δa| against its seed's ``baseline`` decoder; a DynE run that logged no
    decoder (e.g. read from a curves file) is a :class:`ResultsError` before anything is
    written. ``merge``: keep the rows ``path`` already holds of runs that are none of ``runs``
    (:func:`merged_rows`)."""
    require_revision(runs, revision)
    if missing := missing_geometry(runs):
        raise ResultsError(
            f"No decoder artifact in the log of {', '.join(missing)}: --geometry reads the runs' "
            "directories (their <script>.log), not a curves file."
        )
    own = {  # each seed's own ν = 0 decoder, the reference of its null draws
        (run.env, run.seed): decoder_artifact(run)
        for run in runs
        if run.variant == baseline and run.decoder_seed is None
    }
    rows = []
    for run in sorted(runs, key=file_order):
        if (artifact := decoder_artifact(run)) is None:
            continue
        figures = decoder_figures(artifact)
        figures |= actor_box_figures(run, artifact, figures)
        reference = own.get((run.env, run.seed))
        if run.decoder_seed is not None and math.isnan(figures["delta_action_mean"]) and reference:
            figures["delta_action_mean"], figures["delta_action_max"] = redraw_delta(
                artifact, reference
            )
        encoder = encoder_artifact(artifact)
        draw = "" if run.decoder_seed is None else run.decoder_seed
        rows.append(
            [run.env, run.variant, run.seed, draw, written_revision(run, revision), artifact.name]
            + [decoder_latent_metric(artifact)]
            + [figures[name] for name in FIGURES]
            + ["" if encoder is None else encoder.name]
            + list(encoder_figures(encoder).values())
        )
    path = Path(path)
    if merge and path.exists():
        rows = merged_rows(rows, read_rows(path, COLUMNS, "geometry"), path)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, ".tmp.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(COLUMNS)
        writer.writerows(rows)
    return path


def _row_key(row: Sequence[object]) -> tuple[str, ...]:
    """A geometry row's run, as its file writes it: env, variant, seed, decoder seed."""
    return tuple(str(cell) for cell in row[:4])


def _row_order(row: Sequence[object]) -> tuple:
    env, variant, seed, draw = _row_key(row)
    return (env_order(env), variant_sort_key(variant), int(seed), int(draw) if draw else -1)


def merged_rows(
    rows: Sequence[Sequence[object]],
    recorded: Sequence[dict[str, str]],
    path: Path,
    columns: Sequence[str] = COLUMNS,
) -> list[Sequence[object]]:
    """``rows`` and the ``recorded`` rows of the file ``path`` whose runs none of them is (runs
    finished on another machine, their directories gone), in file order. A run in both must
    have acted through the same decoder artifact (its figures are measured anew): else a
    :class:`ResultsError` naming it. ``columns``: the file's, whose first six are
    :data:`COLUMNS`' (the run, its revision and its decoder artifact)."""
    mine = {_row_key(row): row for row in rows}
    kept = []
    for old in recorded:
        key = _row_key([old[column] for column in columns[:4]])
        if key not in mine:
            kept.append([old[column] for column in columns])
        elif str(mine[key][5]) != old["artifact"]:
            raise ResultsError(
                f"{key[1]} seed {key[2]} acted through the decoder {mine[key][5]}, but {path} "
                f"records {old['artifact']} for it: not the same run. Find out why before "
                f"replacing it; to replace it, remove its row from {path}."
            )
    return sorted([*rows, *kept], key=_row_order)


def read_geometry(path: str | os.PathLike) -> list[dict[str, object]]:
    """The rows of a geometry file, figures as floats (NaN where empty)."""
    rows = read_rows(path, COLUMNS, "geometry", "write it with plot.py --geometry")
    try:
        return [
            {
                **row,
                "seed": int(row["seed"]),
                **{
                    name: float(row[name]) if row[name] else math.nan
                    for name in (*FIGURES, *ENCODER_FIGURES)
                },
            }
            for row in rows
        ]
    except ValueError as err:
        raise ResultsError(f"{path} has a value that is not a number ({err}).") from err


def spread_cell(values: np.ndarray) -> str:
    """A table cell: the mean of the values that are not NaN [min, max], the value alone for one,
    ``-`` for none."""
    values = values[~np.isnan(values)]
    if not len(values):
        return "-"
    mean = f"{values.mean():.3g}"
    return mean if len(values) == 1 else f"{mean} [{values.min():.3g}, {values.max():.3g}]"


def geometry_table(
    rows: Sequence[dict[str, object]], figures: Sequence[str] = DEFAULT_FIGURES
) -> str:
    """Per environment, one row per variant: each figure's mean over its decoders [min, max]."""
    known = (*FIGURES, *ENCODER_FIGURES)
    unknown = sorted(set(figures) - set(known))
    if unknown:
        raise ResultsError(f"Unknown geometry figures {unknown}; choose from {list(known)}.")
    caption = (
        "The decoder each variant's runs acted through (its artifact's geometry.json): mean over "
        "the runs' decoders [min, max]; data = the encoder's latents of the dataset, box = "
        "uniform over the latent box [-max_e, max_e]^d; actor's box = the box the run's actor "
        "acts in (that one, or the data's quantile box of agent.latent_box=quantile); |Δa| = mean "
        "or max |d(w) - d_0(w)| over the box against the seed's ν_d = 0 decoder on the same "
        "encoder (for iso-enc, its own regularized one; a null draw: against its seed's own "
        "DynE-TD3 decoder), actions in [-1, 1]."
    )
    raw = sorted(
        {str(row["variant"]) for row in rows if row["latent_metric"] == "raw"},
        key=variant_sort_key,
    )
    if raw and set(figures) & set(METRIC_FIGURES):
        caption += (
            f" The decoder figures of {', '.join(raw)} are in raw latents (iso.latent_metric=raw, "
            "the metric it was trained in: G = diag(s^2) on w), the others' in whitened latents: "
            "the two are not one scale."
        )
    if set(figures) & set(ENCODER_FIGURES):
        caption += (
            " encoder = the encoder mean that decoder was trained on (its artifact's "
            "geometry.json), on the dataset's action windows, in raw latents; the encoder is "
            "wide (k x A inputs, d outputs), so its M is J J^T, d x d (M = I at a co-isometry, "
            "Tr M = d)."
        )
    return caption + "\n" + spread_tables(rows, figures, HEADINGS, "decoders")


def spread_tables(
    rows: Sequence[dict[str, object]],
    figures: Sequence[str],
    headings: dict[str, str],
    count: str,
) -> str:
    """Per environment of ``rows`` (a ``### <task>`` heading), a markdown table with one row per
    variant: the number of its rows (column ``count``), then each figure's :func:`spread_cell`
    over them."""
    lines = []
    for env in dict.fromkeys(str(row["env"]) for row in rows):
        mine = [row for row in rows if row["env"] == env]
        variants = sorted(dict.fromkeys(str(row["variant"]) for row in mine), key=variant_sort_key)
        head = ["variant", count, *(headings[name] for name in figures)]
        lines += ["", f"### {env_title(env)}", "", "| " + " | ".join(head) + " |"]
        lines.append("|" + "---|" * len(head))
        for variant in variants:
            runs = [row for row in mine if row["variant"] == variant]
            cells = [variant, str(len(runs))]
            cells += [
                spread_cell(np.array([row[name] for row in runs], dtype=float)) for name in figures
            ]
            lines.append("| " + " | ".join(cells) + " |")
    return "\n".join(lines) + "\n"


def missing_geometry(runs: Sequence[Run]) -> list[str]:
    """The DynE runs (an embedding) that logged no decoder artifact, by label."""
    return [run_label(r) for r in runs if r.embedding_steps and decoder_artifact(r) is None]
