"""TD3 on raw actions (SPEC §5): its builder, runtime object and update, for the TD3 family.

Fujimoto et al.'s TD3; DynE-TD3 and pixel TD3 share this module's runtime object and update.
:class:`TD3Agent` is what ``sota_scripts/dyne_td3.py`` trains: the behaviour and greedy policies,
the entries the replay buffer keeps, and ``update(sample(), index)``, one update per
``agent.update`` (:func:`make_update_step`): the lean update on plain tensors
(:class:`~dyne_torchrl.lean_update.LeanTD3Update`) or TorchRL's ``TD3Loss`` + ``SoftUpdate``
(:func:`make_update`).
"""

from __future__ import annotations

import dataclasses
import logging
from collections.abc import Callable

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictSequential
from torch import nn
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators

from dyne_torchrl.config.schema import AgentSchema, choices
from dyne_torchrl.data.plan_returns import PlanReturns
from dyne_torchrl.data.replay import ReplaySampler
from dyne_torchrl.lean_update import LeanTD3Update, UnsupportedNetworkError, require_cuda
from dyne_torchrl.modules.agents import make_actor, make_critic
from dyne_torchrl.modules.warmup import UniformActor, Warmup

log = logging.getLogger(__name__)

Update = Callable[[TensorDictBase | dict, int], dict[str, torch.Tensor]]


@dataclasses.dataclass
class TD3Agent:
    """What the training loop needs of a TD3-family agent (TD3, DynE-TD3, pixel TD3)."""

    loss: TD3Loss
    exploration_policy: nn.Module  # collects data (noisy)
    policy: nn.Module  # the same, greedy under ExplorationType.DETERMINISTIC
    plan_returns: PlanReturns | None  # DynE-TD3 only: the data side of eq. 4
    stored_keys: tuple  # the entries the replay buffer keeps
    critic_optimizer: torch.optim.Optimizer
    actor_optimizer: torch.optim.Optimizer
    update: Update  # update(sample(), index): one update (a critic step, and an actor step)
    sample: Callable[[], TensorDictBase | dict]  # a replay batch, as ``update`` reads it

    @property
    def modules(self) -> dict[str, nn.Module | torch.optim.Optimizer]:
        """The ``state_dict`` owners a checkpoint holds."""
        return {
            "loss": self.loss,
            "critic_optimizer": self.critic_optimizer,
            "actor_optimizer": self.actor_optimizer,
        }

    def transitions(self, batch: TensorDictBase) -> TensorDictBase | None:
        """The replay entries of a collected batch: raw steps (TD3), or DynE-TD3's plan
        remainders (eq. 4's data side; ``None`` until a plan has ended), flattened."""
        stored = batch if self.plan_returns is None else self.plan_returns(batch)
        return None if stored is None else stored.reshape(-1).select(*self.stored_keys)

    def act_randomly(self, random: bool) -> None:
        """Collect the next batch with uniform actions (``agent.init_random_steps``) or not."""
        if isinstance(self.exploration_policy, Warmup):
            self.exploration_policy.random = random


def td3_settings(agent_cfg: DictConfig) -> dict:
    """The TD3 loss settings the agents share: target smoothing and the critic's distance."""
    names = ("policy_noise", "noise_clip", "loss_function")
    return {name: agent_cfg[name] for name in names}


def next_keys(obs_key: str) -> list[tuple[str, str]]:
    """The ``next`` entries a stored step keeps."""
    return [("next", k) for k in (obs_key, "reward", "done", "terminated")]


def finish_td3_agent(
    cfg: DictConfig,
    loss: TD3Loss,
    replay_buffer: ReplayBuffer,
    device: torch.device,
    *,
    exploration: nn.Module,
    policy: nn.Module,
    random_policy: nn.Module,
    plan_returns: PlanReturns | None,
    stored: tuple,
) -> TD3Agent:
    """The :class:`TD3Agent` of ``loss``, on ``device``: the uniform warm-up of
    ``agent.init_random_steps`` when set, the optimizers and the update of ``agent.update``."""
    if cfg.agent.init_random_steps:
        exploration = Warmup(exploration, random_policy)  # dyne_td3.py sets .random
    target_updater = SoftUpdate(loss, tau=cfg.agent.tau)
    loss.to(device)
    critic_optimizer, actor_optimizer = make_optimizers(cfg, loss)
    update, sample = make_update_step(
        cfg, loss, target_updater, stored, replay_buffer, critic_optimizer, actor_optimizer
    )
    optimizers = (critic_optimizer, actor_optimizer)
    return TD3Agent(loss, exploration, policy, plan_returns, stored, *optimizers, update, sample)


def td3_agent(
    cfg: DictConfig,
    env: EnvBase,
    replay_buffer: ReplayBuffer,
    device: torch.device,
    *,
    obs_key: str = "observation",
    features: int | None = None,
    encoder: Callable[[], nn.Module | None] = lambda: None,
) -> TD3Agent:
    """TD3 on ``env``'s raw actions, its actor and twin critics reading ``obs_key``; with
    ``encoder``, each network sees a new ``encoder()`` of ``features`` outputs in front."""
    agent_cfg = cfg.agent
    obs_dim = features if features is not None else env.observation_spec[obs_key].shape[-1]
    hidden = tuple(agent_cfg.hidden)
    action_spec = env.action_spec_unbatched
    action_dim = action_spec.shape[-1]
    actor = make_actor(obs_dim, action_dim, 1.0, obs_key, hidden=hidden, encoder=encoder())
    critic = make_critic(obs_dim, action_dim, obs_key, hidden=hidden, encoder=encoder())
    loss = TD3Loss(actor, critic, action_spec=action_spec, **td3_settings(agent_cfg))
    loss.make_value_estimator(ValueEstimators.TD0, gamma=agent_cfg.gamma)
    sigma = agent_cfg.exploration_noise
    noise = AdditiveGaussianModule(
        action_spec, sigma_init=sigma, sigma_end=sigma, annealing_num_steps=1
    )
    return finish_td3_agent(
        cfg,
        loss,
        replay_buffer,
        device,
        exploration=TensorDictSequential(actor, noise),
        policy=actor,
        random_policy=UniformActor(action_dim, 1.0, obs_key, "action"),
        plan_returns=None,
        stored=(obs_key, "action", *next_keys(obs_key)),
    )


def make_td3_agent(
    cfg: DictConfig, env: EnvBase, replay_buffer: ReplayBuffer, device: torch.device, decoder=None
) -> TD3Agent:
    """TD3 on raw actions from ``env``'s ``observation`` (states, or from pixels the frozen
    state encoder's features: S-DynE-TD3). ``decoder`` is unused (raw actions)."""
    return td3_agent(cfg, env, replay_buffer, device)


def make_optimizers(cfg: DictConfig, loss: TD3Loss):
    """Adam for the critic and the actor (the reference's lr 1e-3 each).

    The fused kernel does the same maths as the default one in one pass over all parameters.
    With ``agent.cudagraphs`` the optimizers keep their step counts on the GPU
    (``capturable``), so that a recorded CUDA graph can replay their steps.
    """

    def trainable(params):
        return [p for p in params.values(True, True) if p.requires_grad]

    critic_params = trainable(loss.qvalue_network_params)
    capturable = bool(cfg.agent.get("cudagraphs", False))
    if capturable:  # checked before Adam is built: capturable state must live on the GPU
        require_cuda(critic_params[0].device)
    options = {"fused": True, "capturable": capturable}
    critic = torch.optim.Adam(critic_params, lr=cfg.agent.lr_critic, **options)
    actor = torch.optim.Adam(trainable(loss.actor_network_params), lr=cfg.agent.lr_actor, **options)
    return critic, actor


def make_update(
    loss: TD3Loss,
    critic_optimizer: torch.optim.Optimizer,
    actor_optimizer: torch.optim.Optimizer,
    target_updater: SoftUpdate,
    policy_delay: int = 2,
) -> Update:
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


def make_update_step(
    cfg: DictConfig,
    loss: TD3Loss,
    target_updater: SoftUpdate,
    stored_keys: tuple,
    replay_buffer: ReplayBuffer,
    critic_optimizer: torch.optim.Optimizer,
    actor_optimizer: torch.optim.Optimizer,
) -> tuple[Update, Callable[[], TensorDictBase | dict]]:
    """The update and the replay sampling the script runs, per ``cfg.agent.update``:

    - ``lean``: :class:`~dyne_torchrl.lean_update.LeanTD3Update` on the loss's parameters and a
      :class:`~dyne_torchrl.data.replay.ReplaySampler` (the same maths, about 1.8x faster here);
      ``agent.compile`` and, on CUDA, ``agent.cudagraphs`` apply to it;
    - ``torchrl``: ``TD3Loss.value_loss`` / ``actor_loss`` + ``SoftUpdate`` on
      ``replay_buffer.sample()`` (:func:`make_update`), for networks the lean path does not know;
    - ``auto``: ``lean`` when the agent's networks are the MLPs of ``modules.agents``.

    Returns ``(update, sample)``: ``update(sample(), index)`` is one update.
    """
    agent_cfg = cfg.agent
    mode, modes = agent_cfg.get("update", "auto"), choices(AgentSchema, "update")
    if mode not in modes:
        raise ValueError(f"Unknown agent.update {mode!r}. Valid values: {', '.join(modes)}.")
    fast = {"compile": bool(agent_cfg.get("compile", False))}
    fast["cudagraphs"] = bool(agent_cfg.get("cudagraphs", False))
    if mode != "torchrl":
        try:
            update = LeanTD3Update(
                loss,
                critic_optimizer,
                actor_optimizer,
                tau=agent_cfg.tau,
                policy_delay=agent_cfg.policy_delay,
                gamma=agent_cfg.gamma,
                **fast,
            )
        except UnsupportedNetworkError:
            if mode == "lean":
                raise
            log.info("agent.update=auto: these networks take the TorchRL update (TD3Loss).")
        else:
            roles = update.replay_roles(stored_keys)
            return update, ReplaySampler(replay_buffer, roles, agent_cfg.batch_size)
    if any(fast.values()):
        flags = " and ".join(f"agent.{name}" for name, on in fast.items() if on)
        raise ValueError(
            f"{flags} apply to the lean update only (agent.update=lean, or auto with the MLP "
            "agents of dyne_torchrl.modules.agents); set them to false for this agent."
        )
    update = make_update(
        loss, critic_optimizer, actor_optimizer, target_updater, agent_cfg.policy_delay
    )
    return update, replay_buffer.sample
