"""Train, cache and reload the SA-DynE embedding from pixels and its action decoder (SPEC §6).

The pipeline: random-behaviour pixel windows (:mod:`dyne_torchrl.data.pixel_windows`) -> state
encoder e_s, action encoder e_a and frame predictor under
:class:`~dyne_torchrl.objectives.state_action.StateActionDynELoss` (plus the isometric loss on
e_a's mean, eq. 8, when configured) -> action decoder d_a against the frozen e_a, trained by the
state-based pipeline's :func:`~dyne_torchrl.embedding_training.train_decoder` on the dataset's
action sequences (eq. 3, plus eq. 10 when configured).

Each stage is an artifact of :mod:`dyne_torchrl.artifacts` keyed by the settings that determine
it. After every epoch a PNG of reconstructions is written (one row per fixed window: the input
stack, the target frames at t+k, the predicted frames), by default into the artifact's
``renders/`` folder, so a person can watch training and keep the record with the model.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import time
from collections.abc import Mapping
from dataclasses import asdict, dataclass, field
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from dyne_torchrl.artifacts import ArtifactError, artifact_path, build_or_load
from dyne_torchrl.data.pixel_windows import (
    PixelWindowDataset,
    make_pixel_window_dataset,
    pixel_window_dataset_key,
)
from dyne_torchrl.data.windows import WindowDataset
from dyne_torchrl.embedding_geometry import decoder_geometry, encoder_geometry
from dyne_torchrl.embedding_training import (
    ACTION_BOUND,
    DECODER_SETTINGS,
    GEOMETRY,
    EmbeddingConfig,
    WindowBatches,
    fit_step,
    forked_rng,
    hydra_settings,
    isometric_losses,
    load_decoder_artifact,
    read_geometry,
    train_decoder,
)
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.state_action import StateActionDynE
from dyne_torchrl.objectives.state_action import StateActionDynELoss, sawtooth_kl_schedule

logger = logging.getLogger(__name__)

#: Bump when training changes in a way that makes old model artifacts stale.
FORMAT_VERSION = 1


@dataclass(frozen=True)
class PixelEmbeddingConfig:
    """Everything that determines a trained SA-DynE embedding; defaults are SPEC §6's.

    Attributes:
        task, seed: the task name and the seed of data, initialization and batch sampling.
        k: actions per window.
        dataset_size, stride, data_envs, episode_steps, warmup_steps: the pixel dataset (see
            :func:`~dyne_torchrl.data.pixel_windows.make_pixel_window_dataset`).
        image_size, frame_stack: the observation (``conf/obs/pixels.yaml``).
        epochs, windows_per_epoch, batch_size: ``windows_per_epoch // batch_size`` steps an
            epoch, as in the reference.
        lr: Adam (amsgrad) learning rate of SA-DynE; the decoder stage uses it too, as the
            reference's pixel script does.
        state_kl, action_kl: KL weights; ``kl_period``, ``kl_constant_after``: their sawtooth.
        state_embed_dim, hidden, layers, predicted_frames: the networks.
        dec_layers, decoder_epochs, decoder_steps_per_epoch, eta, norm, stats_batches: the
            action decoder stage (SPEC §3).
        render_windows: rows of the reconstruction PNGs (not part of any cache key).
        iso: the ``iso`` config group as a dict, or None.
    """

    task: str
    seed: int = 0
    k: int = 4
    dataset_size: int = 100_000
    stride: int | None = None
    data_envs: int = 100
    episode_steps: int = 100
    warmup_steps: int = 0
    image_size: int = 64
    frame_stack: int = 4
    epochs: int = 200
    windows_per_epoch: int = 10_000
    batch_size: int = 128
    lr: float = 3e-4
    state_kl: float = 5e-7
    action_kl: float = 5e-7
    kl_period: int = 100
    kl_constant_after: int = 400
    state_embed_dim: int = 100
    hidden: int = 400
    layers: int = 1
    predicted_frames: int = 2
    dec_layers: int = 1
    decoder_epochs: int = 10
    decoder_steps_per_epoch: int = 1000
    eta: float = 1e-4
    norm: str = "reference"
    stats_batches: int = 1000
    render_windows: int = 8
    iso: Mapping[str, Any] | None = None

    @classmethod
    def from_hydra(cls, cfg: DictConfig) -> PixelEmbeddingConfig:
        """Reads the ``env``, ``obs``, ``embedding`` (``pixels``), ``iso`` groups and ``seed``."""
        return cls(
            image_size=cfg.obs.image_size, frame_stack=cfg.obs.frame_stack, **hydra_settings(cfg)
        )

    def action_config(self) -> EmbeddingConfig:
        """The state pipeline's config for what SA-DynE shares with it: e_a's iso, d_a."""
        return EmbeddingConfig(
            task=self.task,
            seed=self.seed,
            k=self.k,
            dataset_size=self.dataset_size,
            data_envs=self.data_envs,
            episode_steps=self.episode_steps,
            batch_size=self.batch_size,
            lr=self.lr,
            hidden=self.hidden,
            layers=self.layers,
            dec_layers=self.dec_layers,
            decoder_epochs=self.decoder_epochs,
            decoder_steps_per_epoch=self.decoder_steps_per_epoch,
            eta=self.eta,
            norm=self.norm,
            stats_batches=self.stats_batches,
            iso=self.iso,
        )

    @property
    def window_stride(self) -> int:
        return self.k if self.stride is None else self.stride

    def data_key(self) -> dict[str, Any]:
        return pixel_window_dataset_key(
            self.task,
            k=self.k,
            size=self.dataset_size,
            stride=self.window_stride,
            seed=self.seed,
            num_envs=self.data_envs,
            episode_steps=self.episode_steps,
            warmup_steps=self.warmup_steps,
            image_size=self.image_size,
        )

    def model_key(self) -> dict[str, Any]:
        """What determines e_s, e_a and the frame predictor."""
        names = (
            "frame_stack",
            "epochs",
            "windows_per_epoch",
            "batch_size",
            "lr",
            "state_kl",
            "action_kl",
            "kl_period",
            "kl_constant_after",
            "state_embed_dim",
            "hidden",
            "layers",
            "predicted_frames",
        )
        return {
            "format": FORMAT_VERSION,
            "data": self.data_key(),
            "seed": self.seed,
            "model": {name: getattr(self, name) for name in names},
            "iso": self.action_config().iso_key("encoder"),
        }

    def decoder_key(self) -> dict[str, Any]:
        """What determines d_a: the SA-DynE model, the decoder settings, iso on the decoder."""
        return {
            "format": FORMAT_VERSION,
            "model": self.model_key(),
            "decoder": {name: getattr(self, name) for name in DECODER_SETTINGS},
            "iso": self.action_config().iso_key("decoder"),
        }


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


def _make_model(config: PixelEmbeddingConfig, action_dim: int) -> StateActionDynE:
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


def train_state_action_dyne(
    config: PixelEmbeddingConfig,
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
    model = _make_model(config, data.action_dim).to(device)
    loss = StateActionDynELoss(model, state_kl=config.state_kl, action_kl=config.action_kl)
    losses = [
        loss,
        *isometric_losses(
            config.action_config(), "encoder", model.action_encoder.mean_map(), ACTION_BOUND
        ),
    ]
    optimizer = torch.optim.Adam(model.parameters(), lr=config.lr, amsgrad=True)
    history: list[dict[str, float]] = []
    if progress_file is not None and progress_file.exists():
        history = _resume(progress_file, model, optimizer)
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
    if steps < 1:
        raise ValueError("windows_per_epoch must be at least batch_size.")
    with logging_redirect_tqdm():
        progress = tqdm(
            range(first_epoch, config.epochs + 1),
            desc="SA-DynE",
            unit="epoch",
            initial=first_epoch - 1,
            total=config.epochs,
        )
        for epoch in progress:
            kl_scale = sawtooth_kl_schedule(epoch, config.kl_period, config.kl_constant_after)
            loss.kl_scale = kl_scale
            model.train()
            start = time.perf_counter()
            sums = None
            for _ in range(steps):
                batch = data[sampler.sample()["window"]].to(device, non_blocking=True)
                entries = fit_step(losses, optimizer, batch)
                sums = entries.detach() if sums is None else sums + entries.detach()
            means = {key: value.item() / steps for key, value in sums.items()}
            seconds = time.perf_counter() - start
            means.update(
                epoch=epoch,
                kl_scale=kl_scale,
                windows_per_second=steps * config.batch_size / seconds,
            )
            history.append(means)
            progress.set_postfix(
                {key: f"{means[key]:.4g}" for key in ("loss_reconstruction", "windows_per_second")}
            )
            logger.info(
                "SA-DynE epoch %d/%d: %s",
                epoch,
                config.epochs,
                ", ".join(f"{key}={value:.6g}" for key, value in means.items()),
            )
            if render_dir is not None:
                model.eval()
                with torch.no_grad():
                    predicted = model.predict_from_means(render_batch.copy())
                save_reconstructions(
                    render_dir / f"recon_epoch{epoch:04d}.png",
                    render_batch,
                    predicted["predicted_frame_logits"],
                )
            if progress_file is not None:
                _save_progress(progress_file, model, optimizer, history)
    model.eval()
    return model, history


def _save_progress(file: Path, model, optimizer, history: list[dict[str, float]]) -> None:
    state = {
        "model": model.state_dict(),
        "optimizer": optimizer.state_dict(),
        "history": history,
        "rng": torch.get_rng_state(),
        "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
    }
    tmp = file.with_name(file.name + ".tmp")
    torch.save(state, tmp)
    os.replace(tmp, file)  # a kill mid-write leaves the previous epoch's file intact


def _resume(file: Path, model, optimizer) -> list[dict[str, float]]:
    try:
        state = torch.load(file, map_location="cpu", weights_only=True)
        model.load_state_dict(state["model"])
        optimizer.load_state_dict(state["optimizer"])
    except Exception as err:
        raise ArtifactError(
            f"The SA-DynE training progress {file} is unreadable or does not fit these "
            f"settings ({err!r}). Delete it to train from the first epoch: rm '{file}'"
        ) from err
    torch.set_rng_state(state["rng"])
    if state.get("cuda_rng") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all(state["cuda_rng"])
    return list(state["history"])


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
            records them (:mod:`dyne_torchrl.embedding_geometry`), the decoder's without a
            ``nu_d = 0`` comparison (that would train a second pixel decoder).
    """

    model: StateActionDynE
    decoder: ActionDecoder
    config: PixelEmbeddingConfig
    model_dir: Path
    decoder_dir: Path
    metrics: dict[str, Any]
    geometry: dict[str, dict[str, float]] = field(default_factory=dict)


def _save_config(path: Path, config: PixelEmbeddingConfig, metrics: Mapping[str, Any]) -> None:
    OmegaConf.save(OmegaConf.create(asdict(config)), path / "config.yaml")
    (path / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))


def train_or_load_pixel_embedding(
    config: PixelEmbeddingConfig,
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
    data = functools.cache(
        lambda: make_pixel_window_dataset(
            config.task,
            k=config.k,
            size=config.dataset_size,
            stride=config.window_stride,
            seed=config.seed,
            num_envs=config.data_envs,
            episode_steps=config.episode_steps,
            warmup_steps=config.warmup_steps,
            image_size=config.image_size,
            frame_stack=config.frame_stack,
            cache_dir=cache_dir,
        )
    )

    def build_model(path: Path) -> dict[str, Any]:
        windows = data()
        renders = path / "renders" if render_dir is None else Path(render_dir)
        logger.info("SA-DynE reconstructions are written to %s", renders)
        start = time.perf_counter()
        with forked_rng(device):
            model, history = train_state_action_dyne(
                config, windows, device, renders, progress_file
            )
        torch.save(model.state_dict(), path / "model.pt")
        _save_config(path, config, {"history": history, "seconds": time.perf_counter() - start})
        return {"action_dim": windows.action_dim}

    def load_model(path: Path, manifest: dict[str, Any]):
        model = _make_model(config, manifest["info"]["action_dim"]).to(device)
        model.load_state_dict(torch.load(path / "model.pt", map_location=device, weights_only=True))
        return model.eval(), json.loads((path / "metrics.json").read_text()), path

    # Per-epoch progress beside the artifact, so that a killed training resumes.
    model_path = artifact_path(cache_dir, "sa_dyne", config.model_key())
    progress_file = model_path.with_name(model_path.name + ".progress.pt")
    model, model_metrics, model_dir = build_or_load(
        cache_dir, "sa_dyne", config.model_key(), build_model, load_model
    )
    progress_file.unlink(missing_ok=True)  # the artifact is complete
    action_config = config.action_config()
    encoder = model.action_encoder

    def measure(decoder: ActionDecoder) -> dict[str, dict[str, float]]:
        actions = data().action_windows()["action_sequence"].to(device)
        return {
            "encoder": encoder_geometry(encoder.mean_map(), actions, ACTION_BOUND),
            "decoder": decoder_geometry(decoder, encoder.mean_map(), actions),
        }

    def build_decoder(path: Path) -> dict[str, Any]:
        # d_a only sees action sequences: the pixels are never read.
        windows = WindowDataset(data().action_windows(), TensorDict())
        start = time.perf_counter()
        with forked_rng(device):
            decoder, metrics = train_decoder(action_config, encoder, windows, device)
        metrics["seconds"] = time.perf_counter() - start
        torch.save(decoder.state_dict(), path / "decoder.pt")
        _save_config(path, config, metrics)
        geometry = measure(decoder)
        (path / GEOMETRY).write_text(json.dumps(geometry, indent=2, sort_keys=True))
        return {"action_dim": decoder.action_dim, "embed_dim": decoder.embed_dim}

    def load_decoder(path: Path, manifest: dict[str, Any]):
        return load_decoder_artifact(
            path, manifest, config.k, config.hidden, config.dec_layers, device
        )

    decoder, decoder_metrics, decoder_dir = build_or_load(
        cache_dir, "sa_dyne_decoder", config.decoder_key(), build_decoder, load_decoder
    )

    geometry = read_geometry(decoder_dir, lambda: measure(decoder))
    model.requires_grad_(False)
    return TrainedPixelEmbedding(
        model=model,
        decoder=decoder,
        config=config,
        model_dir=model_dir,
        decoder_dir=decoder_dir,
        metrics={"model": model_metrics, "decoder": decoder_metrics},
        geometry=geometry,
    )
