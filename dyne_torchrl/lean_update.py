"""The TD3 / DynE-TD3 update on plain tensors, at the speed of its matrix products.

:class:`LeanTD3Update` does what ``TD3Loss.value_loss`` + ``TD3Loss.actor_loss`` + ``SoftUpdate``
do (TD3, and eq. 4-5 for DynE-TD3), on the very parameters, target parameters and optimizers of
a ``TD3Loss``: the loss module stays the owner of the weights (checkpoints, evaluation, other
TorchRL code see the same tensors), only the hot loop is written out by hand. What it saves,
per update, on a 2-core CPU (``benchmarks/bench_update.py``):

- no TensorDict is built, cloned, selected or expanded: the batch's tensors are read once;
- the twin critics are one network: their first layers are one matrix product (both read the
  same input) and the later ones one batched product (``baddbmm``) instead of a vmap;
- the actor step (eq. 5) runs the critic on detached weights, so the critic's weight gradients
  (half the critic's backward) are never computed;
- the soft target update is one ``_foreach_lerp_`` over all target tensors;
- nothing synchronizes with the host: the losses come back as 0-d tensors.

:class:`ReplaySampler` samples a TorchRL replay buffer's storage by index, copying only the
entries the update reads.

On CUDA, ``cudagraphs=True`` records the two update variants (critic only; critic, actor and
targets) as CUDA graphs once and replays them (SPEC §8: a GPU update of these sizes is
launch-bound). ``compile=True`` wraps the two loss computations in ``torch.compile``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
import torch.nn.functional as F
from tensordict import NestedKey, TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.data import TensorDictReplayBuffer
from torchrl.objectives import TD3Loss

from dyne_torchrl.modules.agents import Actor, Critic
from dyne_torchrl.objectives.dyne_td3 import (
    STEPS_TO_NEXT_OBS,
    PlanStart,
    actor_loss,
    critic_loss,
    plan_target,
    smoothed_target_action,
    target_noise,
)

# Modules that only route tensors between TensorDict entries (no maths of their own).
_PLUMBING = (TensorDictModule, TensorDictSequential, nn.ModuleList, PlanStart)

Layers = list[tuple[torch.Tensor, torch.Tensor]]


class UnsupportedNetworkError(TypeError):
    """The loss's networks compute something the lean update does not."""


def _find(network: nn.Module, kind: type) -> tuple[tuple[str, ...], nn.Module]:
    """The ``kind`` module inside ``network`` and its key path, if it is all the network computes.

    Only TensorDict plumbing may wrap it (and DynE-TD3's plan-start tag); anything else, with or
    without parameters (a pixel encoder, an observation normalizer), is refused.
    """
    found = next(
        ((name, m) for name, m in network.named_modules() if isinstance(m, kind)), (None, None)
    )
    inside = set() if found[1] is None else {id(m) for m in found[1].modules()}
    for name, module in network.named_modules():
        if id(module) not in inside and not isinstance(module, _PLUMBING):
            raise UnsupportedNetworkError(
                f"LeanTD3Update computes the {kind.__name__} of dyne_torchrl.modules.agents "
                f"alone, but the network also holds a {type(module).__name__} ({name!r}). Use "
                "agent.update=torchrl for such networks."
            )
    name, module = found
    if module is None:
        raise UnsupportedNetworkError(
            f"LeanTD3Update needs the {kind.__name__} of dyne_torchrl.modules.agents inside "
            f"{type(network).__name__}. Use agent.update=torchrl for other networks."
        )
    return (tuple(name.split(".")) if name else ()), module


def _layers(params: TensorDictBase, prefix: tuple[str, ...], network) -> Layers:
    """The (weight, bias) leaves of ``params`` for ``network``'s layers, which sits at ``prefix``
    in the module ``params`` mirrors; the network names its own layers (``layer_names``)."""
    try:
        names = network.layer_names()
    except TypeError as err:  # a layer the lean update does not compute
        raise UnsupportedNetworkError(f"{err} Use agent.update=torchrl for such networks.") from err
    return [tuple(params.get((*prefix, *name.split("."))) for name in pair) for pair in names]


def _mlp(x: torch.Tensor, layers: Layers) -> torch.Tensor:
    for index, (weight, bias) in enumerate(layers):
        x = F.linear(x, weight, bias)
        if index < len(layers) - 1:
            x = torch.relu(x)
    return x


def _twin_mlp(x: torch.Tensor, layers: Layers) -> torch.Tensor:
    """Both critics at once: ``x`` is ``[B, in]``, the weights are stacked ``[2, out, in]``;
    returns ``[2, B, 1]``.

    Activations are kept feature-major (``[2, features, B]``, i.e. ``h^T = W x^T``) so that the
    weight gradients come out of the batched products in the weights' own ``[out, in]`` layout;
    batch-major products would need a transposed copy of every weight gradient (12% slower).
    """
    weight, bias = layers[0]
    twins, width = weight.shape[0], weight.shape[1]
    # One product for both first layers: they read the same input.
    h = torch.addmm(bias.flatten().unsqueeze(1), weight.flatten(0, 1), x.t())
    h = torch.relu(h.view(twins, width, x.shape[0]))
    for index, (weight, bias) in enumerate(layers[1:], start=1):
        h = torch.baddbmm(bias.unsqueeze(-1), weight, h)
        if index < len(layers) - 1:
            h = torch.relu(h)
    return h.transpose(1, 2)


def require_cuda(device: torch.device) -> None:
    """CUDA graphs (``agent.cudagraphs``) exist on CUDA devices only."""
    if device.type != "cuda":
        raise ValueError(
            f"agent.cudagraphs=true needs the networks on a CUDA device, they are on {device}. "
            "Set agent.cudagraphs=false, or run with device=cuda on a GPU machine."
        )


class LeanTD3Update:
    """One TD3 / DynE-TD3 update on the parameters and optimizers of ``loss``.

    The same maths as TorchRL's path (``TD3Loss.value_loss``, ``TD3Loss.actor_loss`` every
    ``policy_delay`` updates, then ``SoftUpdate``), checked by ``tests/test_update_equivalence``:
    the critic loss (eq. 4) and the actor loss (eq. 5) are those of
    :mod:`dyne_torchrl.objectives.dyne_td3` (plain TD3's when the batch has no
    ``steps_to_next_obs`` and the critic no plan step); this class only runs the networks on the
    loss's tensors and steps the optimizers, then ``theta' <- theta' + tau (theta - theta')``.

    Build it once the loss is on its device: it holds the loss's tensors, and ``Module.to``
    replaces buffers (the target networks) with new ones.

    Args:
        loss: a ``TD3Loss`` (or ``DynETD3Loss``) over :class:`~dyne_torchrl.modules.agents.Actor`
            and :class:`~dyne_torchrl.modules.agents.Critic` networks.
        critic_optimizer, actor_optimizer: optimizers over ``loss``'s critic and actor
            parameters (``builders.make_optimizers``).
        tau: soft target update rate.
        policy_delay: actor and target updates every this many critic updates.
        gamma: discount.
        compile: wrap both loss computations in ``torch.compile``.
        cudagraphs: capture the update as CUDA graphs (CUDA only; optimizers built with
            ``capturable=True``).
    """

    def __init__(
        self,
        loss: TD3Loss,
        critic_optimizer: torch.optim.Optimizer,
        actor_optimizer: torch.optim.Optimizer,
        *,
        tau: float,
        policy_delay: int = 2,
        gamma: float | None = None,
        compile: bool = False,
        cudagraphs: bool = False,
    ) -> None:
        self.loss = loss
        self.critic_optimizer, self.actor_optimizer = critic_optimizer, actor_optimizer
        self.tau, self.policy_delay = float(tau), int(policy_delay)
        if gamma is None:
            gamma = float(loss.value_estimator.gamma)
        self.gamma = float(gamma)
        self.policy_noise, self.noise_clip = float(loss.policy_noise), float(loss.noise_clip)
        self.loss_function = loss.loss_function

        actor_prefix, actor = _find(loss.actor_network, Actor)
        critic_prefix, critic = _find(loss.qvalue_network, Critic)
        self.actor = _layers(loss.actor_network_params, actor_prefix, actor)
        self.actor_target = _layers(loss.target_actor_network_params, actor_prefix, actor)
        self.actor_scale = loss.actor_network_params.get((*actor_prefix, "max_action"))
        self.critic = _layers(loss.qvalue_network_params, critic_prefix, critic)
        self.critic_target = _layers(loss.target_qvalue_network_params, critic_prefix, critic)
        self.repeat, self.plan_step = critic.repeat, critic.plan_step
        critic_in = loss.qvalue_network.in_keys
        if loss.actor_network.in_keys[0] != critic_in[0]:
            raise UnsupportedNetworkError(
                f"The actor reads {loss.actor_network.in_keys[0]!r} and the critic "
                f"{critic_in[0]!r}; LeanTD3Update needs one observation. Use agent.update=torchrl."
            )
        self.keys = {
            "observation": critic_in[0],
            "action": loss.tensor_keys.action,
            "reward": ("next", loss.tensor_keys.reward),
            "next_observation": ("next", critic_in[0]),
            "terminated": ("next", loss.tensor_keys.terminated),
        }
        if self.plan_step:
            self.keys["plan_step"] = critic_in[2]
        self._sources = [t for layers in (self.actor, self.critic) for pair in layers for t in pair]
        self._targets = [
            t for layers in (self.actor_target, self.critic_target) for pair in layers for t in pair
        ]

        self._critic_loss, self._actor_loss = self.critic_loss, self.actor_loss
        if compile:
            self._critic_loss = torch.compile(self.critic_loss, dynamic=False)
            self._actor_loss = torch.compile(self.actor_loss, dynamic=False)
        self.cudagraphs = cudagraphs
        if cudagraphs:
            require_cuda(self.critic[0][0].device)
            self._graphs: dict[bool, tuple[torch.cuda.CUDAGraph, dict]] = {}
            self._static: dict[str, torch.Tensor] | None = None

    # -- the maths -------------------------------------------------------------------------
    def critic_input(self, observation, action, plan_step=None) -> torch.Tensor:
        """``[s, (a, i) repeated]``: the reference's critic input (see ``agents.Critic``)."""
        part = [action, plan_step.to(action.dtype)] if self.plan_step else [action]
        return torch.cat([observation, *(part * self.repeat)], dim=-1)  # one copy, no repeat

    def policy(self, layers: Layers, observation: torch.Tensor) -> torch.Tensor:
        return self.actor_scale * torch.tanh(_mlp(observation, layers))

    def critic_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Eq. 4 (``objectives.dyne_td3``): the twin critics regressed on the plan target."""
        action = batch["action"]
        # Drawn before the target policy runs, as TD3Loss does (same random stream).
        noise = target_noise(action, self.policy_noise, self.noise_clip)
        plan_start = None
        if self.plan_step:  # eq. 4 bootstraps with a fresh plan: i = 0
            plan_start = torch.zeros_like(batch["plan_step"])
        with torch.no_grad():
            next_obs = batch["next_observation"]
            next_action = smoothed_target_action(
                self.policy(self.actor_target, next_obs),
                noise,
                self.loss.min_action,
                self.loss.max_action,
            )
            next_q = _twin_mlp(
                self.critic_input(next_obs, next_action, plan_start), self.critic_target
            ).amin(0)
            target = plan_target(
                batch["reward"], next_q, batch["terminated"], self.gamma, batch.get("steps")
            )
        q = _twin_mlp(
            self.critic_input(batch["observation"], action, batch.get("plan_step")), self.critic
        )
        return critic_loss(q, target, self.loss_function)

    def actor_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Eq. 5 (``objectives.dyne_td3``) on the first critic, with detached weights."""
        observation = batch["observation"]
        plan_start = None
        if self.plan_step:  # eq. 5 scores the first step of a plan
            plan_start = torch.zeros_like(batch["plan_step"])
        action = self.policy(self.actor, observation)
        # Q_1 on detached weights: the actor step needs no critic weight gradient.
        first_critic = [(weight[0].detach(), bias[0].detach()) for weight, bias in self.critic]
        return actor_loss(_mlp(self.critic_input(observation, action, plan_start), first_critic))

    def tensors(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """The entries of a TensorDict batch the update reads, by their role."""
        out = {role: batch.get(key) for role, key in self.keys.items()}
        steps = batch.get(STEPS_TO_NEXT_OBS, None)
        if steps is not None:
            out["steps"] = steps
        return out

    # -- one update ------------------------------------------------------------------------
    def step(self, batch: dict[str, torch.Tensor], actor: bool) -> dict[str, torch.Tensor]:
        """The update on a dict of tensors (``tensors(batch)``); eager, no host sync."""
        critic_loss = self._critic_loss(batch)
        self.critic_optimizer.zero_grad(set_to_none=True)
        critic_loss.backward()
        self.critic_optimizer.step()
        out = {"critic_loss": critic_loss.detach()}
        if actor:
            actor_loss = self._actor_loss(batch)
            self.actor_optimizer.zero_grad(set_to_none=True)
            actor_loss.backward()
            self.actor_optimizer.step()
            with torch.no_grad():
                torch._foreach_lerp_(self._targets, self._sources, self.tau)
            out["actor_loss"] = actor_loss.detach()
        return out

    def __call__(
        self, batch: TensorDictBase | dict[str, torch.Tensor], index: int
    ) -> dict[str, torch.Tensor]:
        tensors = self.tensors(batch) if isinstance(batch, TensorDictBase) else batch
        actor = index % self.policy_delay == 0
        if not self.cudagraphs:
            return self.step(tensors, actor)
        return self._replay(tensors, actor)

    # -- CUDA graphs -----------------------------------------------------------------------
    def _state(self) -> list[torch.Tensor]:
        """Every tensor an update writes: parameters, targets and optimizer moments."""
        tensors = self._sources + self._targets
        for optimizer in (self.critic_optimizer, self.actor_optimizer):
            for state in optimizer.state.values():
                tensors += [v for v in state.values() if isinstance(v, torch.Tensor)]
        return tensors

    def _replay(self, tensors: dict[str, torch.Tensor], actor: bool) -> dict[str, torch.Tensor]:
        # The returned losses are the graph's static outputs: the next replay overwrites them.
        if self._static is None:
            device = self.critic[0][0].device  # static inputs live beside the weights
            self._static = {key: value.to(device).clone() for key, value in tensors.items()}
        for key, value in tensors.items():
            self._static[key].copy_(value, non_blocking=True)
        if actor not in self._graphs:
            self._graphs[actor] = self._capture(actor)
        graph, out = self._graphs[actor]
        graph.replay()
        return out

    def _capture(self, actor: bool):
        """Record one update variant. Warm-up updates run on a side stream first (CUDA graphs
        need the optimizer state allocated); the state they changed is then put back, so the
        recorded graph starts from the parameters the run had."""
        saved = [t.clone() for t in self._state()]
        stream = torch.cuda.Stream()
        stream.wait_stream(torch.cuda.current_stream())
        with torch.cuda.stream(stream):
            for _ in range(3):
                self.step(self._static, actor)
        torch.cuda.current_stream().wait_stream(stream)
        graph = torch.cuda.CUDAGraph()
        self.critic_optimizer.zero_grad(set_to_none=True)
        self.actor_optimizer.zero_grad(set_to_none=True)
        with torch.cuda.graph(graph):
            out = self.step(self._static, actor)
        with torch.no_grad():
            state = self._state()
            for tensor, before in zip(state, saved, strict=False):
                tensor.copy_(before)
            # Optimizer state the warm-up created (moments, step counts): a fresh Adam's zeros.
            for tensor in state[len(saved) :]:
                tensor.zero_()
        return graph, out


class ReplaySampler:
    """Uniform samples of a TorchRL replay buffer, as a dict of the tensors an update reads.

    The same distribution as the buffer's ``RandomSampler`` (``randint`` over the filled
    length), indexing the storage's tensors directly instead of building a TensorDict of every
    stored entry: about 25 us instead of 115 us per batch of 100 here.
    """

    def __init__(
        self, buffer: TensorDictReplayBuffer, roles: dict[str, NestedKey], batch_size: int
    ):
        self.buffer, self.roles, self.batch_size = buffer, dict(roles), int(batch_size)
        self._source = None
        self._leaves: dict[str, torch.Tensor] = {}

    def __call__(self) -> dict[str, torch.Tensor]:
        storage = self.buffer.storage
        # TorchRL has no public handle on the storage's TensorDict: `storage.get(slice(None))`
        # builds a new view each call, which costs what this sampler saves. `_storage` is
        # allocated once by LazyTensorStorage and then written in place.
        data = storage._storage
        if data is not self._source:  # first call, or storage reloaded (resume)
            self._leaves = {role: data.get(key) for role, key in self.roles.items()}
            self._source = data
        filled = len(storage)
        index = torch.randint(0, filled, (self.batch_size,), device=data.device)
        return {role: tensor.index_select(0, index) for role, tensor in self._leaves.items()}


def sampler_roles(update: LeanTD3Update, stored_keys: Sequence[NestedKey]) -> dict:
    """The roles ``update`` reads, with ``steps`` when the buffer stores ``steps_to_next_obs``."""
    roles = dict(update.keys)
    if STEPS_TO_NEXT_OBS in stored_keys:
        roles["steps"] = STEPS_TO_NEXT_OBS
    return roles


__all__ = [
    "LeanTD3Update",
    "ReplaySampler",
    "UnsupportedNetworkError",
    "require_cuda",
    "sampler_roles",
]
