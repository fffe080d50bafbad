"""TD3 actor and critic networks, for raw actions (TD3) and DynE latent actions (DynE-TD3).

Both follow the DynE reference (itself Fujimoto's TD3): 400-300 ReLU MLPs, the actor squashed by
``max_action * tanh``. The critic repeats its action input so that a 2-d action is not drowned by
an 11-d state (SPEC §5): ``max(1, int(0.5 * state_dim // action_dim))`` copies, where for DynE-TD3
the "action" is the latent ``w`` together with the plan step ``i``.

Each network computes through a functional forward over plain parameter tensors
(:meth:`Actor.functional`, :meth:`Critic.functional`, :meth:`Critic.twin_functional`): its own
``forward`` calls it on its own parameters, and the lean update
(:mod:`dyne_torchrl.lean_update`) on a loss's parameters, target copies and stacked twin
critics (:meth:`~Actor.layers` reads them from a TensorDict that mirrors the network), so the
layer layout (:func:`mlp`) and the critic's input live here alone. :func:`functional_network`
finds the network inside TorchRL's wrappers, refusing anything else that computes.

The raw-pixel TD3 baseline puts a :class:`PixelEncoder` in front of the same networks.
"""

from __future__ import annotations

from collections.abc import Callable

import torch
import torch.nn.functional as F
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn

from dyne_torchrl.modules.state_action import ConvTrunk

Layers = list[tuple[torch.Tensor, torch.Tensor]]
"""An MLP's ``(weight, bias)`` pairs in forward order."""

Linear = Callable[[torch.Tensor, torch.Tensor, torch.Tensor], torch.Tensor]


class UnsupportedNetworkError(TypeError):
    """A network computes something its functional forward does not."""


def _mlp(in_dim: int, out_dim: int, hidden: tuple[int, ...]) -> nn.Sequential:
    layers, width = [], in_dim
    for size in hidden:
        layers += [nn.Linear(width, size), nn.ReLU()]
        width = size
    layers.append(nn.Linear(width, out_dim))
    return nn.Sequential(*layers)


def linear_layer_names(mlp: nn.Sequential, prefix: str = "") -> list[tuple[str, str]]:
    """The ``(weight, bias)`` parameter names of ``mlp``'s Linear layers, in forward order.

    Raises :class:`UnsupportedNetworkError` unless ``mlp`` is Linear layers with a ReLU between
    each two (what ``_mlp`` builds): the names alone would then not describe what it computes.
    """
    children = list(mlp.named_children())
    kinds = [type(m) for _, m in children]
    if kinds != [nn.Linear, nn.ReLU] * (len(kinds) // 2) + [nn.Linear]:
        raise UnsupportedNetworkError(
            "linear_layer_names describes Linear/ReLU stacks ending in a Linear layer; this one "
            f"holds {[kind.__name__ for kind in kinds]}."
        )
    lead = f"{prefix}." if prefix else ""
    return [(f"{lead}{name}.weight", f"{lead}{name}.bias") for name, _ in children[::2]]


def mlp(
    x: torch.Tensor, layers: Layers, first: Linear = F.linear, linear: Linear = F.linear
) -> torch.Tensor:
    """The networks' MLP on plain tensors: Linear layers with a ReLU between each two, none
    after (what ``_mlp`` builds). ``first`` and ``linear`` compute the first and the later
    layers (:func:`twin_mlp` gives its batched products)."""
    for index, (weight, bias) in enumerate(layers):
        x = (linear if index else first)(x, weight, bias)
        if index < len(layers) - 1:
            x = torch.relu(x)
    return x


def _twin_first(x: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    # One product for both first layers: they read the same input.
    twins, width = weight.shape[0], weight.shape[1]
    h = torch.addmm(bias.flatten().unsqueeze(1), weight.flatten(0, 1), x.t())
    return h.view(twins, width, x.shape[0])


def _twin_next(h: torch.Tensor, weight: torch.Tensor, bias: torch.Tensor) -> torch.Tensor:
    return torch.baddbmm(bias.unsqueeze(-1), weight, h)


def twin_mlp(x: torch.Tensor, layers: Layers) -> torch.Tensor:
    """Stacked copies of one MLP at once (TD3's twin critics): ``x`` is ``[B, in]``, the weights
    ``[copies, out, in]``; returns ``[copies, B, out]``.

    Activations are kept feature-major (``[copies, features, B]``, i.e. ``h^T = W x^T``) so that
    the weight gradients come out of the batched products in the weights' own ``[out, in]``
    layout; batch-major products would need a transposed copy of every weight gradient (12%
    slower).
    """
    return mlp(x, layers, _twin_first, _twin_next).transpose(1, 2)


def _leaf(params: TensorDictBase, name: str) -> torch.Tensor:
    """The entry of ``params`` (a TensorDict mirroring a module) at ``name`` (``net.0.weight``)."""
    return params.get(tuple(name.split(".")))


class _MLPNetwork(nn.Module):
    """An actor or critic whose computation is ``self.net``, a ``_mlp``."""

    net: nn.Sequential

    def layer_names(self) -> list[tuple[str, str]]:
        """The MLP's ``(weight, bias)`` names in forward order (ReLU between the layers, none
        after)."""
        return linear_layer_names(self.net, "net")

    def layers(self, params: TensorDictBase | None = None) -> Layers:
        """The MLP's ``(weight, bias)`` tensors in forward order: this network's own, or the
        entries of ``params``, a TensorDict that mirrors it (a loss's parameters, their target
        copy, the twin critics stacked)."""
        if params is None:  # every forward: the layers themselves, no walk over their names
            return [(m.weight, m.bias) for m in self.net if isinstance(m, nn.Linear)]
        return [(_leaf(params, w), _leaf(params, b)) for w, b in self.layer_names()]


class Actor(_MLPNetwork):
    """Deterministic policy ``mu(s) = max_action * tanh(MLP(s))``, or ``center + max_action *
    tanh(MLP(s))`` with a ``center``: the box ``[center - max_action, center + max_action]``.

    ``max_action`` is a float (TD3's raw actions, the reference's latent box ``[-max_e,
    max_e]^d``) or one half-width per dimension, ``center`` one per dimension (DynE-TD3's
    ``agent.latent_box=quantile``, :class:`~dyne_torchrl.modules.latent_box.LatentBox`).
    """

    def __init__(
        self,
        obs_dim: int,
        action_dim: int,
        max_action: float | torch.Tensor,
        hidden=(400, 300),
        center: torch.Tensor | None = None,
    ):
        super().__init__()
        self.net = _mlp(obs_dim, action_dim, tuple(hidden))
        self.register_buffer("max_action", _constant(max_action))
        # None is no entry of the state dict: a box centred on 0 keeps the checkpoints' layout.
        self.register_buffer("center", None if center is None else _constant(center))

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return self.functional(self.layers(), observation)

    def functional(self, layers: Layers, observation: torch.Tensor) -> torch.Tensor:
        """``mu(s)`` with the MLP's weights ``layers`` (:meth:`layers`)."""
        action = self.max_action * torch.tanh(mlp(observation, layers))
        return action if self.center is None else action + self.center


def _constant(value: float | torch.Tensor) -> torch.Tensor:
    """A buffer's value, on the CPU like the layers it is built beside."""
    if isinstance(value, torch.Tensor):
        return value.detach().to("cpu", torch.get_default_dtype()).clone()
    return torch.as_tensor(float(value))


class Critic(_MLPNetwork):
    """``Q(s, a)`` or, with ``plan_step=True``, the DynE critic ``Q(s, w, i)`` (eq. 4)."""

    def __init__(self, obs_dim: int, action_dim: int, plan_step: bool = False, hidden=(400, 300)):
        super().__init__()
        self.plan_step = plan_step
        action_part = action_dim + int(plan_step)
        # Reference trick: repeat the action part so it weighs about half the state's width.
        self.repeat = max(1, int(0.5 * obs_dim // action_part))
        self.net = _mlp(obs_dim + self.repeat * action_part, 1, tuple(hidden))

    def forward(self, observation, action, plan_step=None) -> torch.Tensor:
        return self.functional(self.layers(), observation, action, plan_step)

    def input(self, observation, action, plan_step=None) -> torch.Tensor:
        """``[s, (a, i) repeated]``: the reference's critic input, built in one copy."""
        part = [action, plan_step.to(action.dtype)] if self.plan_step else [action]
        return torch.cat([observation, *(part * self.repeat)], dim=-1)

    def functional(self, layers: Layers, observation, action, plan_step=None) -> torch.Tensor:
        """``Q(s, a)`` (``Q(s, w, i)``) with the MLP's weights ``layers`` (:meth:`layers`)."""
        return mlp(self.input(observation, action, plan_step), layers)

    def twin_functional(self, layers: Layers, observation, action, plan_step=None) -> torch.Tensor:
        """Stacked copies of this critic at once (``layers``: each weight ``[copies, out, in]``,
        as TorchRL's ``TD3Loss`` stacks its twins): ``[copies, B, 1]`` (:func:`twin_mlp`)."""
        return twin_mlp(self.input(observation, action, plan_step), layers)


class PlanStart(nn.Module):
    """Tags a policy output as the first step of a new plan (``i = 0``), for the DynE critic."""

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.zeros(*observation.shape[:-1], 1, dtype=torch.long, device=observation.device)


# Modules that only route tensors between TensorDict entries, or tag the plan start.
_PLUMBING = (TensorDictModule, TensorDictSequential, nn.ModuleList, PlanStart)


def functional_network(network: nn.Module) -> tuple[tuple[str, ...], Actor | Critic]:
    """The :class:`Actor` or :class:`Critic` that is all ``network`` computes (TensorDict
    plumbing and the plan-start tag may wrap it), and its key path in ``network``'s parameters.

    Anything else, with or without parameters (a pixel encoder, an observation normalizer), or
    a network without one, is refused (:class:`UnsupportedNetworkError`): its functional forward
    would not be the network's.
    """
    found = [(name, m) for name, m in network.named_modules() if isinstance(m, _MLPNetwork)]
    if len(found) != 1:
        raise UnsupportedNetworkError(
            f"{type(network).__name__} holds {len(found)} Actor/Critic networks of "
            "dyne_torchrl.modules.agents; a functional forward needs exactly one."
        )
    name, core = found[0]
    inside = {id(m) for m in core.modules()}
    for other, module in network.named_modules():
        if id(module) not in inside and not isinstance(module, _PLUMBING):
            raise UnsupportedNetworkError(
                f"The functional forward computes the {type(core).__name__} of "
                "dyne_torchrl.modules.agents alone, but the network also holds a "
                f"{type(module).__name__} ({other!r})."
            )
    core.layer_names()  # refuses an MLP with other layers
    return (tuple(name.split(".")) if name else ()), core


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
    max_action: float | torch.Tensor,
    obs_key="observation",
    action_key="action",
    hidden=(400, 300),
    encoder: nn.Module | None = None,
    center: torch.Tensor | None = None,
) -> TensorDictModule:
    """The actor as a TensorDictModule ``obs_key -> action_key``, in the box ``[center -
    max_action, center + max_action]`` (:class:`Actor`; no ``center``: centred on 0).

    With ``encoder`` (e.g. a :class:`PixelEncoder`), the actor sees ``encoder(obs)``, whose size
    ``obs_dim`` is, and trains it with the actor loss.
    """
    actor = _encoded(Actor(obs_dim, action_dim, max_action, hidden, center), encoder)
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
