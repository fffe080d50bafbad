"""Train, cache and reload the SA-DynE embedding from pixels and its action decoder (SPEC §6).

The pipeline: random-behaviour pixel windows (:mod:`dyne_torchrl.data.pixel_windows`) -> state
encoder e_s, action encoder e_a and frame predictor under
:class:`~dyne_torchrl.objectives.state_action.StateActionDynELoss` (plus the isometric loss on
e_a's mean, eq. 8, when configured) -> action decoder d_a against the frozen e_a, trained by the
decoder stage the state embedding uses (:func:`~dyne_torchrl.embedding.stages.train_decoder`) on
the dataset's action sequences (eq. 3, plus eq. 10 when configured).

Each stage is an artifact of :mod:`dyne_torchrl.cache` keyed by the settings that determine
it. After every epoch a PNG of reconstructions is written (one row per fixed window: the input
stack, the target frames at t+k, the predicted frames), by default into the artifact's
``renders/`` folder, so a person can watch training and keep the record with the model.
"""

from __future__ import annotations

import functools
import hashlib
import io
import logging
import os
import time
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

from dyne_torchrl.cache import ArtifactError, artifact_path, build_or_load
from dyne_torchrl.checkpoint import atomic_save, restore_rng, rng_state
from dyne_torchrl.data.pixel_windows import PixelWindowDataset
from dyne_torchrl.data.windows import WindowDataset
from dyne_torchrl.embedding import stages
from dyne_torchrl.embedding.artifact import load_state, read_metrics, save_stage
from dyne_torchrl.embedding.config import ACTION_BOUND, PixelEmbeddingSettings
from dyne_torchrl.embedding.diagnostics import decoder_geometry, encoder_geometry
from dyne_torchrl.embedding.fit import Stage, WindowBatches, fit, forked_rng
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.state_action import StateActionDynE
from dyne_torchrl.objectives.state_action import StateActionDynELoss, sawtooth_kl_schedule

logger = logging.getLogger(__name__)


def reconstruction_grid(batch: TensorDict, logits: torch.Tensor) -> torch.Tensor:
    """An image ``(B * H, (frame_stack + 2 * P) * W, 3)`` uint8 of B windows, one per row.

    Each row: the input stack (oldest frame first), the P target frames (the end of the stack
    at t+k), the P predicted frames (``sigmoid`` of ``logits``).
    """
    channels = logits.shape[-3]
    inputs = batch["pixels"]
    targets = batch["target_pixels"][..., -channels:, :, :]
    predicted = (logits.sigmoid() * 255).round().to(torch.uint8)
    row = torch.cat([t.cpu().unflatten(-3, (-1, 3)) for t in (inputs, targets, predicted)], 1)
    count, frames, _, height, width = row.shape
    return row.permute(0, 3, 1, 4, 2).reshape(count * height, frames * width, 3)


def save_reconstructions(file: Path, batch: TensorDict, logits: torch.Tensor) -> None:
    """Writes :func:`reconstruction_grid` as a PNG."""
    from PIL import Image  # pillow: only needed once a pixel embedding is trained

    file.parent.mkdir(parents=True, exist_ok=True)
    Image.fromarray(reconstruction_grid(batch, logits).numpy()).save(file)


def make_model(config: PixelEmbeddingSettings, action_dim: int) -> StateActionDynE:
    """SA-DynE's networks (e_s, e_a, frame predictor) for ``config``, untrained."""
    return StateActionDynE(
        action_dim,
        config.k,
        config.frame_stack,
        config.image_size,
        config.state_embed_dim,
        hidden=config.hidden,
        layers=config.layers,
        predicted_frames=config.predicted_frames,
    )


def save_progress(file: Path, model, optimizer, history: list[dict[str, float]]) -> None:
    """SA-DynE's training after an epoch (networks, optimizer, RNG, epoch history), atomically.

    The file holds the serialized state (as raw bytes, a uint8 tensor) and its SHA-256, so that
    one write carries both and a resume verifies the bytes before it reads them
    (:func:`load_progress`).
    """
    state = {"model": model.state_dict(), "optimizer": optimizer.state_dict()}
    buffer = io.BytesIO()
    torch.save({**state, "history": history, **rng_state()}, buffer)
    payload = torch.frombuffer(buffer.getbuffer(), dtype=torch.uint8)
    atomic_save({"sha256": hashlib.sha256(payload.numpy()).hexdigest(), "state": payload}, file)


def load_progress(file: Path, model, optimizer) -> list[dict[str, float]]:
    """Restore :func:`save_progress`'s training into ``model`` and ``optimizer``; the history."""
    fix = f"Delete it to train from the first epoch: rm '{file}'"
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
    except Exception as err:
        raise ArtifactError(
            f"The SA-DynE training progress {file} is unreadable ({err!r}). {fix}"
        ) from err
    if "sha256" in state:
        payload = state["state"].numpy()
        if hashlib.sha256(payload).hexdigest() != state["sha256"]:
            raise ArtifactError(
                f"The SA-DynE training progress {file} is corrupt: its bytes do not match the "
                f"SHA-256 recorded when it was saved. {fix}"
            )
        state = torch.load(io.BytesIO(payload), map_location="cpu", weights_only=True)
    else:  # saved before progress files carried their checksum
        logger.warning("%s predates checksums: it cannot be verified", file)
    try:
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
    except Exception as err:
        raise ArtifactError(
            f"The SA-DynE training progress {file} does not fit these settings ({err!r}). {fix}"
        ) from err
    restore_rng(state)
    return list(state["history"])


def train_state_action_dyne(
    config: PixelEmbeddingSettings,
    data: PixelWindowDataset,
    device: torch.device,
    render_dir: Path | None = None,
    progress_file: Path | None = None,
) -> tuple[StateActionDynE, list[dict[str, float]]]:
    """Trains SA-DynE on ``data``; returns the model and one dict of epoch means per epoch.

    Each epoch's dict holds the mean of every loss entry, ``kl_scale``, ``epoch`` and
    ``windows_per_second`` (training steps only, sampling included, rendering excluded).
    With ``render_dir``, ``recon_epoch<N>.png`` is written there after every epoch, from the
    same ``render_windows`` windows, in eval mode with ``z = mu``.

    With ``progress_file``, the model, optimizer, random state and history are saved there
    (atomically) after every epoch, and a training that finds the file continues after its
    last epoch: the reference's 200 epochs take hours on a CPU. A resumed run keeps the
    schedule (epochs, KL sawtooth) but draws other batches than an uninterrupted one.
    """
    torch.manual_seed(config.seed)
    model = make_model(config, data.action_dim).to(device)
    loss = StateActionDynELoss(model, state_kl=config.state_kl, action_kl=config.action_kl)
    encoder_mean = model.action_encoder.mean_map()
    losses = [loss, *stages.isometric_losses(config, "encoder", encoder_mean, ACTION_BOUND)]
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, amsgrad=True)
    history: list[dict[str, float]] = []
    if progress_file is not None and progress_file.exists():
        history = load_progress(progress_file, model, optimizer)
        logger.info("SA-DynE resumes after epoch %d from %s", len(history), progress_file)
    first_epoch = len(history) + 1
    # Batches of window indices, without replacement (the state pipeline's sampler); the
    # frame stacks are gathered from the stored frames on the CPU, then moved as uint8.
    indices = TensorDict({"window": torch.arange(len(data))}, batch_size=[len(data)])
    sampler = WindowBatches(
        indices, config.batch_size, config.seed + first_epoch - 1, torch.device("cpu")
    )
    render_batch = data[
        torch.linspace(0, len(data) - 1, min(config.render_windows, len(data))).long()
    ].to(device)

    steps = config.windows_per_epoch // config.batch_size

    def sample() -> TensorDict:
        return data[sampler.sample()["window"]].to(device, non_blocking=True)

    kl_scale = {}  # the epoch's value, as before_epoch set it

    def before_epoch(epoch: int) -> None:
        kl_scale[epoch] = sawtooth_kl_schedule(epoch, config.kl_period, config.kl_constant_after)
        loss.kl_scale = kl_scale[epoch]
        model.train()  # the renders of the previous epoch ran in eval mode

    def after_epoch(epoch: int, means: dict[str, float], seconds: float) -> None:
        rate = steps * config.batch_size / seconds
        means.update(epoch=epoch, kl_scale=kl_scale.pop(epoch), windows_per_second=rate)
        history.append(means)
        if render_dir is not None:
            model.eval()
            with torch.no_grad():
                predicted = model.predict_from_means(render_batch.copy())
            file = render_dir / f"recon_epoch{epoch:04d}.png"
            save_reconstructions(file, render_batch, predicted["predicted_frame_logits"])
        if progress_file is not None:
            save_progress(progress_file, model, optimizer, history)

    stage = Stage(losses, optimizer, sample, before_epoch, after_epoch)
    shown = ("loss_reconstruction", "windows_per_second")
    fit(
        stage,
        config.encoder_epochs,
        steps,
        "SA-DynE",
        first_epoch=first_epoch,
        shown=shown,
        steps_setting=stages.ENCODER_STEPS,
    )
    model.eval()
    return model, history


@dataclass
class TrainedPixelEmbedding:
    """A trained (or reloaded) SA-DynE embedding, frozen and in eval mode.

    Attributes:
        model: e_s, e_a and the frame predictor (``model.state_encoder`` feeds
            :class:`~dyne_torchrl.envs.state_encoder.StateEncoderTransform`).
        decoder: d_a for e_a, with its latent statistics.
        config: the settings it was made with.
        model_dir, decoder_dir: the cache directories of the two stages (``model_dir /
            "renders"`` holds the reconstruction PNGs unless another folder was given).
        metrics: ``"model"``: the per-epoch history and the training ``seconds``;
            ``"decoder"``: the decoder's last-epoch means and ``seconds``.
        geometry: ``"encoder"`` (e_a's mean) and ``"decoder"`` (d_a), as the state embedding
            records them (:mod:`dyne_torchrl.embedding.diagnostics`), the decoder's without a
            ``nu_d = 0`` comparison (that would train a second pixel decoder).
    """

    model: StateActionDynE
    decoder: ActionDecoder
    config: PixelEmbeddingSettings
    model_dir: Path
    decoder_dir: Path
    metrics: dict[str, Any]
    geometry: dict[str, dict[str, float]] = field(default_factory=dict)


def train_or_load_pixel_embedding(
    config: PixelEmbeddingSettings,
    cache_dir: str | os.PathLike,
    device: str | torch.device = "cpu",
    render_dir: str | os.PathLike | None = None,
) -> TrainedPixelEmbedding:
    """The SA-DynE embedding of ``config``: read from ``cache_dir``, else trained and stored.

    Args:
        config: the settings.
        cache_dir: the artifact cache (dataset, model, decoder).
        device: where to train and return the networks.
        render_dir: where the per-epoch reconstruction PNGs go; by default the model
            artifact's ``renders/`` (written in its temporary build folder, logged at the start,
            and moved with the model once training completes).
    """
    device = torch.device(device)
    data = functools.cache(lambda: config.dataset(cache_dir))  # only when a stage trains

    def build_model(path: Path) -> dict[str, Any]:
        windows = data()
        renders = path / "renders" if render_dir is None else Path(render_dir)
        logger.info("SA-DynE reconstructions are written to %s", renders)
        start = time.perf_counter()
        with forked_rng(device):
            model, history = train_state_action_dyne(
                config, windows, device, renders, progress_file
            )
        metrics = {"history": history, "seconds": time.perf_counter() - start}
        save_stage(path, config, metrics, model=model)
        return {"action_dim": windows.action_dim}

    def load_model(path: Path, manifest: dict[str, Any]):
        model = make_model(config, manifest["info"]["action_dim"]).to(device)
        load_state(model, path / "model.pt", device)
        return model.eval(), read_metrics(path), path

    # Per-epoch progress beside the artifact, so that a killed training resumes.
    model_path = artifact_path(cache_dir, "sa_dyne", config.model_key())
    progress_file = model_path.with_name(model_path.name + ".progress.pt")
    model, model_metrics, model_dir = build_or_load(
        cache_dir, "sa_dyne", config.model_key(), build_model, load_model
    )
    # The artifact is complete: its progress file (and a write a kill interrupted) can go.
    progress_file.unlink(missing_ok=True)
    progress_file.with_name(f".{progress_file.name}.tmp").unlink(missing_ok=True)
    encoder = model.action_encoder

    def measure(decoder: ActionDecoder) -> dict[str, dict[str, float]]:
        actions = data().action_windows()["action_sequence"].to(device)
        return {
            "encoder": encoder_geometry(encoder.mean_map(), actions, ACTION_BOUND),
            # In the metric its regularizer used (raw z when iso also targets e_a), as DynE's.
            "decoder": decoder_geometry(
                decoder,
                encoder.mean_map(),
                actions,
                metric_in=stages.decoder_metric(config, decoder),
            ),
        }

    def decoder_windows() -> WindowDataset:
        # d_a only sees action sequences: the pixels are never read.
        return WindowDataset(data().action_windows(), TensorDict())

    decoder, decoder_metrics, decoder_dir, geometry = stages.cached_decoder(
        cache_dir, "sa_dyne_decoder", config, encoder, decoder_windows, measure, device
    )
    model.requires_grad_(False)
    metrics = {"model": model_metrics, "decoder": decoder_metrics}
    return TrainedPixelEmbedding(model, decoder, config, model_dir, decoder_dir, metrics, geometry)
