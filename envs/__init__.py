"""The DynE reacher family as dm_control-style tasks (SPEC §1), importable as ``dyne_envs``.

``load(name)`` returns a dm_control ``control.Environment``; importing the package also registers
``dyne/ReacherVertical-v2``, ``dyne/ReacherTurn-v2`` and ``dyne/ReacherPush-v2`` with gymnasium.

The folder is the project's top-level ``envs/``; it is installed as ``dyne_envs`` (pyproject's
``package-dir``) because a package named ``envs`` would clash with other projects' ``envs``. It
imports nothing of TorchRL: ``dyne_torchrl.envs`` adds the TorchRL side (batched envs, pixel and
frame-stack transforms, the state encoder and action-sequence decoder as env transforms, the
gymnasium MuJoCo tasks).
"""

from dyne_envs._gl import configure_gl_backend

# Must run before mujoco / dm_control are first imported: both read MUJOCO_GL at import time.
GL_BACKEND = configure_gl_backend()

from dyne_envs.gym_env import register_gymnasium_envs  # noqa: E402
from dyne_envs.registry import TASKS, TaskEntry, load, make_physics, make_task, task_entry  # noqa: E402

register_gymnasium_envs()

__all__ = ["GL_BACKEND", "TASKS", "TaskEntry", "load", "make_physics", "make_task", "task_entry"]
