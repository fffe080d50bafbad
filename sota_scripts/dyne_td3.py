"""DynE-TD3 and TD3 on the DynE reacher tasks (SPEC §5), from states or pixels (§6), end to end.

    python sota_scripts/dyne_td3.py                                  # DynE-TD3, ReacherVertical
    python sota_scripts/dyne_td3.py env=reacher_turn iso=harmonic    # iso-harmonic-TD3
    python sota_scripts/dyne_td3.py agent=td3                        # TD3 on raw actions
    python sota_scripts/dyne_td3.py -m seed=0,1,2 iso=none,iso,log   # a sweep
    python sota_scripts/dyne_td3.py obs=pixels                       # SA-DynE-TD3
    python sota_scripts/dyne_td3.py obs=pixels agent=td3             # S-DynE-TD3
    python sota_scripts/dyne_td3.py obs=pixels agent=pixel_td3       # TD3 on raw pixels

The embedding of the config is trained first (or reused from ``cache_dir``; SA-DynE's
reconstruction PNGs go to ``renders/``), then the agent, evaluated every ``eval_every`` raw env
steps; ``eval.csv`` holds the curve.
"""

from __future__ import annotations

import logging
import time
from pathlib import Path

import hydra
import torch
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig
from tqdm import tqdm

from dyne_torchrl import agents, builders, evaluation, monitoring, run_loop
from dyne_torchrl.config import check_config, warn_ignored_settings
from dyne_torchrl.evaluation import EVAL_SEED

log = logging.getLogger("dyne_td3")


@hydra.main(config_path="../conf", config_name="config", version_base=None)
def main(cfg: DictConfig) -> float:
    with run_loop.exit_on_bad_input():
        return run(cfg, Path(HydraConfig.get().runtime.output_dir))


def run(cfg: DictConfig, run_dir: Path) -> float:
    """Train the agent of ``cfg`` with outputs in ``run_dir``; return the run's score, its mean
    evaluation return after learning began, step 0 apart (the objective ``hydra/sweeper=optuna_nu``
    maximizes; ``dyne_torchrl.evaluation.learning_score``)."""
    check_config(cfg, run_dir)  # direct callers skip the Hydra callback
    if HydraConfig.initialized():
        warn_ignored_settings(cfg, list(HydraConfig.get().overrides.task))
    device = builders.resolve_device(cfg.device)
    agent_name = agents.check_agent(cfg)
    resume = run_loop.check_resume(cfg, run_dir)
    run_loop.configure_torch()
    timings = {}

    start = time.perf_counter()
    decoder, state_encoder, geometry = builders.make_embedding(cfg, agent_name, device, run_dir)
    timings["time/embedding_s"] = time.perf_counter() - start
    torch.manual_seed(cfg.seed)  # after the embedding: the same draws, trained or cached

    def rl_env(num_envs=None, seed=cfg.seed, env_device=None):  # the run's decoder and encoder
        return builders.make_rl_env(cfg, decoder, num_envs, seed, env_device, state_encoder)

    train_env, eval_env = rl_env(), rl_env(cfg.eval_episodes, EVAL_SEED, device)
    replay_buffer = builders.make_replay_buffer(cfg, device)
    agent = agents.make_agent(cfg, train_env, replay_buffer, device, decoder)
    logger = builders.make_logger(cfg, run_dir, f"{cfg.env.name}-{agent_name}-seed{cfg.seed}")
    monitoring.log_metrics(logger, geometry, 0)  # beside the returns on a dashboard

    def evaluate(step: int) -> float:  # the same episodes for every run at a step
        eval_env.set_seed(EVAL_SEED + step)
        return evaluation.evaluate(agent.policy, eval_env, cfg.env.max_episode_steps)

    run = run_loop.CheckpointedRun(
        cfg, run_dir, agent.modules, replay_buffer, evaluate, logger, device, updates=0
    )
    run.start(resume)  # the checkpoint, or the untrained policy's evaluation (the reference's)
    steps, updates, warmup = run.steps, run.counters["updates"], cfg.agent.init_random_steps
    progress = tqdm(total=cfg.total_steps, initial=steps, desc=agent_name, unit="step")
    start, start_steps = time.perf_counter(), steps
    phases = monitoring.PhaseTimer()
    for stop in run.segments():  # each ends at a checkpoint; a resumed run starts one
        train_env.set_seed(cfg.seed + steps)
        agent.act_randomly(steps < warmup)
        collector = builders.make_collector(cfg, train_env, agent.exploration_policy, device)
        for batch in collector:
            phases.lap("collect")  # env steps and the exploration policy, in the collector
            steps += batch.numel()
            metrics = {}
            if (episode_return := evaluation.ended_episode_return(batch)) is not None:
                metrics["train/episode_reward"] = episode_return
            if steps >= stop:
                run_loop.end_episodes(batch)  # the checkpoint's cut, before the batch is stored
            if (stored := agent.transitions(batch)) is not None:
                replay_buffer.extend(stored)
            phases.lap("store")
            out = {}
            agent.act_randomly(steps < warmup)  # for the next batch
            for _ in range(int(batch.numel() * cfg.agent.utd_ratio) if steps > warmup else 0):
                if len(replay_buffer) < cfg.agent.batch_size:
                    break
                out = agent.update(agent.sample(), updates)  # the storage is on `device`
                updates += 1
            metrics.update({f"train/{k}": float(v) for k, v in out.items()})  # syncs a GPU
            phases.lap("update")
            monitoring.check_finite(metrics, steps)
            metrics["time/steps_per_s"] = (steps - start_steps) / (time.perf_counter() - start)
            monitoring.log_metrics(logger, metrics, steps)
            progress.update(batch.numel())
            rate = f"{metrics['time/steps_per_s']:.0f}"
            progress.set_postfix(steps_per_s=rate, eval_return=f"{run.last_return:.1f}")
            phases.lap("log")
            if steps >= stop:
                break
        collector.shutdown(close_env=False)  # the next segment's collector steps the same env
        run.end_segment(steps, updates=updates)
        phases.lap("eval_checkpoint")
    progress.close()
    if steps > start_steps:
        timings["time/training_s"] = time.perf_counter() - start
        timings.update({f"time/{phase}_s": value for phase, value in phases.seconds.items()})
    log.info("Wall clock by phase: %s", ", ".join(f"{k[5:]} {v:.1f}" for k, v in timings.items()))
    monitoring.log_metrics(logger, timings, steps)
    if cfg.video:
        video, length = run_dir / "final.mp4", cfg.env.max_episode_steps
        env = rl_env(None, EVAL_SEED, device)
        evaluation.record_video(agent.policy, env, video, length, logger=logger, step=steps)
    monitoring.close_logger(logger)
    score = run.score()
    log.info("Final evaluation return %.2f at step %d, score (mean after learning began) %.2f (%s)",
             run.last_return, run.steps, score, run_dir)  # fmt: skip
    return score


if __name__ == "__main__":
    main()
