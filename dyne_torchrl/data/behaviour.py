"""The random behaviours that generate DynE's windows (``embedding.behaviour``, SPEC §2).

``uniform`` (the reference's): every raw action uniform in the action box, drawn by the data
envs' own action spec (:mod:`dyne_torchrl.data.windows`). ``ou`` (issue 28): temporally correlated
actions, an Ornstein-Uhlenbeck process per env and action dimension clipped to the box, to move
the body farther from rest than white noise does.
"""

from __future__ import annotations

import math

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModuleBase

#: ``embedding.behaviour``: the random behaviours that can generate the windows.
BEHAVIOURS = ("uniform", "ou")

# embedding.behaviour=ou's defaults. theta = 0.25 = 1 / k: an action keeps its sign for about a
# window (lag-1 autocorrelation 0.75), so that a window holds a sustained torque instead of white
# noise; sigma = 1 gives a stationary std of 1.51 (ou_stationary_std), so that about half the
# actions sit at the box's bounds: bang-bang pushes that drive the body hard, not nudge it.
# Measured on HalfCheetah-v5 (24 episodes of 1000 steps, against uniform actions): the torso's
# pitch spans 4.1 rad (uniform: 2.5) and the cheetah lies on its back 89% of the time (23%), at a
# forward speed like uniform's (mean |vx| 0.47 m/s, 0.57): far from rest in pose, not in speed.
OU_THETA = 0.25
OU_SIGMA = 1.0


def ou_step(x: torch.Tensor, noise: torch.Tensor, theta: float, sigma: float) -> torch.Tensor:
    """One step of the Ornstein-Uhlenbeck process, discretized with dt = 1 (one env step):
    ``x_{t+1} = x_t - theta x_t + sigma eps_t``, ``eps_t = noise ~ N(0, 1)``.

    Its lag-1 autocorrelation is ``1 - theta`` and its stationary std
    :func:`ou_stationary_std`.
    """
    return x - theta * x + sigma * noise


def ou_stationary_std(theta: float, sigma: float) -> float:
    """The stationary std of :func:`ou_step`'s process: ``sigma / sqrt(2 theta - theta^2)``
    (from ``Var = (1 - theta)^2 Var + sigma^2``)."""
    return sigma / math.sqrt(2 * theta - theta**2)


class OrnsteinUhlenbeckBehaviour(TensorDictModuleBase):
    """``embedding.behaviour=ou``: ``a_t = clip(x_t, low, high)`` with ``x`` an Ornstein-Uhlenbeck
    process (:func:`ou_step`) per env and action dimension.

    ``x`` restarts at each episode start (``step_count == 0``) from a draw of the stationary
    distribution ``N(0, ou_stationary_std^2)``, not from 0, so that every step of an episode has
    the same marginal: no first steps near rest over-represented in the windows. The clip acts on
    the action only; ``x`` itself is never clipped, so the process keeps its closed form.
    Every draw comes from a generator seeded with ``seed``.

    Args:
        low, high: the action box, of the batched env's action shape ``(num_envs, A)``.
        theta: mean reversion per step, in (0, 1]; 1 is white Gaussian noise.
        sigma: the innovation's std, > 0.
        seed: seeds the draws.
    """

    def __init__(
        self, low: torch.Tensor, high: torch.Tensor, theta: float, sigma: float, seed: int
    ) -> None:
        super().__init__()
        if not 0 < theta <= 1:
            raise ValueError(f"ou_theta must be in (0, 1] (1: white noise), got {theta}.")
        if not sigma > 0:
            raise ValueError(f"ou_sigma must be > 0, got {sigma}.")
        self.low, self.high, self.theta, self.sigma = low, high, theta, sigma
        self.stationary_std = ou_stationary_std(theta, sigma)
        self.generator = torch.Generator().manual_seed(seed)
        self.x = torch.zeros(low.shape)
        self.in_keys, self.out_keys = ["step_count"], ["action"]

    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        start = tensordict.get("step_count") == 0  # (num_envs, 1): a new episode
        restart = torch.randn(self.x.shape, generator=self.generator) * self.stationary_std
        noise = torch.randn(self.x.shape, generator=self.generator)
        self.x = torch.where(start, restart, ou_step(self.x, noise, self.theta, self.sigma))
        return tensordict.set("action", self.x.clamp(self.low, self.high))
