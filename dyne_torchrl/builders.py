"""The ``make_*`` builders of what every agent shares: embedding, envs, collector, replay, logger.

TorchRL sota style: one builder per part, each returning a real TorchRL object built from the
Hydra config. The agents themselves are built by :func:`dyne_torchrl.agents.make_agent`.

From pixels (``obs=pixels``, SPEC §6), ``td3`` and ``dyne_td3`` observe through the frozen state
encoder of the pixel embedding (``embedding=pixels``): S-DynE-TD3 and SA-DynE-TD3.
"""

from __future__ import annotations

import logging
import os
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict.nn import TensorDictModule
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv

from dyne_torchrl.agents import LATENT_AGENTS
from dyne_torchrl.config.checks import observation_problems, raise_problems
from dyne_torchrl.config.naming import run_group
from dyne_torchrl.config.schema import LoggerSchema, choices
from dyne_torchrl.embedding import (
    PixelEmbeddingSettings,
    StateEmbeddingSettings,
    embedding_figures,
    train_or_load_embedding,
    train_or_load_pixel_embedding,
)
from dyne_torchrl.envs import (
    ActionSequenceDecode,
    StateEncoderTransform,
    make_env,
)
from dyne_torchrl.modules.plan import plan_primer
from dyne_torchrl.modules.state_action import StateEncoder

log = logging.getLogger(__name__)


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU; anything else is passed to torch."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def check_observation(cfg: DictConfig, agent: str | None = None) -> str:
    """Checks that ``env``, ``obs`` and ``embedding`` fit (and ``agent``, if given): the rules
    of :func:`~dyne_torchrl.config.checks.observation_problems`; returns ``obs``."""
    raise_problems(observation_problems(cfg, agent))
    return cfg.obs.name


def make_embedding(cfg: DictConfig, agent: str, device: torch.device, run_dir: Path):
    """``(decoder, state_encoder, geometry)`` of the run's embedding, trained once per config
    and cached in ``cfg.cache_dir``; the parts ``agent`` does not use are None.

    From states, DynE's decoder (latent-action agents only). From pixels, SA-DynE's frozen state
    encoder, which every env observes through (S-DynE-TD3, SA-DynE-TD3; its per-epoch
    reconstruction PNGs go to ``run_dir/renders``), and its decoder for latent-action agents.
    ``pixel_td3`` needs none. ``geometry``: the embedding's figures for the dashboard.
    """
    latent = agent in LATENT_AGENTS
    if cfg.obs.name == "pixels" and agent != "pixel_td3":
        embedding = train_or_load_pixel_embedding(
            PixelEmbeddingSettings.from_hydra(cfg), cfg.cache_dir, device, run_dir / "renders"
        )
        log.info("SA-DynE embedding: %s, decoder: %s", embedding.model_dir, embedding.decoder_dir)
        decoder = frozen(embedding.decoder) if latent else None
        geometry = embedding_figures(embedding.geometry) if latent else {}
        return decoder, embedding.model.state_encoder, geometry
    if latent:
        embedding = train_or_load_embedding(
            StateEmbeddingSettings.from_hydra(cfg), cfg.cache_dir, device
        )
        return frozen(embedding.decoder), None, embedding_figures(embedding.geometry)
    return None, None, {}


def make_rl_env(
    cfg: DictConfig,
    decoder=None,
    num_envs: int | None = None,
    seed: int = 0,
    device=None,
    state_encoder: StateEncoder | None = None,
):
    """The env of ``cfg.env`` and ``cfg.obs``, with the plan state when acting via a decoder.

    ``device`` is where its tensors live: the policy's device for envs that ``rollout`` drives
    directly (evaluation, videos); collectors move data themselves.

    ``obs=pixels`` stacks ``cfg.obs.frame_stack`` frames of ``cfg.obs.image_size``; with
    ``state_encoder`` (S-/SA-DynE-TD3) the observation is its frozen mean, 100-d, and the pixels
    are dropped; without one (``agent=pixel_td3`` only) the observation stays ``"pixels"``.
    """
    obs = cfg.obs.name
    if obs == "pixels" and state_encoder is None and cfg.agent.name != "pixel_td3":
        raise ValueError(
            f"agent={cfg.agent.name} from pixels observes through the pixel embedding's state "
            "encoder: pass state_encoder."
        )
    if state_encoder is not None and (
        obs != "pixels"
        or (state_encoder.frame_stack, state_encoder.image_size)
        != (cfg.obs.frame_stack, cfg.obs.image_size)
    ):
        raise ValueError(
            "state_encoder needs obs=pixels with its frame_stack and image_size, "
            f"{state_encoder.frame_stack} and {state_encoder.image_size}."
        )
    frames = {}
    if obs == "pixels":
        frames = {"frame_stack": cfg.obs.frame_stack, "image_size": cfg.obs.image_size}
    env = make_env(
        cfg.env.name,
        obs=obs,
        num_envs=num_envs,
        seed=seed,
        device=device,
        max_episode_steps=cfg.env.max_episode_steps,
        **frames,
    )
    if state_encoder is not None:
        env.append_transform(StateEncoderTransform(state_encoder))
    if decoder is not None:
        # Last: the plan state is carried by the env, after every observation transform.
        env.append_transform(plan_primer(decoder.k, decoder.embed_dim, decoder.action_dim))
    return env


def make_latent_env(
    cfg: DictConfig,
    decoder,
    num_envs: int | None = None,
    seed: int = 0,
    device=None,
    state_encoder: StateEncoder | None = None,
) -> TransformedEnv:
    """The env of :func:`make_rl_env` acting through ``decoder``: its actions are DynE latents,
    each executed as ``k`` raw steps (:class:`~dyne_torchrl.envs.ActionSequenceDecode`, with the
    discounted reward of ``cfg.agent.gamma`` per raw step)."""
    env = make_rl_env(cfg, None, num_envs, seed, device, state_encoder)
    env.append_transform(ActionSequenceDecode(decoder, gamma=cfg.agent.gamma))
    return env


def make_collector(
    cfg: DictConfig, env: TransformedEnv, policy, device: torch.device, init_random_frames: int = 0
) -> Collector:
    """TorchRL's collector of batches of ``cfg.agent.frames_per_batch`` steps of ``env`` (raw
    steps, or DynE-SAC's latent ones), until the caller stops iterating; the first
    ``init_random_frames`` with random actions of ``env``'s spec (DynE-SAC's warm-up).

    Unbounded on purpose: a collector that reaches its ``total_frames`` closes its env, and the
    training loop steps the same env with one collector per segment between checkpoints
    (``dyne_torchrl.run_loop``; shut each down with ``close_env=False``).
    """
    return Collector(
        env,
        policy,
        frames_per_batch=cfg.agent.frames_per_batch,
        total_frames=-1,
        init_random_frames=init_random_frames,
        device=device,
        # Our policies keep no per-episode state that InitTracker would reset (the plan
        # executor carries its own): nothing to append to the env.
        auto_register_policy_transforms=False,
    )


def make_replay_buffer(cfg: DictConfig, device: torch.device) -> TensorDictReplayBuffer:
    """Uniform replay over every stored step (SPEC §5: batch 100), at most ``total_steps`` of
    them (every stored step is at least one raw step)."""
    storage = LazyTensorStorage(int(min(cfg.agent.buffer_size, cfg.total_steps)), device=device)
    return TensorDictReplayBuffer(storage=storage, batch_size=cfg.agent.batch_size)


def make_logger(cfg: DictConfig, run_dir: Path, experiment: str, job_type: str = "train"):
    """TorchRL's CSV, wandb (offline unless configured) or TensorBoard logger under ``run_dir``.

    A wandb run carries ``group`` (:func:`~dyne_torchrl.config.naming.run_group`: the variant's
    name, its seeds one group on a dashboard), ``job_type``, tags (env, obs, agent, iso kind) and
    the full resolved config.
    """
    backend, backends = cfg.logger.backend, choices(LoggerSchema, "backend")
    if backend not in backends:
        raise ValueError(f"Unknown logger {backend!r}. Valid loggers: {', '.join(backends)}.")
    log_dir = Path(run_dir) / "logs"
    if backend == "csv":
        from torchrl.record.loggers.csv import CSVLogger

        return CSVLogger(experiment, log_dir=str(log_dir))
    if backend == "tensorboard":
        from torchrl.record.loggers.tensorboard import TensorboardLogger

        return TensorboardLogger(experiment, log_dir=str(log_dir))
    from torchrl.record.loggers.wandb import WandbLogger

    os.environ.setdefault("WANDB_SILENT", "true")
    group, agent = run_group(cfg), OmegaConf.select(cfg, "agent.name")  # no agent: an embedding
    return WandbLogger(
        experiment,
        offline=cfg.logger.mode != "online",
        save_dir=str(run_dir),
        project=cfg.logger.project,
        config=OmegaConf.to_container(cfg, resolve=True),
        group=group,
        job_type=job_type,
        tags=[cfg.env.name, cfg.obs.name, agent or "embedding", f"iso-{cfg.iso.kind or 'none'}"],
    )


def frozen(module: TensorDictModule) -> TensorDictModule:
    """``module`` in eval mode with gradients off (the decoder is fixed during RL)."""
    module.eval()
    for parameter in module.parameters():
        parameter.requires_grad_(False)
    return module
