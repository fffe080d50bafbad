"""``make_*`` builders the scripts call (TorchRL sota style): one per part, each returning a real
TorchRL object built from the Hydra config.

The agent is ``cfg.agent.name``: ``td3`` (raw actions, Fujimoto et al.) or ``dyne_td3``
(latent actions of a DynE decoder, eq. 4-5). Both share networks, noise, optimizers and schedule.
"""

from __future__ import annotations

import dataclasses

import torch
from omegaconf import DictConfig
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.envs import TransformedEnv
from torchrl.modules import AdditiveGaussianModule
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators

from dyne_torchrl.envs import make_env
from dyne_torchrl.modules.agents import make_actor, make_critic
from dyne_torchrl.modules.plan import PlanExecutor, plan_primer
from dyne_torchrl.objectives.dyne_td3 import STEPS_TO_NEXT_OBS, DynETD3Loss, PlanReturns

AGENTS = ("td3", "dyne_td3")
LATENT_KEY = "latent_action"
PLAN_STEP_KEY = "plan_step"


def resolve_device(name: str) -> torch.device:
    """``auto`` picks CUDA when present, else CPU; anything else is passed to torch."""
    if name == "auto":
        return torch.device("cuda" if torch.cuda.is_available() else "cpu")
    return torch.device(name)


def check_agent(cfg: DictConfig) -> str:
    name = cfg.agent.name
    if name not in AGENTS:
        raise ValueError(f"Unknown agent {name!r}. Valid agents: {', '.join(AGENTS)}.")
    return name


def make_rl_env(
    cfg: DictConfig, decoder=None, num_envs: int | None = None, seed: int = 0, device=None
):
    """The env of ``cfg.env`` and ``cfg.obs``, with the plan state when acting via a decoder.

    ``device`` is where its tensors live: the policy's device for envs that ``rollout`` drives
    directly (evaluation, videos); collectors move data themselves.
    """
    if cfg.obs.name != "state":
        raise ValueError(
            f"obs={cfg.obs.name} is not wired into the RL scripts yet (issue 8): the pixel "
            "embedding is in dyne_torchrl.pixel_embedding. Use obs=state."
        )
    env = make_env(
        cfg.env.name,
        obs=cfg.obs.name,
        num_envs=num_envs,
        seed=seed,
        device=device,
        max_episode_steps=cfg.env.max_episode_steps,
    )
    if decoder is not None:
        env.append_transform(plan_primer(decoder.k, decoder.embed_dim, decoder.action_dim))
    return env


@dataclasses.dataclass
class Agent:
    """What the training loop needs of an agent."""

    loss: TD3Loss
    exploration_policy: torch.nn.Module  # collects data (noisy)
    policy: torch.nn.Module  # the same, greedy under ExplorationType.DETERMINISTIC
    target_updater: SoftUpdate
    plan_returns: PlanReturns | None  # DynE-TD3 only: the data side of eq. 4
    stored_keys: tuple  # the entries the replay buffer keeps


def make_agent(cfg: DictConfig, env: TransformedEnv, decoder=None) -> Agent:
    """TD3 on raw actions, or DynE-TD3 on ``decoder``'s latent actions (SPEC §5)."""
    agent_cfg = cfg.agent
    obs_dim = env.observation_spec["observation"].shape[-1]
    hidden = tuple(agent_cfg.hidden)
    next_keys = [("next", k) for k in ("observation", "reward", "done", "terminated")]
    if check_agent(cfg) == "td3":
        action_spec = env.action_spec_unbatched
        action_dim = action_spec.shape[-1]
        actor = make_actor(obs_dim, action_dim, 1.0, hidden=hidden)
        critic = make_critic(obs_dim, action_dim, hidden=hidden)
        loss = TD3Loss(
            actor,
            critic,
            action_spec=action_spec,
            policy_noise=agent_cfg.policy_noise,
            noise_clip=agent_cfg.noise_clip,
            loss_function=agent_cfg.loss_function,
        )
        loss.make_value_estimator(ValueEstimators.TD0, gamma=agent_cfg.gamma)
        noise = AdditiveGaussianModule(
            action_spec,
            sigma_init=agent_cfg.exploration_noise,
            sigma_end=agent_cfg.exploration_noise,
            annealing_num_steps=1,
        )
        policy = actor
        exploration = TensorDictSequential(actor, noise)
        plan_returns, stored = None, ("observation", "action", *next_keys)
    else:
        if decoder is None:
            raise ValueError("agent=dyne_td3 needs a trained action decoder.")
        max_latent = float(decoder.max_embedding)
        latent_dim = decoder.embed_dim
        actor = make_actor(obs_dim, latent_dim, max_latent, action_key=LATENT_KEY, hidden=hidden)
        critic = make_critic(
            obs_dim, latent_dim, action_key=LATENT_KEY, plan_step_key=PLAN_STEP_KEY, hidden=hidden
        )
        loss = DynETD3Loss(
            actor,
            critic,
            max_latent=max_latent,
            k=decoder.k,
            gamma=agent_cfg.gamma,
            policy_noise=agent_cfg.policy_noise,
            noise_clip=agent_cfg.noise_clip,
            loss_function=agent_cfg.loss_function,
            latent_key=LATENT_KEY,
            plan_step_key=PLAN_STEP_KEY,
        )
        # Exploration noise is scaled to the latent box (the reference's 0.1 * max_e).
        exploration = PlanExecutor(
            actor, decoder, agent_cfg.exploration_noise * max_latent, max_latent
        )
        policy = exploration
        plan_returns = PlanReturns(decoder.k, agent_cfg.gamma, plan_step_key=PLAN_STEP_KEY)
        stored = ("observation", LATENT_KEY, PLAN_STEP_KEY, STEPS_TO_NEXT_OBS, *next_keys)
    target_updater = SoftUpdate(loss, tau=agent_cfg.tau)
    return Agent(loss, exploration, policy, target_updater, plan_returns, stored)


def make_replay_buffer(cfg: DictConfig, device: torch.device) -> TensorDictReplayBuffer:
    """Uniform replay over every stored raw step (SPEC §5: batch 100)."""
    storage = LazyTensorStorage(int(min(cfg.agent.buffer_size, cfg.total_steps)), device=device)
    return TensorDictReplayBuffer(storage=storage, batch_size=cfg.agent.batch_size)


def make_optimizers(cfg: DictConfig, loss: TD3Loss):
    """Adam for the critic and the actor (the reference's lr 1e-3 each).

    The fused kernel does the same maths as the default one in one pass over all parameters.
    """

    def trainable(params):
        return [p for p in params.values(True, True) if p.requires_grad]

    critic = torch.optim.Adam(
        trainable(loss.qvalue_network_params), lr=cfg.agent.lr_critic, fused=True
    )
    actor = torch.optim.Adam(
        trainable(loss.actor_network_params), lr=cfg.agent.lr_actor, fused=True
    )
    return critic, actor


def frozen(module: TensorDictModule) -> TensorDictModule:
    """``module`` in eval mode with gradients off (the decoder is fixed during RL)."""
    module.eval()
    for parameter in module.parameters():
        parameter.requires_grad_(False)
    return module
