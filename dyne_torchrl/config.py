"""The typed schema of the Hydra config: one dataclass per group, registered in the ConfigStore.

Each YAML option of a group lists its group's schema first in its ``defaults`` (``base_env``,
``base_agent``, ...), and ``config.yaml`` / ``train_embedding.yaml`` / ``geometry.yaml`` list
``base_config`` (or ``base_embedding_job``). OmegaConf then refuses, while it composes the config
and before anything runs, a key the schema lacks (a typo) and a value of the wrong type
(``iso.decoder_coeff=abc``), naming the key. What types cannot say is in each field's metadata and
checked by :func:`check_config`: the allowed values of a choice, the range of a number (every
number must also be finite: ``nan`` and ``inf`` are refused), that a count is a whole number
(``total_steps=1e6`` is read as 1000000, ``2.5`` is refused), and the rules across groups (which
envs render pixels, which embedding each agent needs from pixels, ``iso.latent_metric`` against
``iso.target``, a cache and run directory that can be made and written). The scripts run it
before any dataset, embedding or output directory is made: the Hydra callback
:class:`CheckConfig` checks a single run, and every job of a multirun before the first starts;
each job checks its own config again.

Importing :mod:`dyne_torchrl` registers the schema.
"""

from __future__ import annotations

import itertools
import logging
import math
import os
import re
import sys
import tempfile
import typing
from dataclasses import dataclass, field, fields, is_dataclass, make_dataclass
from pathlib import Path
from typing import Any

from hydra.core.config_store import ConfigStore
from hydra.core.global_hydra import GlobalHydra
from hydra.core.hydra_config import HydraConfig
from hydra.core.override_parser.overrides_parser import OverridesParser
from hydra.errors import HydraException
from hydra.experimental.callback import Callback
from omegaconf import MISSING, DictConfig, ListConfig, OmegaConf, read_write
from omegaconf.errors import OmegaConfBaseException

from dyne_envs import TASKS as PIXEL_TASKS  # the dm_control tasks, the only ones that render

log = logging.getLogger(__name__)

#: A count (steps, sizes, epochs, widths): a whole number, which people write as ``1e6`` too.
#: OmegaConf's int nodes refuse every float, so counts are untyped in the schema;
#: :func:`check_config` refuses what is not a whole number and makes ``1e6`` the int 1000000.
Count = Any

#: The envs seed numpy's ``RandomState`` (below 2**32) with the seed plus step offsets.
SEED_MAX = 2**31 - 1

OBSERVATIONS = ("state", "pixels")
#: The embedding options (``conf/embedding``): DynE from states, SA-DynE from pixels (SPEC §6).
EMBEDDINGS = ("state", "pixels")
#: The agents that act on raw actions, so that no ``iso`` setting reaches them.
RAW_ACTION_AGENTS = ("td3", "pixel_td3")


class ConfigError(ValueError):
    """A setting has a value it cannot take."""


def choice(default: Any, *choices: Any) -> Any:
    """A field that takes one of ``choices`` (``default`` among them)."""
    return field(default=default, metadata={"choices": choices})


def choices(schema: type, name: str) -> tuple:
    """The values the ``choice`` field ``name`` of ``schema`` takes."""
    return next(item for item in fields(schema) if item.name == name).metadata["choices"]


def number(
    default: Any = MISSING,
    *,
    low: float | None = None,
    above: float | None = None,
    high: float | None = None,
    integer: bool = False,
    nullable: bool = False,
) -> Any:
    """A finite number ``>= low`` (or ``> above``) and ``<= high``; ``integer``: a whole number
    (a :data:`Count`); ``nullable``: or null."""
    metadata = {"low": low, "above": above, "high": high, "integer": integer, "nullable": nullable}
    return field(default=default, metadata=metadata)


def positive(default: Any = MISSING) -> Any:
    return number(default, above=0)


def non_negative(default: Any = MISSING) -> Any:
    return number(default, low=0)


def fraction(default: Any = MISSING) -> Any:
    """A number in (0, 1]: a discount, a soft-update weight."""
    return number(default, above=0, high=1)


#: The metadata of a :data:`Count` field: ``field(default=100, metadata=COUNT)``.
COUNT = number(above=0, integer=True).metadata
NON_NEGATIVE_COUNT = number(low=0, integer=True).metadata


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
    max_episode_steps: Count = field(default=100, metadata=COUNT)
    total_steps: Count = field(default=50_000, metadata=COUNT)  # raw env steps
    # Raw env steps between evaluations: the reacher tasks' 1000 (DynE's notebook); the
    # gymnasium tasks set the TD3 paper's 5000 (10 episodes of 1000 steps each time).
    eval_every: Count = field(default=1000, metadata=COUNT)
    # TD3 settings the task asks for, read by agent/td3.yaml (the gymnasium tasks have them).
    td3: dict[str, Any] = field(default_factory=dict)


@dataclass
class ObsSchema:
    """``obs``: ``state`` or 64x64 RGB ``pixels`` (stacked frames)."""

    name: str = choice("state", *OBSERVATIONS)
    frame_stack: Count = field(default=4, metadata=COUNT)
    image_size: Count = field(default=64, metadata=COUNT)  # a multiple of 16 (see check_config)


@dataclass
class AgentSchema:
    """``agent``: TD3 on raw actions, DynE-TD3 (eq. 4-5) or TD3 on raw pixels."""

    name: str = choice("dyne_td3", "dyne_td3", "td3", "pixel_td3")
    hidden: list[int] = field(default_factory=lambda: [400, 300], metadata={"above": 0})
    lr_actor: float = positive(1e-3)
    lr_critic: float = positive(1e-3)
    batch_size: Count = field(default=100, metadata=COUNT)
    gamma: float = fraction(0.99)
    tau: float = fraction(0.005)
    policy_delay: Count = field(default=2, metadata=COUNT)
    exploration_noise: float = non_negative(0.1)
    policy_noise: float = non_negative(0.2)
    noise_clip: float = non_negative(0.5)
    loss_function: str = choice("l2", "l2", "l1", "smooth_l1")
    buffer_size: Count = field(default=1_000_000, metadata=COUNT)
    frames_per_batch: Count = field(default=100, metadata=COUNT)
    utd_ratio: float = non_negative(1.0)
    # Raw steps of uniform actions, no updates:
    init_random_steps: Count = field(default=0, metadata=NON_NEGATIVE_COUNT)
    update: str = choice("auto", "auto", "lean", "torchrl")
    compile: bool = False
    cudagraphs: bool = False
    features: Count = field(default=100, metadata=COUNT)  # pixel_td3: conv encoder output size
    encoder_hidden: Count = field(default=400, metadata=COUNT)  # pixel_td3: its head's width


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


def _settings_schema(name: str, config_class: type, group_option: str, renamed: dict) -> type:
    """A group's schema from an embedding config dataclass: its settings, typed as it types
    them (less the ones the config gets from elsewhere; an int is a :data:`Count`), plus the
    option's ``name`` and the ``renamed`` settings' old names (null, so that
    :func:`check_config` can point a user of one to the new name).

    Every number must be ``> 0`` if it is in ``_POSITIVE``, else ``>= 0``.
    """
    hints = typing.get_type_hints(config_class)
    outside = {"task", "seed", "episode_steps", "iso", "image_size", "frame_stack"}
    specs = [("name", str, field(default=group_option))]
    for item in fields(config_class):
        if item.name in outside:
            continue
        kind, metadata = hints[item.name], {}
        if kind in (int, float) or kind == (int | None):
            bound = {"above": 0} if item.name in _POSITIVE else {"low": 0}
            integer = kind is not float
            metadata = number(**bound, integer=integer, nullable=kind == (int | None)).metadata
            kind = Count if integer else kind
        if item.name in _CHOICES:
            metadata = {"choices": _CHOICES[item.name]}
        specs.append((item.name, kind, field(default=item.default, metadata=metadata)))
    for old, new in renamed.items():
        specs.append((old, Any, field(default=None, metadata={"renamed": new})))
    return make_dataclass(name, specs)


_POSITIVE = {
    "k",
    "dataset_size",
    "stride",
    "data_envs",
    "encoder_epochs",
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
    seed: int = number(0, low=0, high=SEED_MAX)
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
    total_steps: Count = field(default=50_000, metadata=COUNT)
    eval_every: Count = field(default=1000, metadata=COUNT)
    eval_episodes: Count = field(default=10, metadata=COUNT)
    resume: bool = False
    video: bool = False


@dataclass
class SacAgentSchema:
    """``dyne_sac.yaml``'s ``agent``: TorchRL's SAC on DynE latents (``agents.dyne_sac``)."""

    name: str = choice("dyne_sac", "dyne_sac")
    hidden: list[int] = field(default_factory=lambda: [256, 256], metadata={"above": 0})
    lr: float = positive(3e-4)
    batch_size: Count = field(default=256, metadata=COUNT)
    gamma: float = fraction(0.99)  # per raw step
    tau: float = fraction(0.005)
    alpha_init: float = positive(1.0)
    buffer_size: Count = field(default=1_000_000, metadata=COUNT)
    frames_per_batch: Count = field(default=25, metadata=COUNT)  # latent steps
    init_random_steps: Count = field(default=1000, metadata=NON_NEGATIVE_COUNT)  # raw steps
    utd_ratio: float = non_negative(1.0)  # updates per raw step
    target: str = choice("semi_mdp", "semi_mdp", "latent")


@dataclass
class SacConfigSchema(EmbeddingJobSchema):
    """``dyne_sac.yaml``: SAC through ``envs.ActionSequenceDecode``."""

    agent: SacAgentSchema = field(default_factory=SacAgentSchema)
    device: str = "auto"
    total_steps: Count = field(default=25_000, metadata=COUNT)  # raw env steps
    eval_every: Count = field(default=1000, metadata=COUNT)
    eval_episodes: Count = field(default=10, metadata=COUNT)
    resume: bool = False


@dataclass
class GeometryJobSchema(_JobSchema):
    """``geometry.yaml``: the ν sweep of the geometry (each list's items are checked)."""

    kinds: list[str] = field(
        default_factory=lambda: ["iso", "log", "harmonic"],
        metadata={"choices": ("iso", "log", "harmonic", "relaxed")},
    )
    coeffs: list[float] = field(
        default_factory=lambda: [1e-4, 1e-3, 1e-2, 1e-1, 1.0], metadata={"low": 0}
    )
    seeds: list[int] = field(default_factory=lambda: [0], metadata={"low": 0, "high": SEED_MAX})
    max_latent_error: float = positive(0.1)
    out: str | None = None


def register_configs() -> None:
    """Store every schema in Hydra's ConfigStore (idempotent)."""
    from dyne_torchrl.embedding.config import (
        RENAMED_SETTINGS,
        EmbeddingConfig,
        PixelEmbeddingConfig,
    )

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
    for option, config_class, schema in (
        ("state", EmbeddingConfig, "state"),
        ("pixels", PixelEmbeddingConfig, "pixel"),
    ):
        node = _settings_schema(
            f"{schema.title()}EmbeddingSchema", config_class, option, RENAMED_SETTINGS
        )
        store.store(group="embedding", name=f"base_{schema}_embedding", node=node)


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


def check_config(cfg: DictConfig, run_dir: str | os.PathLike | None = None) -> None:
    """Refuse a config with any of the :func:`config_problems`, or a ``run_dir`` that cannot be
    made and written, naming every problem at once.

    Makes each count written as an integer-valued float an int, in place (``total_steps=1e6``).
    """
    problems = config_problems(cfg)
    if run_dir is not None:
        problems += directory_problems("hydra.run.dir", run_dir)
    if problems:
        raise ConfigError("Invalid config: " + "; ".join(problems) + ".")


def config_problems(cfg: DictConfig) -> list[str]:
    """What is wrong with ``cfg``, each naming the key, its value and the fix: a setting out of
    its choices or range or not finite, a count that is not a whole number (the schema's
    metadata), a rule across groups broken, a ``cache_dir`` that cannot be made and written, a
    device this torch does not have. Makes integer-valued float counts ints, in place."""
    found = _check_node(cfg, "", root=True)
    refused = {key for key, _ in found}
    problems = [problem for _, problem in found] + _cross_group_problems(cfg, refused)
    device = cfg.get("device")
    if device is not None:
        problems += device_problems(str(device))
    return problems


def _check_node(node: DictConfig, prefix: str, root: bool = False) -> list[tuple[str, str]]:
    """``(key, problem)`` for each setting of ``node`` (and of its groups) its metadata refuses."""
    found = []
    for name, spec in _schema_fields(node, root).items():
        if name == "hydra" or name not in node or OmegaConf.is_missing(node, name):
            continue
        meta = spec.metadata
        # Nothing to check, and no interpolation to resolve (e.g. Hydra's paths):
        plain = OmegaConf.is_interpolation(node, name) or not isinstance(node[name], DictConfig)
        if not meta and plain:
            continue
        key, value = f"{prefix}{name}", node[name]
        if isinstance(value, DictConfig):
            found += _check_node(value, f"{key}.")
        elif isinstance(value, ListConfig):
            for index, item in enumerate(value):
                found += [(key, problem) for problem in _problems(f"{key}[{index}]", item, meta)]
        elif problems := _problems(key, value, meta):
            found += [(key, problem) for problem in problems]
        elif meta.get("integer") and value is not None and not isinstance(value, int):
            with read_write(node):
                node[name] = _whole(value)
    return found


def _problems(key: str, value: Any, meta: dict) -> list[str]:
    """What ``meta`` (a field's metadata) refuses in ``value``."""
    if "renamed" in meta:
        new = key.rsplit(".", 1)[0] + "." + meta["renamed"]
        return [] if value is None else [f"{key}={value} was renamed: use {new}={value}"]
    if "choices" in meta:
        if value in meta["choices"]:
            return []
        shown = ", ".join("null" if item is None else str(item) for item in meta["choices"])
        return [f"{key}={value} is not one of the valid values: {shown}"]
    if value is None and meta.get("nullable", True):
        return []
    bounds = _bounds(meta)
    if meta.get("integer"):
        if _whole(value) is None:
            return [f"{key}={value} must be a whole number {bounds}, a count such as 1000 or 1e3"]
        value = _whole(value)
    elif isinstance(value, bool) or not isinstance(value, int | float):
        return []
    elif not math.isfinite(value):
        return [f"{key}={value} must be a finite number {bounds}".rstrip()]
    shown = f"{key}={value}"
    if meta.get("low") is not None and value < meta["low"]:
        return [f"{shown} must be >= {meta['low']}"]
    if meta.get("above") is not None and value <= meta["above"]:
        return [f"{shown} must be > {meta['above']}"]
    if meta.get("high") is not None and value > meta["high"]:
        return [f"{shown} must be <= {meta['high']}"]
    return []


def _bounds(meta: dict) -> str:
    """``meta``'s range in words: ``> 0 and <= 1``."""
    parts = [
        f"{sign} {meta[name]}"
        for name, sign in (("low", ">="), ("above", ">"), ("high", "<="))
        if meta.get(name) is not None
    ]
    return " and ".join(parts)


def _whole(value: Any) -> int | None:
    """``value`` as an int if it is a whole number (``1e6``, ``"1000"``), else None."""
    if isinstance(value, str):
        try:
            return int(value)
        except ValueError:
            try:
                value = float(value)
            except ValueError:
                return None
    if isinstance(value, bool) or not isinstance(value, int | float):
        return None
    if isinstance(value, float):
        return int(value) if value.is_integer() else None  # nan, inf: not integers
    return value


#: ``(key, limit, why)``: the setting ``key`` must be at most the setting ``limit``.
_AT_MOST = (
    ("embedding.k", "env.max_episode_steps", "a window of k actions lies in one episode"),
    (
        "embedding.batch_size",
        "embedding.windows_per_epoch",
        "an encoder epoch takes windows_per_epoch // batch_size steps",
    ),
    ("embedding.predicted_frames", "obs.frame_stack", "the last frames of the stack are predicted"),
    ("agent.batch_size", "agent.buffer_size", "a batch is drawn from the replay buffer"),
)


def _cross_group_problems(cfg: DictConfig, refused: set[str]) -> list[str]:
    """The rules across groups, each checked where the settings it reads passed on their own."""

    def setting(key: str) -> Any:
        return None if key in refused else OmegaConf.select(cfg, key, default=None)

    names = ("env.name", "obs.name", "embedding.name", "agent.name")
    agent = setting("agent.name")
    problems = [] if refused.intersection(names) else observation_problems(cfg, agent)
    kind, target, metric = (setting(f"iso.{name}") for name in ("kind", "target", "latent_metric"))
    if None not in (kind, target, metric) and agent not in RAW_ACTION_AGENTS:
        from dyne_torchrl.embedding.config import ActionEmbeddingSettings

        try:  # the embedding's own rule (ActionEmbeddingSettings.__post_init__)
            iso = {"target": target, "latent_metric": metric}
            ActionEmbeddingSettings(task=setting("env.name"), iso=iso)
        except ValueError as error:
            problems.append(str(error).rstrip("."))
    for key, limit, why in _AT_MOST:
        value, bound = setting(key), setting(limit)
        if None not in (value, bound) and value > bound:
            problems.append(f"{key}={value} must be <= {limit}={bound}: {why}")
    image_size = setting("obs.image_size")
    if setting("obs.name") == "pixels" and image_size is not None and image_size % 16:
        problems.append(
            f"obs.image_size={image_size} must be a multiple of 16 (the conv stacks halve it 4 "
            "times): use 64, as the reference"
        )
    if "kinds" in cfg and setting("iso.kind") is None and "iso.kind" not in refused:
        problems.append(
            "iso.kind=null (iso=none): geometry.py gives each row a kind of `kinds` and takes "
            "the other iso settings from the iso group: pass iso=iso"
        )
    for key in ("cache_dir", "out"):
        problems += _directory_setting_problems(cfg, key)
    return problems


def observation_problems(cfg: DictConfig, agent: str | None = None) -> list[str]:
    """What keeps ``env``, ``obs`` and ``embedding`` (and ``agent``, if given) from going
    together. Pixels come from the dm_control tasks alone; from pixels, every embedding user
    needs the pixel embedding, and only ``pixel_td3`` (which has no embedding) may run with
    another. A job without ``obs`` (geometry.py) measures the state embedding."""
    env = OmegaConf.select(cfg, "env.name")
    obs = OmegaConf.select(cfg, "obs.name", default="state")
    embedding = OmegaConf.select(cfg, "embedding.name")
    if obs not in OBSERVATIONS:
        return [f"Unknown obs {obs!r}. Valid values: {', '.join(OBSERVATIONS)}"]
    if embedding not in EMBEDDINGS:
        return [f"embedding.name={embedding} is unknown. Valid values: {', '.join(EMBEDDINGS)}"]
    problems = []
    if obs == "pixels" and env not in PIXEL_TASKS:
        problems.append(
            f"env={env} with obs=pixels: {env} runs from states only (gymnasium's MuJoCo tasks "
            f"render no pixels here): use obs=state, or a task with pixels "
            f"({', '.join(PIXEL_TASKS)})"
        )
    if embedding == "pixels" and "obs" not in cfg:
        problems.append("embedding=pixels: this job measures the state embedding: drop it")
    elif obs == "state" and embedding == "pixels":
        problems.append(
            "embedding=pixels is the SA-DynE embedding learnt from pixels: add obs=pixels, or "
            "drop embedding=pixels (embedding=state) to stay with obs=state"
        )
    if obs == "pixels" and embedding != "pixels" and agent != "pixel_td3":
        user = f"agent={agent}" if agent is not None else "the embedding"
        problems.append(
            f"obs=pixels with {user} needs the SA-DynE embedding from pixels: drop "
            f"embedding={embedding} (obs=pixels selects it) or add embedding=pixels (or "
            "agent=pixel_td3 for TD3 on raw pixels)"
        )
    if agent == "pixel_td3" and obs != "pixels":
        problems.append("agent=pixel_td3 is TD3 on raw pixels: add obs=pixels")
    return problems


def raise_problems(problems: list[str]) -> None:
    """Raise :class:`ConfigError` naming ``problems``, if there are any."""
    if problems:
        raise ConfigError("; ".join(problems) + ".")


def _directory_setting_problems(cfg: DictConfig, key: str) -> list[str]:
    if key not in cfg:
        return []
    try:
        path = cfg[key]
    except OmegaConfBaseException as error:
        # Outside a Hydra run ${hydra:...} has nothing to resolve from: the caller's business.
        return [f"{key} cannot be resolved: {error}"] if HydraConfig.initialized() else []
    return [] if path is None else directory_problems(key, path)


def directory_problems(key: str, path: str | os.PathLike) -> list[str]:
    """What keeps a folder at ``path`` from being made and written (nothing: an empty list).

    Tried for real in the nearest folder that exists, with a folder made there and removed at
    once, so that permissions, read-only mounts and pseudo-filesystems (/proc, /sys) all give
    the answer the run would get.
    """
    target = Path(path).expanduser().absolute()
    existing = target
    while not existing.exists() and existing != existing.parent:
        existing = existing.parent
    if not existing.is_dir():
        where = "is a file" if existing == target else f"is under {existing}, a file"
        return [f"{key}={path} {where}, not a folder: choose another {key}"]
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".dyne-write-check-", dir=existing))
    except OSError as error:
        return [
            f"{key}={path}: no folder can be made in {existing} ({error.strerror}): choose "
            f"another {key}, in a folder you can write"
        ]
    return []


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


def sweep_jobs(config: DictConfig) -> list[list[str]]:
    """The overrides of each job of the multirun ``config``, in launch order: every combination
    of the values of the sweeper's ``params`` and the command line's overrides, as Hydra's
    basic sweeper launches them.

    A sweeper that searches (Optuna) draws its trials from the same space: its choices and
    ranges are expanded alike and an interval gives its two ends, so every fixed setting and
    every choice is checked, but not the inside of an interval (each trial checks its own).
    """
    params = OmegaConf.select(config, "hydra.sweeper.params") or {}
    arguments = [f"{key}={value}" for key, value in params.items()]
    arguments += list(config.hydra.overrides.task)
    parser = OverridesParser.create(config_loader=GlobalHydra.instance().config_loader())
    values: dict[str, list[str]] = {}
    for override in parser.parse_overrides(arguments):
        key = override.get_key_element()
        if override.is_discrete_sweep():
            values[key] = list(override.sweep_string_iterator())
        elif override.is_interval_sweep():
            interval = override.value()
            values[key] = [str(interval.start), str(interval.end)]
        else:
            values[key] = [override.get_value_element_as_str()]
    return [
        [f"{key}={value}" for key, value in zip(values, combination, strict=True)]
        for combination in itertools.product(*values.values())
    ]


def check_sweep(config: DictConfig) -> None:
    """:func:`check_config` for every job of the multirun ``config`` (:func:`sweep_jobs`), each
    composed as its launcher will compose it, and the sweep directory; every problem is named
    once, with the jobs that have it."""
    loader = GlobalHydra.instance().config_loader()
    problems = directory_problems("hydra.sweep.dir", config.hydra.sweep.dir)
    jobs = sweep_jobs(config)
    found: dict[str, list[int]] = {}
    try:
        for number, overrides in enumerate(jobs):
            try:
                job = loader.load_sweep_config(config, overrides)
                HydraConfig.instance().set_config(job)  # its ${hydra:...}, as in the job
                job_problems = config_problems(job)
            except (HydraException, OmegaConfBaseException) as error:
                cause = f": {str(error.__cause__).splitlines()[0]}" if error.__cause__ else ""
                job_problems = [f"{error}{cause}"]
            for problem in job_problems:
                found.setdefault(problem, []).append(number)
    finally:
        HydraConfig.instance().set_config(config)
    problems += [f"{problem} ({_job_names(numbers, jobs)})" for problem, numbers in found.items()]
    if problems:
        raise ConfigError("Invalid multirun, no job started: " + "; ".join(problems) + ".")


def _job_names(numbers: list[int], jobs: list[list[str]]) -> str:
    """``job 1: seed=-1, job 3: seed=-3`` (by the overrides that differ between jobs), or
    ``every job``."""
    if len(numbers) == len(jobs) > 1:
        return "every job"
    varying = [index for index in range(len(jobs[0])) if len({job[index] for job in jobs}) > 1]
    names = [
        f"job {number}" + (": " + " ".join(jobs[number][i] for i in varying) if varying else "")
        for number in numbers[:3]
    ]
    more = f" and {len(numbers) - 3} more" if len(numbers) > 3 else ""
    return ", ".join(names) + more


def warn_ignored_settings(cfg: DictConfig, overrides: list[str]) -> list[str]:
    """Log one warning per override of an ``iso`` setting that the chosen variant ignores
    (``agent=td3``/``pixel_td3``, or ``iso=none``); return the ignored keys."""
    agent = OmegaConf.select(cfg, "agent.name")
    kind = OmegaConf.select(cfg, "iso.kind")
    if agent not in RAW_ACTION_AGENTS and kind is not None:
        return []
    reason = f"agent={agent} acts on raw actions" if agent in RAW_ACTION_AGENTS else "iso=none"
    ignored = []
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key.startswith("iso."):
            ignored.append(key)
            log.warning("%s is ignored: %s, so no isometric loss is used.", override, reason)
    return ignored


class CheckConfig(Callback):
    """Hydra callback: :func:`check_config` before a single run makes its output directory, and
    :func:`check_sweep` before a multirun makes its sweep directory and starts job 0.

    Hydra turns an exception raised in a callback into a warning and goes on, so a bad config
    ends the process here, with the message on stderr and exit status 2 (as argparse does).
    """

    def on_run_start(self, config: DictConfig, **kwargs: Any) -> None:
        HydraConfig.instance().set_config(config)  # ${hydra:...} resolves, as in the job
        _exit_if_invalid(lambda: check_config(config, config.hydra.run.dir))

    def on_multirun_start(self, config: DictConfig, **kwargs: Any) -> None:
        HydraConfig.instance().set_config(config)
        _exit_if_invalid(lambda: check_sweep(config))


def _exit_if_invalid(check) -> None:
    try:
        check()
    except ConfigError as error:
        print(f"error: {error}", file=sys.stderr)
        raise SystemExit(2) from error
