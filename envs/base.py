"""What every reacher task shares: a Physics with named geometric helpers and a Task skeleton.

The tasks follow dm_control's suite layout (``suite/reacher.py``): the physical model is MJCF in
``assets/``, the logic is a ``Physics`` subclass plus a ``base.Task`` subclass, and
``control.Environment`` runs them. SPEC §1 fixes the behaviour, including two quirks of the DynE
reference that change the numbers and are kept on purpose:

- the reward of a step is computed from the state *before* that step's physics (``before_step``);
- a reset resamples the initial state up to 1000 times until it has no contacts, and keeps the
  last sample if none is contact-free.
"""

from __future__ import annotations

import collections
import functools
import os

import mujoco
import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.suite import base

ASSETS_DIR = os.path.join(os.path.dirname(__file__), "assets")

# One environment step is FRAME_SKIP physics steps of 10 ms; an episode is EPISODE_STEPS steps.
FRAME_SKIP = 2
EPISODE_STEPS = 100
CONTROL_TIMESTEP = 0.02
RESET_ATTEMPTS = 1000


class ReacherPhysics(dm_mujoco.Physics):
    """The two-link arm and its target, with the geometric quantities the tasks are written in."""

    @functools.cached_property
    def _ids(self) -> dict[str, int]:
        body = mujoco.mjtObj.mjOBJ_BODY
        return {
            "fingertip": mujoco.mj_name2id(self.model.ptr, body, "fingertip"),
            "target": mujoco.mj_name2id(self.model.ptr, body, "target"),
        }

    def arm_angles(self) -> np.ndarray:
        """Shoulder and elbow angles (q0, q1)."""
        return self.data.qpos[:2]

    def fingertip_position(self) -> np.ndarray:
        """World (x, y, z) of the fingertip body."""
        return self.data.xpos[self._ids["fingertip"]]

    def target_position(self) -> np.ndarray:
        """World (x, y, z) of the target body."""
        return self.data.xpos[self._ids["target"]]

    def target_xz(self) -> np.ndarray:
        """The target's (x, z) as set in the model (the arm moves in the x-z plane)."""
        return self.model.body_pos[self._ids["target"], [0, 2]]

    def set_target(self, x: float, z: float) -> None:
        """Move the target by editing its body position in the model, as the reference does."""
        self.model.body_pos[self._ids["target"], [0, 2]] = (x, z)

    def fingertip_to_target(self) -> np.ndarray:
        """Vector from the target to the fingertip, ``fingertip - target`` (3,)."""
        return self.fingertip_position() - self.target_position()

    def state_vector(self) -> np.ndarray:
        """``qpos ++ qvel``: the state the DynE predictor works with (SPEC §2)."""
        return np.concatenate([self.data.qpos, self.data.qvel])


class ReacherTask(base.Task):
    """Skeleton of a reacher task: contact-free reset loop and pre-step reward.

    Subclasses implement ``sample_initial_state``, ``reward`` and ``get_observation``.
    """

    def __init__(self, random=None):
        super().__init__(random=random)
        self._pre_step_reward = None

    def sample_initial_state(self, physics: ReacherPhysics) -> None:
        """Write one draw of the reset distribution into ``physics`` (qpos, qvel, target)."""
        raise NotImplementedError

    def reward(self, physics: ReacherPhysics, action: np.ndarray) -> float:
        """The reward of taking ``action`` in the current state of ``physics``."""
        raise NotImplementedError

    def initialize_episode(self, physics: ReacherPhysics) -> None:
        for _ in range(RESET_ATTEMPTS):
            self.sample_initial_state(physics)
            physics.forward()  # updates the contact list that decides acceptance
            if physics.data.ncon == 0:
                break
        self._pre_step_reward = None
        super().initialize_episode(physics)

    def before_step(self, action, physics: ReacherPhysics) -> None:
        # Reference quirk: the reward is evaluated on the state the action is applied to.
        self._pre_step_reward = self.reward(physics, np.asarray(action, dtype=np.float64))
        super().before_step(action, physics)

    def get_reward(self, physics: ReacherPhysics) -> float:
        if self._pre_step_reward is None:
            raise RuntimeError("get_reward() is only defined after a step.")
        return self._pre_step_reward

    @staticmethod
    def arm_observation(physics: ReacherPhysics) -> collections.OrderedDict:
        """The leading entries every task observes: cos and sin of the two arm angles."""
        angles = physics.arm_angles()
        return collections.OrderedDict(arm_cos=np.cos(angles), arm_sin=np.sin(angles))


def uniform_qvel(random: np.random.RandomState, nv: int) -> np.ndarray:
    """The reference's initial joint velocities, ``U[-0.005, 0.005]^nv``."""
    return random.uniform(low=-0.005, high=0.005, size=nv)


def uniform_qpos(random: np.random.RandomState, nq: int) -> np.ndarray:
    """The reference's initial joint positions, ``U[-pi, pi]^nq``."""
    return random.uniform(low=-np.pi, high=np.pi, size=nq)
