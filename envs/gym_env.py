"""The tasks as gymnasium environments, for users outside TorchRL.

``gymnasium.make("dyne/ReacherVertical-v2")`` after ``import dyne_envs`` (or
``gymnasium.make("dyne_envs:dyne/ReacherVertical-v2")`` without it). Episodes are 100 steps and
end by truncation only, through the TimeLimit that ``gymnasium.make`` adds (a directly built
``ReacherGymEnv`` never ends); ``render_mode="rgb_array"`` returns frames of the ``track`` camera.
"""

from __future__ import annotations

from typing import ClassVar

import gymnasium
import numpy as np
from gymnasium import spaces

from dyne_envs import base
from dyne_envs.registry import TASKS, make_physics, make_task
from dyne_envs.rendering import FrameRenderer


class ReacherGymEnv(gymnasium.Env):
    """A reacher task behind the gymnasium API (observations float64, as in the reference)."""

    metadata: ClassVar[dict] = {
        "render_modes": ["rgb_array"],
        "render_fps": round(1 / base.CONTROL_TIMESTEP),
    }

    def __init__(
        self, task: str, render_mode: str | None = None, width: int = 64, height: int = 64
    ):
        if render_mode not in (None, "rgb_array"):
            raise ValueError(f"render_mode must be None or 'rgb_array', got {render_mode!r}.")
        self.render_mode = render_mode
        self._physics = make_physics(task)
        self._task = make_task(task)
        self._renderer = None
        self._size = (height, width)
        with self._physics.reset_context():
            self._task.initialize_episode(self._physics)
        obs_dim = self._flat_observation().shape[0]
        self.observation_space = spaces.Box(-np.inf, np.inf, shape=(obs_dim,), dtype=np.float64)
        self.action_space = spaces.Box(-1.0, 1.0, shape=(self._physics.model.nu,), dtype=np.float32)

    def _flat_observation(self) -> np.ndarray:
        return np.concatenate(list(self._task.get_observation(self._physics).values()))

    def reset(self, *, seed: int | None = None, options: dict | None = None):
        super().reset(seed=seed)
        if seed is not None:
            self._task.random.seed(seed)
        with self._physics.reset_context():
            self._task.initialize_episode(self._physics)
        return self._flat_observation(), {}

    def step(self, action):
        action = np.asarray(action, dtype=np.float64)
        if action.shape != self.action_space.shape or not np.isfinite(action).all():
            raise ValueError(
                f"action must be a finite array of shape {self.action_space.shape}, got {action!r}."
            )
        self._task.before_step(action, self._physics)
        self._physics.step(base.FRAME_SKIP)
        reward = self._task.get_reward(self._physics)
        return self._flat_observation(), reward, False, False, {}

    def render(self):
        if self.render_mode != "rgb_array":
            return None
        if self._renderer is None:
            self._renderer = FrameRenderer(self._physics.model.ptr, *self._size)
        return self._renderer.render(self._physics.data.ptr)

    def close(self):
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None


def register_gymnasium_envs() -> None:
    """Register ``dyne/<Task>-v2`` ids (idempotent, so re-imports are harmless)."""
    for entry in TASKS.values():
        env_id = f"dyne/{entry.gym_id}"
        if env_id not in gymnasium.registry:
            gymnasium.register(
                id=env_id,
                entry_point="dyne_envs.gym_env:ReacherGymEnv",
                kwargs={"task": entry.name},
                max_episode_steps=base.EPISODE_STEPS,
            )
