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
import dataclasses
import functools
import os
from collections.abc import Mapping

import numpy as np
from dm_control import mujoco as dm_mujoco
from dm_control.suite import base

ASSETS_DIR = os.path.join(os.path.dirname(__file__), "assets")

# One environment step is FRAME_SKIP physics steps of 10 ms; an episode is EPISODE_STEPS steps.
FRAME_SKIP = 2
EPISODE_STEPS = 100
CONTROL_TIMESTEP = 0.02
RESET_ATTEMPTS = 1000


@dataclasses.dataclass
class Snapshot:
    """The kinematic state of B simulations of one task, one row per simulation.

    Rewards and observations are written once, as vectorized functions of a snapshot, so the
    batched TorchRL env (B rows) and dm_control's ``control.Environment`` (one row) share them.
    """

    qpos: np.ndarray  # (B, nq)
    qvel: np.ndarray  # (B, nv)
    xpos: np.ndarray  # (B, nbody, 3), body frame origins in world coordinates
    site_xpos: np.ndarray  # (B, nsite, 3)
    target_xz: np.ndarray  # (B, 2), the target as placed in the model
    ids: Mapping[str, int]  # body and site names -> row in xpos / site_xpos

    def body(self, name: str) -> np.ndarray:
        """World (x, y, z) of a body, (B, 3)."""
        return self.xpos[:, self.ids[name]]

    def site(self, name: str) -> np.ndarray:
        """World (x, y, z) of a site, (B, 3)."""
        return self.site_xpos[:, self.ids[name]]

    def state_vector(self) -> np.ndarray:
        """``qpos ++ qvel`` (B, nq + nv): the state the DynE predictor works with (SPEC §2)."""
        return np.concatenate([self.qpos, self.qvel], axis=1)


class ReacherPhysics(dm_mujoco.Physics):
    """The two-link arm and its target, with the geometric quantities the tasks are written in."""

    @functools.cached_property
    def ids(self) -> dict[str, int]:
        """Names of bodies and sites -> their index (names are unique across both here)."""
        model = self.model.ptr
        names = {model.body(i).name: i for i in range(model.nbody)}
        names.update({model.site(i).name: i for i in range(model.nsite)})
        return names

    def arm_angles(self) -> np.ndarray:
        """Shoulder and elbow angles (q0, q1)."""
        return self.data.qpos[:2]

    def target_xz(self) -> np.ndarray:
        """The target's (x, z) as set in the model (the arm moves in the x-z plane)."""
        return self.model.body_pos[self.ids["target"], [0, 2]]

    def set_target(self, x: float, z: float) -> None:
        """Move the target by editing its body position in the model, as the reference does."""
        self.model.body_pos[self.ids["target"], [0, 2]] = (x, z)

    def fingertip_to_target(self) -> np.ndarray:
        """Vector from the target to the fingertip, ``fingertip - target`` (3,)."""
        xpos = self.data.xpos
        return xpos[self.ids["fingertip"]] - xpos[self.ids["target"]]

    def snapshot(self) -> Snapshot:
        """This simulation's state as a one-row snapshot (copies, safe to keep)."""
        data = self.data
        return Snapshot(
            qpos=data.qpos[None].copy(),
            qvel=data.qvel[None].copy(),
            xpos=data.xpos[None].copy(),
            site_xpos=data.site_xpos[None].copy(),
            target_xz=self.target_xz()[None].copy(),
            ids=self.ids,
        )

    def state_vector(self) -> np.ndarray:
        """``qpos ++ qvel`` of this simulation."""
        return np.concatenate([self.data.qpos, self.data.qvel])


class ReacherTask(base.Task):
    """Skeleton of a reacher task: contact-free reset loop and pre-step reward.

    Subclasses implement ``sample_initial_state`` and the vectorized ``reward`` and
    ``observation`` of a :class:`Snapshot`; dm_control's per-simulation ``get_reward`` and
    ``get_observation`` are derived from them.
    """

    def __init__(self, random=None):
        super().__init__(random=random)
        self._pre_step_reward = None

    def sample_initial_state(self, physics: ReacherPhysics) -> None:
        """Write one draw of the reset distribution into ``physics`` (qpos, qvel, target)."""
        raise NotImplementedError

    def reward(self, state: Snapshot, action: np.ndarray) -> np.ndarray:
        """Rewards (B,) of taking ``action`` (B, nu) in ``state``."""
        raise NotImplementedError

    def observation(self, state: Snapshot) -> collections.OrderedDict:
        """Named observation parts, each (B, d), in the order they are concatenated."""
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
        action = np.asarray(action, dtype=np.float64)[None]
        self._pre_step_reward = float(self.reward(physics.snapshot(), action)[0])
        super().before_step(action[0], physics)

    def get_reward(self, physics: ReacherPhysics) -> float:
        if self._pre_step_reward is None:
            raise RuntimeError("get_reward() is only defined after a step.")
        return self._pre_step_reward

    def get_observation(self, physics: ReacherPhysics) -> collections.OrderedDict:
        parts = self.observation(physics.snapshot())
        return collections.OrderedDict((name, part[0]) for name, part in parts.items())

    @staticmethod
    def arm_observation(state: Snapshot) -> collections.OrderedDict:
        """The leading entries every task observes: cos and sin of the two arm angles."""
        angles = state.qpos[:, :2]
        return collections.OrderedDict(arm_cos=np.cos(angles), arm_sin=np.sin(angles))


def distance(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Row-wise Euclidean distance between points (B, 3)."""
    return np.sqrt(np.square(a - b).sum(axis=-1))


def control_cost(action: np.ndarray) -> np.ndarray:
    """Row-wise ``||a||^2`` (B,)."""
    return np.square(action).sum(axis=-1)


def uniform_qvel(random: np.random.RandomState, nv: int) -> np.ndarray:
    """The reference's initial joint velocities, ``U[-0.005, 0.005]^nv``."""
    return random.uniform(low=-0.005, high=0.005, size=nv)


def uniform_qpos(random: np.random.RandomState, nq: int) -> np.ndarray:
    """The reference's initial joint positions, ``U[-pi, pi]^nq``."""
    return random.uniform(low=-np.pi, high=np.pi, size=nq)
