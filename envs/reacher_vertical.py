"""ReacherVertical-v2 (DynE): reach a target in the vertical plane of a two-link arm (SPEC §1).

- reset: ``q ~ U[-pi, pi]^2``, ``g ~ U[-0.2, 0.2]^2``, target at ``(x, z) = (g0, g1 + 0.25)``,
  ``qvel ~ U[-0.005, 0.005]^2``;
- reward: ``-||fingertip - target|| - ||a||^2``, on the pre-step state;
- observation (11): ``cos q, sin q, target (x, z), qvel (2), fingertip - target (3)``.
"""

from __future__ import annotations

import collections

import numpy as np

from dyne_envs import base


class Physics(base.ReacherPhysics):
    """ReacherVertical physics: the arm and its target."""


class ReacherVertical(base.ReacherTask):
    """The reaching task of ReacherVertical-v2."""

    def sample_initial_state(self, physics: Physics) -> None:
        # Draw order follows the reference (qpos, goal, qvel) so its random stream maps onto ours.
        qpos = base.uniform_qpos(self.random, physics.model.nq)
        goal = self.random.uniform(low=-0.2, high=0.2, size=2)
        physics.set_target(goal[0], goal[1] + 0.25)
        physics.data.qpos[:] = qpos
        physics.data.qvel[:] = base.uniform_qvel(self.random, physics.model.nv)

    def reward(self, state: base.Snapshot, action: np.ndarray) -> np.ndarray:
        reach = base.distance(state.body("fingertip"), state.body("target"))
        return -reach - base.control_cost(action)

    def observation(self, state: base.Snapshot) -> collections.OrderedDict:
        obs = self.arm_observation(state)
        obs["target"] = state.target_xz
        obs["velocity"] = state.qvel
        obs["to_target"] = state.body("fingertip") - state.body("target")
        return obs
