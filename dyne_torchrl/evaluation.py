"""Evaluation of a policy: deterministic episodes on seeded envs, the training episodes' returns,
a run's score (:func:`learning_score`) and a video of the final policy (sent to the logger where
it shows videos)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import torch
from torchrl.envs.utils import ExplorationType, set_exploration_type

EVAL_SEED = 10_000
"""Evaluation episodes use their own seeds, ``EVAL_SEED + step`` at each evaluation step: every
run (any variant, seed or script) is evaluated on the same episodes at a step, so comparisons
are paired."""


def learning_score(steps, returns, learning_starts: int = 0) -> float:
    """A run's score (issue 26): the mean of ``returns`` over its evaluations at ``steps`` after
    ``learning_starts``, the raw step after which the agent updates (the evaluation at step 0 is
    the untrained actor through the run's decoder: no learning); NaN if there is none. The one
    definition that the training loop's objective and the results tables both use."""
    keep = np.asarray(steps) > learning_starts
    return float(np.asarray(returns)[keep].mean()) if keep.any() else float("nan")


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
