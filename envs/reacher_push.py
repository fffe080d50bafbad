"""ReacherPush-v2 (DynE, not in the seed): push a box along the floor to a target (SPEC §1).

- reset: ``q ~ U[-pi, pi]^5`` with the box at ``x ~ U[-0.2, 0.2]``, ``z ~ U[0.03, 0.05]``,
  ``qvel ~ U[-0.005, 0.005]^5`` with the box at rest, target at ``(x, z) = (U[-0.2, 0.2], 0.03)``;
- reward: ``-10 ||box - target|| - 0.5 ||fingertip - box|| - ||a||^2``, on the pre-step state;
- observation (14): ``cos q_arm, sin q_arm, box qpos (x, z, angle), target (x, z), qvel (5)``.
"""

from __future__ import annotations

import collections
import functools

import mujoco
import numpy as np

from dyne_envs import base


class Physics(base.ReacherPhysics):
    """ReacherPush physics: the arm, a free box on the floor, and the target."""

    @functools.cached_property
    def _box_id(self) -> int:
        return mujoco.mj_name2id(self.model.ptr, mujoco.mjtObj.mjOBJ_BODY, "box0")

    def box_position(self) -> np.ndarray:
        """World (x, y, z) of the box."""
        return self.data.xpos[self._box_id]


class ReacherPush(base.ReacherTask):
    """The pushing task of ReacherPush-v2."""

    def sample_initial_state(self, physics: Physics) -> None:
        qpos = base.uniform_qpos(self.random, physics.model.nq)
        qpos[-3] = self.random.uniform(low=-0.2, high=0.2)
        qpos[-2] = self.random.uniform(low=0.03, high=0.05)
        physics.set_target(self.random.uniform(low=-0.2, high=0.2), 0.03)
        qvel = base.uniform_qvel(self.random, physics.model.nv)
        qvel[-3:] = 0.0
        physics.data.qpos[:] = qpos
        physics.data.qvel[:] = qvel

    def reward(self, physics: Physics, action: np.ndarray) -> float:
        box_to_target = np.linalg.norm(physics.box_position() - physics.target_position())
        finger_to_box = np.linalg.norm(physics.fingertip_position() - physics.box_position())
        return float(-10.0 * box_to_target - 0.5 * finger_to_box - np.square(action).sum())

    def get_observation(self, physics: Physics) -> collections.OrderedDict:
        obs = self.arm_observation(physics)
        obs["box"] = physics.data.qpos[2:].copy()
        obs["target"] = physics.target_xz().copy()
        obs["velocity"] = physics.data.qvel.copy()
        return obs
