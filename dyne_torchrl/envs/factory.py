"""``make_env``: the one way the library and scripts build an environment (Hydra ``env`` group)."""

from __future__ import annotations

from torchrl.envs import CatFrames, Compose, TransformedEnv

from dyne_envs import TASKS
from dyne_envs.base import EPISODE_STEPS
from dyne_torchrl.envs.gym_tasks import GYM_TASKS, make_gym_env
from dyne_torchrl.envs.reacher import ReacherEnv

OBSERVATION_KINDS = ("state", "pixels")


def make_env(
    task: str = "reacher_vertical",
    obs: str = "state",
    num_envs: int | None = None,
    seed: int | None = None,
    device=None,
    physics_state: bool = False,
    frame_stack: int = 4,
    image_size: int = 64,
    max_episode_steps: int = EPISODE_STEPS,
) -> TransformedEnv:
    """A reacher task as a TorchRL ``TransformedEnv``.

    - ``obs="state"``: ``observation`` float32 (11 for Vertical and Turn);
    - ``obs="pixels"``: ``pixels`` uint8 of ``frame_stack`` RGB frames stacked on the channel axis,
      (3 * frame_stack, image_size, image_size), by TorchRL's ``CatFrames``. At a reset the stack
      holds copies of the first frame (the DynE reference instead took 3 random steps to fill it).
    - always: ``step_count`` with truncation after ``max_episode_steps`` (never termination) and
      ``episode_reward``, kept by the base env with the semantics of TorchRL's ``StepCounter`` and
      ``RewardSum``.

    ``task`` may also be a gymnasium MuJoCo task of :data:`~dyne_torchrl.envs.gym_tasks.GYM_TASKS`
    (``halfcheetah``, ``hopper``; from states only), with the same keys; Hopper terminates.
    """
    if obs not in OBSERVATION_KINDS:
        raise ValueError(f"Unknown obs {obs!r}. Valid values: {', '.join(OBSERVATION_KINDS)}.")
    if task not in GYM_TASKS and task not in TASKS:
        valid = ", ".join(sorted([*TASKS, *GYM_TASKS]))
        raise ValueError(f"Unknown task {task!r}. Valid tasks: {valid}.")
    if task in GYM_TASKS:
        if obs != "state" or physics_state:
            raise ValueError(
                f"{task} runs from states only (obs=state): gymnasium's MuJoCo tasks have no "
                "pixel or physics-state observation here."
            )
        return make_gym_env(task, num_envs, seed, device, max_episode_steps)
    base = ReacherEnv(
        task,
        num_envs=num_envs,
        from_pixels=obs == "pixels",
        physics_state=physics_state,
        image_size=image_size,
        max_episode_steps=max_episode_steps,
        seed=seed,
        device=device,
    )
    transforms = []
    if obs == "pixels":
        transforms.append(CatFrames(N=frame_stack, dim=-3, in_keys=["pixels"]))
    return TransformedEnv(base, Compose(*transforms))


def action_size(task: str) -> int:
    """The size A of one raw action of ``task`` (its env's action spec): the bound k x A of a
    DynE latent, which the config checks read before anything is trained."""
    env = make_env(task)
    try:
        return int(env.action_spec.shape[-1])
    finally:
        env.close()
