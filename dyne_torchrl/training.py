"""Pieces of the RL training loop shared by the scripts and benchmarks: the update step,
evaluation, loggers and videos."""

from __future__ import annotations

import logging
import os
from collections.abc import Callable
from pathlib import Path

import torch
from omegaconf import DictConfig, OmegaConf
from tensordict import TensorDictBase
from torchrl.envs.utils import ExplorationType, set_exploration_type
from torchrl.objectives import SoftUpdate, TD3Loss

log = logging.getLogger(__name__)

LOGGERS = ("csv", "wandb", "tensorboard")


def configure_torch() -> None:
    """Process-wide settings the scripts run with.

    Denormal floats appear in late training (tiny gradients in Adam's moments, weights decaying
    toward zero) and are up to 100x slower on x86 CPUs: a TD3 update went from 8 ms to 80 ms, a
    decoder epoch from 4 s to 90 s. Flushing them to zero changes results by less than 1e-38.
    """
    torch.set_flush_denormal(True)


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


def check_finite(metrics: dict[str, float], step: int) -> None:
    bad = [name for name, value in metrics.items() if not torch.isfinite(torch.tensor(value))]
    if bad:
        raise NonFiniteLossError(
            f"{', '.join(bad)} became NaN/inf at env step {step}. The last checkpoint is intact: "
            "resume=true continues from it; if it recurs, lower agent.lr_critic/lr_actor."
        )


@torch.no_grad()
def evaluate(policy, env, max_steps: int) -> float:
    """Mean return of one deterministic episode in each of ``env``'s batched copies."""
    with set_exploration_type(ExplorationType.DETERMINISTIC):
        rollout = env.rollout(max_steps, policy, break_when_any_done=False)
    return float(rollout["next", "episode_reward"][..., -1, :].mean())


def make_logger(cfg: DictConfig, run_dir: Path, experiment: str):
    """TorchRL's CSV, wandb (offline unless configured) or TensorBoard logger under ``run_dir``."""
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
    return WandbLogger(
        experiment,
        offline=cfg.logger.mode != "online",
        save_dir=str(run_dir),
        project=cfg.logger.project,
        config=OmegaConf.to_container(cfg, resolve=True),
    )


def log_metrics(logger, metrics: dict[str, float], step: int) -> None:
    for name, value in metrics.items():
        logger.log_scalar(name, value, step=step)


@torch.no_grad()
def record_video(policy, env, path: Path, max_steps: int, size: int = 256) -> None:
    """An mp4 of one deterministic episode of the first of ``env``'s simulations."""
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
