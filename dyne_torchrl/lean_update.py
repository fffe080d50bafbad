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

It runs the networks through their own functional forwards
(:meth:`~dyne_torchrl.modules.agents.Actor.functional`,
:meth:`~dyne_torchrl.modules.agents.Critic.twin_functional`) on the loss's tensors, and samples
with :class:`~dyne_torchrl.data.replay.ReplaySampler` (:meth:`LeanTD3Update.replay_roles`).

On CUDA, ``cudagraphs=True`` records the two update variants (critic only; critic, actor and
targets) as CUDA graphs once and replays them (SPEC §8: a GPU update of these sizes is
launch-bound). ``compile=True`` wraps the two loss computations in ``torch.compile``.
"""

from __future__ import annotations

from collections.abc import Sequence

import torch
from tensordict import NestedKey, TensorDictBase
from torchrl.objectives import TD3Loss

from dyne_torchrl.modules.agents import UnsupportedNetworkError, functional_network
from dyne_torchrl.objectives.dyne_td3 import (
    STEPS_TO_NEXT_OBS,
    actor_loss,
    critic_loss,
    plan_target,
    smoothed_target_action,
    target_noise,
)


def _network(network, params: TensorDictBase, *copies: TensorDictBase):
    """``network``'s Actor or Critic, and its layers in ``params`` and each of ``copies``."""
    try:
        prefix, core = functional_network(network)
    except UnsupportedNetworkError as err:
        raise UnsupportedNetworkError(
            f"LeanTD3Update: {err} Use agent.update=torchrl for such networks."
        ) from err
    return core, *(core.layers(p.get(prefix) if prefix else p) for p in (params, *copies))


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
            parameters (:func:`~dyne_torchrl.agents.td3.make_optimizers`).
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
        noise = loss.policy_noise  # a float, or DynETD3Loss's buffer of one std per dimension
        self.policy_noise = noise if isinstance(noise, torch.Tensor) else float(noise)
        self.noise_clip = float(loss.noise_clip)
        self.loss_function = loss.loss_function

        self.actor_module, self.actor, self.actor_target = _network(
            loss.actor_network, loss.actor_network_params, loss.target_actor_network_params
        )
        self.critic_module, self.critic, self.critic_target = _network(
            loss.qvalue_network, loss.qvalue_network_params, loss.target_qvalue_network_params
        )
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
        if self.critic_module.plan_step:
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
    def _plan_start(self, batch: dict[str, torch.Tensor]) -> torch.Tensor | None:
        """``i = 0`` for every row (DynE-TD3's bootstrap and actor loss); None for TD3."""
        return torch.zeros_like(batch["plan_step"]) if self.critic_module.plan_step else None

    def critic_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Eq. 4 (``objectives.dyne_td3``): the twin critics regressed on the plan target."""
        action = batch["action"]
        # Drawn before the target policy runs, as TD3Loss does (same random stream).
        noise = target_noise(action, self.policy_noise, self.noise_clip)
        plan_start = self._plan_start(batch)  # eq. 4 bootstraps with a fresh plan
        critic = self.critic_module.twin_functional
        with torch.no_grad():
            next_obs = batch["next_observation"]
            next_action = smoothed_target_action(
                self.actor_module.functional(self.actor_target, next_obs),
                noise,
                self.loss.min_action,
                self.loss.max_action,
            )
            next_q = critic(self.critic_target, next_obs, next_action, plan_start).amin(0)
            target = plan_target(
                batch["reward"], next_q, batch["terminated"], self.gamma, batch.get("steps")
            )
        q = critic(self.critic, batch["observation"], action, batch.get("plan_step"))
        return critic_loss(q, target, self.loss_function)

    def actor_loss(self, batch: dict[str, torch.Tensor]) -> torch.Tensor:
        """Eq. 5 (``objectives.dyne_td3``) on the first critic, with detached weights."""
        observation = batch["observation"]
        plan_start = self._plan_start(batch)  # eq. 5 scores the first step of a plan
        action = self.actor_module.functional(self.actor, observation)
        # Q_1 on detached weights: the actor step needs no critic weight gradient.
        first_critic = [(weight[0].detach(), bias[0].detach()) for weight, bias in self.critic]
        q = self.critic_module.functional(first_critic, observation, action, plan_start)
        return actor_loss(q)

    def tensors(self, batch: TensorDictBase) -> dict[str, torch.Tensor]:
        """The entries of a TensorDict batch the update reads, by their role."""
        out = {role: batch.get(key) for role, key in self.keys.items()}
        steps = batch.get(STEPS_TO_NEXT_OBS, None)
        if steps is not None:
            out["steps"] = steps
        return out

    def replay_roles(self, stored_keys: Sequence[NestedKey]) -> dict[str, NestedKey]:
        """The entries :meth:`tensors` reads, for a :class:`~dyne_torchrl.data.replay.ReplaySampler`
        of a buffer that stores ``stored_keys`` (``steps`` where it holds ``steps_to_next_obs``)."""
        roles = dict(self.keys)
        if STEPS_TO_NEXT_OBS in stored_keys:
            roles["steps"] = STEPS_TO_NEXT_OBS
        return roles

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


__all__ = ["LeanTD3Update", "UnsupportedNetworkError", "require_cuda"]
