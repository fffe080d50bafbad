"""Open-loop execution of decoded action plans (DynE-TD3 acting, SPEC §5).

Every k raw steps (and at every episode start) the actor picks a whitened latent ``w`` in the
latent box (``[-max_e, max_e]^d``, or the data's per-dimension quantiles:
:mod:`~dyne_torchrl.modules.latent_box`), exploration noise is added to it, and the frozen
decoder turns it into k raw actions that are executed one per step without querying the actor
again. The plan lives in the rollout tensordict as carried state (like a recurrent policy's
hidden state), reset to "no plan" by a ``TensorDictPrimer`` when an episode starts, so
collectors, batched envs and partial resets need nothing special. Each step records the plan's
``w`` and its plan step ``i``.
"""

from __future__ import annotations

import torch
from tensordict import TensorDictBase
from tensordict.nn import TensorDictModule, TensorDictModuleBase
from torchrl.data import Bounded, Unbounded
from torchrl.envs import TensorDictPrimer
from torchrl.envs.utils import ExplorationType, exploration_type

from dyne_torchrl.modules.latent_box import LatentBox

PLAN_CLOCK = "plan_clock"  # steps of the current plan already executed (0: start a new plan)
PLAN_LATENT = "plan_latent"
PLAN_ACTIONS = "plan_actions"
CARRIED_KEYS = (PLAN_CLOCK, PLAN_LATENT, PLAN_ACTIONS)


def plan_primer(k: int, latent_dim: int, action_dim: int) -> TensorDictPrimer:
    """The env transform that creates (and resets to zero: no plan) the carried plan state."""
    return TensorDictPrimer(
        {
            PLAN_CLOCK: Bounded(0, k - 1, shape=(1,), dtype=torch.int64),
            PLAN_LATENT: Unbounded((latent_dim,)),
            PLAN_ACTIONS: Unbounded((k, action_dim)),
        },
        default_value=0,
        expand_specs=True,  # the same primer serves single and batched envs
    )


class PlanExecutor(TensorDictModuleBase):
    """A DynE-TD3 behaviour policy: actor -> noisy latent -> decoder -> one raw action a step.

    Writes ``action`` (the raw action, clipped to ``[-action_bound, action_bound]``),
    ``latent_action`` (the plan's ``w``) and ``plan_step`` (``i`` of this action in its plan), and
    advances the carried plan state. Gaussian noise of std ``noise_std`` (a float, or one per
    latent dimension) is added to ``w`` (then clamped to the latent box ``max_latent``: ``max_e``
    for ``[-max_e, max_e]^d``, or a :class:`~dyne_torchrl.modules.latent_box.LatentBox`) only
    under ``ExplorationType.RANDOM`` (collectors' default); under ``DETERMINISTIC`` the policy is
    the greedy one used for evaluation.
    """

    def __init__(
        self,
        actor: TensorDictModule,
        decoder: TensorDictModule,
        noise_std: float | torch.Tensor,
        max_latent: float | LatentBox,
        action_bound: float = 1.0,
        observation_key="observation",
        latent_key="latent_action",
        plan_step_key="plan_step",
        action_key="action",
    ):
        super().__init__()
        self.actor, self.decoder = actor, decoder
        self.noise_std, self.action_bound = noise_std, action_bound
        self.box = LatentBox.of(max_latent)
        self.latent_key, self.plan_step_key, self.action_key = latent_key, plan_step_key, action_key
        self.k = decoder.k
        self.in_keys = [observation_key, *CARRIED_KEYS]
        self.out_keys = [action_key, latent_key, plan_step_key] + [
            ("next", k) for k in CARRIED_KEYS
        ]

    @torch.no_grad()
    def forward(self, tensordict: TensorDictBase) -> TensorDictBase:
        clock = tensordict.get(PLAN_CLOCK)
        latent, actions = tensordict.get(PLAN_LATENT), tensordict.get(PLAN_ACTIONS)
        replan = clock == 0
        # One host sync decides whether any env needs the actor: with a single env the actor runs
        # once per k steps, as in the reference.
        if replan.any():
            proposal = self.actor(tensordict.select(*self.actor.in_keys).clone(False))
            new_latent = proposal.get(self.latent_key)
            if exploration_type() in (ExplorationType.RANDOM, None):
                noise = torch.randn_like(new_latent) * self.noise_std
                new_latent = self.box.clamp(new_latent + noise)
            decoded = self.decoder(proposal.set(self.decoder.in_keys[0], new_latent))
            new_actions = decoded.get(self.decoder.out_keys[0])
            latent = torch.where(replan, new_latent, latent)
            actions = torch.where(replan.unsqueeze(-1), new_actions, actions)
        step = clock.squeeze(-1)
        index = step.reshape(*step.shape, 1, 1).expand(*step.shape, 1, actions.shape[-1])
        action = actions.gather(-2, index).squeeze(-2)
        tensordict.set(self.action_key, action.clamp(-self.action_bound, self.action_bound))
        tensordict.set(self.latent_key, latent)
        tensordict.set(self.plan_step_key, clock.clone())
        # The plan state of the next step, carried by the env into "next" (recurrent-state style).
        tensordict.set(("next", PLAN_CLOCK), (clock + 1) % self.k)
        tensordict.set(("next", PLAN_LATENT), latent)
        tensordict.set(("next", PLAN_ACTIONS), actions)
        return tensordict
