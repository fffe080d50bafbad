"""TD3 actor and critic networks, for raw actions (TD3) and DynE latent actions (DynE-TD3).

Both follow the DynE reference (itself Fujimoto's TD3): 400-300 ReLU MLPs, the actor squashed by
``max_action * tanh``. The critic repeats its action input so that a 2-d action is not drowned by
an 11-d state (SPEC §5): ``max(1, int(0.5 * state_dim // action_dim))`` copies, where for DynE-TD3
the "action" is the latent ``w`` together with the plan step ``i``.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn


def _mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers, width = [], in_dim
    for size in hidden:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


class Actor(nn.Module):
    """Deterministic policy ``mu(s) = max_action * tanh(MLP(s))``."""

    def __init__(self, obs_dim: int, action_dim: int, max_action: float, hidden=(400, 300)):
        super().__init__()
        self.net = _mlp(obs_dim, action_dim, tuple(hidden))
        self.register_buffer("max_action", torch.as_tensor(float(max_action)))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.max_action * torch.tanh(self.net(observation))


class Critic(nn.Module):
    """``Q(s, a)`` or, with ``plan_step=True``, the DynE critic ``Q(s, w, i)`` (eq. 4)."""

    def __init__(self, obs_dim: int, action_dim: int, plan_step: bool = False, hidden=(400, 300)):
        super().__init__()
        self.plan_step = plan_step
        action_part = action_dim + int(plan_step)
        # Reference trick: repeat the action part so it weighs about half the state's width.
        self.repeat = max(1, int(0.5 * obs_dim // action_part))
        self.net = _mlp(obs_dim + self.repeat * action_part, 1, tuple(hidden))

    def forward(self, observation, action, plan_step=None) -> torch.Tensor:
        if self.plan_step:
            action = torch.cat([action, plan_step.to(action.dtype)], dim=-1)
        repeated = action.repeat(*([1] * (action.dim() - 1)), self.repeat)
        return self.net(torch.cat([observation, repeated], dim=-1))


def make_actor(
    obs_dim: int,
    action_dim: int,
    max_action: float,
    obs_key="observation",
    action_key="action",
    hidden=(400, 300),
) -> TensorDictModule:
    """The actor as a TensorDictModule ``obs_key -> action_key``."""
    actor = Actor(obs_dim, action_dim, max_action, hidden)
    return TensorDictModule(actor, in_keys=[obs_key], out_keys=[action_key])


def make_critic(
    obs_dim: int,
    action_dim: int,
    obs_key="observation",
    action_key="action",
    plan_step_key=None,
    hidden=(400, 300),
) -> TensorDictModule:
    """The critic as a TensorDictModule writing ``state_action_value`` (TD3Loss's default key).

    With ``plan_step_key`` it reads the plan step too and is the DynE critic ``Q(s, w, i)``.
    """
    critic = Critic(obs_dim, action_dim, plan_step=plan_step_key is not None, hidden=hidden)
    in_keys = [obs_key, action_key] + ([plan_step_key] if plan_step_key is not None else [])
    return TensorDictModule(critic, in_keys=in_keys, out_keys=["state_action_value"])
