"""DynE-TD3's target (eq. 4) and actor loss (eq. 5) against hand-computed values."""

import pytest
import torch
from tensordict import TensorDict
from tensordict.nn import TensorDictModule
from torch import nn

from dyne_torchrl.data.plan_returns import PlanReturns
from dyne_torchrl.modules.agents import make_actor
from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss

K, GAMMA = 4, 0.5


class ProbeCritic(nn.Module):
    """Q(s, w, i) = s_0 + 10 i: the target shows which state and plan step it bootstrapped from."""

    def __init__(self):
        super().__init__()
        self.scale = nn.Parameter(torch.ones(()))

    def forward(self, observation, latent, plan_step):
        return self.scale * (observation[..., :1] + 10.0 * plan_step.to(observation.dtype))


def _trajectory():
    """12 raw steps of one env. Episode A: plan steps 0 1 2 3 | 0 1, truncated at step 5.
    Episode B: 0 1 2 | terminated at step 8; episode C: 0 1 2 (plan still open)."""
    plan_step = torch.tensor([0, 1, 2, 3, 0, 1, 0, 1, 2, 0, 1, 2])[:, None]
    truncated = torch.zeros(12, 1, dtype=torch.bool)
    terminated = torch.zeros(12, 1, dtype=torch.bool)
    truncated[5] = True
    terminated[8] = True
    obs = torch.arange(12.0)[:, None].repeat(1, 3)
    return TensorDict(
        {
            "observation": obs,
            "latent_action": torch.zeros(12, 2),
            "plan_step": plan_step,
            "next": {
                "observation": obs + 1,
                "reward": torch.arange(1.0, 13.0)[:, None],
                "done": truncated | terminated,
                "truncated": truncated,
                "terminated": terminated,
            },
        },
        [12],
    )


def _discounted(rewards):
    return sum(GAMMA**j * r for j, r in enumerate(rewards))


def test_plan_returns_hand_computed_for_every_plan_step():
    returns = PlanReturns(K, GAMMA)
    out = returns(_trajectory())
    assert out.shape == (9,)  # the 3 steps of the open plan wait for their plan to close
    r = list(range(1, 13))
    expected_return = [
        _discounted(r[0:4]),  # i = 0: k - i = 4 steps
        _discounted(r[1:4]),  # i = 1
        _discounted(r[2:4]),  # i = 2
        _discounted(r[3:4]),  # i = 3
        _discounted(r[4:6]),  # i = 0, cut short by the truncation after 2 steps
        _discounted(r[5:6]),  # i = 1
        _discounted(r[6:9]),  # i = 0, cut short by the termination after 3 steps
        _discounted(r[7:9]),
        _discounted(r[8:9]),
    ]
    torch.testing.assert_close(out["next", "reward"].squeeze(-1), torch.tensor(expected_return))
    assert out["steps_to_next_obs"].squeeze(-1).tolist() == [4, 3, 2, 1, 2, 1, 3, 2, 1]
    # The next plan starts where the window ends.
    boundary = [4, 4, 4, 4, 6, 6, 9, 9, 9]
    assert out["next", "observation"][:, 0].tolist() == boundary
    assert out["next", "terminated"].squeeze(-1).tolist() == [False] * 6 + [True] * 3
    assert out["next", "truncated"].squeeze(-1).tolist() == [False] * 4 + [True] * 2 + [False] * 3
    # The open plan closes in the next batch.
    more = _trajectory()[:1]
    more["plan_step"][:] = 0
    closed = returns(more)
    assert closed.shape == (3,) and closed["steps_to_next_obs"].squeeze(-1).tolist() == [3, 2, 1]


def test_batched_rows_are_kept_apart():
    data = torch.stack([_trajectory(), _trajectory()], 0)
    data["next", "reward"][1] *= 2
    out = PlanReturns(K, GAMMA)(data)
    assert out.shape == (18,)
    torch.testing.assert_close(out["next", "reward"][9:], 2 * out["next", "reward"][:9])


def _loss():
    actor = make_actor(3, 2, max_latent := 2.0, action_key="latent_action", hidden=(8,))
    critic = TensorDictModule(
        ProbeCritic(),
        in_keys=["observation", "latent_action", "plan_step"],
        out_keys=["state_action_value"],
    )
    return DynETD3Loss(actor, critic, max_latent=max_latent, k=K, gamma=GAMMA)


def test_target_matches_eq4_for_every_plan_step():
    loss = _loss()
    batch = PlanReturns(K, GAMMA)(_trajectory())
    _, metadata = loss.value_loss(batch)
    length = batch["steps_to_next_obs"].squeeze(-1).float()
    terminated = batch["next", "terminated"].squeeze(-1).float()
    # Q'(s', w', 0) = s'_0: bootstrapped from the plan boundary with plan step 0, gamma^(k-i),
    # nothing after a termination, and a truncation is not terminal.
    expected = (
        batch["next", "reward"].squeeze(-1)
        + GAMMA**length * (1 - terminated) * batch["next", "observation"][:, 0]
    )
    torch.testing.assert_close(metadata["target_value"], expected)
    predicted = batch["observation"][:, 0] + 10.0 * batch["plan_step"].squeeze(-1)
    torch.testing.assert_close(metadata["pred_value"][0], predicted)


def test_actor_loss_is_eq5_at_plan_step_zero():
    loss = _loss()
    batch = PlanReturns(K, GAMMA)(_trajectory())
    actor_loss, _ = loss.actor_loss(batch)
    # -Q_1(s, pi(s), 0) = -s_0, whatever plan step the sample was stored with.
    assert actor_loss.item() == pytest.approx(-batch["observation"][:, 0].mean().item())


def test_one_update_changes_actor_and_critic():
    from torchrl.objectives import SoftUpdate

    from dyne_torchrl.agents.td3 import make_update
    from dyne_torchrl.modules.agents import make_critic

    actor = make_actor(3, 2, 2.0, action_key="latent_action", hidden=(16,))
    critic = make_critic(3, 2, action_key="latent_action", plan_step_key="plan_step", hidden=(16,))
    loss = DynETD3Loss(actor, critic, max_latent=2.0, k=K)
    critic_opt = torch.optim.Adam(loss.qvalue_network_params.values(True, True), lr=1e-2)
    actor_opt = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=1e-2)
    update = make_update(loss, critic_opt, actor_opt, SoftUpdate(loss, tau=0.5), policy_delay=2)
    # The twin critics are TorchRL's stacked copies of ``critic``: they are what trains.
    params = [*actor.parameters(), *loss.qvalue_network_params.values(True, True)]
    before = [p.clone() for p in params]
    target_before = loss.target_actor_network_params.clone()
    out = update(PlanReturns(K, GAMMA)(_trajectory()), 0)
    after = params
    assert torch.isfinite(out["critic_loss"]) and torch.isfinite(out["actor_loss"])
    assert all(not torch.equal(a, b) for a, b in zip(before, after, strict=True))
    moved = (loss.target_actor_network_params - target_before).abs()
    assert sum(value.sum() for value in moved.values(True, True)) > 0  # soft target update ran


def test_plan_target_by_hand():
    from dyne_torchrl.objectives.dyne_td3 import plan_target

    # Plan remainders of 4, 2 and 1 steps; the second ended in a termination.
    reward = torch.tensor([[1.0], [2.0], [3.0]])
    next_q = torch.tensor([[8.0], [8.0], [8.0]])
    terminated = torch.tensor([[False], [True], [False]])
    steps = torch.tensor([[4], [2], [1]])
    y = plan_target(reward, next_q, terminated, GAMMA, steps)
    torch.testing.assert_close(y, torch.tensor([[1.0 + 8 / 16], [2.0], [3.0 + 4.0]]))
    # Without steps it is TD3's one-step target.
    y = plan_target(reward, next_q, terminated, GAMMA)
    torch.testing.assert_close(y, torch.tensor([[5.0], [2.0], [7.0]]))


def test_target_smoothing_and_losses_by_hand():
    from dyne_torchrl.objectives.dyne_td3 import (
        actor_loss,
        critic_loss,
        smoothed_target_action,
        target_noise,
    )

    noise = target_noise(torch.zeros(10000, 2), std=1.0, clip=0.5)
    assert noise.abs().max() == 0.5 and noise.std() > 0.3  # clipped, not constant
    w = smoothed_target_action(torch.tensor([0.9, -0.2]), torch.tensor([0.3, -0.3]), -1.0, 1.0)
    torch.testing.assert_close(w, torch.tensor([1.0, -0.5]))
    # Twin critics [2, B=2, 1] against y = [1, 3]: (0 + 4) / 2 + (1 + 1) / 2 = 3.
    q = torch.tensor([[[1.0], [1.0]], [[0.0], [2.0]]])
    target = torch.tensor([[1.0], [3.0]])
    assert critic_loss(q, target).item() == pytest.approx(3.0)
    assert critic_loss(q, target, "l1").item() == pytest.approx(1.0 + 1.0)
    assert actor_loss(torch.tensor([[2.0], [4.0]])).item() == -3.0
