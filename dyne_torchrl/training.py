"""Pieces of the RL training loop shared by the scripts and benchmarks: evaluation, the NaN
guard, phase timing, logging metrics and videos (the ``make_*`` builders are in ``builders``)."""

from __future__ import annotations

import logging
import os
import time
from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

log = logging.getLogger(__name__)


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
