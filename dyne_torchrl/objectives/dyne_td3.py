"""DynE-TD3 (eq. 4-5): TD3 in the latent action space of a DynE decoder.

The critic is ``Q(s, w, i)``: state, the plan's whitened latent ``w`` and the plan step ``i`` of the
stored raw step. Its target (eq. 4) for a raw step ``t`` taken at plan step ``i`` is

    y = sum_{j=0}^{k-i-1} gamma^j r_{t+j} + gamma^{k-i} (1 - d) min_{1,2} Q'(s_{t+k-i}, w', 0),
    w' = clamp(pi'(s_{t+k-i}) + clip(N(0, sigma_p), -c, c), -max_e, max_e).

It is computed in two named places:
- :class:`PlanReturns` (data side) turns each raw step into its plan remainder: the discounted
  sum over the rest of its plan, the observation where the next plan starts, the number of steps
  ``k - i`` as ``steps_to_next_obs``, and the end flags there. An episode end inside the window
  cuts it short: later rewards are masked, a termination stops bootstrapping, a time-limit
  truncation bootstraps (it is not terminal) from the state reached, with a fresh plan.
- :class:`DynETD3Loss` is TorchRL's ``TD3Loss`` on those entries: its TD(0) estimator raises gamma
  to ``steps_to_next_obs``, and the target policy's output is tagged with plan step 0, so both the
  bootstrap ``Q'(s', w', 0)`` of eq. 4 and the actor loss ``-Q_1(s, pi(s), 0)`` of eq. 5 hold.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.objectives import TD3Loss, ValueEstimators

STEPS_TO_NEXT_OBS = "steps_to_next_obs"


class PlanReturns:
    """Data-side half of eq. 4: each raw step becomes its plan remainder.

    Call it on collector batches (time last: ``[T]`` or ``[N, T]``) in order; it returns the flat
    steps whose plan has closed, with ``("next", reward)`` the discounted plan return,
    ``"next"`` entries taken where the next plan starts, ``steps_to_next_obs`` and the raw reward
    kept as ``("next", "step_reward")``. Steps of a plan still running wait for the next batch
    (they are not checkpointed: a resumed run starts a new episode, and with the default
    100-step batches and k = 4 no plan is open at a checkpoint).
    """

    def __init__(self, k: int, gamma: float, plan_step_key="plan_step", reward_key="reward"):
        self.k, self.gamma = k, gamma
        self.plan_step_key, self.reward_key = plan_step_key, reward_key
        self._pending: list[TensorDictBase | None] = []

    def __call__(self, batch: TensorDictBase) -> TensorDictBase | None:
        rows = batch.reshape(-1, batch.shape[-1]) if batch.ndim else batch.reshape(1, 1)
        if len(self._pending) != rows.shape[0]:
            self._pending = [None] * rows.shape[0]
        closed = []
        for n in range(rows.shape[0]):
            row = rows[n]
            if self._pending[n] is not None:
                row = torch.cat([self._pending[n], row], 0)
            done_part, self._pending[n] = self._split(row)
            if done_part is not None:
                closed.append(done_part)
        if not closed:
            return None
        return torch.cat(closed, 0) if len(closed) > 1 else closed[0]

    def _split(self, row: TensorDictBase):
        plan_step = row.get(self.plan_step_key).reshape(-1)
        end = (plan_step == self.k - 1) | row.get(("next", "done")).reshape(-1)
        end[:-1] |= plan_step[1:] == 0  # a new plan started, e.g. after a replan
        if not end.any():
            return None, row
        last = int(torch.nonzero(end).max())
        closed, rest = row[: last + 1], row[last + 1 :]
        return self.remainder(closed, end[: last + 1]), (rest if rest.numel() else None)

    def remainder(self, steps: TensorDictBase, plan_end: torch.Tensor) -> TensorDictBase:
        """Plan remainders of consecutive steps of one env whose last step ends a plan."""
        count = steps.shape[0]
        segment = torch.cumsum(plan_end.long(), 0) - plan_end.long()  # plan index of each step
        reward = steps.get(("next", self.reward_key))
        time = torch.arange(count, device=reward.device)
        plan_return = torch.zeros_like(reward)
        length = torch.zeros(count, dtype=torch.long, device=reward.device)
        for j in range(self.k):  # sum_{j=0}^{k-i-1} gamma^j r_{t+j}, masked past the plan's end
            later = (time + j).clamp(max=count - 1)
            same_plan = (time + j < count) & (segment[later] == segment)
            plan_return += torch.where(same_plan[:, None], self.gamma**j * reward[later], 0.0)
            length += same_plan
        out = steps.clone(False)
        out.set("next", steps.get("next")[time + length - 1])  # where the next plan starts
        out.set(("next", self.reward_key), plan_return)
        out.set(("next", "step_reward"), reward)
        out.set(STEPS_TO_NEXT_OBS, length[:, None])
        return out


class _PlanStart(nn.Module):
    """Tags a policy output as the first step of a new plan (``i = 0``)."""

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.zeros(*observation.shape[:-1], 1, dtype=torch.long, device=observation.device)


class DynETD3Loss(TD3Loss):
    """TorchRL's ``TD3Loss`` for DynE-TD3 (eq. 4-5) on :class:`PlanReturns` entries.

    Args:
        actor_network: ``observation -> latent_key``, bounded by ``max_latent``.
        qvalue_network: ``(observation, latent_key, plan_step_key) -> state_action_value``.
        max_latent: ``max_e``, the bound of the whitened latent box.
        k: plan length; the target policy noise is ``policy_noise * max_e / k`` (SPEC §5).
        gamma: discount; ``steps_to_next_obs`` powers it per sample.
        noise_clip: ``c``, in latent units (the reference keeps TD3's 0.5).
        loss_function: ``"l2"`` (the reference's MSE) by default.
    """

    def __init__(
        self,
        actor_network: TensorDictModule,
        qvalue_network: TensorDictModule,
        *,
        max_latent: float,
        k: int,
        gamma: float = 0.99,
        policy_noise: float = 0.2,
        noise_clip: float = 0.5,
        loss_function: str = "l2",
        latent_key="latent_action",
        plan_step_key="plan_step",
        **kwargs,
    ):
        plan_start = TensorDictModule(
            _PlanStart(), in_keys=actor_network.in_keys[:1], out_keys=[plan_step_key]
        )
        super().__init__(
            TensorDictSequential(actor_network, plan_start),
            qvalue_network,
            bounds=(-float(max_latent), float(max_latent)),
            policy_noise=policy_noise * float(max_latent) / k,
            noise_clip=noise_clip,
            loss_function=loss_function,
            **kwargs,
        )
        self.set_keys(action=latent_key)
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.k = k


__all__ = ["STEPS_TO_NEXT_OBS", "DynETD3Loss", "PlanReturns"]
