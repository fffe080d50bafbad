"""The typed schema of the Hydra config: one dataclass per group, registered in the ConfigStore.

Each YAML option of a group lists its group's schema first in its ``defaults`` (``base_env``,
``base_agent``, ...), and ``config.yaml`` / ``train_embedding.yaml`` / ``geometry.yaml`` list
``base_config`` (or ``base_embedding_job``). OmegaConf then refuses, while it composes the config
and before anything runs, a key the schema lacks (a typo) and a value of the wrong type
(``iso.decoder_coeff=abc``), naming the key. What types cannot say, the allowed values of a
choice and the range of a number, is in each field's metadata and checked by
:func:`check_config`, which the scripts run before any dataset, embedding or output directory is
made (a Hydra callback, :class:`CheckConfig`, for single runs; again in the job for multiruns).

Importing :mod:`dyne_torchrl` registers the schema.
"""

from __future__ import annotations

import logging
import re
import sys
import typing
from dataclasses import dataclass, field, fields, is_dataclass, make_dataclass
from typing import Any

from hydra.core.config_store import ConfigStore
from hydra.experimental.callback import Callback
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf

log = logging.getLogger(__name__)


class ConfigError(ValueError):
    """A setting has a value it cannot take."""


def choice(default: Any, *choices: Any) -> Any:
    """A field that takes one of ``choices`` (``default`` among them)."""
    return field(default=default, metadata={"choices": choices})


def number(default: Any = MISSING, *, low: float | None = None, above: float | None = None) -> Any:
    """A number ``>= low`` (or ``> above``)."""
    return field(default=default, metadata={"low": low, "above": above})


def positive(default: Any = MISSING) -> Any:
    return number(default, above=0)


def non_negative(default: Any = MISSING) -> Any:
    return number(default, low=0)


# The groups. Defaults are the values of the YAML option most runs use; each option's YAML states
# its own values explicitly, so the files read on their own.


@dataclass
class EnvSchema:
    """``env``: a task of :mod:`dyne_envs` and its budget."""

    name: str = choice(
        "reacher_vertical",
        "reacher_vertical",
        "reacher_turn",
        "reacher_push",
        "halfcheetah",
        "hopper",
    )
    max_episode_steps: int = positive(100)
    total_steps: int = positive(50_000)  # raw env steps
    # Raw env steps between evaluations: the reacher tasks' 1000 (DynE's notebook); the
    # gymnasium tasks set the TD3 paper's 5000 (10 episodes of 1000 steps each time).
    eval_every: int = positive(1000)
    # TD3 settings the task asks for, read by agent/td3.yaml (the gymnasium tasks have them).
    td3: dict[str, Any] = field(default_factory=dict)


@dataclass
class ObsSchema:
    """``obs``: ``state`` or 64x64 RGB ``pixels`` (stacked frames)."""

    name: str = choice("state", "state", "pixels")
    frame_stack: int = positive(4)
    image_size: int = positive(64)


@dataclass
class AgentSchema:
    """``agent``: TD3 on raw actions, DynE-TD3 (eq. 4-5) or TD3 on raw pixels."""

    name: str = choice("dyne_td3", "dyne_td3", "td3", "pixel_td3")
    hidden: list[int] = field(default_factory=lambda: [400, 300])
    lr_actor: float = positive(1e-3)
    lr_critic: float = positive(1e-3)
    batch_size: int = positive(100)
    gamma: float = number(0.99, low=0)
    tau: float = positive(0.005)
    policy_delay: int = positive(2)
    exploration_noise: float = non_negative(0.1)
    policy_noise: float = non_negative(0.2)
    noise_clip: float = non_negative(0.5)
    loss_function: str = choice("l2", "l2", "l1", "smooth_l1")
    buffer_size: int = positive(1_000_000)
    frames_per_batch: int = positive(100)
    utd_ratio: float = non_negative(1.0)
    init_random_steps: int = non_negative(0)  # raw steps of uniform actions, no updates
    update: str = choice("auto", "auto", "lean", "torchrl")
    compile: bool = False
    cudagraphs: bool = False
    features: int = positive(100)  # pixel_td3: conv encoder output size
    encoder_hidden: int = positive(400)  # pixel_td3: the encoder head's width


@dataclass
class IsoSchema:
    """``iso``: the isometric regularizer (eq. 8, 10 with 11-13); ``kind: null`` is none."""

    kind: str | None = choice(None, None, "iso", "log", "harmonic", "relaxed")
    target: str = choice("decoder", "decoder", "encoder", "both")
    decoder_coeff: float = non_negative(1e-4)
    encoder_coeff: float = non_negative(1e-3)
    sampling: str = choice("data", "data", "mixup", "box")
    reduction: str = choice("mean", "mean", "sum")
    latent_metric: str = choice("auto", "auto", "whitened", "raw")


@dataclass
class LoggerSchema:
    """``logger``: TorchRL's CSV, wandb or TensorBoard logger."""

    backend: str = choice("csv", "csv", "wandb", "tensorboard")
    project: str = "dyne-torchrl"  # wandb
    mode: str = choice("offline", "offline", "online", "disabled")  # wandb


def _settings_schema(name: str, config_class: type, group_option: str) -> type:
    """A group's schema from an embedding config dataclass: its settings, typed as it types
    them (less the ones the config gets from elsewhere), plus the option's ``name``.

    Counts and epochs must be positive, weights non-negative: every number is checked as
    ``>= 0`` except the fields of ``_POSITIVE`` (see :func:`check_config`).
    """
    hints = typing.get_type_hints(config_class)
    outside = {"task", "seed", "episode_steps", "iso", "image_size", "frame_stack"}
    specs = [("name", str, field(default=group_option))]
    for item in fields(config_class):
        if item.name in outside:
            continue
        kind = hints[item.name]
        metadata = {}
        if kind in (int, float) or kind == (int | None):
            metadata = {"above": 0} if item.name in _POSITIVE else {"low": 0}
        if item.name in _CHOICES:
            metadata = {"choices": _CHOICES[item.name]}
        specs.append((item.name, kind, field(default=item.default, metadata=metadata)))
    return make_dataclass(name, specs)


_POSITIVE = {
    "k",
    "dataset_size",
    "stride",
    "data_envs",
    "encoder_epochs",
    "epochs",
    "windows_per_epoch",
    "batch_size",
    "lr",
    "hidden",
    "dec_layers",
    "decoder_epochs",
    "decoder_steps_per_epoch",
    "stats_batches",
    "state_embed_dim",
    "predicted_frames",
    "kl_period",
}
_CHOICES = {"norm": ("reference", "squared"), "predictor_state": ("reference", "real")}

DEVICE = re.compile(r"^(auto|cpu|cuda(:\d+)?|mps)$")


@dataclass
class _JobSchema:
    """What every job reads: the task, the embedding and its regularizer, where it is cached."""

    env: EnvSchema = MISSING
    iso: IsoSchema = MISSING
    embedding: Any = MISSING
    seed: int = non_negative(0)
    device: str = "cpu"
    cache_dir: str = MISSING


@dataclass
class EmbeddingJobSchema(_JobSchema):
    """``train_embedding.yaml``: an embedding alone."""

    obs: ObsSchema = MISSING
    logger: LoggerSchema = MISSING


@dataclass
class ConfigSchema(EmbeddingJobSchema):
    """``config.yaml``: the RL run."""

    agent: AgentSchema = MISSING
    device: str = "auto"
    total_steps: int = positive(50_000)
    eval_every: int = positive(1000)
    eval_episodes: int = positive(10)
    resume: bool = False
    video: bool = False


@dataclass
class SacAgentSchema:
    """``dyne_sac.yaml``'s ``agent``: TorchRL's SAC on DynE latents (``builders.make_sac``)."""

    name: str = choice("dyne_sac", "dyne_sac")
    hidden: list[int] = field(default_factory=lambda: [256, 256])
    lr: float = positive(3e-4)
    batch_size: int = positive(256)
    gamma: float = number(0.99, low=0)  # per raw step
    tau: float = positive(0.005)
    alpha_init: float = positive(1.0)
    buffer_size: int = positive(1_000_000)
    frames_per_batch: int = positive(25)  # latent steps
    init_random_steps: int = non_negative(1000)  # raw steps
    utd_ratio: float = non_negative(1.0)  # updates per raw step
    target: str = choice("semi_mdp", "semi_mdp", "latent")


@dataclass
class SacConfigSchema(EmbeddingJobSchema):
    """``dyne_sac.yaml``: SAC through ``envs.ActionSequenceDecode``."""

    agent: SacAgentSchema = field(default_factory=SacAgentSchema)
    device: str = "auto"
    total_steps: int = positive(25_000)  # raw env steps
    eval_every: int = positive(1000)
    eval_episodes: int = positive(10)
    resume: bool = False


@dataclass
class GeometryJobSchema(_JobSchema):
    """``geometry.yaml``: the ν sweep of the geometry."""

    kinds: list[str] = field(default_factory=lambda: ["iso", "log", "harmonic"])
    coeffs: list[float] = field(default_factory=lambda: [1e-4, 1e-3, 1e-2, 1e-1, 1.0])
    seeds: list[int] = field(default_factory=lambda: [0])
    max_latent_error: float = positive(0.1)
    out: str | None = None


def register_configs() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent)."""
    from dyne_torchrl.embedding.config import EmbeddingConfig, PixelEmbeddingConfig

    store = ConfigStore.instance()
    store.store(name="base_config", node=ConfigSchema)
    store.store(name="base_embedding_job", node=EmbeddingJobSchema)
    store.store(name="base_geometry_job", node=GeometryJobSchema)
    store.store(name="base_sac_config", node=SacConfigSchema)
    for group, schema in (
        ("env", EnvSchema),
        ("obs", ObsSchema),
        ("agent", AgentSchema),
        ("iso", IsoSchema),
        ("logger", LoggerSchema),
    ):
        store.store(group=group, name=f"base_{group}", node=schema)
    store.store(
        group="embedding",
        name="base_state_embedding",
        node=_settings_schema("StateEmbeddingSchema", EmbeddingConfig, "state"),
    )
    store.store(
        group="embedding",
        name="base_pixel_embedding",
        node=_settings_schema("PixelEmbeddingSchema", PixelEmbeddingConfig, "pixels"),
    )


def _schema_fields(node: Any, root: bool = False) -> dict[str, Any]:
    schema = OmegaConf.get_type(node)
    if is_dataclass(schema):
        return {item.name: item for item in fields(schema)}
    if not root:
        return {}
    # A root merged with Hydra's own node loses its type: its keys are those of the jobs.
    return {
        item.name: item
        for job in (GeometryJobSchema, SacConfigSchema, ConfigSchema)
        for item in fields(job)
    }


def check_config(cfg: DictConfig) -> None:
    """Refuse, naming the key, its value and what it may be, a setting out of its choices or
    range (the schema's metadata), and a device this torch does not have."""
    problems: list[str] = []
    _check_node(cfg, "", problems, root=True)
    device = cfg.get("device")
    if device is not None:
        problems += device_problems(str(device))
    if problems:
        raise ConfigError("Invalid config: " + "; ".join(problems) + ".")


def _check_node(node: DictConfig, prefix: str, problems: list[str], root: bool = False) -> None:
    for name, spec in _schema_fields(node, root).items():
        if name == "hydra" or name not in node:
            continue
        meta = spec.metadata
        if OmegaConf.is_missing(node, name):
            continue
        # Nothing to check, and no interpolation to resolve (e.g. Hydra's paths):
        plain = OmegaConf.is_interpolation(node, name) or not isinstance(node[name], DictConfig)
        if not meta and plain:
            continue
        value = node[name]
        key = f"{prefix}{name}"
        if isinstance(value, DictConfig):
            _check_node(value, f"{key}.", problems)
            continue
        if isinstance(value, ListConfig):
            continue
        if "choices" in meta and value not in meta["choices"]:
            shown = ", ".join("null" if c is None else str(c) for c in meta["choices"])
            problems.append(f"{key}={value} is not one of the valid values: {shown}")
        if isinstance(value, bool) or not isinstance(value, int | float) or value is None:
            continue
        if meta.get("low") is not None and value < meta["low"]:
            problems.append(f"{key}={value} must be >= {meta['low']}")
        if meta.get("above") is not None and value <= meta["above"]:
            problems.append(f"{key}={value} must be > {meta['above']}")


def device_problems(device: str) -> list[str]:
    """What is wrong with ``device`` on this machine (nothing: an empty list)."""
    import torch

    if not DEVICE.match(device):
        return [f"device={device} is not one of auto, cpu, cuda, cuda:N, mps"]
    if device.startswith("cuda"):
        if not torch.cuda.is_available():
            return [f"device={device} but this torch has no CUDA; use device=cpu or device=auto"]
        index = int(device.split(":")[1]) if ":" in device else 0
        if index >= torch.cuda.device_count():
            count = torch.cuda.device_count()
            return [f"device={device} but this machine has {count} CUDA device(s)"]
    if device == "mps" and not torch.backends.mps.is_available():
        return ["device=mps but MPS is not available here; use device=cpu or device=auto"]
    return []


def warn_ignored_settings(cfg: DictConfig, overrides: list[str]) -> list[str]:
    """Log one warning per override of an ``iso`` setting that the chosen variant ignores
    (``agent=td3``/``pixel_td3``, or ``iso=none``); return the ignored keys."""
    agent = OmegaConf.select(cfg, "agent.name")
    kind = OmegaConf.select(cfg, "iso.kind")
    if agent not in ("td3", "pixel_td3") and kind is not None:
        return []
    reason = f"agent={agent} acts on raw actions" if agent in ("td3", "pixel_td3") else "iso=none"
    ignored = []
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key.startswith("iso."):
            ignored.append(key)
            log.warning("%s is ignored: %s, so no isometric loss is used.", override, reason)
    return ignored


class CheckConfig(Callback):
    """Hydra callback: :func:`check_config` before a single run makes its output directory.

    Hydra turns an exception raised in a callback into a warning and goes on, so a bad config
    ends the process here, with the message on stderr and exit status 2 (as argparse does).
    """

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        try:
            check_config(config)
        except ConfigError as error:
            print(f"error: {error}", file=sys.stderr)
            raise SystemExit(2) from error
