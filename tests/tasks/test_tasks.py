"""The dm_control-style tasks: fidelity to the reference model and to the SPEC §1 formulas."""

import os

import mujoco
import numpy as np
import pytest

import dyne_envs
from dyne_envs import base

TASK_NAMES = ["reacher_vertical", "reacher_turn", "reacher_push"]


def _placed(name, qpos, qvel=None, target=(0.1, 0.3)):
    physics = dyne_envs.make_physics(name)
    physics.set_target(*target)
    physics.data.qpos[:] = qpos
    physics.data.qvel[:] = 0.0 if qvel is None else qvel
    physics.forward()
    return physics, dyne_envs.make_task(name, random=0)


def _fingertip(q0, q1):
    # Joints rotate about -y, so a positive angle lifts the link from +x towards +z.
    return np.array(
        [
            0.2 * np.cos(q0) + 0.21 * np.cos(q0 + q1),
            0.0,
            0.25 + 0.2 * np.sin(q0) + 0.21 * np.sin(q0 + q1),
        ]
    )


@pytest.mark.parametrize("name", TASK_NAMES)
def test_same_trajectory_as_reference_model(name, reference_dir):
    ours = dyne_envs.make_physics(name)
    ref_model = mujoco.MjModel.from_xml_path(os.path.join(reference_dir, f"{name}.xml"))
    ref_data = mujoco.MjData(ref_model)
    rng = np.random.default_rng(0)
    qpos = rng.uniform(-np.pi, np.pi, ref_model.nq)
    qvel = rng.uniform(-0.005, 0.005, ref_model.nv)
    ours.data.qpos[:], ours.data.qvel[:] = qpos, qvel
    ref_data.qpos[:], ref_data.qvel[:] = qpos, qvel
    worst = 0.0
    for _ in range(200):
        action = rng.uniform(-1, 1, ref_model.nu)
        ours.set_control(action)
        ours.step(base.FRAME_SKIP)
        ref_data.ctrl[:] = action
        mujoco.mj_step(ref_model, ref_data, base.FRAME_SKIP)
        worst = max(
            worst,
            np.abs(ours.data.qpos - ref_data.qpos).max(),
            np.abs(ours.data.qvel - ref_data.qvel).max(),
        )
    assert worst < 1e-9
    assert np.abs(ref_data.qvel).max() > 0.1  # the arm really moved


def test_vertical_observation_and_reward_formulas():
    q, qvel, target = np.array([0.7, -1.2]), np.array([0.3, -0.4]), (0.15, 0.1)
    physics, task = _placed("reacher_vertical", q, qvel, target)
    obs = task.get_observation(physics)
    expected_to_target = _fingertip(*q) - np.array([target[0], 0.0, target[1]])
    flat = np.concatenate(list(obs.values()))
    expected = np.concatenate([np.cos(q), np.sin(q), target, qvel, expected_to_target])
    np.testing.assert_allclose(flat, expected, atol=1e-12)
    action = np.array([0.5, -0.25])
    task.before_step(action, physics)
    physics.step(base.FRAME_SKIP)
    # Reward of the pre-step state, not of the state the step reached.
    expected_reward = -np.linalg.norm(expected_to_target) - (0.25 + 0.0625)
    assert task.get_reward(physics) == pytest.approx(expected_reward, abs=1e-12)
    after = -np.linalg.norm(physics.fingertip_to_target()) - 0.3125
    assert abs(after - expected_reward) > 1e-4


def test_turn_observation_and_reward_formulas():
    q = np.array([0.3, 0.9, 1.1])
    qvel = np.array([0.1, 0.2, -0.5])
    target = (0.35 + 0.15 * np.cos(2.0), 0.25 + 0.15 * np.sin(2.0))
    physics, task = _placed("reacher_turn", q, qvel, target)
    # The tip site sits 0.14 above the spinner axis and turns with it about -y.
    tip = np.array([0.35 - 0.14 * np.sin(q[2]), 0.0, 0.25 + 0.14 * np.cos(q[2])])
    flat = np.concatenate(list(task.get_observation(physics).values()))
    expected = np.concatenate([np.cos(q[:2]), np.sin(q[:2]), target, qvel, tip[[0, 2]]])
    np.testing.assert_allclose(flat, expected, atol=1e-12)
    action = np.array([-1.0, 0.5])
    task.before_step(action, physics)
    distance = np.linalg.norm(tip - np.array([target[0], 0.0, target[1]]))
    assert task.get_reward(physics) == pytest.approx(-10 * distance - 0.5 * 1.25, abs=1e-12)


def test_push_reward_formula():
    q = np.array([0.2, 0.4, 0.1, 0.04, 0.3])
    physics, task = _placed("reacher_push", q, target=(-0.1, 0.03))
    box = np.array([0.1, 0.0, 0.04])
    target = np.array([-0.1, 0.0, 0.03])
    task.before_step(np.array([1.0, 0.0]), physics)
    expected = (
        -10 * np.linalg.norm(box - target) - 0.5 * np.linalg.norm(_fingertip(*q[:2]) - box) - 1.0
    )
    assert task.get_reward(physics) == pytest.approx(expected, abs=1e-12)
    assert np.concatenate(list(task.get_observation(physics).values())).shape == (14,)


@pytest.mark.parametrize("name", ["reacher_vertical", "reacher_turn"])
def test_reset_distribution(name):
    env = dyne_envs.load(name, random=3)
    physics = env.physics
    targets, contact_free = [], 0
    for _ in range(30):
        env.reset()
        targets.append(physics.target_xz().copy())
        contact_free += physics.data.ncon == 0
        assert np.all(np.abs(physics.data.qvel[:2]) <= 0.005)
        assert np.all(np.abs(physics.data.qpos) <= np.pi)
    targets = np.array(targets)
    if name == "reacher_vertical":
        assert np.all(np.abs(targets[:, 0]) <= 0.2)
        assert np.all((targets[:, 1] >= 0.05) & (targets[:, 1] <= 0.45))
    else:
        assert physics.data.qvel[-1] == 0.0  # spinner at rest
        radius = np.linalg.norm(targets - np.array([0.35, 0.25]), axis=1)
        np.testing.assert_allclose(radius, 0.15, atol=1e-12)
    assert contact_free == 30
    assert len(np.unique(targets[:, 0])) == 30


def test_dm_control_episode_is_100_steps_and_truncated():
    env = dyne_envs.load("reacher_vertical", random=0)
    step = env.reset()
    count = 0
    while not step.last():
        step = env.step(np.zeros(2))
        count += 1
    assert count == base.EPISODE_STEPS
    assert step.discount == 1.0  # a time limit, not a terminal state


def test_unknown_task_lists_valid_ones():
    with pytest.raises(ValueError, match="reacher_turn, reacher_vertical"):
        dyne_envs.task_entry("reacher_sideways")
    assert dyne_envs.task_entry("ReacherTurn-v2").name == "reacher_turn"
