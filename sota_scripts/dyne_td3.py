"""DynE-TD3 and TD3 on the DynE reacher tasks (SPEC §5), from states or pixels (§6), end to end.

    python sota_scripts/dyne_td3.py                                  # DynE-TD3, ReacherVertical
    python sota_scripts/dyne_td3.py env=reacher_turn iso=harmonic    # iso-harmonic-TD3
    python sota_scripts/dyne_td3.py agent=td3                        # TD3 on raw actions
    python sota_scripts/dyne_td3.py -m seed=0,1,2 iso=none,iso,log   # a sweep
    python sota_scripts/dyne_td3.py obs=pixels embedding=pixels      # SA-DynE-TD3
    python sota_scripts/dyne_td3.py obs=pixels embedding=pixels agent=td3  # S-DynE-TD3
    python sota_scripts/dyne_td3.py obs=pixels agent=pixel_td3       # TD3 on raw pixels

DynE-TD3 first trains (or reuses from ``cache_dir``) the action embedding and decoder of its
config, then trains the agent, evaluating every ``eval_every`` raw env steps with
``eval_episodes`` deterministic episodes; ``eval.csv`` in the run directory holds the curve.
From pixels (SPEC §6), td3 and dyne_td3 first train or reuse the SA-DynE embedding (its per-epoch
reconstruction PNGs go to the run directory's ``renders/``) and observe through its frozen state
encoder.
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

from dyne_torchrl.builders import (
    check_agent,
    make_agent,
    make_collector,
    make_embedding,
    make_optimizers,
    make_replay_buffer,
    make_rl_env,
    resolve_device,
)
from dyne_torchrl.checkpoint import (
    load_checkpoint,
    refuse_overwrite,
    restore_training_state,
    save_checkpoint,
    training_state,
)
from dyne_torchrl.config import check_config, warn_ignored_settings
from dyne_torchrl.training import (
    EVAL_SEED,
    PhaseTimer,
    check_finite,
    close_logger,
    configure_torch,
    ended_episode_return,
    evaluate,
    log_metrics,
    make_logger,
    make_update_step,
    record_video,
)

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
    device = resolve_device(cfg.device)
    agent_name = check_agent(cfg)
    refuse_overwrite(run_dir, cfg.resume)
    configure_torch()
    torch.manual_seed(cfg.seed)
    timings = {}

    start = time.perf_counter()
    decoder, state_encoder, geometry = make_embedding(cfg, agent_name, device, run_dir)
    timings["time/embedding_s"] = time.perf_counter() - start

    train_env = make_rl_env(cfg, decoder, seed=cfg.seed, state_encoder=state_encoder)
    eval_env = make_rl_env(
        cfg,
        decoder,
        num_envs=cfg.eval_episodes,
        seed=EVAL_SEED,
        device=device,
        state_encoder=state_encoder,
    )
    agent = make_agent(cfg, train_env, decoder)
    agent.loss.to(device)
    replay_buffer = make_replay_buffer(cfg, device)
    critic_optimizer, actor_optimizer = make_optimizers(cfg, agent.loss)
    update, sample = make_update_step(cfg, agent, replay_buffer, critic_optimizer, actor_optimizer)
    logger = make_logger(cfg, run_dir, f"{cfg.env.name}-{agent_name}-seed{cfg.seed}")
    log_metrics(logger, geometry, 0)  # beside the returns on a dashboard

    modules = {
        "loss": agent.loss,
        "critic_optimizer": critic_optimizer,
        "actor_optimizer": actor_optimizer,
    }
    steps, updates, history = 0, 0, []
    state = load_checkpoint(run_dir, replay_buffer, device) if cfg.resume else None
    if state is not None:
        history = restore_training_state(state, modules)
        steps, updates = int(state["steps"]), int(state["updates"])
        log.info("Resumed %s at step %d", run_dir, steps)

    def evaluate_and_checkpoint() -> float:
        eval_env.set_seed(EVAL_SEED + steps)
        value = evaluate(agent.policy, eval_env, cfg.env.max_episode_steps)
        history.append((steps, value))
        state = training_state(modules, history, steps=steps, updates=updates)
        save_checkpoint(run_dir, state, replay_buffer)
        log_metrics(logger, {"eval/return": value}, steps)
        return value

    if not history:
        evaluate_and_checkpoint()  # the untrained policy, as the reference does
    last_eval = history[-1][1]
    remaining = max(0, cfg.total_steps - steps)
    if remaining:
        # A resumed run starts a fresh episode; reseeding keeps it reproducible.
        train_env.set_seed(cfg.seed + steps)
        collector = make_collector(cfg, train_env, agent.exploration_policy, remaining, device)
        warmup = cfg.agent.init_random_steps
        agent.act_randomly(steps < warmup)
        progress = tqdm(total=cfg.total_steps, initial=steps, desc=agent_name, unit="step")
        start, start_steps = time.perf_counter(), steps
        phases = PhaseTimer()
        for batch in collector:
            phases.lap("collect")  # env steps and the exploration policy, in the collector
            steps += batch.numel()
            metrics = {}
            episode_return = ended_episode_return(batch)
            if episode_return is not None:
                metrics["train/episode_reward"] = episode_return
            stored = batch if agent.plan_returns is None else agent.plan_returns(batch)
            if stored is not None:
                replay_buffer.extend(stored.reshape(-1).select(*agent.stored_keys))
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
            check_finite(metrics, steps)
            rate = (steps - start_steps) / (time.perf_counter() - start)
            metrics["time/steps_per_s"] = rate
            log_metrics(logger, metrics, steps)
            if steps // cfg.eval_every > (steps - batch.numel()) // cfg.eval_every:
                phases.lap("log")
                last_eval = evaluate_and_checkpoint()
                phases.lap("eval_checkpoint")
            progress.update(batch.numel())
            progress.set_postfix(steps_per_s=f"{rate:.0f}", eval_return=f"{last_eval:.1f}")
            phases.lap("log")
        progress.close()
        collector.shutdown()
        if history[-1][0] != steps:
            last_eval = evaluate_and_checkpoint()
        phases.lap("eval_checkpoint")
        timings["time/training_s"] = time.perf_counter() - start
        timings.update({f"time/{phase}_s": value for phase, value in phases.seconds.items()})
    log.info("Wall clock by phase: %s", ", ".join(f"{k[5:]} {v:.1f}" for k, v in timings.items()))
    log_metrics(logger, timings, steps)
    if cfg.video:
        video_env = make_rl_env(cfg, decoder, None, EVAL_SEED, device, state_encoder)
        record_video(
            agent.policy,
            video_env,
            run_dir / "final.mp4",
            cfg.env.max_episode_steps,
            logger=logger,
            step=steps,
        )
    close_logger(logger)
    score = sum(value for _, value in history) / len(history)
    log.info("Final evaluation return %.2f at step %d, score (mean over the run) %.2f (%s)",
             last_eval, steps, score, run_dir)  # fmt: skip
    return score


if __name__ == "__main__":
    main()
