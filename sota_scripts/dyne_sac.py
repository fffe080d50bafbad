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

from dyne_torchrl.builders import (
    check_observation,
    make_embedding,
    make_latent_env,
    make_logger,
    make_sac,
    resolve_device,
)
from dyne_torchrl.checkpoint import (
    load_checkpoint,
    refuse_overwrite,
    restore_training_state,
    save_checkpoint,
    training_state,
)
from dyne_torchrl.config import check_config
from dyne_torchrl.envs.action_sequence import RAW_STEPS
from dyne_torchrl.training import (
    EVAL_SEED,
    check_finite,
    close_logger,
    configure_torch,
    evaluate,
    log_metrics,
)

log = logging.getLogger("dyne_sac")


@hydra.main(config_path="../conf", config_name="dyne_sac", version_base=None)
def main(cfg: DictConfig) -> float:
    return run(cfg, Path(HydraConfig.get().runtime.output_dir))


def run(cfg: DictConfig, run_dir: Path) -> float:
    """Train DynE-SAC with outputs in ``run_dir``; return the mean evaluation return over the
    run (the score ``dyne_td3.py`` returns too)."""
    check_config(cfg)
    check_observation(cfg, "dyne_sac")
    device = resolve_device(cfg.device)
    refuse_overwrite(run_dir, cfg.resume)
    configure_torch()
    torch.manual_seed(cfg.seed)
    decoder, state_encoder, geometry = make_embedding(cfg, "dyne_sac", device, run_dir)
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
    log_metrics(logger, geometry, 0)

    modules = {"loss": loss, "optimizer": optimizer}
    steps, frames, updates, history = 0, 0, 0, []
    state = load_checkpoint(run_dir, replay_buffer, device) if cfg.resume else None
    if state is not None:
        history = restore_training_state(state, modules)
        steps, frames, updates = int(state["steps"]), int(state["frames"]), int(state["updates"])
        log.info("Resumed %s at step %d", run_dir, steps)

    def evaluate_and_checkpoint() -> float:
        eval_env.set_seed(EVAL_SEED + steps)  # the episodes dyne_td3.py evaluates at this step
        value = evaluate(actor, eval_env, eval_steps)
        history.append((steps, value))
        state = training_state(modules, history, steps=steps, frames=frames, updates=updates)
        save_checkpoint(run_dir, state, replay_buffer)
        log_metrics(logger, {"eval/return": value}, steps)
        return value

    if not history:
        evaluate_and_checkpoint()
    last_eval = history[-1][1]
    if steps < cfg.total_steps:
        train_env.set_seed(cfg.seed + steps)
        random_frames = max(0, math.ceil(cfg.agent.init_random_steps / decoder.k) - frames)
        collector = Collector(
            train_env,
            actor,
            frames_per_batch=cfg.agent.frames_per_batch,
            total_frames=-1,  # the budget is in raw steps, counted below
            init_random_frames=random_frames,
            device=device,
            auto_register_policy_transforms=False,  # the actor keeps no per-episode state
        )
        progress = tqdm(total=cfg.total_steps, initial=steps, desc="dyne_sac", unit="step")
        for batch in collector:
            raw = int(batch["next", RAW_STEPS].sum())
            steps, frames = steps + raw, frames + batch.numel()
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
                check_finite(metrics, steps)
            log_metrics(logger, metrics, steps)
            if steps // cfg.eval_every > (steps - raw) // cfg.eval_every:
                last_eval = evaluate_and_checkpoint()
            progress.update(raw)
            progress.set_postfix(eval_return=f"{last_eval:.1f}")
            if steps >= cfg.total_steps:
                break
        progress.close()
        collector.shutdown()
        if history[-1][0] != steps:
            last_eval = evaluate_and_checkpoint()
    close_logger(logger)
    score = sum(value for _, value in history) / len(history)
    log.info("Final evaluation return %.2f at step %d, score %.2f", last_eval, steps, score)
    return score


if __name__ == "__main__":
    main()
