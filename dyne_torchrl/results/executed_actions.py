"""The raw actions each run executed, from its replay rows, and its decoder at the box's corners.

Issue 28 asks why DynE-TD3 stalls on HalfCheetah-v5. A run's replay buffer holds what its
collector did (``dyne_torchrl.checkpoint.read_replay_rows``, every file checked against the
checkpoint's manifest first): TD3's rows hold the raw action it executed, DynE-TD3's the latent
action of the plan and the plan's step, so the raw action it executed is the decoder's output
``d_a(w)_i`` (eq. 3) at that step, decoded again here through the run's own decoder artifact (the
one :func:`~dyne_torchrl.results.run_geometry.decoder_artifact` finds, its files checked). Both
are read from the warm-up's end on (``agent.init_random_steps``: its random actions say nothing
of the policy) and include the exploration noise the run acted with.

Per run, with raw actions in the env's [-1, 1] box:

- ``executed/mean_abs``: the mean ``|a_j|`` over the executed raw actions' coordinates;
- ``executed/at_bound``: the fraction of them with ``|a_j| >= 0.999`` (:data:`AT_BOUND`), where a
  saturating policy acts;
- ``latent/at_box`` (DynE runs): the fraction of the latent coordinates the run acted with (the
  actor's output plus its exploration noise, clamped to the box) on the bound of the box it acts
  in (within :data:`BOX_TOLERANCE` of it; ``agent.latent_box``);
- ``data/mean_abs`` and ``data/action_norm`` (DynE runs): the mean ``|a_j|`` and the mean per-step
  L2 norm of the raw actions of the dataset the run's embedding was learnt from (the windows
  artifact of its encoder's key, checked): the yardstick of the decoder's ``action_norm``
  (:mod:`~dyne_torchrl.results.run_geometry`, the same norm of what it decodes from the data's
  latents) and of what the runs executed;
- ``reach/mean_abs`` and ``reach/at_bound`` (DynE runs): the same two figures of the decoder at
  the corners of that box (all of them for d <= :data:`ALL_CORNERS_DIM`, else a seeded sample of
  :data:`CORNER_SAMPLE`), where a latent actor that saturates every coordinate acts. They are
  not a bound on what the decoder gives inside the box (a nonlinear map can go farther from
  rest inside it than at its corners): what the runs executed is the ``executed`` figures.

``plot.py --actions FILE`` writes one row per run (like ``--geometry``), and marked
``kind=actions`` tables (:mod:`~dyne_torchrl.results.report`) show them per variant.
"""

from __future__ import annotations

import csv
import json
import math
import os
from collections.abc import Sequence
from pathlib import Path

import numpy as np
import torch
from omegaconf import OmegaConf
from tensordict import TensorDict

from dyne_torchrl.cache import (
    MANIFEST,
    ArtifactError,
    artifact_path,
    read_manifest,
    verify_checksums,
)
from dyne_torchrl.checkpoint import CheckpointError, atomic_file, read_replay_rows
from dyne_torchrl.results.run_geometry import (
    actor_box,
    decoder_artifact,
    encoder_artifact,
    load_decoder,
    merged_rows,
    spread_tables,
)
from dyne_torchrl.results.runs import (
    Run,
    file_order,
    read_rows,
    require_revision,
    run_label,
    written_revision,
)
from dyne_torchrl.results.variants import ResultsError

#: ``|a_j|`` from which a raw action coordinate counts as on the bound of [-1, 1] (the decoder's
#: tanh reaches 1 only in the limit).
AT_BOUND = 0.999
#: A latent coordinate within this fraction of the box's half-width from its bound is on it (the
#: actor clamps its noisy latents to the box, so on it is exact up to float rounding).
BOX_TOLERANCE = 1e-3
#: Up to this latent size every corner of the box is decoded (2^12 = 4096), above it a sample.
ALL_CORNERS_DIM = 12
CORNER_SAMPLE = 4096
CORNER_SEED = 0
#: Raw actions decoded at once (a 300k-step run in a few batches, in bounded memory).
DECODE_BATCH = 65536
FIGURES = (
    "executed/mean_abs",
    "executed/at_bound",
    "latent/at_box",
    "data/mean_abs",
    "data/action_norm",
    "reach/mean_abs",
    "reach/at_bound",
)
#: An actions file's columns: the run (as a geometry file names it), the rows read, the figures.
COLUMNS = ("env", "variant", "seed", "decoder_seed", "revision", "artifact", "rows", *FIGURES)
HEADINGS = {
    "executed/mean_abs": "executed mean \\|a\\|",
    "executed/at_bound": "executed at bound",
    "latent/at_box": "latent on its box",
    "data/mean_abs": "dataset mean \\|a\\|",
    "data/action_norm": "dataset action norm",
    "reach/mean_abs": "decoder at box corners, mean \\|a\\|",
    "reach/at_bound": "decoder at box corners, at bound",
}


def action_figures(actions) -> dict[str, float]:
    """``mean_abs`` and ``at_bound`` of raw actions (a tensor, last dimension the action's); an
    action outside [-1, 1] is an error: these figures are of that box."""
    size = float(actions.abs().max()) if actions.numel() else 0.0
    if not math.isfinite(size) or size > 1 + 1e-6:
        raise ResultsError(
            f"Raw actions with |a| = {size:.4g}: the executed-action figures are of actions in "
            "[-1, 1] (every task of this package); these are not."
        )
    return {
        "mean_abs": float(actions.abs().mean()),
        "at_bound": float((actions.abs() >= AT_BOUND).double().mean()),
    }


def box_corners(box, dim: int):
    """The corners of the latent box ``box`` (a :class:`~dyne_torchrl.modules.latent_box.LatentBox`
    in ``dim`` dimensions): all ``2^dim`` up to :data:`ALL_CORNERS_DIM`, else a seeded sample."""
    if dim <= ALL_CORNERS_DIM:
        signs = torch.tensor(list(np.ndindex(*(2,) * dim)), dtype=torch.float32) * 2 - 1
    else:
        generator = torch.Generator().manual_seed(CORNER_SEED)
        signs = torch.randint(0, 2, (CORNER_SAMPLE, dim), generator=generator).float() * 2 - 1
    corners = signs * torch.as_tensor(box.half_width, dtype=torch.float32)
    return corners if box.center is None else corners + box.center.float()


def dataset_figures(decoder: Path) -> dict[str, float]:
    """``data/mean_abs`` and ``data/action_norm`` of the dataset the decoder's encoder was learnt
    from (NaN for a decoder whose key names no encoder, e.g. SA-DynE's); the windows artifact is
    found by the encoder's key and its files checked against its manifest."""
    encoder = encoder_artifact(decoder)
    if encoder is None:
        return {"data/mean_abs": math.nan, "data/action_norm": math.nan}
    key = json.loads((encoder / MANIFEST).read_text())["key"]["data"]
    path = artifact_path(encoder.parent, "windows", key)
    try:
        verify_checksums(path, read_manifest(path, "windows", key))
    except ArtifactError as err:
        raise ResultsError(
            f"The dataset of the encoder {encoder.name} ({path}): {err} Restore it, or leave "
            "--actions out."
        ) from err
    actions = TensorDict.load_memmap(path / "data")["windows", "action_sequence"]
    figures = action_figures(actions)
    return {
        "data/mean_abs": figures["mean_abs"],
        "data/action_norm": float(actions.norm(dim=-1).mean()),
    }


#: The runs whose replay rows these figures read: ``dyne_td3.py``'s state-based agents (one row
#: per env step; TD3's ``action``, DynE-TD3's ``latent_action`` and ``plan_step``).
AGENTS = ("td3", "dyne_td3")


def refuse_other_agents(run: Run) -> None:
    """A :class:`ResultsError` for a run of another agent or from pixels: DynE-SAC's rows are one
    per plan, its ``action`` the latent; pixel runs' rows hold frames, too large to read back."""
    config = OmegaConf.load(Path(run.path) / ".hydra" / "config.yaml")
    agent = OmegaConf.select(config, "agent.name")
    obs = OmegaConf.select(config, "obs.name", default="state")
    if agent not in AGENTS or obs != "state":
        raise ResultsError(
            f"{run_label(run)} ({run.path}) is agent={agent} obs={obs}: --actions reads the runs "
            f"of agent={' or '.join(AGENTS)} from states only; leave it out of the runs given."
        )


def run_actions(run: Run) -> tuple[int, dict[str, float], Path | None]:
    """The rows read, :data:`FIGURES` (NaN where they do not apply) and the decoder artifact of
    one run directory (None for a raw-action agent)."""
    refuse_other_agents(run)
    try:
        # From the warm-up's end on: its random actions say nothing of the policy.
        rows = read_replay_rows(Path(run.path), since=run.learning_starts)
    except CheckpointError as err:
        raise ResultsError(f"{run_label(run)} ({run.path}): {err}") from err
    figures = dict.fromkeys(FIGURES, math.nan)
    artifact = decoder_artifact(run)
    if artifact is None:
        executed = action_figures(rows["action"])
        figures |= {f"executed/{name}": value for name, value in executed.items()}
        return len(rows), figures, None
    decoder = load_decoder(artifact)
    box = actor_box(run, artifact, decoder)
    latents, plan_step = rows["latent_action"], rows["plan_step"].reshape(-1).long()
    with torch.no_grad():
        # Each row's plan decoded, its step's action taken (in batches: bounded memory).
        actions = torch.cat([
            decoder.module(latent)[torch.arange(len(latent)), step]
            for latent, step in zip(
                latents.split(DECODE_BATCH), plan_step.split(DECODE_BATCH), strict=True
            )
        ])  # fmt: skip
        reach = action_figures(decoder.module(box_corners(box, decoder.embed_dim)))
    center = 0.0 if box.center is None else box.center
    half_width = torch.as_tensor(box.half_width, dtype=latents.dtype)
    on_box = (latents - center).abs() >= half_width * (1 - BOX_TOLERANCE)
    figures |= {f"executed/{name}": value for name, value in action_figures(actions).items()}
    figures |= {f"reach/{name}": value for name, value in reach.items()}
    figures["latent/at_box"] = float(on_box.double().mean())
    figures |= dataset_figures(artifact)
    return len(rows), figures, artifact


def write_actions(
    runs: Sequence[Run], path: str | os.PathLike, revision: str = "", merge: bool = False
) -> Path:
    """The executed-action figures of every run among ``runs`` as an actions file (atomically).
    ``merge``: keep the rows ``path`` already holds of runs that are none of ``runs`` (finished
    on another machine, their directories gone); a run in both must have acted through the same
    decoder."""
    require_revision(runs, revision)
    if from_files := [run_label(run) for run in runs if Path(run.path).suffix == ".csv"]:
        raise ResultsError(
            f"{', '.join(from_files)} come from a curves file: --actions reads the runs' "
            "directories (their replay rows), not a curves file."
        )
    rows = []
    for run in sorted(runs, key=file_order):
        count, figures, artifact = run_actions(run)
        draw = "" if run.decoder_seed is None else run.decoder_seed
        rows.append(
            [run.env, run.variant, run.seed, draw, written_revision(run, revision)]
            + ["" if artifact is None else artifact.name, count]
            + [figures[name] for name in FIGURES]
        )
    path = Path(path)
    if merge and path.exists():
        rows = merged_rows(rows, read_rows(path, COLUMNS, "actions"), path, COLUMNS)
    path.parent.mkdir(parents=True, exist_ok=True)
    with atomic_file(path, ".tmp.csv") as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle, lineterminator="\n")
        writer.writerow(COLUMNS)
        writer.writerows(rows)
    return path


def read_actions(path: str | os.PathLike) -> list[dict[str, object]]:
    """The rows of an actions file, figures as floats (NaN where empty)."""
    rows = read_rows(path, COLUMNS, "actions", "write it with plot.py --actions")
    try:
        return [
            {
                **row,
                "seed": int(row["seed"]),
                "rows": int(row["rows"]),
                **{name: float(row[name]) if row[name] else math.nan for name in FIGURES},
            }
            for row in rows
        ]
    except ValueError as err:
        raise ResultsError(f"{path} has a value that is not a number ({err}).") from err


def actions_table(rows: Sequence[dict[str, object]]) -> str:
    """Per environment, one row per variant: each figure's mean over its runs [min, max]."""
    caption = (
        "The raw actions each variant's runs executed (their replay rows from the warm-up's end "
        "on, exploration noise included; a DynE run's decoded through its own decoder at the "
        f"plan's step), in [-1, 1]: mean |a| over the coordinates, and the fraction at |a| >= "
        f"{AT_BOUND}; latent on its box: the fraction of the latent coordinates the run acted "
        "with (noise included, clamped to the box) on the bound of the box its actor acts in; "
        "dataset: mean |a| and the mean per-step L2 norm of the raw actions the embedding was "
        "learnt from (the yardstick of the geometry's action norm, the same norm decoded); "
        "decoder at box corners: the same two figures of the decoder there (not a bound "
        "on what it gives inside the box). Mean over the runs [min, max]."
    )
    return caption + "\n" + spread_tables(rows, FIGURES, HEADINGS, "runs")
