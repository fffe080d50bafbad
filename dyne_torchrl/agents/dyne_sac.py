"""DynE-SAC: its builder, runtime object and update, TorchRL's SAC on decoded latent actions.

TorchRL's SAC (Haarnoja et al. 2018), unchanged, acts on the latent actions of an env that
decodes them (:class:`~dyne_torchrl.envs.ActionSequenceDecode`); ``sota_scripts/dyne_sac.py``
trains it.
"""

from __future__ import annotations

import dataclasses

import torch
from omegaconf import DictConfig
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule
from torch import nn
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase
from torchrl.modules import MLP, NormalParamExtractor, ProbabilisticActor, TanhNormal, ValueOperator
from torchrl.objectives import SACLoss, SoftUpdate, ValueEstimators

from dyne_torchrl.config.schema import SacAgentSchema, choices
from dyne_torchrl.envs.action_sequence import DISCOUNTED_REWARD, RAW_STEPS


def make_sac(cfg: DictConfig, env: EnvBase) -> tuple[SACLoss, ProbabilisticActor]:
    """TorchRL's SAC on ``env``'s latent actions: a tanh-Gaussian actor on the latent box, two
    Q networks, the entropy weight learnt towards ``-d``; TD(0) targets.

    ``cfg.agent.target``: ``semi_mdp`` (default) bootstraps the exact k-step target
    ``sum_j gamma^j r_j + gamma^n Q(s', a')`` from the transform's ``discounted_reward`` and
    ``raw_steps``; ``latent`` treats latent steps as plain MDP steps, ``sum_j r_j +
    gamma^k Q(s', a')``.
    """
    agent = cfg.agent
    targets = choices(SacAgentSchema, "target")
    if agent.target not in targets:
        raise ValueError(
            f"Unknown agent.target {agent.target!r}. Valid values: {', '.join(targets)}."
        )
    spec = env.action_spec_unbatched  # SAC's target entropy is -d, not -(batch x d)
    observation_dim = env.observation_spec["observation"].shape[-1]
    latent_dim = spec.shape[-1]
    hidden = list(agent.hidden)
    actor_net = torch.nn.Sequential(
        MLP(in_features=observation_dim, out_features=2 * latent_dim, num_cells=hidden),
        NormalParamExtractor(),
    )
    actor = ProbabilisticActor(
        TensorDictModule(actor_net, in_keys=["observation"], out_keys=["loc", "scale"]),
        in_keys=["loc", "scale"],
        spec=spec,
        distribution_class=TanhNormal,
        distribution_kwargs={"low": spec.space.low, "high": spec.space.high},
        return_log_prob=False,
    )
    qvalue = ValueOperator(
        MLP(in_features=observation_dim + latent_dim, out_features=1, num_cells=hidden),
        in_keys=["observation", "action"],
    )
    loss = SACLoss(
        actor,
        qvalue,
        num_qvalue_nets=2,
        loss_function="l2",
        alpha_init=agent.alpha_init,
        action_spec=spec,
        delay_qvalue=True,
    )
    k = env.transform[-1].k
    if agent.target == "semi_mdp":
        loss.make_value_estimator(ValueEstimators.TD0, gamma=agent.gamma)
        loss.set_keys(reward=DISCOUNTED_REWARD)
        loss.value_estimator.set_keys(steps_to_next_obs=("next", RAW_STEPS))
    else:
        loss.make_value_estimator(ValueEstimators.TD0, gamma=agent.gamma**k)
    return loss, actor


@dataclasses.dataclass
class DynESACAgent:
    """What ``sota_scripts/dyne_sac.py``'s loop needs of DynE-SAC."""

    loss: SACLoss
    policy: ProbabilisticActor  # samples under RANDOM exploration, its mode under DETERMINISTIC
    optimizer: torch.optim.Optimizer
    target_updater: SoftUpdate
    replay_buffer: ReplayBuffer

    @property
    def modules(self) -> dict[str, nn.Module | torch.optim.Optimizer]:
        """The ``state_dict`` owners a checkpoint holds."""
        return {"loss": self.loss, "optimizer": self.optimizer}

    def transitions(self, batch: TensorDictBase) -> TensorDictBase:
        """The replay entries of a collected batch: its latent steps, flattened."""
        return batch.reshape(-1)

    def sample(self) -> TensorDictBase:
        return self.replay_buffer.sample()

    def update(self, batch: TensorDictBase) -> TensorDictBase:
        """One SAC update on ``batch``; returns SACLoss's losses."""
        losses = self.loss(batch)
        # The three losses touch disjoint parameters (TorchRL detaches across them).
        total = losses["loss_actor"] + losses["loss_qvalue"] + losses["loss_alpha"]
        self.optimizer.zero_grad(set_to_none=True)
        total.backward()
        self.optimizer.step()
        self.target_updater.step()
        return losses


def make_dyne_sac_agent(
    cfg: DictConfig, env: EnvBase, replay_buffer: ReplayBuffer, device: torch.device, decoder=None
) -> DynESACAgent:
    """DynE-SAC on ``env``, an env of latent actions (``builders.make_latent_env``, which holds
    the decoder; ``decoder`` is unused), on ``device``: one Adam over all of SAC's parameters."""
    loss, actor = make_sac(cfg, env)
    loss.to(device)
    target_updater = SoftUpdate(loss, tau=cfg.agent.tau)
    optimizer = torch.optim.Adam(loss.parameters(), lr=cfg.agent.lr)
    return DynESACAgent(loss, actor, optimizer, target_updater, replay_buffer)
