"""TD3 actor and critic networks, for raw actions (TD3) and DynE latent actions (DynE-TD3).

Both follow the DynE reference (itself Fujimoto's TD3): 400-300 ReLU MLPs, the actor squashed by
``max_action * tanh``. The critic repeats its action input so that a 2-d action is not drowned by
an 11-d state (SPEC §5): ``max(1, int(0.5 * state_dim // action_dim))`` copies, where for DynE-TD3
the "action" is the latent ``w`` together with the plan step ``i``.

The raw-pixel TD3 baseline puts a :class:`PixelEncoder` in front of the same networks.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule
from torch import nn

from dyne_torchrl.modules.state_action import ConvTrunk


def _mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers, width = [], in_dim
    for size in hidden:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def linear_layer_names(mlp: nn.Sequential, prefix: str = "") -> list[tuple[str, str]]:
    """The ``(weight, bias)`` parameter names of ``mlp``'s Linear layers, in forward order.

    Raises ``TypeError`` unless ``mlp`` is Linear layers with a ReLU between each two (what
    ``_mlp`` builds): the names alone would then not describe what the network computes.
    """
    children = list(mlp.named_children())
    kinds = [type(m) for _, m in children]
    if kinds != [nn.Linear, nn.ReLU] * (len(kinds) // 2) + [nn.Linear]:
        raise TypeError(
            "linear_layer_names describes Linear/ReLU stacks ending in a Linear layer; this one "
            f"holds {[kind.__name__ for kind in kinds]}."
        )
    lead = f"{prefix}." if prefix else ""
    return [(f"{lead}{name}.weight", f"{lead}{name}.bias") for name, _ in children[::2]]


class Actor(nn.Module):
    """Deterministic policy ``mu(s) = max_action * tanh(MLP(s))``."""

    def __init__(self, obs_dim: int, action_dim: int, max_action: float, hidden=(400, 300)):
        super().__init__()
        self.net = _mlp(obs_dim, action_dim, tuple(hidden))
        self.register_buffer("max_action", torch.as_tensor(float(max_action)))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.max_action * torch.tanh(self.net(observation))

    def layer_names(self) -> list[tuple[str, str]]:
        """The MLP's ``(weight, bias)`` names in forward order (ReLU between the layers, none
        after): how code that runs this actor on other copies of its parameters (the target
        network, ``dyne_torchrl.lean_update``) finds them."""
        return linear_layer_names(self.net, "net")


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

    def layer_names(self) -> list[tuple[str, str]]:
        """The MLP's ``(weight, bias)`` names in forward order, as :meth:`Actor.layer_names`."""
        return linear_layer_names(self.net, "net")


class PixelEncoder(nn.Module):
    """A uint8 frame stack ``(*B, 3 * frame_stack, H, W)`` to features in [-1, 1] (pixel TD3).

    The convolution stack is SA-DynE's e_s (:class:`~dyne_torchrl.modules.state_action.ConvTrunk`)
    without its BatchNorm layers, then a linear layer to ``features``, LayerNorm and tanh, as
    SAC-AE (Yarats et al., 2021) bounds its features to keep the critic's targets stable.
    BatchNorm is left out because TD3Loss evaluates the twin critics under ``torch.vmap``, where
    running statistics cannot be updated in place, and because in RL the statistics would drift
    with the policy and differ between acting and learning.

    ``features`` defaults to 100, the size of S-DynE's state embedding, so that the actor and
    critic behind it are those of S-DynE-TD3.
    """

    def __init__(
        self, frame_stack: int = 4, image_size: int = 64, features: int = 100, hidden: int = 400
    ) -> None:
        super().__init__()
        self.trunk = ConvTrunk(3 * frame_stack, image_size, hidden, batch_norm=False)
        self.head = nn.Sequential(nn.Linear(hidden, features), nn.LayerNorm(features), nn.Tanh())
        self.features = features

    def forward(self, pixels: torch.Tensor) -> torch.Tensor:
        return self.head(self.trunk(pixels))


class Encoded(nn.Module):
    """``head(encoder(observation), *rest)``: a network that sees learnt features.

    The encoder is part of the network, so its loss trains it end to end.
    """

    def __init__(self, encoder: nn.Module, head: nn.Module) -> None:
        super().__init__()
        self.encoder, self.head = encoder, head

    def forward(self, observation: torch.Tensor, *rest: torch.Tensor) -> torch.Tensor:
        return self.head(self.encoder(observation), *rest)


def _encoded(network: nn.Module, encoder: nn.Module | None) -> nn.Module:
    return network if encoder is None else Encoded(encoder, network)


def make_actor(
    obs_dim: int,
    action_dim: int,
    max_action: float,
    obs_key="observation",
    action_key="action",
    hidden=(400, 300),
    encoder: nn.Module | None = None,
) -> TensorDictModule:
    """The actor as a TensorDictModule ``obs_key -> action_key``.

    With ``encoder`` (e.g. a :class:`PixelEncoder`), the actor sees ``encoder(obs)``, whose size
    ``obs_dim`` is, and trains it with the actor loss.
    """
    actor = _encoded(Actor(obs_dim, action_dim, max_action, hidden), encoder)
    return TensorDictModule(actor, in_keys=[obs_key], out_keys=[action_key])


def make_critic(
    obs_dim: int,
    action_dim: int,
    obs_key="observation",
    action_key="action",
    plan_step_key=None,
    hidden=(400, 300),
    encoder: nn.Module | None = None,
) -> TensorDictModule:
    """The critic as a TensorDictModule writing ``state_action_value`` (TD3Loss's default key).

    With ``plan_step_key`` it reads the plan step too and is the DynE critic ``Q(s, w, i)``.
    With ``encoder``, it sees ``encoder(obs)`` (of size ``obs_dim``) and trains it with the
    critic loss.
    """
    critic = _encoded(
        Critic(obs_dim, action_dim, plan_step=plan_step_key is not None, hidden=hidden), encoder
    )
    in_keys = [obs_key, action_key] + ([plan_step_key] if plan_step_key is not None else [])
    return TensorDictModule(critic, in_keys=in_keys, out_keys=["state_action_value"])
