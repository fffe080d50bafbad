"""The data side of DynE-TD3's target (eq. 4): raw steps become plan remainders.

The analogue of TorchRL's ``MultiStep`` for k-step open-loop plans: a stored raw step taken at plan
step ``i`` gets the discounted reward over the rest of its plan, the observation where the next
plan starts and ``steps_to_next_obs = k - i``, so that TorchRL's TD(0) estimator (gamma raised to
``steps_to_next_obs``) computes eq. 4 (see :mod:`dyne_torchrl.objectives.dyne_td3`).
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase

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
