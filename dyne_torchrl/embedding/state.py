"""Train, cache and reload the DynE action embedding from states (SPEC §2-3).

The pipeline (ARCHITECTURE, data flow 1): random-behaviour windows
(:mod:`dyne_torchrl.data.windows`) -> the encoder stage -> latent statistics -> the decoder stage
(:mod:`dyne_torchrl.embedding.stages`). Each stage is an artifact of :mod:`dyne_torchrl.cache`
keyed by the settings that determine it
(:class:`~dyne_torchrl.embedding.config.StateEmbeddingSettings`), so the RL script can call
:func:`train_or_load_embedding` and get the same embedding whether it was just trained or read
back.
"""

from __future__ import annotations

import functools
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch

from dyne_torchrl.cache import build_or_load
from dyne_torchrl.embedding import stages
from dyne_torchrl.embedding.artifact import (
    load_state,
    read_geometry,
    read_metrics,
    save_stage,
    write_geometry,
)
from dyne_torchrl.embedding.config import ACTION_BOUND, StateEmbeddingSettings
from dyne_torchrl.embedding.diagnostics import decoder_geometry, encoder_geometry
from dyne_torchrl.embedding.fit import forked_rng
from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder, DynamicsPredictor


@dataclass
class TrainedEmbedding:
    """A trained (or reloaded) embedding.

    Attributes:
        encoder: e_a (frozen after the decoder was trained against it).
        predictor: f.
        decoder: d_a, with its latent statistics (``max_embedding`` bounds the policy's box).
        config: the settings it was made with.
        encoder_dir, decoder_dir: the cache directories of the two stages.
        metrics: per stage, the last-epoch means of every loss entry and the training's
            wall-clock ``seconds`` (data generation excluded).
        geometry: per stage, the map's geometry (:mod:`dyne_torchrl.embedding.diagnostics`;
            the decoder's against the ``nu_d = 0`` decoder of the same encoder).
    """

    encoder: ActionEncoder
    predictor: DynamicsPredictor
    decoder: ActionDecoder
    config: StateEmbeddingSettings
    encoder_dir: Path
    decoder_dir: Path
    metrics: dict[str, dict[str, float]]
    geometry: dict[str, dict[str, float]] = field(default_factory=dict)


def train_or_load_embedding(
    config: StateEmbeddingSettings, cache_dir: str | os.PathLike, device: str | torch.device = "cpu"
) -> TrainedEmbedding:
    """The embedding of ``config``: read from ``cache_dir`` if it was made before, else trained.

    The dataset is generated (or read from the cache) only when a stage must be trained. A
    cached stage whose files differ from the checksums recorded when it was built (checked
    before it is loaded), or whose manifest does not match ``config``, raises
    :class:`~dyne_torchrl.cache.ArtifactError` rather than being silently used or replaced.
    """
    device = torch.device(device)
    data = functools.cache(lambda: config.dataset(cache_dir))  # only when a stage trains

    def build_encoder(path: Path) -> dict[str, Any]:
        windows = data()
        start = time.perf_counter()
        with forked_rng(device):  # the geometry draws too: the caller's stream stays the same
            encoder, predictor, metrics = stages.train_encoder(config, windows, device)
            metrics["seconds"] = time.perf_counter() - start
            save_stage(path, config, metrics, encoder=encoder, predictor=predictor)
            write_geometry(path, measure_encoder(encoder))
        return {
            "action_dim": encoder.action_dim,
            "embed_dim": encoder.embed_dim,
            "state_dim": predictor.state_dim,
        }

    def load_encoder(path: Path, manifest: dict[str, Any]):
        info, width, layers = manifest["info"], config.hidden, config.layers
        encoder = ActionEncoder(
            info["action_dim"], config.k, info["embed_dim"], hidden=width, layers=layers
        ).to(device)
        predictor = DynamicsPredictor(
            info["state_dim"], info["embed_dim"], hidden=width, layers=layers
        ).to(device)
        load_state(encoder, path / "encoder.pt", device)
        load_state(predictor, path / "predictor.pt", device)
        return encoder, predictor, read_metrics(path), path

    def measure_encoder(encoder: ActionEncoder) -> dict[str, float]:
        return encoder_geometry(
            encoder.mean_map(), data().windows["action_sequence"].to(device), ACTION_BOUND
        )

    encoder, predictor, encoder_metrics, encoder_dir = build_or_load(
        cache_dir, "encoder", config.encoder_key(), build_encoder, load_encoder
    )
    encoder_geom = read_geometry(encoder_dir, lambda: measure_encoder(encoder))

    def measure_decoder(decoder: ActionDecoder) -> dict[str, float]:
        # The nu_d = 0 decoder of the same encoder, trained (once, cached) if need be.
        plain = config.without_decoder_iso()
        reference = None
        if plain is not config:
            reference = train_or_load_embedding(plain, cache_dir, device).decoder
        return decoder_geometry(
            decoder,
            encoder.mean_map(),
            data().windows["action_sequence"].to(device),
            reference=reference,
            metric_in=stages.decoder_metric(config, decoder),
        )

    decoder, decoder_metrics, decoder_dir, decoder_geom = stages.cached_decoder(
        cache_dir, "decoder", config, encoder, data, measure_decoder, device
    )
    # The decoder was trained against a frozen encoder; keep the returned one frozen too.
    encoder.requires_grad_(False)
    metrics = {"encoder": encoder_metrics, "decoder": decoder_metrics}
    geometry = {"encoder": encoder_geom, "decoder": decoder_geom}
    return TrainedEmbedding(
        encoder, predictor, decoder, config, encoder_dir, decoder_dir, metrics, geometry
    )
