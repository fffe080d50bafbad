"""The TorchRL side: make_env, specs, batching, seeding, pixels and bad input."""

import os
import subprocess
import sys

import numpy as np
import pytest
import torch
from torchrl.envs.utils import check_env_specs

import dyne_envs
from dyne_envs import _gl
from dyne_torchrl.envs import make_env


@pytest.mark.parametrize("task", ["reacher_vertical", "reacher_turn"])
@pytest.mark.parametrize("obs", ["state", "pixels"])
@pytest.mark.parametrize("num_envs", [None, 3])
def test_check_env_specs(task, obs, num_envs):
    env = make_env(task, obs, num_envs=num_envs, seed=0)
    check_env_specs(env)
    td = env.reset()
    if obs == "state":
        assert td["observation"].dtype == torch.float32
        assert td["observation"].shape[-1] == 11
    else:
        assert td["pixels"].dtype == torch.uint8
        assert td["pixels"].shape[-3:] == (12, 64, 64)
    assert env.action_spec.shape[-1] == 2
    assert torch.all(env.action_spec.space.low == -1) and torch.all(env.action_spec.space.high == 1)
    env.close()


def test_episode_truncates_after_100_steps_and_sums_reward():
    env = make_env("reacher_vertical", num_envs=2, seed=0)
    rollout = env.rollout(100, break_when_any_done=False)
    nxt = rollout["next"]
    assert not nxt["terminated"].any()
    assert nxt["truncated"][:, -1].all() and not nxt["truncated"][:, :-1].any()
    assert nxt["done"][:, -1].all()
    torch.testing.assert_close(nxt["episode_reward"][:, -1], nxt["reward"].sum(1))
    assert nxt["step_count"][:, -1].eq(100).all()


def _rollout(seed, steps=30):
    env = make_env("reacher_turn", num_envs=2, seed=seed)
    torch.manual_seed(0)
    actions = torch.rand(steps, 2, 2) * 2 - 1
    td = env.reset()
    observations = [td["observation"]]
    for action in actions:
        td["action"] = action
        td = env.step(td)["next"]
        observations.append(td["observation"])
    return torch.stack(observations)


def test_seeding_is_reproducible_and_seeds_differ():
    first, second, other = _rollout(7), _rollout(7), _rollout(8)
    torch.testing.assert_close(first, second, rtol=0, atol=0)
    assert (first - other).abs().max() > 1e-2
    assert (first[:, 0] - first[:, 1]).abs().max() > 1e-2  # batch members are independent


def test_matches_the_dm_control_environment_step_by_step():
    env = make_env("reacher_vertical", physics_state=True, seed=0)
    reference = dyne_envs.load("reacher_vertical", random=0)
    reference.reset()
    td = env.reset()
    ours = env.base_env.physics[0]
    # Put the dm_control env in exactly our state, then step both with the same actions.
    reference.physics.set_target(*ours.target_xz())
    with reference.physics.reset_context():
        reference.physics.data.qpos[:] = ours.data.qpos
        reference.physics.data.qvel[:] = ours.data.qvel
    rng = np.random.default_rng(0)
    for _ in range(20):
        action = rng.uniform(-1, 1, 2).astype(np.float32)
        td["action"] = torch.from_numpy(action)
        td = env.step(td)["next"]
        step = reference.step(action)
        expected = np.concatenate(list(step.observation.values()))
        np.testing.assert_allclose(td["observation"].numpy(), expected, rtol=1e-6, atol=1e-6)
        assert td["reward"].item() == pytest.approx(step.reward, abs=1e-5)
        state = np.concatenate([reference.physics.data.qpos, reference.physics.data.qvel])
        np.testing.assert_allclose(td["physics_state"].numpy(), state, rtol=1e-6, atol=1e-6)


def test_partial_reset_only_resets_masked_envs():
    env = make_env("reacher_vertical", num_envs=3, seed=0)
    td = env.reset()
    td["action"] = torch.ones(3, 2)
    td = env.step(td)["next"]
    before = td["observation"].clone()
    reset = torch.tensor([[True], [False], [False]])
    after = env.reset(td.set("_reset", reset))
    assert not torch.equal(after["observation"][0], before[0])
    torch.testing.assert_close(after["observation"][1:], before[1:])
    assert after["step_count"][0].item() == 0 and after["step_count"][1].item() == 1


def test_pixels_change_with_the_arm_and_stack_four_frames():
    env = make_env("reacher_vertical", "pixels", seed=0)
    rollout = env.rollout(5)
    stack = rollout["next", "pixels"][-1]
    frames = stack.reshape(4, 3, 64, 64)
    assert frames.float().std() > 5  # an image, not a blank buffer
    assert not torch.equal(frames[-1], frames[-2])  # consecutive frames differ
    # At reset the stack is four copies of the first frame.
    first = rollout["pixels"][0].reshape(4, 3, 64, 64)
    assert all(torch.equal(first[0], first[i]) for i in range(4))
    env.close()


def test_unknown_task_and_obs_fail_with_valid_values():
    with pytest.raises(
        ValueError, match="Valid tasks: halfcheetah, hopper, reacher_push, reacher_turn"
    ):
        make_env("reacher_sideways")
    with pytest.raises(ValueError, match="Valid values: state, pixels"):
        make_env("reacher_vertical", obs="depth")


def test_bad_actions_fail_clearly_and_leave_the_simulation_untouched():
    env = make_env("reacher_vertical", num_envs=2, seed=0)
    td = env.reset()
    state = env.base_env.physics[0].state_vector()
    with pytest.raises(ValueError, match=r"expected an action of shape \(2, 2\)"):
        env.step(td.set("action", torch.zeros(2, 3)))
    with pytest.raises(ValueError, match="NaN or inf"):
        env.step(td.set("action", torch.tensor([[0.0, float("nan")], [0.0, 0.0]])))
    np.testing.assert_array_equal(env.base_env.physics[0].state_vector(), state)


def test_import_is_silent_and_exits_cleanly():
    environment = {k: v for k, v in os.environ.items() if k not in ("MUJOCO_GL", "DISPLAY")}
    code = (
        "import torchrl, dyne_torchrl\n"
        "from dyne_torchrl.envs import make_env\n"
        "env = make_env('reacher_vertical', 'pixels')\n"
        "env.rollout(2)\n"
    )
    for script in ("import dyne_torchrl", code):
        result = subprocess.run(
            [sys.executable, "-c", script], capture_output=True, text=True, env=environment
        )
        assert result.returncode == 0, result.stderr
        assert result.stdout == "" and "GLFW" not in result.stderr and result.stderr == ""


def test_missing_gl_backend_gives_one_clear_error(monkeypatch):
    monkeypatch.setenv("MUJOCO_GL", "disable")
    with pytest.raises(_gl.HeadlessRenderingError, match="apt-get install libegl1"):
        make_env("reacher_vertical", "pixels")
