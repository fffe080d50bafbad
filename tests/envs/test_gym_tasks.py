"""gymnasium's HalfCheetah and Hopper in the pipeline: specs from the tasks, Hopper's
termination (in episodes, in the embedding's windows, inside a DynE-TD3 plan), errors."""

import pytest
import torch
from torchrl.envs.utils import check_env_specs

from dyne_torchrl.data.plan_returns import PlanReturns
from dyne_torchrl.data.windows import episode_spans, generate_windows
from dyne_torchrl.envs import make_env
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.agents import make_actor, make_critic
from dyne_torchrl.modules.plan import PlanExecutor, plan_primer
from dyne_torchrl.modules.warmup import UniformActor
from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss

K, GAMMA = 4, 0.9
SIZES = {"halfcheetah": (17, 6), "hopper": (11, 3)}  # observation, action


@pytest.mark.parametrize("task", ["halfcheetah", "hopper"])
@pytest.mark.parametrize("num_envs", [None, 2])
def test_specs_come_from_the_task(task, num_envs):
    env = make_env(task, num_envs=num_envs, seed=0)
    check_env_specs(env)
    shape = () if num_envs is None else (num_envs,)
    observation, action = SIZES[task]
    assert env.observation_spec["observation"].shape == (*shape, observation)
    assert env.observation_spec["observation"].dtype == torch.float32
    assert env.action_spec.shape == (*shape, action)
    assert {"step_count", "episode_reward"} <= set(env.observation_spec.keys())


def _healthy(observation: torch.Tensor) -> torch.Tensor:
    """Hopper-v5's healthy condition on its observation (z > 0.7, |angle| < 0.2, |s| < 100)."""
    return (
        (observation[..., 0] > 0.7)
        & (observation[..., 1].abs() < 0.2)
        & (observation[..., 1:].abs() < 100).all(-1)
    )


def test_hopper_episodes_terminate_and_count_their_own_return():
    env = make_env("hopper", num_envs=2, seed=1)
    rollout = env.rollout(200, break_when_any_done=False)
    terminated = rollout["next", "terminated"].squeeze(-1)
    assert terminated.any() and not rollout["next", "truncated"].any()
    for row in range(2):
        ends = torch.nonzero(terminated[row]).flatten().tolist()
        first_end = ends[0]
        rewards = rollout["next", "reward"][row, : first_end + 1].sum()
        torch.testing.assert_close(rollout["next", "episode_reward"][row, first_end, 0], rewards)
        assert rollout["next", "step_count"][row, first_end, 0] == first_end + 1
        assert not _healthy(rollout["next", "observation"][row, first_end])
        assert rollout["next", "step_count"][row, first_end + 1, 0] == 1  # a new episode


def test_episode_spans():
    done = torch.tensor([False, True, False, False, True, False])
    assert episode_spans(done) == [(0, 2), (2, 5), (5, 6)]
    assert episode_spans(torch.tensor([False, False, True])) == [(0, 3)]


def test_hopper_windows_never_cross_an_episode_end():
    windows = generate_windows("hopper", k=K, size=600, seed=0, num_envs=4, episode_steps=200)
    states = windows["state"]
    assert states.shape == (600, K + 1, 11) and windows["action_sequence"].shape == (600, K, 3)
    # Only the last state of a window may be a fallen one (its episode terminated there): a
    # window crossing an end would hold a fallen state and then the reset pose after it.
    healthy = _healthy(states)
    assert healthy[:, :-1].all()
    assert (~healthy[:, -1]).any()  # some windows do end at a termination


def _terminated_mid_plan():
    """A Hopper episode under a DynE-TD3 plan executor that falls at plan step i < k - 1."""
    torch.manual_seed(0)
    decoder = ActionDecoder(3, K, 3, hidden=16)
    decoder.set_latent_stats(torch.zeros(3), torch.ones(3), 3.0)
    actor = UniformActor(3, 3.0, "observation", "latent_action")
    executor = PlanExecutor(actor, decoder, 0.0, 3.0)
    for seed in range(20):
        env = make_env("hopper", seed=seed)
        env.append_transform(plan_primer(K, 3, 3))
        rollout = env.rollout(1000, executor, break_when_any_done=True)
        if rollout["next", "terminated"][-1] and rollout["plan_step"][-1] < K - 1:
            return rollout
    raise AssertionError("no episode fell inside a plan in 20 seeds")


def test_a_termination_inside_a_plan_ends_it_and_stops_bootstrapping():
    rollout = _terminated_mid_plan()
    last = rollout.shape[0] - 1
    fell_at = int(rollout["plan_step"][-1])  # the plan ends after fell_at + 1 < k steps
    batch = PlanReturns(K, GAMMA, plan_step_key="plan_step")(rollout)
    assert batch.shape[0] == rollout.shape[0]  # every plan closed, the last by the termination
    rewards = rollout["next", "reward"].squeeze(-1)
    for i in range(fell_at + 1):  # the steps of the final plan, hand-computed
        t = last - fell_at + i
        remaining = rewards[t : last + 1]
        expected = sum(GAMMA**j * r for j, r in enumerate(remaining))
        torch.testing.assert_close(batch["next", "reward"][t, 0], expected)
        assert batch["steps_to_next_obs"][t, 0] == last - t + 1
        assert batch["next", "terminated"][t, 0]
        torch.testing.assert_close(
            batch["next", "observation"][t], rollout["next", "observation"][last]
        )
    # eq. 4's target: no bootstrap after a termination, the plan return alone.
    actor = make_actor(11, 3, 3.0, action_key="latent_action", hidden=(16, 16))
    critic = make_critic(
        11, 3, action_key="latent_action", plan_step_key="plan_step", hidden=(16, 16)
    )
    loss = DynETD3Loss(actor, critic, max_latent=3.0, k=K, gamma=GAMMA)
    _, metadata = loss.value_loss(batch)
    final = slice(last - fell_at, last + 1)
    torch.testing.assert_close(metadata["target_value"][final], batch["next", "reward"][final, 0])
    assert (
        metadata["target_value"][: last - fell_at] != batch["next", "reward"][: last - fell_at, 0]
    ).all()


def test_gym_tasks_refuse_pixels_and_unknown_tasks():
    with pytest.raises(ValueError, match="from states only"):
        make_env("hopper", obs="pixels")
    with pytest.raises(ValueError, match="Unknown"):
        make_env("walker")
