"""A natively batched TorchRL environment over the reacher tasks of ``dyne_envs``.

One ``ReacherEnv`` steps ``num_envs`` MuJoCo simulations of one task in a loop inside a single
``EnvBase.step``: TorchRL's per-step overhead (about 0.6 ms here) is paid once per batch instead of
once per simulation, which is where batching pays on a CPU. The task logic (reset distribution,
pre-step reward, observation) is the dm_control ``Task`` of ``dyne_envs``, so this env and
``dyne_envs.load(name)`` compute the same numbers.
"""

from __future__ import annotations

import mujoco
import numpy as np
import torch
from tensordict import TensorDict, TensorDictBase
from torchrl.data import Bounded, Composite, Unbounded
from torchrl.envs import EnvBase

import dyne_envs
from dyne_envs.base import FRAME_SKIP
from dyne_envs.rendering import FrameRenderer


class ReacherEnv(EnvBase):
    """``num_envs`` copies of one reacher task, batch size ``[num_envs]`` (``[]`` when None).

    Keys: ``observation`` float32 (state tasks), ``pixels`` uint8 (3, H, W) of the ``track``
    camera (``from_pixels=True``), ``physics_state`` float32 ``qpos ++ qvel`` (optional), ``action``
    in ``[-1, 1]^nu``, ``reward``, ``done``/``terminated`` (never set: episodes end by the time
    limit, which ``make_env`` adds as truncation). Actions outside the box are used as given, like
    the reference: MuJoCo clamps the motor input, the control cost sees the raw value.
    """

    batch_locked = True

    def __init__(
        self,
        task: str = "reacher_vertical",
        num_envs: int | None = None,
        from_pixels: bool = False,
        physics_state: bool = False,
        image_size: int = 64,
        seed: int | None = None,
        device=None,
    ):
        batch_size = torch.Size([] if num_envs is None else [num_envs])
        super().__init__(device=device, batch_size=batch_size)
        if num_envs is not None and num_envs < 1:
            raise ValueError(f"num_envs must be a positive integer or None, got {num_envs}.")
        self.task_name = dyne_envs.task_entry(task).name
        self.num_envs = 1 if num_envs is None else num_envs
        self.from_pixels = from_pixels
        self.physics_state = physics_state
        self.image_size = image_size
        # Each simulation owns its model: resets move the target by editing the model.
        self._physics = [dyne_envs.make_physics(task) for _ in range(self.num_envs)]
        self._tasks = [dyne_envs.make_task(task) for _ in range(self.num_envs)]
        self._models = [p.model.ptr for p in self._physics]
        self._datas = [p.data.ptr for p in self._physics]
        self._renderer = (
            FrameRenderer(self._models[0], image_size, image_size) if from_pixels else None
        )
        self._nu = self._models[0].nu
        self._obs_dim = self._observation(0).shape[0]
        self._state_dim = self._models[0].nq + self._models[0].nv
        self._make_specs()
        self.set_seed(0 if seed is None else seed)

    # -- specs ---------------------------------------------------------------------------------
    def _make_specs(self) -> None:
        shape = self.batch_size
        observation = {}
        if self.from_pixels:
            size = self.image_size
            observation["pixels"] = Bounded(
                0, 255, shape=(*shape, 3, size, size), dtype=torch.uint8, device=self.device
            )
        else:
            observation["observation"] = Unbounded(
                (*shape, self._obs_dim), dtype=torch.float32, device=self.device
            )
        if self.physics_state:
            observation["physics_state"] = Unbounded(
                (*shape, self._state_dim), dtype=torch.float32, device=self.device
            )
        self.observation_spec = Composite(observation, shape=shape, device=self.device)
        self.action_spec = Bounded(
            -1.0, 1.0, shape=(*shape, self._nu), dtype=torch.float32, device=self.device
        )
        self.reward_spec = Unbounded((*shape, 1), dtype=torch.float32, device=self.device)

    # -- simulation ----------------------------------------------------------------------------
    def _observation(self, i: int) -> np.ndarray:
        return np.concatenate(list(self._tasks[i].get_observation(self._physics[i]).values()))

    def _observe(self, indices) -> dict[str, np.ndarray]:
        """Observations of the simulations in ``indices`` as batched numpy arrays."""
        out = {}
        if self.from_pixels:
            size = self.image_size
            frames = np.empty((len(indices), size, size, 3), dtype=np.uint8)
            for row, i in enumerate(indices):
                self._renderer.render(self._datas[i], out=frames[row])
            out["pixels"] = frames.transpose(0, 3, 1, 2)
        else:
            out["observation"] = np.stack([self._observation(i) for i in indices])
        if self.physics_state:
            out["physics_state"] = np.stack([self._physics[i].state_vector() for i in indices])
        return out

    def _to_tensordict(self, arrays: dict[str, np.ndarray]) -> TensorDict:
        tensors = {}
        for key, value in arrays.items():
            tensor = torch.from_numpy(np.ascontiguousarray(value))
            if tensor.dtype == torch.float64:
                tensor = tensor.to(torch.float32)
            tensors[key] = tensor.reshape(*self.batch_size, *tensor.shape[1:])
        return TensorDict(tensors, batch_size=self.batch_size).to(self.device)

    def _step(self, tensordict: TensorDictBase) -> TensorDictBase:
        action = self._validated_action(tensordict.get("action"))
        rewards = np.empty(self.num_envs, dtype=np.float32)
        for i in range(self.num_envs):
            task, physics = self._tasks[i], self._physics[i]
            task.before_step(action[i], physics)
            rewards[i] = task.get_reward(physics)
            # dm_control's Physics.step for RK4 is mj_step followed by mj_step1 (so positions
            # and the camera match the new state); calling them directly saves ~18 us per step.
            mujoco.mj_step(self._models[i], self._datas[i], FRAME_SKIP)
            mujoco.mj_step1(self._models[i], self._datas[i])
        arrays = self._observe(range(self.num_envs))
        self._check_finite(arrays)
        arrays["reward"] = rewards[:, None]
        out = self._to_tensordict(arrays)
        done = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        out.set("done", done)
        out.set("terminated", done.clone())
        return out

    def _reset(self, tensordict: TensorDictBase | None = None, **kwargs) -> TensorDictBase:
        reset = None if tensordict is None else tensordict.get("_reset", None)
        if reset is None:
            indices = range(self.num_envs)
        else:
            indices = torch.nonzero(reset.reshape(self.num_envs).cpu()).flatten().tolist()
        for i in indices:
            with self._physics[i].reset_context():
                self._tasks[i].initialize_episode(self._physics[i])
        # Entries of environments that were not reset are returned unchanged (current state).
        out = self._to_tensordict(self._observe(range(self.num_envs)))
        done = torch.zeros((*self.batch_size, 1), dtype=torch.bool, device=self.device)
        out.set("done", done)
        out.set("terminated", done.clone())
        return out

    def _validated_action(self, action: torch.Tensor) -> np.ndarray:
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

    def _check_finite(self, arrays: dict[str, np.ndarray]) -> None:
        for key in ("observation", "physics_state"):
            if key in arrays and not np.isfinite(arrays[key]).all():
                raise RuntimeError(
                    f"{self.task_name}: the simulation diverged ({key} is not finite). Reset the "
                    "environment; if it recurs, the actions are probably far outside [-1, 1]."
                )

    def _set_seed(self, seed: int | None) -> None:
        # Independent streams per simulation; the same seed gives the same batch of episodes.
        children = np.random.SeedSequence(seed).spawn(self.num_envs)
        for task, child in zip(self._tasks, children, strict=True):
            task.random.seed(child.generate_state(1)[0])

    # -- access for tools (rendering videos, fidelity checks) ---------------------------------
    @property
    def physics(self) -> list:
        """The dm_control ``Physics`` of each simulation."""
        return self._physics

    def close(self, *, raise_if_closed: bool = True) -> None:
        if self._renderer is not None:
            self._renderer.close()
            self._renderer = None
        super().close(raise_if_closed=raise_if_closed)
