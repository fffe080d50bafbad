"""Random-behaviour k-step windows of pixel observations, the data of SA-DynE (SPEC §6).

Storage: every frame is stored once. An episode of ``T`` steps keeps its ``T + 1`` single RGB
frames (uint8, ``(3, H, W)``) and its ``T`` actions; the dataset is one uint8 tensor of shape
``(episodes, frames, 3, H, W)`` and one float tensor of actions. A window is a pair
``(episode, t)`` computed from its index, and the frame stacks it needs (the ``frame_stack``
frames ending at ``t`` for the state encoder, and those ending at ``t + k`` for the prediction
targets) are gathered when a batch is sampled. The reference instead stored ``k + 1`` float32
stacks per window (about 98 GB for 100k windows); see :func:`pixel_dataset_bytes`.

Stacks at an episode start: the frames before the first recorded one are copies of it, which is
what TorchRL's ``CatFrames`` (and so the pixel env of :func:`~dyne_torchrl.envs.make_env` that
the agent later sees) does at a reset. The reference instead filled the stack with 3 random-action
steps taken before ``t = 0``; ``warmup_steps=3`` records such steps (their frames are stored, no
window starts inside them), and the stacks at ``t < 3`` then hold real frames. The default,
``warmup_steps=0``, keeps the dataset's stacks identical to the ones the frozen encoder will be
fed during RL.

Windows start every ``stride`` steps (default ``k``: consecutive, non-overlapping windows as in
the reference and in :mod:`dyne_torchrl.data.windows`); ``stride=1`` draws every start from the
same frames, ``k`` times fewer episodes for the same number of windows.

Datasets are cached as memory-mapped TensorDicts (:mod:`dyne_torchrl.cache`), written
episode batch by episode batch straight into the memory map, so a dataset larger than the RAM
can be built and trained on.
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict
from torchrl.envs.utils import step_mdp
from tqdm import tqdm

from dyne_torchrl.cache import build_or_load
from dyne_torchrl.data.windows import window_dataset_key
from dyne_torchrl.envs import make_env

#: Bump when the generation or storage format changes, so that old caches are not reused.
FORMAT_VERSION = 1

#: Entries of a sampled batch: the stack at t, the action sequence, the stack at t + k.
PIXELS_KEY = "pixels"
ACTIONS_KEY = "action_sequence"
TARGET_KEY = "target_pixels"


def windows_per_episode(episode_steps: int, k: int, stride: int) -> int:
    """Windows of ``k`` actions starting every ``stride`` steps of an episode."""
    if k > episode_steps:
        raise ValueError(f"k={k} is longer than an episode ({episode_steps} steps).")
    return (episode_steps - k) // stride + 1


def stack_frame_indices(t: torch.Tensor, frame_stack: int, warmup_steps: int) -> torch.Tensor:
    """Indices into an episode's stored frames of the ``frame_stack`` frames ending at step ``t``.

    Stored frame ``warmup_steps + t`` is the observation at step ``t``; indices before the first
    stored frame are clamped to it (``CatFrames``' padding at a reset). Oldest frame first, as
    ``CatFrames`` stacks them. Shape ``(*t.shape, frame_stack)``.
    """
    offsets = torch.arange(1 - frame_stack, 1, device=t.device)
    return (t[..., None] + warmup_steps + offsets).clamp_min(0)


def pixel_dataset_bytes(
    size: int = 100_000,
    *,
    k: int = 4,
    stride: int | None = None,
    episode_steps: int = 100,
    warmup_steps: int = 0,
    image_size: int = 64,
    action_dim: int = 2,
    frame_stack: int = 4,
) -> dict[str, int]:
    """Bytes of a pixel window dataset (memory-mapped: the same in RAM and on disk).

    Returns:
        ``episodes``, ``frames`` (uint8 frames), ``actions`` (float32), ``total``, and for
        comparison ``reference_float32``: the reference's layout, ``k + 1`` float32 stacks of
        ``frame_stack`` frames per window.
    """
    stride = k if stride is None else stride
    episodes = math.ceil(size / windows_per_episode(episode_steps, k, stride))
    frame_bytes = 3 * image_size * image_size
    frames = episodes * (warmup_steps + episode_steps + 1) * frame_bytes
    actions = episodes * (warmup_steps + episode_steps) * action_dim * 4
    return {
        "episodes": episodes,
        "frames": frames,
        "actions": actions,
        "total": frames + actions,
        "reference_float32": size * (k + 1) * frame_stack * frame_bytes * 4,
    }


def generate_episodes(
    task: str,
    out: TensorDict,
    *,
    seed: int,
    num_envs: int,
    episode_steps: int,
    warmup_steps: int,
    image_size: int,
) -> None:
    """Rolls ``task`` with uniform random actions and writes every frame and action into ``out``.

    ``out`` has batch size ``[episodes]`` and entries ``"frames"``
    ``(episodes, warmup_steps + episode_steps + 1, 3, H, W)`` uint8 and ``"action"``
    ``(episodes, warmup_steps + episode_steps, A)``; it may be a memory map, which is then filled
    batch of episodes by batch of episodes. Episodes are rolled ``num_envs`` at a time, each from
    a fresh reset; the env and the action draws are seeded from ``seed`` inside a forked RNG.
    """
    episodes = out.batch_size[0]
    steps = warmup_steps + episode_steps
    num_envs = min(num_envs, episodes)
    with (
        torch.random.fork_rng(devices=[]),
        tqdm(total=episodes * (steps + 1), desc=f"{task} pixel episodes", unit="frame") as bar,
    ):
        torch.manual_seed(seed)
        env = make_env(
            task=task,
            obs="pixels",
            num_envs=num_envs,
            seed=seed,
            frame_stack=1,
            image_size=image_size,
            max_episode_steps=steps,
        )
        try:
            for first in range(0, episodes, num_envs):
                rows = slice(first, min(first + num_envs, episodes))
                used = rows.stop - rows.start
                td = env.reset()
                out["frames"][rows, 0] = td["pixels"][:used]
                bar.update(used)
                for step in range(steps):
                    td = env.rand_step(td)
                    if step < steps - 1 and td["next", "done"].any():
                        raise RuntimeError(
                            f"{task} ended an episode before {steps} steps: windows would "
                            "straddle a reset. Set episode_steps to the task's episode length."
                        )
                    out["action"][rows, step] = td["action"][:used]
                    out["frames"][rows, step + 1] = td["next", "pixels"][:used]
                    td = step_mdp(td)
                    bar.update(used)
        finally:
            env.close()


@dataclass
class PixelWindowDataset:
    """Pixel windows assembled on demand from frames stored once (see the module docstring).

    ``dataset[index]`` (an int64 tensor of window indices) returns a TensorDict of batch size
    ``index.shape`` with

    - ``"pixels"`` ``(3 * frame_stack, H, W)`` uint8: the stack ending at ``t``, the input of
      the state encoder (oldest frame first, like ``CatFrames``);
    - ``"action_sequence"`` ``(k, A)``: the actions ``a_t .. a_{t+k-1}``;
    - ``"target_pixels"`` ``(3 * frame_stack, H, W)`` uint8: the stack ending at ``t + k``.

    Windows are numbered episode-major: window ``i`` is episode ``i // per_episode`` at step
    ``(i % per_episode) * stride``.

    Attributes:
        episodes: batch size ``[episodes]``; ``"frames"`` and ``"action"`` (see
            :func:`generate_episodes`); memory-mapped when read from the cache.
        k, stride, warmup_steps, frame_stack: the window layout.
        size: the number of windows (the last episode may be partly used).
        path: the cache directory it was read from, if any.
    """

    episodes: TensorDict
    k: int
    stride: int
    warmup_steps: int
    frame_stack: int
    size: int
    path: Path | None = None

    def __len__(self) -> int:
        return self.size

    @property
    def episode_steps(self) -> int:
        return self.episodes["action"].shape[1] - self.warmup_steps

    @property
    def per_episode(self) -> int:
        return windows_per_episode(self.episode_steps, self.k, self.stride)

    @property
    def action_dim(self) -> int:
        return self.episodes["action"].shape[-1]

    @property
    def image_size(self) -> int:
        return self.episodes["frames"].shape[-1]

    def locate(self, index: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
        """The episode and the start step ``t`` of each window index."""
        if index.numel() and (index.min() < 0 or index.max() >= self.size):
            raise IndexError(f"window indices must lie in [0, {self.size}).")
        return index // self.per_episode, (index % self.per_episode) * self.stride

    def _stacks(self, episode: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        frames = self.episodes["frames"]
        index = stack_frame_indices(t, self.frame_stack, self.warmup_steps)
        # Advanced indexing copies (also out of a memory map): (*B, frame_stack, 3, H, W).
        return frames[episode[..., None], index].flatten(-4, -3)

    def _actions(self, episode: torch.Tensor, t: torch.Tensor) -> torch.Tensor:
        steps = t[..., None] + self.warmup_steps + torch.arange(self.k)
        return self.episodes["action"][episode[..., None], steps]

    def __getitem__(self, index: torch.Tensor) -> TensorDict:
        index = torch.as_tensor(index, dtype=torch.long)
        episode, t = self.locate(index)
        return TensorDict(
            {
                PIXELS_KEY: self._stacks(episode, t),
                ACTIONS_KEY: self._actions(episode, t),
                TARGET_KEY: self._stacks(episode, t + self.k),
            },
            batch_size=index.shape,
        )

    def action_windows(self) -> TensorDict:
        """Every window's ``"action_sequence"`` (batch size ``[size]``, in memory).

        This is the data the action decoder d_a is trained on (SPEC §3), without any pixels.
        """
        episode, t = self.locate(torch.arange(self.size))
        return TensorDict({ACTIONS_KEY: self._actions(episode, t)}, batch_size=[self.size])


def pixel_window_dataset_key(
    task: str, *, stride: int, warmup_steps: int, image_size: int, **settings: int
) -> dict[str, Any]:
    """Everything that determines the stored frames (the cache key): the state dataset's
    settings (``settings``: ``k``, ``size``, ``seed``, ``num_envs``, ``episode_steps``; see
    :func:`~dyne_torchrl.data.windows.window_dataset_key`) and the frames'.

    ``frame_stack`` is not in it: stacks are assembled when sampled, so every stack size reads
    the same stored frames.
    """
    frames = {"stride": stride, "warmup_steps": warmup_steps, "image_size": image_size}
    key = {**window_dataset_key(task, **settings), "format": FORMAT_VERSION, **frames}
    return {**key, "obs": "pixels"}


def make_pixel_window_dataset(
    task: str,
    *,
    k: int = 4,
    size: int = 100_000,
    stride: int | None = None,
    seed: int = 0,
    num_envs: int = 100,
    episode_steps: int = 100,
    warmup_steps: int = 0,
    image_size: int = 64,
    frame_stack: int = 4,
    cache_dir: str | os.PathLike | None = None,
) -> PixelWindowDataset:
    """The pixel window dataset of ``task``, generated or read from the cache.

    With ``cache_dir``, the episodes are written into a memory-mapped TensorDict in
    ``<cache_dir>/pixel_windows-<hash of the settings>`` and a later call with the same
    settings reuses it (whatever its ``frame_stack``). Without it, they are kept in memory.
    """
    stride = k if stride is None else stride
    if stride < 1:
        raise ValueError(f"stride must be a positive integer, got {stride}.")
    per_episode = windows_per_episode(episode_steps, k, stride)
    episodes = math.ceil(size / per_episode)
    steps = warmup_steps + episode_steps
    frames = {"stride": stride, "warmup_steps": warmup_steps, "image_size": image_size}
    settings = {"k": k, "size": size, "seed": seed, "num_envs": num_envs}
    key = pixel_window_dataset_key(task, **frames, **settings, episode_steps=episode_steps)
    # The action size is only known from the env; the shapes are fixed before any memory is
    # used (expanded zeros), so the memory map can be allocated and filled in place.
    probe = make_env(task=task, obs="state")
    action_dim = probe.action_spec.shape[-1]
    probe.close()
    template = TensorDict(
        {
            "frames": torch.zeros((), dtype=torch.uint8).expand(
                episodes, steps + 1, 3, image_size, image_size
            ),
            "action": torch.zeros(()).expand(episodes, steps, action_dim),
        },
        batch_size=[episodes],
    )

    def wrap(episodes_td: TensorDict, path: Path | None) -> PixelWindowDataset:
        return PixelWindowDataset(
            episodes_td, k, stride, warmup_steps, frame_stack, size, path=path
        )

    def fill(out: TensorDict) -> None:
        generate_episodes(
            task,
            out,
            seed=seed,
            num_envs=num_envs,
            episode_steps=episode_steps,
            warmup_steps=warmup_steps,
            image_size=image_size,
        )

    if cache_dir is None:
        episodes_td = template.apply(torch.empty_like)
        fill(episodes_td)
        return wrap(episodes_td, None)

    def build(path: Path) -> dict[str, Any]:
        out = template.memmap_like(path / "data", copy_existing=False)
        fill(out)
        return {"action_dim": action_dim, "episodes": episodes}

    def load(path: Path, manifest: dict[str, Any]) -> PixelWindowDataset:
        episodes_td = TensorDict.load_memmap(path / "data")
        for name in ("frames", "action"):
            if episodes_td[name].shape != template[name].shape:
                raise ValueError(
                    f"{name!r} has shape {tuple(episodes_td[name].shape)}, "
                    f"expected {tuple(template[name].shape)}"
                )
        return wrap(episodes_td, path)

    return build_or_load(cache_dir, "pixel_windows", key, build, load)
