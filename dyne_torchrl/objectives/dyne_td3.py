"""DynE-TD3 (eq. 4-5): TD3 in the latent action space of a DynE decoder.

The critic is ``Q(s, w, i)``: state, the plan's whitened latent ``w`` and the plan step ``i`` of the
stored raw step. Its target (eq. 4) for a raw step ``t`` taken at plan step ``i`` is

    y = sum_{j=0}^{k-i-1} gamma^j r_{t+j} + gamma^{k-i} (1 - d) min_{1,2} Q'(s_{t+k-i}, w', 0),
    w' = clamp(pi'(s_{t+k-i}) + clip(N(0, sigma_p), -c, c), -max_e, max_e).

It is computed in two named places:
- :class:`~dyne_torchrl.data.plan_returns.PlanReturns` (data side, the analogue of TorchRL's
  ``MultiStep``) turns each raw step into its plan remainder: the discounted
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
from tensordict.nn import TensorDictModule, TensorDictSequential
from torch import nn
from torchrl.objectives import TD3Loss, ValueEstimators

from dyne_torchrl.data.plan_returns import STEPS_TO_NEXT_OBS


class PlanStart(nn.Module):
    """Tags a policy output as the first step of a new plan (``i = 0``)."""

    def forward(self, observation: torch.Tensor) -> torch.Tensor:
        return torch.zeros(*observation.shape[:-1], 1, dtype=torch.long, device=observation.device)


class DynETD3Loss(TD3Loss):
    """TorchRL's ``TD3Loss`` for DynE-TD3 (eq. 4-5) on ``PlanReturns`` entries.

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
            PlanStart(), in_keys=actor_network.in_keys[:1], out_keys=[plan_step_key]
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


__all__ = ["STEPS_TO_NEXT_OBS", "DynETD3Loss", "PlanStart"]
