"""What an embedding artifact holds, and the decoder artifact both embeddings share.

An artifact holds the networks' ``<name>.pt`` state dicts, ``config.yaml`` (the settings),
``metrics.json`` (training figures) and ``geometry.json`` (:mod:`dyne_torchrl.embedding.geometry`).
The artifact itself (its key, manifest, checksums and atomic publication) is
:mod:`dyne_torchrl.artifacts`'. :func:`cached_decoder` is the decoder stage (eq. 3, 10) as an
artifact: DynE's and SA-DynE's decoders differ only in the encoder and windows they get.
"""

from __future__ import annotations

import json
import os
import time
from collections.abc import Callable, Mapping
from dataclasses import asdict
from pathlib import Path
from typing import Any

import torch
from omegaconf import OmegaConf

from dyne_torchrl.artifacts import build_or_load
from dyne_torchrl.data.windows import WindowDataset
from dyne_torchrl.embedding import stages
from dyne_torchrl.embedding.config import ActionEmbeddingSettings
from dyne_torchrl.embedding.fit import forked_rng
from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder

#: The file of an encoder or decoder artifact that holds its geometry.
GEOMETRY = "geometry.json"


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


def cached_decoder(
    cache_dir: str | os.PathLike,
    kind: str,
    config: ActionEmbeddingSettings,
    encoder: ActionEncoder,
    windows: Callable[[], WindowDataset],
    measure: Callable[[ActionDecoder], dict[str, Any]],
    device: torch.device,
) -> tuple[ActionDecoder, dict[str, Any], Path, dict[str, Any]]:
    """d_a for the frozen ``encoder``: the artifact ``kind`` keyed by ``config.decoder_key()``,
    read back or trained on ``windows()`` (called only then) and stored with ``measure``'s
    geometry. Returns the decoder, its metrics, its directory and its geometry."""

    def build(path: Path) -> dict[str, Any]:
        data = windows()
        start = time.perf_counter()
        with forked_rng(device):  # the geometry draws too: the caller's stream stays the same
            decoder, metrics = stages.train_decoder(config, encoder, data, device)
            metrics["seconds"] = time.perf_counter() - start
            save_stage(path, config, metrics, decoder=decoder)
            write_geometry(path, measure(decoder))
        return {"action_dim": decoder.action_dim, "embed_dim": decoder.embed_dim}

    def load(path: Path, manifest: dict[str, Any]):
        return load_decoder_artifact(path, manifest, config, device)

    decoder, metrics, path = build_or_load(cache_dir, kind, config.decoder_key(), build, load)
    return decoder, metrics, path, read_geometry(path, lambda: measure(decoder))
