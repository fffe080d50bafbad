"""DynE-TD3 (eq. 4-5, SPEC §5): its builder, TD3 on the latent actions of a DynE decoder.

The agent acts through k-step open-loop plans and learns from plan remainders.

Its runtime object and update are TD3's (:mod:`dyne_torchrl.agents.td3`) on
:class:`~dyne_torchrl.objectives.dyne_td3.DynETD3Loss`, whose target (eq. 4) and actor loss
(eq. 5) are the functions of :mod:`dyne_torchrl.objectives.dyne_td3`.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase

from dyne_torchrl.agents.td3 import TD3Agent, finish_td3_agent, next_keys, td3_settings
from dyne_torchrl.data.plan_returns import STEPS_TO_NEXT_OBS, PlanReturns
from dyne_torchrl.modules.agents import make_actor, make_critic
from dyne_torchrl.modules.latent_box import LatentBox
from dyne_torchrl.modules.plan import PlanExecutor
from dyne_torchrl.modules.warmup import UniformActor
from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss

LATENT_KEY = "latent_action"
PLAN_STEP_KEY = "plan_step"


def make_dyne_td3_agent(
    cfg: DictConfig, env: EnvBase, replay_buffer: ReplayBuffer, device: torch.device, decoder=None
) -> TD3Agent:
    """DynE-TD3 on ``decoder``'s latent actions: the actor and critic ``Q(s, w, i)``
    (:class:`~dyne_torchrl.modules.agents.Critic`), acting through
    :class:`~dyne_torchrl.modules.plan.PlanExecutor` and storing plan remainders
    (:class:`~dyne_torchrl.data.plan_returns.PlanReturns`), in the latent box of
    ``agent.latent_box`` (:class:`~dyne_torchrl.modules.latent_box.LatentBox`)."""
    if decoder is None:
        raise ValueError("agent=dyne_td3 needs a trained action decoder.")
    agent_cfg = cfg.agent
    obs_dim, hidden = env.observation_spec["observation"].shape[-1], tuple(agent_cfg.hidden)
    # [-max_e, max_e]^d (agent.latent_box=max), or the data latents' quantiles per dimension.
    box = LatentBox.from_decoder(
        decoder, agent_cfg.get("latent_box", "max"), agent_cfg.get("latent_quantile", 0.99)
    )
    latent_dim = decoder.embed_dim
    actor = make_actor(
        obs_dim, latent_dim, box.half_width, action_key=LATENT_KEY, hidden=hidden, center=box.center
    )
    critic = make_critic(
        obs_dim, latent_dim, action_key=LATENT_KEY, plan_step_key=PLAN_STEP_KEY, hidden=hidden
    )
    loss = DynETD3Loss(
        actor,
        critic,
        max_latent=box,
        k=decoder.k,
        gamma=agent_cfg.gamma,
        latent_key=LATENT_KEY,
        plan_step_key=PLAN_STEP_KEY,
        **td3_settings(agent_cfg),
    )
    # Exploration noise is scaled to the latent box (the reference's 0.1 * max_e; per dimension,
    # 0.1 times its half-width).
    exploration = PlanExecutor(actor, decoder, agent_cfg.exploration_noise * box.half_width, box)
    uniform = UniformActor(latent_dim, box, "observation", LATENT_KEY)
    stored = (
        "observation",
        LATENT_KEY,
        PLAN_STEP_KEY,
        STEPS_TO_NEXT_OBS,
        *next_keys("observation"),
    )
    return finish_td3_agent(
        cfg,
        loss,
        replay_buffer,
        device,
        exploration=exploration,
        policy=exploration,  # the same executor, greedy under DETERMINISTIC exploration
        random_policy=PlanExecutor(uniform, decoder, 0.0, box),
        plan_returns=PlanReturns(decoder.k, agent_cfg.gamma, plan_step_key=PLAN_STEP_KEY),
        stored=stored,
    )
