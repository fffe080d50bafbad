"""ReacherTurn-v2 (DynE): turn a free spinner until its tip reaches a target (SPEC §1).

- reset: ``q ~ U[-pi, pi]^3`` (arm and spinner), ``qvel ~ U[-0.005, 0.005]^3`` with the spinner's
  set to 0, target angle ``phi ~ U[-pi, pi]`` on the circle ``(0.35, 0.25) + 0.15 (cos, sin)``;
- reward: ``-10 ||tip - target|| - 0.5 ||a||^2``, on the pre-step state;
- observation (11): ``cos q_arm, sin q_arm, target (x, z), qvel (3), tip (x, z)``. The tip's
  position stands in for the spinner angle, which grows without bound as it spins.
"""

from __future__ import annotations

import collections

import numpy as np

from dyne_envs import base

SPINNER_CENTER = np.array([0.35, 0.25])
TARGET_RADIUS = 0.15


class Physics(base.ReacherPhysics):
    """ReacherTurn physics: the arm, the spinner with its ``tip`` site, and the target."""


class ReacherTurn(base.ReacherTask):
    """The turning task of ReacherTurn-v2."""

    def sample_initial_state(self, physics: Physics) -> None:
        qpos = base.uniform_qpos(self.random, physics.model.nq)
        qvel = base.uniform_qvel(self.random, physics.model.nv)
        qvel[-1] = 0.0  # the spinner starts at rest
        angle = self.random.uniform(low=-np.pi, high=np.pi)
        target = SPINNER_CENTER + TARGET_RADIUS * np.array([np.cos(angle), np.sin(angle)])
        physics.set_target(*target)
        physics.data.qpos[:] = qpos
        physics.data.qvel[:] = qvel

    def reward(self, state: base.Snapshot, action: np.ndarray) -> np.ndarray:
        reach = base.distance(state.site("tip"), state.body("target"))
        return -10.0 * reach - 0.5 * base.control_cost(action)

    def observation(self, state: base.Snapshot) -> collections.OrderedDict:
        obs = self.arm_observation(state)
        obs["target"] = state.target_xz
        obs["velocity"] = state.qvel
        obs["tip"] = state.site("tip")[:, [0, 2]]
        return obs
