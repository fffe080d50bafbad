"""The gymnasium registration of the tasks."""

import gymnasium as gym
import numpy as np
import pytest

import dyne_envs  # noqa: F401  (registers the ids)


@pytest.mark.parametrize("env_id", ["dyne/ReacherVertical-v2", "dyne/ReacherTurn-v2"])
def test_gym_episode(env_id):
    env = gym.make(env_id, render_mode="rgb_array")
    obs, _ = env.reset(seed=5)
    assert obs.shape == (11,)
    again, _ = env.reset(seed=5)
    np.testing.assert_array_equal(obs, again)
    steps, truncated, terminated = 0, False, False
    while not (truncated or terminated):
        obs, _, terminated, truncated, _ = env.step(env.action_space.sample())
        steps += 1
    assert steps == 100 and truncated and not terminated
    frame = env.render()
    assert frame.shape == (64, 64, 3) and frame.dtype == np.uint8 and frame.std() > 0
    env.close()


def test_gym_rejects_bad_action():
    env = gym.make("dyne/ReacherVertical-v2")
    env.reset(seed=0)
    with pytest.raises(ValueError, match="finite array of shape"):
        env.step(np.array([np.nan, 0.0]))
