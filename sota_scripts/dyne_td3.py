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

from dyne_torchrl import builders, checkpoint, training
from dyne_torchrl.config import check_config, warn_ignored_settings
from dyne_torchrl.training import EVAL_SEED

log = logging.getLogger("dyne_td3")


@hydra.main(config_path="../conf", config_name="config", version_base=None)
def main(cfg: DictConfig) -> float:
    return run(cfg, Path(HydraConfig.get().runtime.output_dir))


def run(cfg: DictConfig, run_dir: Path) -> float:
    """Train the agent of ``cfg`` with outputs in ``run_dir``; return the run's score, its mean
    evaluation return over all its evaluations (the objective ``hydra/sweeper=optuna_nu``
    maximizes; ``dyne_torchrl.statistics.run_score``)."""
    check_config(cfg)  # a multirun's jobs and direct callers skip the Hydra callback
    if HydraConfig.initialized():
        warn_ignored_settings(cfg, list(HydraConfig.get().overrides.task))
    device = builders.resolve_device(cfg.device)
    agent_name = builders.check_agent(cfg)
    checkpoint.refuse_overwrite(run_dir, cfg.resume)
    training.configure_torch()
    torch.manual_seed(cfg.seed)
    timings = {}

    start = time.perf_counter()
    decoder, state_encoder, geometry = builders.make_embedding(cfg, agent_name, device, run_dir)
    timings["time/embedding_s"] = time.perf_counter() - start

    def rl_env(num_envs=None, seed=cfg.seed, env_device=None):  # the run's decoder and encoder
        return builders.make_rl_env(cfg, decoder, num_envs, seed, env_device, state_encoder)

    train_env, eval_env = rl_env(), rl_env(cfg.eval_episodes, EVAL_SEED, device)
    agent = builders.make_agent(cfg, train_env, decoder)
    agent.loss.to(device)
    replay_buffer = builders.make_replay_buffer(cfg, device)
    critic_opt, actor_opt = builders.make_optimizers(cfg, agent.loss)
    update, sample = builders.make_update_step(cfg, agent, replay_buffer, critic_opt, actor_opt)
    logger = builders.make_logger(cfg, run_dir, f"{cfg.env.name}-{agent_name}-seed{cfg.seed}")
    training.log_metrics(logger, geometry, 0)  # beside the returns on a dashboard
    modules = {"loss": agent.loss, "critic_optimizer": critic_opt, "actor_optimizer": actor_opt}
    steps, updates, history = 0, 0, []
    state = checkpoint.load_checkpoint(run_dir, replay_buffer, device) if cfg.resume else None
    if state is not None:
        history = checkpoint.restore_training_state(state, modules)
        steps, updates = int(state["steps"]), int(state["updates"])
        log.info("Resumed %s at step %d", run_dir, steps)

    def evaluate_and_checkpoint() -> float:
        eval_env.set_seed(EVAL_SEED + steps)
        value = training.evaluate(agent.policy, eval_env, cfg.env.max_episode_steps)
        history.append((steps, value))
        state = checkpoint.training_state(modules, history, steps=steps, updates=updates)
        checkpoint.save_checkpoint(run_dir, state, replay_buffer)
        training.log_metrics(logger, {"eval/return": value}, steps)
        return value

    if not history:
        evaluate_and_checkpoint()  # the untrained policy, as the reference does
    last_eval = history[-1][1]
    remaining = max(0, cfg.total_steps - steps)
    if remaining:
        # A resumed run starts a fresh episode; reseeding keeps it reproducible.
        train_env.set_seed(cfg.seed + steps)
        policy = agent.exploration_policy
        collector = builders.make_collector(cfg, train_env, policy, remaining, device)
        warmup = cfg.agent.init_random_steps
        agent.act_randomly(steps < warmup)
        progress = tqdm(total=cfg.total_steps, initial=steps, desc=agent_name, unit="step")
        start, start_steps = time.perf_counter(), steps
        phases = training.PhaseTimer()
        for batch in collector:
            phases.lap("collect")  # env steps and the exploration policy, in the collector
            steps += batch.numel()
            metrics = {}
            if (episode_return := training.ended_episode_return(batch)) is not None:
                metrics["train/episode_reward"] = episode_return
            if (stored := agent.transitions(batch)) is not None:
                replay_buffer.extend(stored)
            phases.lap("store")
            out = {}
            agent.act_randomly(steps < warmup)  # for the next batch
            for _ in range(int(batch.numel() * cfg.agent.utd_ratio) if steps > warmup else 0):
                if len(replay_buffer) < cfg.agent.batch_size:
                    break
                out = update(sample(), updates)  # the storage is on `device`
                updates += 1
            metrics.update({f"train/{k}": float(v) for k, v in out.items()})  # syncs a GPU
            phases.lap("update")
            training.check_finite(metrics, steps)
            metrics["time/steps_per_s"] = (steps - start_steps) / (time.perf_counter() - start)
            training.log_metrics(logger, metrics, steps)
            if steps // cfg.eval_every > (steps - batch.numel()) // cfg.eval_every:
                phases.lap("log")
                last_eval = evaluate_and_checkpoint()
                phases.lap("eval_checkpoint")
            progress.update(batch.numel())
            rate = f"{metrics['time/steps_per_s']:.0f}"
            progress.set_postfix(steps_per_s=rate, eval_return=f"{last_eval:.1f}")
            phases.lap("log")
        progress.close()
        collector.shutdown()
        if history[-1][0] != steps:
            last_eval = evaluate_and_checkpoint()
        phases.lap("eval_checkpoint")
        timings["time/training_s"] = time.perf_counter() - start
        timings.update({f"time/{phase}_s": value for phase, value in phases.seconds.items()})
    log.info("Wall clock by phase: %s", ", ".join(f"{k[5:]} {v:.1f}" for k, v in timings.items()))
    training.log_metrics(logger, timings, steps)
    if cfg.video:
        video, length = run_dir / "final.mp4", cfg.env.max_episode_steps
        env = rl_env(None, EVAL_SEED, device)
        training.record_video(agent.policy, env, video, length, logger=logger, step=steps)
    training.close_logger(logger)
    score = sum(value for _, value in history) / len(history)
    log.info("Final evaluation return %.2f at step %d, score (mean over the run) %.2f (%s)",
             last_eval, steps, score, run_dir)  # fmt: skip
    return score


if __name__ == "__main__":
    main()
