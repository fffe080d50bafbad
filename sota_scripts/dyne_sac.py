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
from tqdm import tqdm

from dyne_torchrl import agents, builders, evaluation, monitoring, run_loop
from dyne_torchrl.config import check_config
from dyne_torchrl.envs.action_sequence import RAW_STEPS
from dyne_torchrl.evaluation import EVAL_SEED

log = logging.getLogger("dyne_sac")


@hydra.main(config_path="../conf", config_name="dyne_sac", version_base=None)
def main(cfg: DictConfig) -> float:
    with run_loop.exit_on_bad_input():
        return run(cfg, Path(HydraConfig.get().runtime.output_dir))


def run(cfg: DictConfig, run_dir: Path) -> float:
    """Train DynE-SAC with outputs in ``run_dir``; return its score, the mean evaluation
    return after the warm-up (the score ``dyne_td3.py`` returns too)."""
    check_config(cfg, run_dir)
    agents.check_agent(cfg)
    device = builders.resolve_device(cfg.device)
    resume = run_loop.check_resume(cfg, run_dir)
    run_loop.configure_torch()
    decoder, state_encoder, geometry = builders.make_embedding(cfg, "dyne_sac", device, run_dir)
    torch.manual_seed(cfg.seed)  # after the embedding: the same draws, trained or cached

    def latent_env(num_envs=None, seed=cfg.seed, env_device=None):  # acting through the decoder
        return builders.make_latent_env(cfg, decoder, num_envs, seed, env_device, state_encoder)

    train_env, eval_env = latent_env(), latent_env(cfg.eval_episodes, EVAL_SEED, device)
    # One evaluation episode in latent steps (k raw steps each, the last one possibly fewer).
    eval_steps = math.ceil(cfg.env.max_episode_steps / decoder.k)
    replay_buffer = builders.make_replay_buffer(cfg, device)
    agent = agents.make_agent(cfg, train_env, replay_buffer, device)
    logger = builders.make_logger(cfg, run_dir, f"{cfg.env.name}-dyne_sac-seed{cfg.seed}")
    monitoring.log_metrics(logger, geometry, 0)

    def evaluate(step: int) -> float:
        eval_env.set_seed(EVAL_SEED + step)  # the episodes dyne_td3.py evaluates at this step
        return evaluation.evaluate(agent.policy, eval_env, eval_steps)

    run = run_loop.CheckpointedRun(
        cfg, run_dir, agent.modules, replay_buffer, evaluate, logger, device, frames=0, updates=0
    )
    run.start(resume)
    steps, frames, updates = run.steps, run.counters["frames"], run.counters["updates"]
    random_frames = math.ceil(cfg.agent.init_random_steps / decoder.k)
    progress = tqdm(total=cfg.total_steps, initial=steps, desc="dyne_sac", unit="step")
    for stop in run.segments():  # each ends at a checkpoint; a resumed run starts one
        train_env.set_seed(cfg.seed + steps)
        warmup = max(0, random_frames - frames)  # latent steps of random actions still due
        collector = builders.make_collector(cfg, train_env, agent.policy, device, warmup)
        for batch in collector:
            raw = int(batch["next", RAW_STEPS].sum())
            steps, frames = steps + raw, frames + batch.numel()
            if steps >= stop:
                run_loop.end_episodes(batch)  # the checkpoint's cut, before the batch is stored
            replay_buffer.extend(agent.transitions(batch))
            metrics = {}
            if frames > random_frames and len(replay_buffer) >= cfg.agent.batch_size:
                for _ in range(int(raw * cfg.agent.utd_ratio)):
                    metrics = agent.update(agent.sample())
                    updates += 1
                metrics = {f"train/{key}": float(value.detach()) for key, value in metrics.items()}
                monitoring.check_finite(metrics, steps)
            monitoring.log_metrics(logger, metrics, steps)
            progress.update(raw)
            progress.set_postfix(eval_return=f"{run.last_return:.1f}")
            if steps >= stop:
                break
        collector.shutdown(close_env=False)  # the next segment's collector steps the same env
        run.end_segment(steps, frames=frames, updates=updates)
    progress.close()
    monitoring.close_logger(logger)
    score = run.score()
    log.info("Final evaluation return %.2f at step %d, score %.2f", run.last_return, steps, score)
    return score


if __name__ == "__main__":
    main()
