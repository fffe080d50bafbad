"""Builders that train, cache and reload a DynE action embedding (SPEC §2-3).

The pipeline (ARCHITECTURE, data flow 1): random-behaviour windows -> action encoder e_a and
dynamics predictor f under :class:`~dyne_torchrl.objectives.dyne.DynELoss` (eq. 1-2, plus the
isometric loss on the encoder mean, eq. 8, when configured) -> latent statistics -> action
decoder d_a under :class:`~dyne_torchrl.objectives.decoder.DecoderLoss` (eq. 3, plus the
isometric loss on the decoder, eq. 10, when configured).

Each stage is an artifact of :mod:`dyne_torchrl.artifacts`, keyed by the settings that determine
it, so the RL script can call :func:`train_or_load_embedding` and get the same embedding whether
it was just trained or read back. The encoder key leaves out every decoder setting, so all
decoder variants (e.g. the seed's iso-on-decoder runs) share one DynE encoder and differ only in
their decoder.
"""

from __future__ import annotations

import functools
import json
import logging
import os
import time
from collections.abc import Callable, Iterable, Mapping
from dataclasses import asdict, dataclass, field, replace
from pathlib import Path
from typing import Any

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDict
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torchrl.objectives import LossModule
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

from dyne_torchrl.artifacts import build_or_load
from dyne_torchrl.data.windows import WindowDataset, make_window_dataset, window_dataset_key
from dyne_torchrl.embedding_geometry import decoder_geometry, encoder_geometry
from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder, DynamicsPredictor
from dyne_torchrl.objectives.decoder import DecoderLoss
from dyne_torchrl.objectives.dyne import DynELoss
from dyne_torchrl.objectives.isometric import IsometricLoss

logger = logging.getLogger(__name__)

#: Bump when training changes in a way that makes old model artifacts stale.
FORMAT_VERSION = 1

#: Which maps each value of ``iso.target`` regularizes.
ISO_TARGETS = {"decoder": ("decoder",), "encoder": ("encoder",), "both": ("encoder", "decoder")}

#: ``iso.latent_metric``: the metric of the latent space in which isometry is measured.
#: ``whitened``: the identity on the decoder's input ``w = (z - m) / s`` (the seed's code, which
#: regularizes the decoder alone); ``raw``: the identity on the encoder's output ``z``, the only
#: latent metric known while the encoder trains (its statistics come after), so the decoder then
#: uses ``G = diag(s^2)`` on ``w``, the pullback of that metric. ``auto`` picks ``whitened`` for
#: ``iso.target=decoder`` and ``raw`` when the encoder is regularized (alone or with the decoder,
#: iso-enc), so that both maps of iso-enc are isometric in one metric.
LATENT_METRICS = ("auto", "whitened", "raw")

#: The action box of every reacher task is [-1, 1]^action_dim: the encoder's "box" sampling
#: range for the isometric loss.
ACTION_BOUND = 1.0


@dataclass(frozen=True)
class EmbeddingConfig:
    """Everything that determines a trained embedding; defaults are SPEC §2-3's.

    Attributes:
        task: the task name (``conf/env``'s ``name``).
        seed: seeds the dataset, the initializations and the batch sampling.
        k: actions per window (the reference's ``traj_len``).
        dataset_size: windows in the random-behaviour dataset.
        data_envs: batched envs used to generate it.
        episode_steps: episode length of the task; episodes are cut into windows.
        encoder_epochs, windows_per_epoch: encoder training length (``windows_per_epoch //
            batch_size`` steps an epoch, as in the reference).
        batch_size: windows (or latents) per step, both stages.
        lr: Adam learning rate, both stages (the encoder's Adam uses amsgrad).
        alpha: KL weight of eq. 2.
        hidden, layers: width and hidden layers (after the input layer) of e_a and f.
        dec_layers: hidden layers of d_a (same width).
        decoder_epochs, decoder_steps_per_epoch: decoder training length.
        eta: norm weight of eq. 3; ``norm``: ``"reference"`` or ``"squared"`` (DecoderLoss).
        predictor_state: ``"reference"`` (whitened row 0, a constant) or ``"real"`` (s_t).
        stats_batches: batches encoded for the latent statistics.
        iso: the ``iso`` config group as a dict (``kind``, ``target``, ``decoder_coeff``,
            ``encoder_coeff``, ``sampling``), or None when ``iso.kind`` is null.
    """

    task: str
    seed: int = 0
    k: int = 4
    dataset_size: int = 100_000
    data_envs: int = 100
    episode_steps: int = 100
    encoder_epochs: int = 50
    windows_per_epoch: int = 10_000
    batch_size: int = 128
    lr: float = 1e-4
    alpha: float = 1e-4
    hidden: int = 400
    layers: int = 1
    dec_layers: int = 1
    decoder_epochs: int = 10
    decoder_steps_per_epoch: int = 1000
    eta: float = 1e-4
    norm: str = "reference"
    predictor_state: str = "reference"
    stats_batches: int = 1000
    iso: Mapping[str, Any] | None = None

    def __post_init__(self) -> None:
        if self.iso is None:
            return
        if self.iso.get("target") not in ISO_TARGETS:
            raise ValueError(
                f"iso.target must be one of {sorted(ISO_TARGETS)}, got {self.iso.get('target')!r}."
            )
        metric = self.iso.get("latent_metric", "auto")
        if metric not in LATENT_METRICS:
            raise ValueError(
                f"iso.latent_metric must be one of {list(LATENT_METRICS)}, got {metric!r}."
            )
        if metric == "whitened" and "encoder" in ISO_TARGETS[self.iso["target"]]:
            raise ValueError(
                f"iso.latent_metric=whitened cannot apply to the encoder (iso.target="
                f"{self.iso['target']}): its whitening is known only after it is trained. Use "
                "iso.latent_metric=raw (or auto)."
            )

    def latent_metric(self) -> str:
        """``"whitened"`` or ``"raw"``: ``iso.latent_metric`` with ``auto`` resolved."""
        metric = "auto" if self.iso is None else self.iso.get("latent_metric", "auto")
        if metric != "auto":
            return metric
        return "whitened" if self.iso is None or self.iso["target"] == "decoder" else "raw"

    def without_decoder_iso(self) -> EmbeddingConfig:
        """The same embedding with ``nu_d = 0``: the decoder the regularized one is compared
        with (same encoder, iso on the encoder kept)."""
        if self.iso_for("decoder") is None:
            return self
        iso = None
        if self.iso_for("encoder") is not None:
            iso = {**self.iso, "target": "encoder", "latent_metric": "raw"}
        return replace(self, iso=iso)

    @classmethod
    def from_hydra(cls, cfg: DictConfig) -> EmbeddingConfig:
        """Reads the ``env``, ``embedding`` and ``iso`` groups and ``seed`` of a Hydra config."""
        return cls(**hydra_settings(cfg))

    def iso_for(self, target: str) -> Mapping[str, Any] | None:
        """The iso settings if they regularize ``target`` (``"encoder"``/``"decoder"``)."""
        if self.iso is None or target not in ISO_TARGETS[self.iso["target"]]:
            return None
        return self.iso

    def iso_key(self, target: str) -> dict[str, Any] | None:
        """The iso settings that change ``target``'s training, for its cache key.

        Leaves out ``iso.target`` and the other map's coefficient: iso-enc (``target=both``)
        and iso on the encoder alone train the same encoder, and changing ``decoder_coeff``
        must not retrain it.
        """
        iso = self.iso_for(target)
        if iso is None:
            return None
        other = "decoder" if target == "encoder" else "encoder"
        key = {"sampling": "data"}  # IsometricLoss's default, so that omitting it is the same
        key.update({k: v for k, v in iso.items() if k not in ("target", f"{other}_coeff")})
        # Settings added later enter a key only away from their defaults, so that the
        # artifacts made before they existed keep their keys.
        key.pop("latent_metric", None)
        if target == "decoder" and self.latent_metric() == "raw":
            key["latent_metric"] = "raw"  # the encoder is always measured in raw z
        if key.get("reduction", "mean") == "mean":
            key.pop("reduction", None)
        return key

    def data_key(self) -> dict[str, Any]:
        return window_dataset_key(
            self.task,
            k=self.k,
            size=self.dataset_size,
            seed=self.seed,
            num_envs=self.data_envs,
            episode_steps=self.episode_steps,
        )

    def encoder_key(self) -> dict[str, Any]:
        """What determines e_a and f: the data, their own settings, iso on the encoder."""
        return {
            "format": FORMAT_VERSION,
            "data": self.data_key(),
            "seed": self.seed,
            "encoder": {
                name: getattr(self, name)
                for name in (
                    "encoder_epochs",
                    "windows_per_epoch",
                    "batch_size",
                    "lr",
                    "alpha",
                    "hidden",
                    "layers",
                    "predictor_state",
                )
            },
            "iso": self.iso_key("encoder"),
        }

    def decoder_key(self) -> dict[str, Any]:
        """What determines d_a: the encoder, its own settings, iso on the decoder."""
        return {
            "format": FORMAT_VERSION,
            "encoder": self.encoder_key(),
            "decoder": {name: getattr(self, name) for name in DECODER_SETTINGS},
            "iso": self.iso_key("decoder"),
        }


#: The settings of the action decoder stage (SPEC §3), shared by the state and pixel embeddings.
DECODER_SETTINGS = (
    "hidden",
    "dec_layers",
    "decoder_epochs",
    "decoder_steps_per_epoch",
    "batch_size",
    "lr",
    "eta",
    "norm",
    "stats_batches",
)


def hydra_settings(cfg: DictConfig) -> dict[str, Any]:
    """The embedding settings a Hydra config holds: the ``embedding`` group, the task, its
    episode length and the seed, and the ``iso`` group (None when it regularizes nothing)."""
    embedding = OmegaConf.to_container(cfg.embedding, resolve=True)
    embedding.pop("name", None)  # the group's option, not a setting
    iso = OmegaConf.to_container(cfg.iso, resolve=True) if "iso" in cfg else None
    return {
        "task": cfg.env.name,
        "seed": cfg.seed,
        "episode_steps": cfg.env.max_episode_steps,
        "iso": iso if iso and iso.get("kind") is not None else None,
        **embedding,
    }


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
        geometry: per stage, the map's geometry (:mod:`dyne_torchrl.embedding_geometry`;
            the decoder's against the ``nu_d = 0`` decoder of the same encoder).
    """

    encoder: ActionEncoder
    predictor: DynamicsPredictor
    decoder: ActionDecoder
    config: EmbeddingConfig
    encoder_dir: Path
    decoder_dir: Path
    metrics: dict[str, dict[str, float]]
    geometry: dict[str, dict[str, float]] = field(default_factory=dict)


def embedding_figures(geometry: Mapping[str, Mapping[str, float]]) -> dict[str, float]:
    """A :attr:`TrainedEmbedding.geometry` as flat logger metrics ``embedding/<stage>/<name>``."""
    return {
        f"embedding/{stage}/{name}": value
        for stage, figures in geometry.items()
        for name, value in figures.items()
    }


def forked_rng(device: torch.device):
    # Training seeds the global RNG; forking it keeps the caller's random stream the same
    # whether the embedding was trained or read from the cache.
    if device.type == "cpu":
        return torch.random.fork_rng(devices=[])
    return torch.random.fork_rng(devices=[device], device_type=device.type)


class WindowBatches:
    """Batches of windows drawn without replacement, reshuffled once the data is exhausted.

    This matches the reference, which iterates a shuffled loader over the cached windows. The
    order is exactly that of TorchRL's ``TensorDictReplayBuffer`` with
    ``SamplerWithoutReplacement(drop_last=True)`` and the same generator (a ``randperm`` of the
    windows, cut into consecutive batches, redrawn when less than a batch is left; a test checks
    it), but a batch is a few index operations on tensors held in memory: 0.05 ms instead of
    about 2.8 ms through the replay buffer here, which was 40% of an embedding training step.
    """

    def __init__(self, windows: TensorDict, batch_size: int, seed: int, device: torch.device):
        # In memory on `device` (a cached dataset is memory-mapped): 100k windows are ~25 MB.
        windows = windows.to(device)
        self.windows = windows.clone() if windows.is_memmap() else windows
        self._leaves = dict(self.windows.items(include_nested=True, leaves_only=True))
        self.batch_size, self.size = int(batch_size), len(self.windows)
        if self.size < self.batch_size:
            raise ValueError(
                f"{self.size} windows cannot fill a batch of {self.batch_size}: lower "
                "embedding.batch_size or raise embedding.dataset_size."
            )
        self.generator = torch.Generator().manual_seed(seed)
        self._order = torch.empty(0, dtype=torch.long)

    def sample(self) -> TensorDict:
        if self._order.numel() < self.batch_size:  # drop_last: the remainder is never used
            self._order = torch.randperm(self.size, generator=self.generator)
        index, self._order = self._order[: self.batch_size], self._order[self.batch_size :]
        index = index.to(self.windows.device)
        batch = {key: value[index] for key, value in self._leaves.items()}
        return TensorDict(batch, batch_size=[self.batch_size], device=self.windows.device)


def total_loss(losses: TensorDict) -> torch.Tensor:
    """The sum of every ``loss_*`` entry: how the DynE, decoder and isometric terms compose."""
    return sum(value for key, value in losses.items() if key.startswith("loss_"))


def fit_step(
    loss_modules: Iterable[LossModule], optimizer: torch.optim.Optimizer, batch: TensorDict
) -> TensorDict:
    """One optimizer step on the summed ``loss_*`` terms; returns every entry the losses wrote."""
    losses = TensorDict()
    for loss_module in loss_modules:
        losses.update(loss_module(batch))
    optimizer.zero_grad(set_to_none=True)
    total_loss(losses).backward()
    optimizer.step()
    return losses


def fit(
    loss_modules: Iterable[LossModule],
    optimizer: torch.optim.Optimizer,
    sample: Callable[[], TensorDict],
    epochs: int,
    steps_per_epoch: int,
    stage: str,
) -> dict[str, float]:
    """Minimizes the summed ``loss_*`` terms of ``loss_modules`` on batches from ``sample``.

    Returns:
        the last epoch's mean of every entry the losses return.
    """
    loss_modules = list(loss_modules)
    means: dict[str, float] = {}
    # Log lines go through tqdm so that they do not break the progress bar.
    with logging_redirect_tqdm():
        progress = tqdm(range(epochs), desc=stage, unit="epoch")
        for epoch in progress:
            sums = None
            for _ in range(steps_per_epoch):
                losses = fit_step(loss_modules, optimizer, sample())
                # Detached sums, read once an epoch: no graph kept, no device sync per step.
                sums = losses.detach() if sums is None else sums + losses.detach()
            means = {key: value.item() / steps_per_epoch for key, value in sums.items()}
            progress.set_postfix({key: f"{value:.4g}" for key, value in means.items()})
            logger.info(
                "%s epoch %d/%d: %s",
                stage,
                epoch + 1,
                epochs,
                ", ".join(f"{key}={value:.6g}" for key, value in means.items()),
            )
    return means


def isometric_losses(
    config: EmbeddingConfig,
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
    metric_in = None
    if target == "decoder":
        metric_in = decoder_metric(config, map_module)
    return [
        IsometricLoss(
            map_module,
            kind=iso["kind"],
            coeff=iso[f"{target}_coeff"],
            metric_in=metric_in,
            sampling=iso.get("sampling", "data"),
            reduction=iso.get("reduction", "mean"),
            bound=bound,
            write_output=write_output and iso.get("sampling", "data") == "data",
        )
    ]


def decoder_metric(config: EmbeddingConfig, decoder: ActionDecoder) -> torch.Tensor | None:
    """``G`` on the decoder's input ``w`` for ``iso.latent_metric`` (see ``LATENT_METRICS``):
    None (identity) when whitened, ``diag(s^2)`` (the raw latent's metric) when raw."""
    if config.latent_metric() == "whitened":
        return None
    return torch.diag(decoder.latent_std.square())


@dataclass
class Stage:
    """One training stage: its losses, optimizer and batch sampler (what :func:`fit` runs)."""

    losses: list[LossModule]
    optimizer: torch.optim.Optimizer
    sample: Callable[[], TensorDict]


def encoder_stage(
    config: EmbeddingConfig, data: WindowDataset, device: torch.device
) -> tuple[ActionEncoder, DynamicsPredictor, Stage]:
    """e_a and f, untrained, with eq. 1-2 (and eq. 8 when iso targets the encoder)."""
    encoder = ActionEncoder(
        data.action_dim, config.k, hidden=config.hidden, layers=config.layers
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
    config: EmbeddingConfig, data: WindowDataset, device: torch.device
) -> tuple[ActionEncoder, DynamicsPredictor, dict[str, float]]:
    """Trains e_a and f with eq. 1-2 (and eq. 8 when iso targets the encoder)."""
    torch.manual_seed(config.seed)
    encoder, predictor, stage = encoder_stage(config, data, device)
    metrics = fit(
        stage.losses,
        stage.optimizer,
        stage.sample,
        config.encoder_epochs,
        config.windows_per_epoch // config.batch_size,
        "encoder",
    )
    return encoder, predictor, metrics


@torch.no_grad()
def latent_statistics(
    encoder_mean: TensorDictModule, sample: Callable[[], TensorDict], batches: int
) -> tuple[torch.Tensor, torch.Tensor, torch.Tensor]:
    """Mean and std per latent dimension of the encoder's marginal, and ``max |w|``.

    ``w = (mu - mean) / std`` over ``batches`` data batches; the max over all dimensions bounds
    the high-level action box.
    """
    key = encoder_mean.out_keys[0]
    latents = torch.cat([encoder_mean(sample()).get(key) for _ in range(batches)])
    mean, std = latents.mean(0), latents.std(0)
    return mean, std, ((latents - mean) / std).abs().max()


def decoder_stage(
    config: EmbeddingConfig, encoder: ActionEncoder, data: WindowDataset, device: torch.device
) -> tuple[ActionDecoder, Stage]:
    """d_a, untrained but with its latent statistics, with eq. 3 (and eq. 10 when iso targets
    the decoder) against the frozen e_a."""
    encoder_mean = encoder.mean_map()
    sampler = WindowBatches(data.windows, config.batch_size, config.seed, device)
    decoder = ActionDecoder(
        encoder.action_dim,
        config.k,
        encoder.embed_dim,
        hidden=config.hidden,
        layers=config.dec_layers,
    ).to(device)
    decoder.set_latent_stats(*latent_statistics(encoder_mean, sampler.sample, config.stats_batches))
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
    config: EmbeddingConfig, encoder: ActionEncoder, data: WindowDataset, device: torch.device
) -> tuple[ActionDecoder, dict[str, float]]:
    """Trains d_a with eq. 3 (and eq. 10 when iso targets the decoder); e_a is frozen."""
    torch.manual_seed(config.seed)
    decoder, stage = decoder_stage(config, encoder, data, device)
    metrics = fit(
        stage.losses,
        stage.optimizer,
        stage.sample,
        config.decoder_epochs,
        config.decoder_steps_per_epoch,
        "decoder",
    )
    return decoder, metrics


#: The file of an encoder or decoder artifact that holds its geometry.
GEOMETRY = "geometry.json"


def _save(path: Path, config: EmbeddingConfig, metrics: dict[str, float], **modules) -> None:
    for name, module in modules.items():
        torch.save(module.state_dict(), path / f"{name}.pt")
    OmegaConf.save(OmegaConf.create(asdict(config)), path / "config.yaml")
    (path / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True))


def read_geometry(path: Path, measure: Callable[[], dict[str, float]]) -> dict[str, float]:
    """The geometry an artifact recorded, or ``measure()`` for one made before artifacts did
    (measured again at each load: a finished artifact is never rewritten)."""
    file = path / GEOMETRY
    return json.loads(file.read_text()) if file.exists() else measure()


def _load_state(module: torch.nn.Module, file: Path, device: torch.device) -> None:
    module.load_state_dict(torch.load(file, map_location=device, weights_only=True))


def load_decoder_artifact(
    path: Path, manifest: dict[str, Any], k: int, hidden: int, layers: int, device: torch.device
) -> tuple[ActionDecoder, dict[str, float], Path]:
    """A decoder artifact's d_a (``decoder.pt``), its metrics and its directory."""
    info = manifest["info"]
    decoder = ActionDecoder(
        info["action_dim"], k, info["embed_dim"], hidden=hidden, layers=layers
    ).to(device)
    _load_state(decoder, path / "decoder.pt", device)
    return decoder, json.loads((path / "metrics.json").read_text()), path


def train_or_load_embedding(
    config: EmbeddingConfig, cache_dir: str | os.PathLike, device: str | torch.device = "cpu"
) -> TrainedEmbedding:
    """The embedding of ``config``: read from ``cache_dir`` if it was made before, else trained.

    The dataset is generated (or read from the cache) only when a stage must be trained. A
    cached stage that is corrupt, or whose manifest does not match ``config``, raises
    :class:`~dyne_torchrl.artifacts.ArtifactError` rather than being silently used or replaced.
    """
    device = torch.device(device)
    data = functools.cache(
        lambda: make_window_dataset(
            config.task,
            k=config.k,
            size=config.dataset_size,
            seed=config.seed,
            num_envs=config.data_envs,
            episode_steps=config.episode_steps,
            predictor_state=config.predictor_state,
            cache_dir=cache_dir,
        )
    )

    def build_encoder(path: Path) -> dict[str, Any]:
        windows = data()
        start = time.perf_counter()
        with forked_rng(device):
            encoder, predictor, metrics = train_encoder(config, windows, device)
        metrics["seconds"] = time.perf_counter() - start
        _save(path, config, metrics, encoder=encoder, predictor=predictor)
        geometry = measure_encoder(encoder)
        (path / GEOMETRY).write_text(json.dumps(geometry, indent=2, sort_keys=True))
        return {
            "action_dim": encoder.action_dim,
            "embed_dim": encoder.embed_dim,
            "state_dim": predictor.state_dim,
        }

    def load_encoder(path: Path, manifest: dict[str, Any]):
        info = manifest["info"]
        encoder = ActionEncoder(
            info["action_dim"],
            config.k,
            info["embed_dim"],
            hidden=config.hidden,
            layers=config.layers,
        ).to(device)
        predictor = DynamicsPredictor(
            info["state_dim"], info["embed_dim"], hidden=config.hidden, layers=config.layers
        ).to(device)
        _load_state(encoder, path / "encoder.pt", device)
        _load_state(predictor, path / "predictor.pt", device)
        return encoder, predictor, json.loads((path / "metrics.json").read_text()), path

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
            metric_in=decoder_metric(config, decoder),
        )

    def build_decoder(path: Path) -> dict[str, Any]:
        windows = data()
        start = time.perf_counter()
        with forked_rng(device):
            decoder, metrics = train_decoder(config, encoder, windows, device)
        metrics["seconds"] = time.perf_counter() - start
        _save(path, config, metrics, decoder=decoder)
        geometry = measure_decoder(decoder)
        (path / GEOMETRY).write_text(json.dumps(geometry, indent=2, sort_keys=True))
        return {"action_dim": decoder.action_dim, "embed_dim": decoder.embed_dim}

    def load_decoder(path: Path, manifest: dict[str, Any]):
        return load_decoder_artifact(
            path, manifest, config.k, config.hidden, config.dec_layers, device
        )

    decoder, decoder_metrics, decoder_dir = build_or_load(
        cache_dir, "decoder", config.decoder_key(), build_decoder, load_decoder
    )
    decoder_geom = read_geometry(decoder_dir, lambda: measure_decoder(decoder))
    # The decoder was trained against a frozen encoder; keep the returned one frozen too.
    encoder.requires_grad_(False)
    return TrainedEmbedding(
        encoder=encoder,
        predictor=predictor,
        decoder=decoder,
        config=config,
        encoder_dir=encoder_dir,
        decoder_dir=decoder_dir,
        metrics={"encoder": encoder_metrics, "decoder": decoder_metrics},
        geometry={"encoder": encoder_geom, "decoder": decoder_geom},
    )
