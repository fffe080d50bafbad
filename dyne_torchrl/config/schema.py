"""The typed schema of the Hydra config: one dataclass per group (stored by config/store.py).

Each YAML option of a group lists its group's schema first in its ``defaults`` (``base_env``,
``base_agent``, ...), and ``config.yaml`` / ``train_embedding.yaml`` / ``nu_sweep.yaml`` list
``base_config`` (or ``base_embedding_job``). OmegaConf then refuses, while it composes the config
and before anything runs, a key the schema lacks (a typo) and a value of the wrong type
(``iso.decoder_coeff=abc``), naming the key. What types cannot say is in each field's metadata
(:func:`choice`, :func:`number`), checked by :mod:`dyne_torchrl.config.checks`.

Importing :mod:`dyne_torchrl` registers the schema.
"""

from __future__ import annotations

from dataclasses import dataclass, field, fields
from typing import Any

from omegaconf import MISSING

from dyne_torchrl.objectives.iso_settings import (
    ISO_TARGETS,
    KINDS,
    LATENT_METRICS,
    REDUCTIONS,
    SAMPLINGS,
)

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
    # dyne_td3: the latent box, [-max_e, max_e]^d (max) or the data latents' quantiles at the
    # levels (1 - q) / 2 and (1 + q) / 2 per dimension (quantile, q = latent_quantile, a
    # multiple of 0.001): dyne_torchrl.modules.latent_box.
    latent_box: str = choice("max", "max", "quantile")
    latent_quantile: float = fraction(0.99)


@dataclass
class IsoSchema:
    """``iso``: the isometric regularizer (eq. 8, 10 with 11-13); ``kind: null`` is none."""

    # The choices of IsoSettings, which the embedding stages and IsometricLoss receive.
    kind: str | None = choice(None, None, *KINDS)
    target: str = choice("decoder", *ISO_TARGETS)
    decoder_coeff: float = non_negative(1e-4)
    encoder_coeff: float = non_negative(1e-3)
    sampling: str = choice("data", *SAMPLINGS)
    reduction: str = choice("mean", *REDUCTIONS)
    latent_metric: str = choice("auto", *LATENT_METRICS)


@dataclass
class LoggerSchema:
    """``logger``: TorchRL's CSV, wandb or TensorBoard logger."""

    backend: str = choice("csv", "csv", "wandb", "tensorboard")
    project: str = "dyne-torchrl"  # wandb
    mode: str = choice("offline", "offline", "online", "disabled")  # wandb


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
class NuSweepJobSchema(_JobSchema):
    """``nu_sweep.yaml``: the ν sweep of the geometry (each list's items are checked)."""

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
