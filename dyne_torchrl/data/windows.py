"""Random-behaviour datasets of k-step windows, the training data of the DynE embedding (SPEC §2).

The behaviour policy (``embedding.behaviour``) draws every raw action uniformly from the action
box (``uniform``, the reference's), or follows an Ornstein-Uhlenbeck process per env and action
dimension, clipped to the box (``ou``, :mod:`dyne_torchrl.data.behaviour`): temporally correlated
actions, whose windows hold a torque for several steps where independent uniform draws average
out within a window (see ``OU_THETA`` for what it does to HalfCheetah). Each episode of
``episode_steps`` steps is cut into consecutive windows of ``k`` actions; a window holds the
actions ``a_{1:k}`` and the ``k + 1`` physical states ``s_t .. s_{t+k}`` (``qpos ++ qvel``, not
the observation).

Reference quirk kept on purpose: the whole window is delta-coded (row ``j`` becomes
``s_{t+j} - s_t``, so row 0 is identically zero) and every row is whitened with one mean/std
pooled over all ``k + 1`` rows of all windows (a zero std replaced by 1). The predictor's
"state" is then whitened row 0 -- a constant -- and it predicts the whitened change
``row k`` from the latent action alone. ``predictor_state="real"`` instead conditions it on the
whitened real ``s_t``, which is what eq. 1 says once e_s is removed.

Datasets are cached as memory-mapped TensorDicts under a directory keyed by everything that
determines their content (see :mod:`dyne_torchrl.cache`).
"""

from __future__ import annotations

import math
import os
from dataclasses import dataclass
from pathlib import Path
from typing import Any, Literal

import torch
from tensordict import TensorDict
from tqdm import tqdm

from dyne_torchrl.cache import build_or_load
from dyne_torchrl.data.behaviour import (
    BEHAVIOURS,
    OU_SIGMA,
    OU_THETA,
    OrnsteinUhlenbeckBehaviour,
)
from dyne_torchrl.envs import GYM_TASKS, make_env

#: Bump when the generation or storage format changes, so that old caches are not reused.
FORMAT_VERSION = 1

PredictorState = Literal["reference", "real"]


def delta_code(states: torch.Tensor) -> torch.Tensor:
    """Row ``j`` of each window becomes ``s_{t+j} - s_t`` (states of shape ``(*B, k+1, D)``)."""
    return states - states[..., :1, :]


def whitening_stats(rows: torch.Tensor) -> tuple[torch.Tensor, torch.Tensor]:
    """Per-dimension mean and std over every leading dimension; a zero std becomes 1.

    A constant coordinate (e.g. row 0 of delta-coded windows when it is whitened alone) would
    otherwise divide by zero.
    """
    rows = rows.reshape(-1, rows.shape[-1])
    mean, std = rows.mean(0), rows.std(0)
    return mean, torch.where(std == 0, torch.ones_like(std), std)


def cut_windows(
    states: torch.Tensor, actions: torch.Tensor, k: int
) -> tuple[torch.Tensor, torch.Tensor]:
    """Cuts episodes into consecutive, non-overlapping windows of ``k`` actions.

    Args:
        states: ``(E, T + 1, D)``, the states ``s_0 .. s_T`` of E episodes.
        actions: ``(E, T, A)``, the actions taken between them.
        k: window length; the last ``T mod k`` steps of each episode are dropped.

    Returns:
        window states ``(E * (T // k), k + 1, D)`` (consecutive windows share their boundary
        state) and window actions ``(E * (T // k), k, A)``, episode-major.
    """
    episodes, steps, action_dim = actions.shape
    per_episode = steps // k
    window_states = states[:, : per_episode * k + 1].unfold(1, k + 1, k).transpose(-1, -2)
    window_actions = actions[:, : per_episode * k].reshape(episodes, per_episode, k, action_dim)
    return window_states.flatten(0, 1), window_actions.flatten(0, 1)


def generate_windows(
    task: str,
    *,
    k: int,
    size: int,
    seed: int,
    num_envs: int = 100,
    episode_steps: int = 100,
    behaviour: str = "uniform",
    ou_theta: float = OU_THETA,
    ou_sigma: float = OU_SIGMA,
) -> TensorDict:
    """Rolls ``task`` with random actions of ``behaviour`` and returns the raw windows.

    ``uniform``: each action uniform in the action box; ``ou``: the
    :class:`OrnsteinUhlenbeckBehaviour` of ``ou_theta`` and ``ou_sigma``. Episodes are rolled
    ``num_envs`` at a time (a batched env), ``episode_steps`` steps a round. An episode that ends
    earlier (Hopper terminates) is cut there and a new one starts; windows never cross an episode
    end (the last ``length mod k`` steps of each episode are dropped). The env and the action
    draws are seeded from ``seed`` inside a forked RNG, so the result depends on the arguments
    only and the caller's global RNG is left untouched.

    Returns:
        a TensorDict of batch size ``[size]`` with ``"action_sequence"`` ``(k, A)`` and
        ``"state"`` ``(k + 1, D)``: raw ``qpos ++ qvel`` for the reacher tasks, the observation
        for gymnasium's (:mod:`dyne_torchrl.envs.gym_tasks`).
    """
    per_episode = episode_steps // k
    if per_episode == 0:
        raise ValueError(f"k={k} is longer than an episode ({episode_steps} steps).")
    if behaviour not in BEHAVIOURS:
        raise ValueError(f"behaviour must be one of {', '.join(BEHAVIOURS)}, got {behaviour!r}.")
    gym = task in GYM_TASKS
    state_key = "observation" if gym else "physics_state"
    num_envs = min(num_envs, math.ceil(size / per_episode))
    states, actions, count = [], [], 0
    with (
        torch.random.fork_rng(devices=[]),
        tqdm(total=size, desc=f"{task} windows", unit="window") as progress,
    ):
        torch.manual_seed(seed)
        env = make_env(
            task=task,
            obs="state",
            num_envs=num_envs,
            seed=seed,
            physics_state=not gym,
            max_episode_steps=episode_steps,
        )
        policy = None  # uniform: the rollout's own draws from the action spec
        if behaviour == "ou":
            space = env.action_spec.space
            policy = OrnsteinUhlenbeckBehaviour(space.low, space.high, ou_theta, ou_sigma, seed)
        try:
            while count < size:
                # Ended episodes are reset inside the rollout: the next row starts a new one.
                rollout = env.rollout(episode_steps, policy, break_when_any_done=False)
                for row in rollout.unbind(0):
                    for first, last in episode_spans(row["next", "done"].reshape(-1)):
                        if last - first < k:
                            continue  # too short for one window
                        episode_states = torch.cat(
                            [row[state_key][first:last], row["next", state_key][last - 1 : last]]
                        )
                        window_states, window_actions = cut_windows(
                            episode_states[None], row["action"][None, first:last], k
                        )
                        states.append(window_states)
                        actions.append(window_actions)
                        count += window_states.shape[0]
                progress.update(min(count, size) - progress.n)
        finally:
            env.close()
    return TensorDict(
        {"action_sequence": torch.cat(actions)[:size], "state": torch.cat(states)[:size]},
        batch_size=[size],
    )


def episode_spans(done: torch.Tensor) -> list[tuple[int, int]]:
    """``[first, last)`` step ranges of the episodes in one env's rollout (``done`` per step);
    the last span may be an unfinished episode."""
    ends = (torch.nonzero(done).flatten() + 1).tolist()
    if not ends or ends[-1] != done.numel():
        ends.append(done.numel())
    return list(zip([0, *ends[:-1]], ends, strict=True))


def whiten_windows(raw: TensorDict) -> TensorDict:
    """Adds the delta-coded, pooled-whitened ``"window"`` and returns the whitening statistics.

    Returns:
        a TensorDict (batch size ``[]``) with ``delta_mean``/``delta_std`` (pooled over all
        ``k + 1`` delta-coded rows, the reference's whitening) and ``state_mean``/``state_std``
        (over the real ``s_t``, used by ``predictor_state="real"``).
    """
    deltas = delta_code(raw["state"])
    delta_mean, delta_std = whitening_stats(deltas)
    state_mean, state_std = whitening_stats(raw["state"][:, 0])
    raw.set("window", (deltas - delta_mean) / delta_std)
    return TensorDict(
        {
            "delta_mean": delta_mean,
            "delta_std": delta_std,
            "state_mean": state_mean,
            "state_std": state_std,
        }
    )


@dataclass
class WindowDataset:
    """A window dataset ready for :class:`~dyne_torchrl.objectives.dyne.DynELoss`.

    Attributes:
        windows: batch size ``[size]``; stored entries ``"action_sequence"`` ``(k, A)``,
            ``"state"`` ``(k + 1, D)`` (raw) and ``"window"`` ``(k + 1, D)`` (delta-coded,
            whitened), plus the derived ``"target_delta"`` (whitened row k) and
            ``"predictor_state"`` (whitened row 0, or the whitened real ``s_t``).
        stats: the whitening statistics (see :func:`whiten_windows`).
        path: the cache directory it was read from, if any.
    """

    windows: TensorDict
    stats: TensorDict
    path: Path | None = None

    @property
    def action_dim(self) -> int:
        return self.windows["action_sequence"].shape[-1]

    @property
    def state_dim(self) -> int:
        return self.windows["state"].shape[-1]


def training_view(
    stored: TensorDict, stats: TensorDict, predictor_state: PredictorState
) -> TensorDict:
    """Adds the loss inputs to stored windows (a shallow copy; the stored data is untouched).

    ``"target_delta"`` is whitened row k; ``"predictor_state"`` is whitened row 0 for
    ``"reference"`` and the real ``s_t`` whitened with its own statistics for ``"real"``.
    """
    windows = stored.copy()
    windows.set("target_delta", windows["window"][:, -1])
    if predictor_state == "reference":
        windows.set("predictor_state", windows["window"][:, 0])
    else:
        windows.set(
            "predictor_state", (windows["state"][:, 0] - stats["state_mean"]) / stats["state_std"]
        )
    return windows


def window_dataset_key(
    task: str,
    *,
    k: int,
    size: int,
    seed: int,
    num_envs: int,
    episode_steps: int,
    behaviour: str = "uniform",
    ou_theta: float = OU_THETA,
    ou_sigma: float = OU_SIGMA,
) -> dict[str, Any]:
    """Everything that determines a window dataset's content (the cache key).

    ``policy`` names the behaviour; the OU parameters enter only with ``behaviour="ou"``, so that
    the uniform datasets made before the behaviour was a setting keep their keys.
    """
    key = {
        "format": FORMAT_VERSION,
        "task": task,
        "k": k,
        "size": size,
        "seed": seed,
        "num_envs": num_envs,
        "episode_steps": episode_steps,
        "obs": "physics_state",
        "policy": behaviour,
    }
    if behaviour == "ou":
        key.update(ou_theta=ou_theta, ou_sigma=ou_sigma)
    return key


def make_window_dataset(
    task: str,
    *,
    k: int = 4,
    size: int = 100_000,
    seed: int = 0,
    num_envs: int = 100,
    episode_steps: int = 100,
    behaviour: str = "uniform",
    ou_theta: float = OU_THETA,
    ou_sigma: float = OU_SIGMA,
    predictor_state: PredictorState = "reference",
    cache_dir: str | os.PathLike | None = None,
) -> WindowDataset:
    """The random-behaviour window dataset of ``task``, generated or read from the cache.

    With ``cache_dir``, the dataset is stored as a memory-mapped TensorDict in
    ``<cache_dir>/windows-<hash of the settings>`` and a later call with the same settings
    reuses it. ``behaviour``, ``ou_theta`` and ``ou_sigma``: see :func:`generate_windows`.
    ``predictor_state`` only changes the derived view, not the stored data.
    """
    if predictor_state not in ("reference", "real"):
        raise ValueError(f"predictor_state must be 'reference' or 'real', got {predictor_state!r}.")
    settings = {
        "k": k,
        "size": size,
        "seed": seed,
        "num_envs": num_envs,
        "episode_steps": episode_steps,
        "behaviour": behaviour,
        "ou_theta": ou_theta,
        "ou_sigma": ou_sigma,
    }
    key = window_dataset_key(task, **settings)

    def generate() -> TensorDict:
        raw = generate_windows(task, **settings)
        stats = whiten_windows(raw)
        return TensorDict({"windows": raw, "stats": stats})

    if cache_dir is None:
        data = generate()
        return WindowDataset(
            training_view(data["windows"], data["stats"], predictor_state), data["stats"]
        )

    def build(path: Path) -> None:
        generate().memmap_(path / "data")

    def load(path: Path, manifest: dict[str, Any]) -> WindowDataset:
        data = TensorDict.load_memmap(path / "data")
        windows, stats = data["windows"], data["stats"]
        expected = {
            "action_sequence": (size, k),
            "state": (size, k + 1),
            "window": (size, k + 1),
        }
        for name, shape in expected.items():
            if tuple(windows[name].shape[:2]) != shape:
                raise ValueError(
                    f"{name!r} has shape {tuple(windows[name].shape)}, expected {shape}"
                )
        return WindowDataset(training_view(windows, stats, predictor_state), stats, path)

    return build_or_load(cache_dir, "windows", key, build, load)
