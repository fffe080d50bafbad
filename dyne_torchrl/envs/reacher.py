"""A natively batched TorchRL environment over the reacher tasks of ``dyne_envs``.

One ``ReacherEnv`` steps ``num_envs`` MuJoCo simulations of one task inside a single
``EnvBase.step``: TorchRL's per-step overhead is paid once per batch instead of once per
simulation, which is where batching pays on a CPU. Rewards and observations are the task's own
vectorized formulas (``dyne_envs``), evaluated on all simulations at once, so this env and
``dyne_envs.load(name)`` compute the same numbers. Step counting, time-limit truncation and the
episode return are kept here too (same keys and semantics as TorchRL's ``StepCounter`` and
``RewardSum``), which saves those transforms' per-step cost.
"""

from __future__ import annotations

import dataclasses

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Categorical, Composite, Unbounded
from torchrl.envs import EnvBase

import dyne_envs
from dyne_envs.base import EPISODE_STEPS, FRAME_SKIP
from dyne_envs.rendering import FrameRenderer


class ReacherEnv(EnvBase):
    """``num_envs`` copies of one reacher task, batch size ``[num_envs]`` (``[]`` when None).

    Keys: ``observation`` float32 (state), ``pixels`` uint8 (3, H, W) of the ``track`` camera
    (``from_pixels=True``), ``physics_state`` float32 ``qpos ++ qvel`` (optional), ``action`` in
    ``[-1, 1]^nu``, ``reward``, ``step_count``, ``episode_reward``, and ``done``/``terminated``/
    ``truncated``: episodes end by truncation after ``max_episode_steps``, never by termination.
    Actions outside the box are used as given, like the reference: MuJoCo clamps the motor input,
    the control cost sees the raw value. Partial steps (TorchRL's ``"_step"`` mask) advance only
    the masked simulations, so ``MultiAction`` and
    :class:`~dyne_torchrl.envs.ActionSequenceDecode` can stop an episode mid-sequence.
    """

    batch_locked = True

    def __init__(
        self,
        task: str = "reacher_vertical",
        num_envs: int | None = None,
        from_pixels: bool = False,
        physics_state: bool = False,
        image_size: int = 64,
        max_episode_steps: int = EPISODE_STEPS,
        seed: int | None = None,
        device=None,
    ):
        if num_envs is not None and num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer or None, got {num_envs}.")
        super().__init__(
            device=device, batch_size=torch.Size([] if num_envs is None else [num_envs])
        )
        self.task_name = dyne_envs.task_entry(task).name
        self.num_envs = 1 if num_envs is None else num_envs
        self.from_pixels = from_pixels
        self.physics_state = physics_state
        self.image_size = image_size
        self.max_episode_steps = max_episode_steps
        # Each simulation owns its model: resets move the target by editing the model.
        self._physics = [dyne_envs.make_physics(task) for _ in range(self.num_envs)]
        self._tasks = [dyne_envs.make_task(task) for _ in range(self.num_envs)]
        self._task = self._tasks[0]  # formulas are shared; per-sim tasks keep their RNG streams
        self._models = [p.model.ptr for p in self._physics]
        self._datas = [p.data.ptr for p in self._physics]
        self._renderer = (
            FrameRenderer(self._models[0], image_size, image_size) if from_pixels else None
        )
        # The batched state of all simulations, refreshed after every step and reset; the reward
        # of the next step is read from it before the physics moves (pre-step reward, SPEC §1).
        one = self._physics[0].snapshot()
        self._state = dataclasses.replace(
            one,
            **{
                name: np.repeat(getattr(one, name), self.num_envs, axis=0)
                for name in ("qpos", "qvel", "xpos", "site_xpos", "target_xz")
            },
        )
        self._step_count = np.zeros(self.num_envs, dtype=np.int64)
        self._episode_reward = np.zeros(self.num_envs, dtype=np.float32)
        self._nu = self._models[0].nu
        self._make_specs()
        self.set_seed(0 if seed is None else seed)

    # -- specs ---------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        shape, device = self.batch_size, self.device
        observation = {}
        if self.from_pixels:
            size = self.image_size
            observation["pixels"] = Bounded(
                0, 255, shape=(*shape, 3, size, size), dtype=torch.uint8, device=device
            )
        else:
            dim = self._observation_array().shape[1]
            observation["observation"] = Unbounded(
                (*shape, dim), dtype=torch.float32, device=device
            )
        if self.physics_state:
            dim = self._state.state_vector().shape[1]
            observation["physics_state"] = Unbounded(
                (*shape, dim), dtype=torch.float32, device=device
            )
        observation["step_count"] = Bounded(
            0, self.max_episode_steps, shape=(*shape, 1), dtype=torch.int64, device=device
        )
        observation["episode_reward"] = Unbounded((*shape, 1), dtype=torch.float32, device=device)
        self.observation_spec = Composite(observation, shape=shape, device=device)
        self.action_spec = Bounded(
            -1.0, 1.0, shape=(*shape, self._nu), dtype=torch.float32, device=device
        )
        self.reward_spec = Unbounded((*shape, 1), dtype=torch.float32, device=device)
        flag = Categorical(2, shape=(*shape, 1), dtype=torch.bool, device=device)
        self.done_spec = Composite(
            done=flag, terminated=flag.clone(), truncated=flag.clone(), shape=shape, device=device
        )

    # -- simulation ----------------------------------------------------------------------------
    def _refresh(self, i: int) -> None:
        """Copy simulation ``i``'s kinematics into row ``i`` of the batched snapshot."""
        data, state = self._datas[i], self._state
        state.qpos[i] = data.qpos
        state.qvel[i] = data.qvel
        state.xpos[i] = data.xpos
        state.site_xpos[i] = data.site_xpos

    def _advance(self, action: np.ndarray, active: np.ndarray) -> None:
        for i, data in enumerate(self._datas):
            if not active[i]:
                continue
            data.ctrl[:] = action[i]
            # dm_control's Physics.step for RK4 is mj_step followed by mj_step1 (so positions
            # and the camera match the new state); calling them directly saves ~18 us per step.
            mujoco.mj_step(self._models[i], data, FRAME_SKIP)
            mujoco.mj_step1(self._models[i], data)
            self._refresh(i)

    def _observation_array(self) -> np.ndarray:
        parts = self._task.observation(self._state).values()
        return np.concatenate(list(parts), axis=1, dtype=np.float32)

    def _observe(self, reward: np.ndarray | None = None) -> TensorDict:
        """The current observation of every simulation (and ``reward``), batched."""
        out = {}
        if self.from_pixels:
            size = self.image_size
            frames = np.empty((self.num_envs, size, size, 3), dtype=np.uint8)
            for i, data in enumerate(self._datas):
                self._renderer.render(data, out=frames[i])
            out["pixels"] = torch.from_numpy(frames).permute(0, 3, 1, 2).contiguous()
        else:
            out["observation"] = self._checked(self._observation_array(), "observation")
        if self.physics_state:
            state = self._state.state_vector().astype(np.float32)
            out["physics_state"] = self._checked(state, "physics_state")
        if reward is not None:
            out["reward"] = torch.from_numpy(reward)[:, None]
        out["step_count"] = torch.from_numpy(self._step_count.copy())[:, None]
        out["episode_reward"] = torch.from_numpy(self._episode_reward.copy())[:, None]
        truncated = out["step_count"] >= self.max_episode_steps
        out["done"], out["truncated"] = truncated, truncated.clone()
        out["terminated"] = torch.zeros_like(truncated)
        if not self.batch_size:  # a single env has no batch dimension
            out = {key: value[0] for key, value in out.items()}
        return TensorDict(out, batch_size=self.batch_size, device=self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self._validated_action(tensordict.get("action"))
        active = self._active(tensordict.get("_step", None))
        reward = self._task.reward(self._state, action).astype(np.float32)
        reward[~active] = 0.0
        self._advance(action, active)
        self._step_count += active
        self._episode_reward += reward
        return self._observe(reward)

    def _active(self, partial: torch.Tensor | None) -> np.ndarray:
        """Which simulations step: all, or those of TorchRL's ``"_step"`` partial-step mask.
        The others keep their state and report it again with a zero reward."""
        if partial is None:
            return np.ones(self.num_envs, dtype=bool)
        return partial.reshape(self.num_envs).cpu().numpy().astype(bool)

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            indices = range(self.num_envs)
        else:
            indices = torch.nonzero(reset.reshape(self.num_envs).cpu()).flatten().tolist()
        for i in indices:
            with self._physics[i].reset_context():
                self._tasks[i].initialize_episode(self._physics[i])
            self._refresh(i)
            self._state.target_xz[i] = self._physics[i].target_xz()
            self._step_count[i] = 0
            self._episode_reward[i] = 0.0
        # Entries of environments that were not reset are returned unchanged (current state).
        return self._observe()

    def _validated_action(self, action: torch.Tensor | None) -> np.ndarray:
        expected = (*self.batch_size, self._nu)
        if action is None or tuple(action.shape) != expected:
            shape = None if action is None else tuple(action.shape)
            raise ValueError(
                f"{self.task_name}: expected an action of shape {expected}, got {shape}. "
                "Batched envs take one action row per environment."
            )
        array = action.detach().to("cpu", torch.float64).numpy().reshape(self.num_envs, self._nu)
        if not np.isfinite(array).all():
            raise ValueError(
                f"{self.task_name}: the action contains NaN or inf ({array.tolist()}); the "
                "simulation was not stepped. Check the policy's output (exploding weights?)."
            )
        return array

    def _checked(self, array: np.ndarray, key: str) -> torch.Tensor:
        if not np.isfinite(array).all():
            raise RuntimeError(
                f"{self.task_name}: the simulation diverged ({key} is not finite). Reset the "
                "environment; if it recurs, the actions are probably far outside [-1, 1]."
            )
        return torch.from_numpy(array)

    def _set_seed(self, seed: int | None) -> None:
        # Independent streams per simulation; the same seed gives the same batch of episodes.
        children = np.random.SeedSequence(seed).spawn(self.num_envs)
        for task, child in zip(self._tasks, children, strict=True):
            task.random.seed(child.generate_state(1)[0])

    @property
    def physics(self) -> list:
        """The dm_control ``Physics`` of each simulation (for videos and fidelity checks)."""
        return self._physics

    def close(self, *, raise_if_closed: bool = True) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close(raise_if_closed=raise_if_closed)
