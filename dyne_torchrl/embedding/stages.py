"""The stages of the state embedding (DynE, SPEC §2-3) and the decoder stage both embeddings use
(trained, or read back from the cache: :func:`cached_decoder`).

- encoder: e_a and the dynamics predictor f under :class:`~dyne_torchrl.objectives.dyne.DynELoss`
  (eq. 1-2), plus the isometric loss on the encoder mean (eq. 8) when configured;
- decoder: d_a under :class:`~dyne_torchrl.objectives.decoder.DecoderLoss` (eq. 3) against the
  frozen e_a, on latents of the encoder's whitened marginal, plus the isometric loss on the
  decoder (eq. 10) when configured. SA-DynE (``embedding.pixels``) trains its d_a with it too.
"""

from __future__ import annotations

import os
import time
from collections.abc import Callable
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torchrl.objectives import LossModule

from dyne_torchrl.cache import build_or_load
from dyne_torchrl.data.windows import WindowDataset
from dyne_torchrl.embedding.artifact import (
    load_decoder_artifact,
    read_geometry,
    read_latent_quantiles,
    save_stage,
    write_geometry,
    write_latent_quantiles,
)
from dyne_torchrl.embedding.config import (
    ACTION_BOUND,
    ActionEmbeddingSettings,
    StateEmbeddingSettings,
)
from dyne_torchrl.embedding.fit import Stage, WindowBatches, fit, forked_rng
from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder, DynamicsPredictor
from dyne_torchrl.modules.latent_box import latent_quantiles
from dyne_torchrl.objectives.decoder import DecoderLoss
from dyne_torchrl.objectives.dyne import DynELoss
from dyne_torchrl.objectives.isometric import IsometricLoss

#: The fix for an encoder stage without a step an epoch (``windows_per_epoch // batch_size``).
ENCODER_STEPS = "embedding.windows_per_epoch >= embedding.batch_size"


def isometric_losses(
    config: ActionEmbeddingSettings,
    target: str,
    map_module: TensorDictModuleBase,
    bound: float | torch.Tensor,
    write_output: bool = False,
) -> list[LossModule]:
    """The isometric loss on ``map_module`` if ``config.iso`` regularizes ``target``, else none.

    Args:
        config: the embedding settings.
        target: ``"encoder"`` (eq. 8, ``nu_e``) or ``"decoder"`` (eq. 10, ``nu_d``).
        map_module: the encoder mean map or the decoder (one in_key, one out_key).
        bound: half-width of the input box, used by ``sampling="box"``.
        write_output: let the loss write ``map_module``'s output into the batch (for a loss
            computed after it to reuse); only honoured with ``sampling="data"``.
    """
    iso = config.iso_for(target)
    if iso is None:
        return []
    metric_in = decoder_metric(config, map_module) if target == "decoder" else None
    write_output = write_output and iso.sampling == "data"
    loss = IsometricLoss.from_settings(
        map_module, iso, target, metric_in=metric_in, bound=bound, write_output=write_output
    )
    return [loss]


def decoder_metric(config: ActionEmbeddingSettings, decoder: ActionDecoder) -> torch.Tensor | None:
    """``G`` on the decoder's input ``w`` for ``iso.latent_metric`` (see
    :data:`~dyne_torchrl.objectives.iso_settings.LATENT_METRICS`): :func:`latent_metric_matrix`
    of the resolved setting."""
    return latent_metric_matrix(config.latent_metric(), decoder)


def latent_metric_matrix(latent_metric: str, decoder: ActionDecoder) -> torch.Tensor | None:
    """``G`` on the decoder's input ``w`` for a resolved latent metric: None (identity) when
    ``"whitened"``, ``diag(s^2)`` (the raw latent's metric pulled back to ``w``) when ``"raw"``."""
    if latent_metric == "whitened":
        return None
    return torch.diag(decoder.latent_std.square())


def encoder_stage(
    config: StateEmbeddingSettings, data: WindowDataset, device: torch.device
) -> tuple[ActionEncoder, DynamicsPredictor, Stage]:
    """e_a and f, untrained, with eq. 1-2 (and eq. 8 when iso targets the encoder)."""
    encoder = ActionEncoder(
        data.action_dim, config.k, config.embed_dim, hidden=config.hidden, layers=config.layers
    ).to(device)
    predictor = DynamicsPredictor(
        data.state_dim, encoder.embed_dim, hidden=config.hidden, layers=config.layers
    ).to(device)
    losses = [
        DynELoss(encoder, predictor, alpha=config.alpha),
        *isometric_losses(config, "encoder", encoder.mean_map(), ACTION_BOUND),
    ]
    optimizer = torch.optim.Adam(
        [*encoder.parameters(), *predictor.parameters()], lr=config.lr, amsgrad=True
    )
    sampler = WindowBatches(data.windows, config.batch_size, config.seed, device)
    return encoder, predictor, Stage(losses, optimizer, sampler.sample)


def train_encoder(
    config: StateEmbeddingSettings, data: WindowDataset, device: torch.device
) -> tuple[ActionEncoder, DynamicsPredictor, dict[str, float]]:
    """Trains e_a and f with eq. 1-2 (and eq. 8 when iso targets the encoder)."""
    torch.manual_seed(config.seed)
    encoder, predictor, stage = encoder_stage(config, data, device)
    steps = config.windows_per_epoch // config.batch_size
    metrics = fit(stage, config.encoder_epochs, steps, "encoder", steps_setting=ENCODER_STEPS)
    return encoder, predictor, metrics


@torch.no_grad()
def latent_statistics(
    encoder_mean: TensorDictModule, sample: Callable[[], TensorDict], batches: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mean and std per latent dimension of the encoder's marginal, ``max |w|`` and the quantile
    table of ``w``.

    ``w = (mu - mean) / std`` over ``batches`` data batches; the max over all dimensions bounds
    the high-level action box of ``agent.latent_box=max``, the quantiles of each dimension
    (:func:`~dyne_torchrl.modules.latent_box.latent_quantiles`, the same sample) that of
    ``agent.latent_box=quantile``.
    """
    key = encoder_mean.out_keys[0]
    latents = torch.cat([encoder_mean(sample()).get(key) for _ in range(batches)])
    mean, std = latents.mean(0), latents.std(0)
    whitened = (latents - mean) / std
    return mean, std, whitened.abs().max(), latent_quantiles(whitened)


def statistics_batches(
    config: ActionEmbeddingSettings, data: WindowDataset, device: torch.device
) -> WindowBatches:
    """The batches the decoder stage starts from: its latent statistics' sample, then (unless
    ``decoder_seed`` redraws them) its training batches."""
    return WindowBatches(data.windows, config.batch_size, config.seed, device)


def decoder_stage(
    config: ActionEmbeddingSettings,
    encoder: ActionEncoder,
    data: WindowDataset,
    device: torch.device,
) -> tuple[ActionDecoder, Stage]:
    """d_a, untrained but with its latent statistics, with eq. 3 (and eq. 10 when iso targets
    the decoder) against the frozen e_a."""
    encoder_mean = encoder.mean_map()
    sampler = statistics_batches(config, data, device)
    decoder = ActionDecoder(
        encoder.action_dim,
        config.k,
        encoder.embed_dim,
        hidden=config.hidden,
        layers=config.dec_layers,
    ).to(device)
    decoder.set_latent_stats(*latent_statistics(encoder_mean, sampler.sample, config.stats_batches))
    if config.decoder_seed is not None:  # a redraw: its own batches, the seed's statistics
        sampler = WindowBatches(data.windows, config.batch_size, config.decoder_draw_seed(), device)
    # The isometric loss runs first: its Jacobian pass computes d_a(w) anyway, and the
    # reconstruction reuses it (the batch holds only latents, so nothing is overwritten).
    iso_losses = isometric_losses(
        config, "decoder", decoder, decoder.max_embedding, write_output=True
    )
    reuse = any(loss.write_output for loss in iso_losses)
    losses = [
        *iso_losses,
        DecoderLoss(decoder, encoder_mean, eta=config.eta, norm=config.norm, reuse_decoded=reuse),
    ]
    latent_key = decoder.in_keys[0]

    @torch.no_grad()
    def sample_latents() -> TensorDict:
        # The reference samples w from the encoder's whitened marginal, not from N(0, I).
        latent = decoder.whiten(encoder_mean(sampler.sample()).get(encoder_mean.out_keys[0]))
        return TensorDict({latent_key: latent}, batch_size=latent.shape[:1])

    optimizer = torch.optim.Adam(decoder.parameters(), lr=config.lr)
    return decoder, Stage(losses, optimizer, sample_latents)


def train_decoder(
    config: ActionEmbeddingSettings,
    encoder: ActionEncoder,
    data: WindowDataset,
    device: torch.device,
) -> tuple[ActionDecoder, dict[str, float]]:
    """Trains d_a with eq. 3 (and eq. 10 when iso targets the decoder); e_a is frozen."""
    torch.manual_seed(config.decoder_draw_seed())
    decoder, stage = decoder_stage(config, encoder, data, device)
    steps, fix = config.decoder_steps_per_epoch, "embedding.decoder_steps_per_epoch >= 1"
    metrics = fit(stage, config.decoder_epochs, steps, "decoder", steps_setting=fix)
    return decoder, metrics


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
    read back or trained on ``windows()`` (called only then, or for an artifact made before the
    latent quantiles were stored: :func:`~dyne_torchrl.embedding.artifact.read_latent_quantiles`)
    and stored with ``measure``'s geometry. Returns the decoder, its metrics, its directory and
    its geometry."""

    def build(path: Path) -> dict[str, Any]:
        data = windows()
        start = time.perf_counter()
        with forked_rng(device):  # the geometry draws too: the caller's stream stays the same
            decoder, metrics = train_decoder(config, encoder, data, device)
            metrics["seconds"] = time.perf_counter() - start
            save_stage(path, config, metrics, decoder=decoder)
            write_latent_quantiles(path, decoder)
            write_geometry(path, measure(decoder))
        return {"action_dim": decoder.action_dim, "embed_dim": decoder.embed_dim}

    def quantiles() -> torch.Tensor:
        # The decoder stage's own sample (same batches, same encoder): its table, bit for bit
        # on the device it was trained on.
        sample = statistics_batches(config, windows(), device).sample
        return latent_statistics(encoder.mean_map(), sample, config.stats_batches)[3]

    def load(path: Path, manifest: dict[str, Any]):
        decoder, metrics, path = load_decoder_artifact(path, manifest, config, device)
        decoder.latent_quantiles.copy_(read_latent_quantiles(path, quantiles, device))
        return decoder, metrics, path

    decoder, metrics, path = build_or_load(cache_dir, kind, config.decoder_key(), build, load)
    return decoder, metrics, path, read_geometry(path, lambda: measure(decoder))
