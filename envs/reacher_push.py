"""ReacherPush-v2 (DynE, not in the seed): push a box along the floor to a target (SPEC §1).

- reset: ``q ~ U[-pi, pi]^5`` with the box at ``x ~ U[-0.2, 0.2]``, ``z ~ U[0.03, 0.05]``,
  ``qvel ~ U[-0.005, 0.005]^5`` with the box at rest, target at ``(x, z) = (U[-0.2, 0.2], 0.03)``;
- reward: ``-10 ||box - target|| - 0.5 ||fingertip - box|| - ||a||^2``, on the pre-step state;
- observation (14): ``cos q_arm, sin q_arm, box qpos (x, z, angle), target (x, z), qvel (5)``.
"""

from __future__ import annotations

import collections

import numpy as np

from dyne_envs import base


class Physics(base.ReacherPhysics):
    """ReacherPush physics: the arm, a free box on the floor, and the target."""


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

    def reward(self, state: base.Snapshot, action: np.ndarray) -> np.ndarray:
        box = state.body("box0")
        push = base.distance(box, state.body("target"))
        reach = base.distance(state.body("fingertip"), box)
        return -10.0 * push - 0.5 * reach - base.control_cost(action)

    def observation(self, state: base.Snapshot) -> collections.OrderedDict:
        obs = self.arm_observation(state)
        obs["box"] = state.qpos[:, 2:]
        obs["target"] = state.target_xz
        obs["velocity"] = state.qvel
        return obs
