"""DynE-TD3 (eq. 4-5): TD3 in the latent action space of a DynE decoder.

The critic is ``Q(s, w, i)``: state, the plan's whitened latent ``w`` and the plan step ``i`` of the
stored raw step. Its target (eq. 4) for a raw step ``t`` taken at plan step ``i`` is

    y = sum_{j=0}^{k-i-1} gamma^j r_{t+j} + gamma^{k-i} (1 - d) min_{1,2} Q'(s_{t+k-i}, w', 0),
    w' = clamp(pi'(s_{t+k-i}) + clip(N(0, sigma_p), -c, c), -max_e, max_e).

(With ``agent.latent_box=quantile`` the clamp is to the per-dimension box ``[lo_j, hi_j]`` and
``sigma_p`` scales with its half-width ``h_j`` instead of ``max_e``:
:mod:`dyne_torchrl.modules.latent_box`.)

The update the scripts run by default (``dyne_torchrl.lean_update.LeanTD3Update``) computes it
with the functions of this module, on plain tensors:

- :func:`target_noise` and :func:`smoothed_target_action`: ``w'``, target policy smoothing;
- :func:`plan_target`: ``y`` from the plan remainder's reward sum, ``gamma^{k-i}`` and ``d``;
- :func:`critic_loss`: the twin critics' regression on ``y``;
- :func:`actor_loss` (eq. 5): ``-E[Q_1(s, pi(s), 0)]``.

With ``steps`` absent (``gamma^1``) and no plan step they are plain TD3's. TorchRL's own path,
the reference the fast one is held to (``tests/test_update_equivalence.py``), is in two places:
- :class:`~dyne_torchrl.data.plan_returns.PlanReturns` (data side, the analogue of TorchRL's
  ``MultiStep``) turns each raw step into its plan remainder: the discounted
  sum over the rest of its plan, the observation where the next plan starts, the number of steps
  ``k - i`` as ``steps_to_next_obs``, and the end flags there. An episode end inside the window
  cuts it short: later rewards are masked, a termination stops bootstrapping, a time-limit
  truncation bootstraps (it is not terminal) from the state reached, with a fresh plan.
- :class:`DynETD3Loss` is TorchRL's ``TD3Loss`` on those entries: its TD(0) estimator raises gamma
  to ``steps_to_next_obs``, and the target policy's output is tagged with plan step 0
  (:class:`~dyne_torchrl.modules.agents.PlanStart`), so both the
  bootstrap ``Q'(s', w', 0)`` of eq. 4 and the actor loss ``-Q_1(s, pi(s), 0)`` of eq. 5 hold.
"""

from __future__ import annotations

import torch
from tensordict.nn import TensorDictModule, TensorDictSequential
from torchrl.objectives import TD3Loss, ValueEstimators
from torchrl.objectives.utils import distance_loss

from dyne_torchrl.data.plan_returns import STEPS_TO_NEXT_OBS
from dyne_torchrl.modules.agents import PlanStart
from dyne_torchrl.modules.latent_box import LatentBox


def target_noise(action: torch.Tensor, std: float | torch.Tensor, clip: float) -> torch.Tensor:
    """``clip(N(0, std), -clip, clip)`` of ``action``'s shape (a latent ``w`` for DynE-TD3; ``std``
    a float or one per dimension): eq. 4's target smoothing noise."""
    return (torch.randn_like(action) * std).clamp(-clip, clip)


def smoothed_target_action(
    target_action: torch.Tensor,
    noise: torch.Tensor,
    low: float | torch.Tensor,
    high: float | torch.Tensor,
) -> torch.Tensor:
    """``w' = clamp(pi'(s') + noise, low, high)`` (eq. 4; the latent box for DynE-TD3)."""
    return (target_action + noise).clamp(low, high)


def plan_target(
    reward: torch.Tensor,
    next_q: torch.Tensor,
    terminated: torch.Tensor,
    gamma: float,
    steps: torch.Tensor | None = None,
) -> torch.Tensor:
    """Eq. 4's target ``y = R + gamma^(k-i) (1 - d) min_j Q'_j(s', w', 0)``.

    ``reward`` is the plan remainder's discounted sum ``R`` (``PlanReturns``), ``steps`` its
    length ``k - i`` (``steps_to_next_obs``; ``None``: one step, TD3's target), ``terminated``
    the boolean ``d`` at the step reached and ``next_q`` the twin minimum there.
    """
    discount = gamma**steps if steps is not None else gamma
    return reward + discount * (~terminated) * next_q


def critic_loss(q: torch.Tensor, target: torch.Tensor, loss_function: str = "l2") -> torch.Tensor:
    """``sum_j E[dist(Q_j(s, w, i), y)]`` over the twins stacked on ``q``'s first dim."""
    return distance_loss(q, target.expand_as(q), loss_function).mean(tuple(range(1, q.dim()))).sum()


def actor_loss(first_critic_q: torch.Tensor) -> torch.Tensor:
    """Eq. 5: ``-E[Q_1(s, pi(s), 0)]``, the first critic at the policy's latent, plan step 0."""
    return -first_critic_q.mean()


class DynETD3Loss(TD3Loss):
    """TorchRL's ``TD3Loss`` for DynE-TD3 (eq. 4-5) on ``PlanReturns`` entries.

    Args:
        actor_network: ``observation -> latent_key``, bounded by ``max_latent``.
        qvalue_network: ``(observation, latent_key, plan_step_key) -> state_action_value``.
        max_latent: ``max_e``, the bound of the whitened latent box ``[-max_e, max_e]^d``, or a
            :class:`~dyne_torchrl.modules.latent_box.LatentBox` (per dimension, half-width
            ``h_j``).
        k: plan length; the target policy noise is ``policy_noise * max_e / k`` (SPEC §5), or
            ``policy_noise * h_j / k`` per dimension.
        gamma: discount; ``steps_to_next_obs`` powers it per sample.
        noise_clip: ``c``, in latent units (the reference keeps TD3's 0.5).
        loss_function: ``"l2"`` (the reference's MSE) by default.
    """

    def __init__(
        self,
        actor_network: TensorDictModule,
        qvalue_network: TensorDictModule,
        *,
        max_latent: float | LatentBox,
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
        box = LatentBox.of(max_latent)
        super().__init__(
            TensorDictSequential(actor_network, plan_start),
            qvalue_network,
            bounds=(box.low, box.high),
            policy_noise=policy_noise * box.half_width / k,
            noise_clip=noise_clip,
            loss_function=loss_function,
            **kwargs,
        )
        if isinstance(self.policy_noise, torch.Tensor):
            # One std per dimension: a buffer, so that it follows the loss to its device.
            noise = self.policy_noise
            del self.policy_noise
            self.register_buffer("policy_noise", noise.detach().clone())
        self.set_keys(action=latent_key)
        self.make_value_estimator(ValueEstimators.TD0, gamma=gamma)
        self.k = k


__all__ = [
    "STEPS_TO_NEXT_OBS",
    "DynETD3Loss",
    "actor_loss",
    "critic_loss",
    "plan_target",
    "smoothed_target_action",
    "target_noise",
]
