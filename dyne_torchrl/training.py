"""Pieces of the RL training loop shared by the scripts and benchmarks: the update step,
evaluation, loggers and videos."""

from __future__ import annotations

import logging
import os
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SoftUpdate, TD3Loss

log = logging.getLogger(__name__)

LOGGERS = ("csv", "wandb", "tensorboard")
UPDATES = ("auto", "lean", "torchrl")


EVAL_SEED = 10_000
"""Evaluation episodes use their own seeds, ``EVAL_SEED + step`` at each evaluation step: every
run (any variant, seed or script) is evaluated on the same episodes at a step, so comparisons
are paired."""


def configure_torch() -> None:
    """Process-wide settings the scripts run with.

    Denormal floats appear in late training (tiny gradients in Adam's moments, weights decaying
    toward zero) and are up to 100x slower on x86 CPUs: a TD3 update went from 8 ms to 80 ms, a
    decoder epoch from 4 s to 90 s. Flushing them to zero changes results by less than 1e-38.
    """
    torch.set_flush_denormal(True)
    if os.environ.get("DYNE_DETERMINISTIC") == "1":
        # For comparisons that must be repeatable on a GPU (benchmarks/gpu_check.py); cuBLAS
        # also needs CUBLAS_WORKSPACE_CONFIG=:4096:8 in the environment.
        torch.backends.cudnn.deterministic = True
        torch.backends.cudnn.benchmark = False


class PhaseTimer:
    """Wall-clock seconds of a loop, split by phase: ``lap(name)`` charges the time since the
    previous lap to ``name``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, phase: str) -> None:
        now = time.perf_counter()
        self.seconds[phase] = self.seconds.get(phase, 0.0) + now - self._last
        self._last = now


class NonFiniteLossError(FloatingPointError):
    """Training produced NaN or inf."""


def make_update(
    loss: TD3Loss,
    critic_optimizer: torch.optim.Optimizer,
    actor_optimizer: torch.optim.Optimizer,
    target_updater: SoftUpdate,
    policy_delay: int = 2,
) -> Callable[[TensorDictBase, int], dict[str, torch.Tensor]]:
    """One TD3 / DynE-TD3 update: a critic step, and every ``policy_delay`` updates an actor step
    (eq. 5) followed by the soft target update (the reference updates targets with the actor)."""

    def update(batch: TensorDictBase, index: int) -> dict[str, torch.Tensor]:
        critic_loss, _ = loss.value_loss(batch)
        critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        critic_optimizer.step()
        out = {"critic_loss": critic_loss.detach()}
        if index % policy_delay == 0:
            actor_loss, _ = loss.actor_loss(batch)
            actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            actor_optimizer.step()
            target_updater.step()
            out["actor_loss"] = actor_loss.detach()
        return out

    return update


def make_update_step(cfg: DictConfig, agent, replay_buffer, critic_optimizer, actor_optimizer):
    """The update and the replay sampling the script runs, per ``cfg.agent.update``:

    - ``lean``: :class:`~dyne_torchrl.lean_update.LeanTD3Update` on the loss's parameters and a
      :class:`~dyne_torchrl.lean_update.ReplaySampler` (the same maths, about 1.8x faster here);
      ``agent.compile`` and, on CUDA, ``agent.cudagraphs`` apply to it;
    - ``torchrl``: ``TD3Loss.value_loss`` / ``actor_loss`` + ``SoftUpdate`` on
      ``replay_buffer.sample()`` (:func:`make_update`), for networks the lean path does not know;
    - ``auto``: ``lean`` when the agent's networks are the MLPs of ``modules.agents``.

    Returns ``(update, sample)``: ``update(sample(), index)`` is one update.
    """
    from dyne_torchrl.lean_update import (
        LeanTD3Update,
        ReplaySampler,
        UnsupportedNetworkError,
        sampler_roles,
    )

    agent_cfg = cfg.agent
    mode = agent_cfg.get("update", "auto")
    if mode not in UPDATES:
        raise ValueError(f"Unknown agent.update {mode!r}. Valid values: {', '.join(UPDATES)}.")
    fast = {"compile": bool(agent_cfg.get("compile", False))}
    fast["cudagraphs"] = bool(agent_cfg.get("cudagraphs", False))
    if mode != "torchrl":
        try:
            update = LeanTD3Update(
                agent.loss,
                critic_optimizer,
                actor_optimizer,
                tau=agent_cfg.tau,
                policy_delay=agent_cfg.policy_delay,
                gamma=agent_cfg.gamma,
                **fast,
            )
        except UnsupportedNetworkError:
            if mode == "lean":
                raise
            log.info("agent.update=auto: these networks take the TorchRL update (TD3Loss).")
        else:
            roles = sampler_roles(update, agent.stored_keys)
            return update, ReplaySampler(replay_buffer, roles, agent_cfg.batch_size)
    if any(fast.values()):
        flags = " and ".join(f"agent.{name}" for name, on in fast.items() if on)
        raise ValueError(
            f"{flags} apply to the lean update only (agent.update=lean, or auto with the MLP "
            "agents of dyne_torchrl.modules.agents); set them to false for this agent."
        )
    update = make_update(
        agent.loss, critic_optimizer, actor_optimizer, agent.target_updater, agent_cfg.policy_delay
    )
    return update, replay_buffer.sample


def check_finite(metrics: dict[str, float], step: int) -> None:
    bad = [name for name, value in metrics.items() if not torch.isfinite(torch.tensor(value))]
    if bad:
        raise NonFiniteLossError(
            f"{', '.join(bad)} became NaN/inf at env step {step}. The last checkpoint is intact: "
            "resume=true continues from it; if it recurs, lower agent.lr_critic/lr_actor."
        )


@torch.no_grad()
def evaluate(policy, env, max_steps: int) -> float:
    """Mean return of the first deterministic episode of each of ``env``'s batched copies (an
    episode that terminates early, e.g. Hopper falling, counts until there; the copies go on
    into new episodes until the slowest ends or ``max_steps``)."""
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(max_steps, policy, break_when_any_done=False)
    done = rollout["next", "done"].squeeze(-1)
    returns = rollout["next", "episode_reward"].squeeze(-1)
    # The first done step of each copy; the last step for a copy whose episode did not end.
    last = torch.full_like(done[..., 0], done.shape[-1] - 1, dtype=torch.long)
    first = torch.where(done.any(-1), done.long().argmax(-1), last)
    return float(returns.gather(-1, first[..., None]).mean())


def ended_episode_return(batch) -> float | None:
    """Mean return of the episodes that ended in ``batch`` (a raw collector batch)."""
    ended = batch["next", "done"].squeeze(-1)
    if not ended.any():
        return None
    return float(batch["next", "episode_reward"][ended].mean())


def run_group(cfg: DictConfig) -> str:
    """The variant a run belongs to, the same for all its seeds: env, obs, agent, iso kind,
    target and weights (wandb's ``group``, so that a dashboard aggregates seeds)."""
    parts = [cfg.env.name, cfg.obs.name]
    agent = OmegaConf.select(cfg, "agent.name")
    if agent is not None:
        parts.append(agent)
    iso = cfg.iso
    if iso.kind is None or agent in ("td3", "pixel_td3"):
        parts.append("iso-none")
    else:
        parts.append(
            f"iso-{iso.kind}_{iso.target}_nud{iso.decoder_coeff:g}_nue{iso.encoder_coeff:g}"
            + ("" if iso.get("reduction", "mean") == "mean" else f"_{iso.reduction}")
        )
    return "/".join(parts)


def make_logger(cfg: DictConfig, run_dir: Path, experiment: str, job_type: str = "train"):
    """TorchRL's CSV, wandb (offline unless configured) or TensorBoard logger under ``run_dir``.

    A wandb run carries ``group`` (:func:`run_group`: its seeds are one group on a dashboard),
    ``job_type``, tags (env, obs, agent, iso kind) and the full resolved config.
    """
    backend = cfg.logger.backend
    if backend not in LOGGERS:
        raise ValueError(f"Unknown logger {backend!r}. Valid loggers: {', '.join(LOGGERS)}.")
    log_dir = Path(run_dir) / "logs"
    if backend == "csv":
        from torchrl.record.loggers.csv import CSVLogger

        return CSVLogger(experiment, log_dir=str(log_dir))
    if backend == "tensorboard":
        from torchrl.record.loggers.tensorboard import TensorboardLogger

        return TensorboardLogger(experiment, log_dir=str(log_dir))
    from torchrl.record.loggers.wandb import WandbLogger

    os.environ.setdefault("WANDB_SILENT", "true")
    group = run_group(cfg)
    return WandbLogger(
        experiment,
        offline=cfg.logger.mode != "online",
        save_dir=str(run_dir),
        project=cfg.logger.project,
        config=OmegaConf.to_container(cfg, resolve=True),
        group=group,
        job_type=job_type,
        tags=group.split("/"),
    )


def close_logger(logger) -> None:
    """Flush and close the logger's backend (a wandb run writes its record as it finishes)."""
    experiment = getattr(logger, "experiment", None)
    for method in ("finish", "close"):  # wandb's run, TensorBoard's SummaryWriter
        if callable(getattr(experiment, method, None)):
            getattr(experiment, method)()
            return


def log_metrics(logger, metrics: dict[str, float], step: int) -> None:
    for name, value in metrics.items():
        logger.log_scalar(name, value, step=step)


@torch.no_grad()
def record_video(
    policy, env, path: Path, max_steps: int, size: int = 256, logger=None, step: int = 0
) -> None:
    """An mp4 of one deterministic episode of the first of ``env``'s simulations, also sent to
    ``logger`` when it shows videos (wandb, TensorBoard) as ``eval/final_video``."""
    import imageio

    from dyne_envs.rendering import FrameRenderer

    physics = env.base_env.physics[0]
    renderer = FrameRenderer(physics.model.ptr, size, size)
    frames = []

    def grab(*_):
        frames.append(renderer.render(physics.data.ptr).copy())

    with set_exploration_type(ExplorationType.DETERMINISTIC):
        env.rollout(max_steps, policy, callback=grab, break_when_any_done=False)
    renderer.close()
    imageio.mimwrite(path, frames, fps=50)
    if logger is not None:
        log_video(logger, path, frames, step)


def log_video(logger, path: Path, frames: list, step: int, fps: int = 50) -> None:
    """Send a recorded episode to the logger's backend: wandb takes the mp4 file itself,
    TensorBoard the frames (its encoder needs moviepy < 2, in the ``video`` extra); the CSV
    logger has no videos (the file is beside it)."""
    from torchrl.record.loggers.tensorboard import TensorboardLogger
    from torchrl.record.loggers.wandb import WandbLogger

    if isinstance(logger, WandbLogger):
        import wandb

        logger.experiment.log({"eval/final_video": wandb.Video(str(path), format="mp4")})
    elif isinstance(logger, TensorboardLogger):
        video = torch.as_tensor(np.stack(frames)).permute(0, 3, 1, 2).unsqueeze(0)
        logger.experiment.add_video("eval/final_video", video, step, fps=fps)
