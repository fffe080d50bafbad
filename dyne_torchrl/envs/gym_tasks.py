"""gymnasium's MuJoCo tasks in the pipeline: the seed's future work ("the embedding from more
complex environments, such as hopper, halfcheetah of MuJoCo").

Each task is TorchRL's ``GymEnv`` (``SerialEnv`` of them when batched: one process, as the
reacher envs, since worker processes only compete for this machine's cores) with the transforms
the pipeline reads: float32 observations (``DoubleToFloat``), ``step_count`` (``StepCounter``,
truncating at ``max_episode_steps``) and ``episode_reward`` (``RewardSum``), the keys and
semantics :class:`~dyne_torchrl.envs.ReacherEnv` has. Everything that depends on the task (action
and observation sizes, hence the embedding, decoder and networks) is read from the specs.

Hopper terminates (it falls): ``terminated`` ends the episode, and a k-step plan with it
(:class:`~dyne_torchrl.data.plan_returns.PlanReturns` closes the plan there and the target stops
bootstrapping). The embedding's windows never cross an episode end
(:func:`~dyne_torchrl.data.windows.generate_windows`). The state the DynE predictor targets is
the observation (gymnasium's, which leaves out the x position of the torso).
"""

from __future__ import annotations

import functools

from torchrl.envs import (
    Compose,
    DoubleToFloat,
    GymEnv,
    RewardSum,
    SerialEnv,
    StepCounter,
    TransformedEnv,
)

#: Our task names and their gymnasium ids.
GYM_TASKS = {"halfcheetah": "HalfCheetah-v5", "hopper": "Hopper-v5"}
#: Their time limit, gymnasium's: 1000 steps.
GYM_EPISODE_STEPS = 1000


def make_gym_env(
    task: str,
    num_envs: int | None = None,
    seed: int | None = None,
    device=None,
    max_episode_steps: int = GYM_EPISODE_STEPS,
) -> TransformedEnv:
    """``task`` (a key of :data:`GYM_TASKS`) as a TorchRL env, batch ``[num_envs]`` or ``[]``."""
    if task not in GYM_TASKS:
        raise ValueError(f"Unknown gym task {task!r}. Valid values: {', '.join(GYM_TASKS)}.")
    if num_envs is not None and num_envs < 1:
        raise ValueError(f"num_envs must be a positive integer or None, got {num_envs}.")
    make = functools.partial(GymEnv, GYM_TASKS[task], device="cpu")
    base = make() if num_envs is None else SerialEnv(num_envs, make)
    env = TransformedEnv(
        base,
        Compose(
            DoubleToFloat(),
            StepCounter(max_steps=max_episode_steps),
            RewardSum(in_keys=["reward"], out_keys=["episode_reward"]),
        ),
    )
    if device is not None:
        env = env.to(device)
    env.set_seed(0 if seed is None else seed)
    return env
