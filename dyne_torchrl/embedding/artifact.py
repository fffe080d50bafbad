"""What an embedding artifact holds: how its networks, settings, metrics and geometry are stored.

An artifact holds the networks' ``<name>.pt`` state dicts, ``config.yaml`` (the settings),
``metrics.json`` (training figures) and ``geometry.json``
(:mod:`dyne_torchrl.embedding.diagnostics`); a decoder artifact also ``latent_quantiles.pt``, the
quantile table of its whitened data latents (:mod:`dyne_torchrl.modules.latent_box`). The
artifact itself (its key, manifest, checksums and atomic publication) is
:mod:`dyne_torchrl.cache`'s; the stage that trains the shared decoder artifact is
:func:`dyne_torchrl.embedding.stages.cached_decoder`.
"""

from __future__ import annotations

import json
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from dyne_torchrl.embedding.config import ActionEmbeddingSettings
from dyne_torchrl.modules.action_embedding import ActionDecoder

#: The file of an encoder or decoder artifact that holds its geometry.
GEOMETRY = "geometry.json"

#: The file of a decoder artifact that holds the quantile table of its latents: apart from
#: ``decoder.pt``, whose state dict keeps the layout of the artifacts made before it existed.
LATENT_QUANTILES = "latent_quantiles.pt"


def save_stage(
    path: Path, config: ActionEmbeddingSettings, metrics: Mapping[str, Any], **modules
) -> None:
    """Write ``modules`` (``<name>.pt``), the settings and the metrics into ``path``."""
    for name, module in modules.items():
        torch.save(module.state_dict(), path / f"{name}.pt")
    OmegaConf.save(OmegaConf.create(asdict(config)), path / "config.yaml")
    (path / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))


def write_geometry(path: Path, geometry: Mapping[str, Any]) -> None:
    (path / GEOMETRY).write_text(json.dumps(geometry, indent=2, sort_keys=True))


def read_geometry(path: Path, measure: Callable[[], dict[str, float]]) -> dict[str, float]:
    """The geometry an artifact recorded, or ``measure()`` for one made before artifacts did
    (measured again at each load: a finished artifact is never rewritten)."""
    file = path / GEOMETRY
    return json.loads(file.read_text()) if file.exists() else measure()


def write_latent_quantiles(path: Path, decoder: ActionDecoder) -> None:
    torch.save(decoder.latent_quantiles.cpu(), path / LATENT_QUANTILES)


def read_latent_quantiles(
    path: Path, compute: Callable[[], torch.Tensor], device: torch.device
) -> torch.Tensor:
    """The latent quantile table a decoder artifact stored, or ``compute()`` for one made
    before artifacts did (computed again at each load, from the stored encoder and the cached
    windows: a finished artifact is never rewritten)."""
    file = path / LATENT_QUANTILES
    if not file.exists():
        return compute()
    return torch.load(file, map_location=device, weights_only=True)


def read_metrics(path: Path) -> dict[str, Any]:
    return json.loads((path / "metrics.json").read_text())


def load_state(module: torch.nn.Module, file: Path, device: torch.device) -> None:
    module.load_state_dict(torch.load(file, map_location=device, weights_only=True))


def load_decoder_artifact(
    path: Path, manifest: dict[str, Any], config: ActionEmbeddingSettings, device: torch.device
) -> tuple[ActionDecoder, dict[str, Any], Path]:
    """A decoder artifact's d_a (``decoder.pt``), its metrics and its directory."""
    info = manifest["info"]
    decoder = ActionDecoder(
        info["action_dim"],
        config.k,
        info["embed_dim"],
        hidden=config.hidden,
        layers=config.dec_layers,
    ).to(device)
    load_state(decoder, path / "decoder.pt", device)
    return decoder, read_metrics(path), path
