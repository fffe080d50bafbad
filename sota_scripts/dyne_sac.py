"""DynE-SAC: TorchRL's SAC acting in DynE's latent action space through an env transform.

    python sota_scripts/dyne_sac.py                        # ReacherVertical, 25k raw steps
    python sota_scripts/dyne_sac.py -m seed=0,1,2          # a seed sweep
    python sota_scripts/dyne_sac.py iso=iso iso.decoder_coeff=0.01   # an iso decoder

The run's DynE decoder (the same cached artifact DynE-TD3 uses for the same ``embedding``,
``iso`` and ``seed``) goes on the env as :class:`~dyne_torchrl.envs.ActionSequenceDecode`; SAC's
loss (``SACLoss``), collector, replay buffer and target updates are TorchRL's own. Budgets,
evaluations and ``eval.csv`` count raw env steps, on the evaluation episodes ``dyne_td3.py``
uses, so that ``plot.py`` compares DynE-SAC with DynE-TD3 and TD3 on paired episodes. Neither the
seed nor the DynE paper has this variant.
"""

from __future__ import annotations

import logging
import math
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from torchrl.collectors import Collector
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate
from tqdm import tqdm

from dyne_torchrl import run_loop, training
from dyne_torchrl.builders import (
    check_observation,
    make_embedding,
    make_latent_env,
    make_logger,
    make_sac,
    resolve_device,
)
from dyne_torchrl.config import check_config
from dyne_torchrl.envs.action_sequence import RAW_STEPS
from dyne_torchrl.training import EVAL_SEED

log = logging.getLogger("dyne_sac")


@hydra.main(config_path="../conf", config_name="dyne_sac", version_base=None)
def main(cfg: DictConfig) -> float:
    with run_loop.exit_on_bad_input():
        return run(cfg, Path(HydraConfig.get().runtime.output_dir))


def run(cfg: DictConfig, run_dir: Path) -> float:
    """Train DynE-SAC with outputs in ``run_dir``; return the mean evaluation return over the
    run (the score ``dyne_td3.py`` returns too)."""
    check_config(cfg, run_dir)
    check_observation(cfg, "dyne_sac")
    device = resolve_device(cfg.device)
    resume = run_loop.check_resume(cfg, run_dir)
    training.configure_torch()
    decoder, state_encoder, geometry = make_embedding(cfg, "dyne_sac", device, run_dir)
    torch.manual_seed(cfg.seed)  # after the embedding: the same draws, trained or cached
    train_env = make_latent_env(cfg, decoder, seed=cfg.seed, state_encoder=state_encoder)
    eval_env = make_latent_env(
        cfg, decoder, cfg.eval_episodes, EVAL_SEED, device, state_encoder=state_encoder
    )
    # One evaluation episode in latent steps (k raw steps each, the last one possibly fewer).
    eval_steps = math.ceil(cfg.env.max_episode_steps / decoder.k)
    loss, actor = make_sac(cfg, train_env)
    loss.to(device)
    target_updater = SoftUpdate(loss, tau=cfg.agent.tau)
    optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.agent.lr)
    storage = LazyTensorStorage(int(cfg.agent.buffer_size), device=device)
    replay_buffer = TensorDictReplayBuffer(storage=storage, batch_size=cfg.agent.batch_size)
    logger = make_logger(cfg, run_dir, f"{cfg.env.name}-dyne_sac-seed{cfg.seed}")
    training.log_metrics(logger, geometry, 0)

    def evaluate(step: int) -> float:
        eval_env.set_seed(EVAL_SEED + step)  # the episodes dyne_td3.py evaluates at this step
        return training.evaluate(actor, eval_env, eval_steps)

    modules = {"loss": loss, "optimizer": optimizer}
    run = run_loop.CheckpointedRun(
        cfg, run_dir, modules, replay_buffer, evaluate, logger, device, frames=0, updates=0
    )
    run.start(resume)
    steps, frames, updates = run.steps, run.counters["frames"], run.counters["updates"]
    random_frames = math.ceil(cfg.agent.init_random_steps / decoder.k)
    progress = tqdm(total=cfg.total_steps, initial=steps, desc="dyne_sac", unit="step")
    for stop in run.segments():  # each ends at a checkpoint; a resumed run starts one
        train_env.set_seed(cfg.seed + steps)
        collector = Collector(
            train_env,
            actor,
            frames_per_batch=cfg.agent.frames_per_batch,
            total_frames=-1,  # the budget is in raw steps, counted below
            init_random_frames=max(0, random_frames - frames),
            device=device,
            auto_register_policy_transforms=False,  # the actor keeps no per-episode state
        )
        for batch in collector:
            raw = int(batch["next", RAW_STEPS].sum())
            steps, frames = steps + raw, frames + batch.numel()
            if steps >= stop:
                run_loop.end_episodes(batch)  # the checkpoint's cut, before the batch is stored
            replay_buffer.extend(batch.reshape(-1))
            metrics = {}
            if frames > random_frames and len(replay_buffer) >= cfg.agent.batch_size:
                for _ in range(int(raw * cfg.agent.utd_ratio)):
                    losses = loss(replay_buffer.sample())
                    # The three losses touch disjoint parameters (TorchRL detaches across them).
                    total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
                    optimizer.zero_grad(set_to_none=True)
                    total.backward()
                    optimizer.step()
                    target_updater.step()
                    updates += 1
                    metrics = losses
                metrics = {f"train/{key}": float(value.detach()) for key, value in metrics.items()}
                training.check_finite(metrics, steps)
            training.log_metrics(logger, metrics, steps)
            progress.update(raw)
            progress.set_postfix(eval_return=f"{run.last_return:.1f}")
            if steps >= stop:
                break
        collector.shutdown(close_env=False)  # the next segment's collector steps the same env
        run.end_segment(steps, frames=frames, updates=updates)
    progress.close()
    training.close_logger(logger)
    score = run.score()
    log.info("Final evaluation return %.2f at step %d, score %.2f", run.last_return, steps, score)
    return score


if __name__ == "__main__":
    main()
