"""The settings of an action embedding, one family: what both embeddings share, then each one's.

:class:`ActionEmbeddingSettings` holds what the state embedding (DynE, SPEC §2) and the pixel one
(SA-DynE, SPEC §6) have in common: the task and its random-behaviour dataset, the encoder stage's
batching, the action decoder stage (d_a, eq. 3, SPEC §3) and the isometric regularizer (eq. 8 on
the encoder mean, eq. 10 on the decoder). :class:`StateEmbeddingSettings` and
:class:`PixelEmbeddingSettings` add their encoder stage. Each field is declared once; the Hydra
schema of ``conf/embedding`` is derived from these classes (``dyne_torchrl.config``).

Each stage's cache key (``*_key``) lists the settings that determine it, so the encoder key
leaves out every decoder setting: all decoder variants (e.g. the seed's iso-on-decoder runs)
share one encoder and differ only in their decoder.
"""

from __future__ import annotations

import os
from dataclasses import asdict, dataclass, replace
from typing import Any

import numpy as np
from omegaconf import DictConfig, OmegaConf

from dyne_torchrl.data.behaviour import OU_SIGMA, OU_THETA
from dyne_torchrl.data.pixel_windows import (
    PixelWindowDataset,
    make_pixel_window_dataset,
    pixel_window_dataset_key,
)
from dyne_torchrl.data.windows import WindowDataset, make_window_dataset, window_dataset_key
from dyne_torchrl.objectives.iso_settings import IsoSettings, latent_metric_of

#: Bump when training changes in a way that makes old model artifacts stale.
FORMAT_VERSION = 1

#: The action box of every task is [-1, 1]^action_dim: the encoder's "box" sampling range for
#: the isometric loss.
ACTION_BOUND = 1.0

#: Settings renamed so that both embeddings spell a setting alike, old name -> new one. The Hydra
#: schema keeps each old name only to refuse it with a pointer to the new one; a cache key keeps
#: the name it had, so that artifacts made before the rename are still found.
RENAMED_SETTINGS = {"epochs": "encoder_epochs"}

# The settings of each stage, in its cache key (fields of the settings classes below):
#: DynE's encoder stage (e_a and f, SPEC §2);
ENCODER_SETTINGS = tuple(
    "encoder_epochs windows_per_epoch batch_size lr alpha hidden layers predictor_state".split()
)
#: SA-DynE's model (e_s, e_a and the frame predictor, SPEC §6), less its ``encoder_epochs``;
SA_DYNE_SETTINGS = tuple(
    "frame_stack windows_per_epoch batch_size lr state_kl action_kl kl_period kl_constant_after "
    "state_embed_dim hidden layers predicted_frames".split()
)
#: the action decoder stage (SPEC §3).
DECODER_SETTINGS = tuple(
    "hidden dec_layers decoder_epochs decoder_steps_per_epoch batch_size lr eta norm "
    "stats_batches".split()
)


@dataclass(frozen=True, kw_only=True)
class ActionEmbeddingSettings:
    """What every action embedding is made with; defaults are SPEC §2-3's.

    Attributes:
        task: the task name (``conf/env``'s ``name``).
        seed: seeds the dataset, the initializations and the batch sampling.
        k: actions per window (the reference's ``traj_len``).
        dataset_size: windows in the random-behaviour dataset.
        data_envs: batched envs used to generate it.
        episode_steps: episode length of the task; episodes are cut into windows.
        windows_per_epoch: ``windows_per_epoch // batch_size`` encoder steps an epoch, as in
            the reference.
        batch_size: windows (or latents) per step, both stages.
        lr: Adam learning rate, both stages (the encoder's Adam uses amsgrad).
        hidden, layers: width and hidden layers (after the input layer) of e_a (and f).
        dec_layers: hidden layers of d_a (same width).
        decoder_epochs, decoder_steps_per_epoch: decoder training length.
        eta: norm weight of eq. 3; ``norm``: ``"reference"`` or ``"squared"`` (DecoderLoss).
        stats_batches: batches encoded for the latent statistics.
        decoder_seed: None (the default) trains d_a from ``seed`` like every other stage; an
            integer redraws d_a alone, its initialization and its minibatch order (from the
            pair ``(seed, decoder_seed)``), while the dataset, the encoder and the latent
            statistics stay ``seed``'s: the ν = 0 draws that a variant's effect is measured
            against (what decoder noise alone does to a run). Part of the decoder's cache key
            only when set, so the keys of earlier artifacts hold.
        iso: the isometric regularizer
            (:class:`~dyne_torchrl.objectives.iso_settings.IsoSettings`), or None for none; a
            mapping of its settings (a dict, the ``iso`` group) is converted to it.
    """

    task: str
    seed: int = 0
    k: int = 4
    dataset_size: int = 100_000
    data_envs: int = 100
    episode_steps: int = 100
    windows_per_epoch: int = 10_000
    batch_size: int = 128
    lr: float = 1e-4
    hidden: int = 400
    layers: int = 1
    dec_layers: int = 1
    decoder_epochs: int = 10
    decoder_steps_per_epoch: int = 1000
    eta: float = 1e-4
    norm: str = "reference"
    stats_batches: int = 1000
    decoder_seed: int | None = None
    iso: IsoSettings | None = None

    def __post_init__(self) -> None:
        # The one conversion, checked by IsoSettings: a dict is accepted for convenience.
        object.__setattr__(self, "iso", IsoSettings.coerce(self.iso))

    @classmethod
    def from_hydra(cls, cfg: DictConfig):
        """Reads the ``env``, ``embedding`` and ``iso`` groups and ``seed`` of a Hydra config."""
        return cls(**hydra_settings(cfg))

    def latent_metric(self) -> str:
        """``"whitened"`` or ``"raw"``: ``iso.latent_metric`` with ``auto`` resolved
        (``"whitened"`` without a regularizer)."""
        return latent_metric_of(self.iso)

    def without_decoder_iso(self):
        """The same embedding with ``nu_d = 0``: the decoder the regularized one is compared
        with (same encoder, iso on the encoder kept)."""
        if self.iso_for("decoder") is None:
            return self
        iso = None
        if self.iso_for("encoder") is not None:
            iso = replace(self.iso, target="encoder", latent_metric="raw")
        return replace(self, iso=iso)

    def iso_for(self, target: str) -> IsoSettings | None:
        """The iso settings if they regularize ``target`` (``"encoder"``/``"decoder"``)."""
        if self.iso is None or not self.iso.regularizes(target):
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
        other_coeff = "decoder_coeff" if target == "encoder" else "encoder_coeff"
        key = {k: v for k, v in asdict(iso).items() if k not in ("target", other_coeff)}
        # Settings added later enter a key only away from their defaults, so that the
        # artifacts made before they existed keep their keys.
        key.pop("latent_metric")
        if target == "decoder" and self.latent_metric() == "raw":
            key["latent_metric"] = "raw"  # the encoder is always measured in raw z
        if key["reduction"] == "mean":
            key.pop("reduction")
        return key

    def _dataset_settings(self) -> dict[str, Any]:
        """The dataset settings both embeddings have, by their dataset function's names."""
        names = {"k": "k", "size": "dataset_size", "seed": "seed", "num_envs": "data_envs"}
        settings = {name: getattr(self, field) for name, field in names.items()}
        return {**settings, "episode_steps": self.episode_steps}

    def _encoder_stage_key(self, name: str, settings: dict[str, Any]) -> dict[str, Any]:
        """The first stage's key: the data, the seed, the stage's ``settings`` under ``name``
        and iso on the encoder (``data_key`` is each embedding's dataset key)."""
        data = self.data_key()  # type: ignore[attr-defined]
        iso = self.iso_key("encoder")
        return {
            "format": FORMAT_VERSION,
            "data": data,
            "seed": self.seed,
            name: settings,
            "iso": iso,
        }

    def _decoder_stage_key(self, name: str, upstream: dict[str, Any]) -> dict[str, Any]:
        """d_a's key: the first stage's key ``upstream`` under ``name``, the decoder settings
        and iso on the decoder."""
        decoder, iso = self.decoder_settings_key(), self.iso_key("decoder")
        return {"format": FORMAT_VERSION, name: upstream, "decoder": decoder, "iso": iso}

    def decoder_settings_key(self) -> dict[str, Any]:
        key = {name: getattr(self, name) for name in DECODER_SETTINGS}
        if self.decoder_seed is not None:  # absent by default: the earlier keys hold
            key["decoder_seed"] = self.decoder_seed
        return key

    def decoder_draw_seed(self) -> int:
        """The seed of d_a's initialization and minibatches: ``seed``, or for a redraw
        (``decoder_seed`` set) one derived from ``(seed, decoder_seed)``, so that no redraw of
        one seed repeats the default draw of another."""
        if self.decoder_seed is None:
            return self.seed
        return int(np.random.SeedSequence([self.seed, self.decoder_seed]).generate_state(1)[0])


@dataclass(frozen=True, kw_only=True)
class StateEmbeddingSettings(ActionEmbeddingSettings):
    """DynE from states (SPEC §2): e_a and the dynamics predictor f, then d_a.

    Attributes (beyond :class:`ActionEmbeddingSettings`'):
        encoder_epochs: encoder training length.
        alpha: KL weight of eq. 2.
        predictor_state: ``"reference"`` (whitened row 0, a constant) or ``"real"`` (s_t).
        embed_dim: the latent size of e_a and d_a; None is DynE's, the action dimension (a k x A
            sequence compressed to A numbers); up to ``k * action_dim``, no compression. In the
            encoder's key only when set, so the keys of earlier artifacts hold.
        behaviour: the random behaviour of the windows: ``"uniform"`` (the reference's) or
            ``"ou"``, an Ornstein-Uhlenbeck process of ``ou_theta`` and ``ou_sigma``
            (:func:`~dyne_torchrl.data.windows.generate_windows`). The dataset's key, hence the
            encoder's and the decoder's, holds them only for ``"ou"``, so the keys of earlier
            artifacts hold.
    """

    encoder_epochs: int = 50
    alpha: float = 1e-4
    predictor_state: str = "reference"
    embed_dim: int | None = None
    behaviour: str = "uniform"
    ou_theta: float = OU_THETA
    ou_sigma: float = OU_SIGMA

    def _dataset_settings(self) -> dict[str, Any]:
        behaviour = {"behaviour": self.behaviour, "ou_theta": self.ou_theta}
        return {**super()._dataset_settings(), **behaviour, "ou_sigma": self.ou_sigma}

    def data_key(self) -> dict[str, Any]:
        return window_dataset_key(self.task, **self._dataset_settings())

    def dataset(self, cache_dir: str | os.PathLike | None) -> WindowDataset:
        """The random-behaviour windows (:func:`~dyne_torchrl.data.windows.make_window_dataset`),
        generated or read from ``cache_dir``."""
        settings = self._dataset_settings()
        return make_window_dataset(
            self.task, **settings, predictor_state=self.predictor_state, cache_dir=cache_dir
        )

    def encoder_key(self) -> dict[str, Any]:
        """What determines e_a and f: the data, their own settings, iso on the encoder."""
        encoder = {name: getattr(self, name) for name in ENCODER_SETTINGS}
        if self.embed_dim is not None:  # absent by default: the earlier keys hold
            encoder["embed_dim"] = self.embed_dim
        return self._encoder_stage_key("encoder", encoder)

    def decoder_key(self) -> dict[str, Any]:
        """What determines d_a: the encoder, its own settings, iso on the decoder."""
        return self._decoder_stage_key("encoder", self.encoder_key())


@dataclass(frozen=True, kw_only=True)
class PixelEmbeddingSettings(ActionEmbeddingSettings):
    """SA-DynE from pixels (SPEC §6): e_s, e_a and the frame predictor, then d_a.

    Attributes (beyond :class:`ActionEmbeddingSettings`'):
        lr: 3e-4, the reference's pixel script (both stages).
        stride, warmup_steps: the pixel dataset (see
            :func:`~dyne_torchrl.data.pixel_windows.make_pixel_window_dataset`).
        image_size, frame_stack: the observation (``conf/obs/pixels.yaml``).
        encoder_epochs: SA-DynE training length (e_s, e_a and the frame predictor).
        state_kl, action_kl: KL weights; ``kl_period``, ``kl_constant_after``: their sawtooth.
        state_embed_dim, predicted_frames: the networks (with ``hidden`` and ``layers``).
        render_windows: rows of the reconstruction PNGs (not part of any cache key).
    """

    lr: float = 3e-4
    stride: int | None = None
    warmup_steps: int = 0
    image_size: int = 64
    frame_stack: int = 4
    encoder_epochs: int = 200
    state_kl: float = 5e-7
    action_kl: float = 5e-7
    kl_period: int = 100
    kl_constant_after: int = 400
    state_embed_dim: int = 100
    predicted_frames: int = 2
    render_windows: int = 8

    @classmethod
    def from_hydra(cls, cfg: DictConfig) -> PixelEmbeddingSettings:
        """Reads the ``env``, ``obs``, ``embedding`` (``pixels``), ``iso`` groups and ``seed``."""
        return cls(
            image_size=cfg.obs.image_size, frame_stack=cfg.obs.frame_stack, **hydra_settings(cfg)
        )

    @property
    def window_stride(self) -> int:
        return self.k if self.stride is None else self.stride

    def _dataset_settings(self) -> dict[str, Any]:
        pixels = {"stride": self.window_stride, "warmup_steps": self.warmup_steps}
        return {**super()._dataset_settings(), **pixels, "image_size": self.image_size}

    def data_key(self) -> dict[str, Any]:
        return pixel_window_dataset_key(self.task, **self._dataset_settings())

    def dataset(self, cache_dir: str | os.PathLike | None) -> PixelWindowDataset:
        """The random-behaviour pixel windows
        (:func:`~dyne_torchrl.data.pixel_windows.make_pixel_window_dataset`), generated or read
        from ``cache_dir``."""
        settings = self._dataset_settings()
        return make_pixel_window_dataset(
            self.task, **settings, frame_stack=self.frame_stack, cache_dir=cache_dir
        )

    def model_key(self) -> dict[str, Any]:
        """What determines e_s, e_a and the frame predictor."""
        model = {name: getattr(self, name) for name in SA_DYNE_SETTINGS}
        # The setting's name before it was renamed: the models cached since keep their keys.
        model["epochs"] = self.encoder_epochs
        return self._encoder_stage_key("model", model)

    def decoder_key(self) -> dict[str, Any]:
        """What determines d_a: the SA-DynE model, the decoder settings, iso on the decoder."""
        return self._decoder_stage_key("model", self.model_key())


def hydra_settings(cfg: DictConfig) -> dict[str, Any]:
    """The embedding settings a Hydra config holds: the ``embedding`` group, the task, its
    episode length and the seed, and the ``iso`` group as
    :class:`~dyne_torchrl.objectives.iso_settings.IsoSettings` (None when it regularizes
    nothing)."""
    embedding = OmegaConf.to_container(cfg.embedding, resolve=True)
    embedding.pop("name", None)  # the group's option, not a setting
    for old, new in RENAMED_SETTINGS.items():
        if embedding.pop(old, None) is not None:
            raise ValueError(f"embedding.{old} was renamed: use embedding.{new}")
    return {
        "task": cfg.env.name,
        "seed": cfg.seed,
        "episode_steps": cfg.env.max_episode_steps,
        "iso": IsoSettings.coerce(cfg.iso) if "iso" in cfg else None,
        **embedding,
    }
