"""Names of the tasks and constructors for their physics, task and dm_control environment."""

from __future__ import annotations

import dataclasses
import os

from dm_control.rl import control

from dyne_envs import base, reacher_push, reacher_turn, reacher_vertical


@dataclasses.dataclass(frozen=True)
class TaskEntry:
    """Everything needed to build one task."""

    name: str
    gym_id: str
    xml: str
    physics_cls: type[base.ReacherPhysics]
    task_cls: type[base.ReacherTask]

    @property
    def xml_path(self) -> str:
        return os.path.join(base.ASSETS_DIR, self.xml)


TASKS: dict[str, TaskEntry] = {
    entry.name: entry
    for entry in (
        TaskEntry(
            "reacher_vertical",
            "ReacherVertical-v2",
            "reacher_vertical.xml",
            reacher_vertical.Physics,
            reacher_vertical.ReacherVertical,
        ),
        TaskEntry(
            "reacher_turn",
            "ReacherTurn-v2",
            "reacher_turn.xml",
            reacher_turn.Physics,
            reacher_turn.ReacherTurn,
        ),
        TaskEntry(
            "reacher_push",
            "ReacherPush-v2",
            "reacher_push.xml",
            reacher_push.Physics,
            reacher_push.ReacherPush,
        ),
    )
}

# The DynE/gym ids are accepted too, so `ReacherTurn-v2` and `reacher_turn` name the same task.
_ALIASES = {entry.gym_id.lower(): entry.name for entry in TASKS.values()}


def task_entry(name: str) -> TaskEntry:
    """Look a task up by name (``reacher_vertical``) or DynE id (``ReacherVertical-v2``)."""
    key = name.lower().removeprefix("dyne/")
    key = _ALIASES.get(key, key)
    if key not in TASKS:
        raise ValueError(f"Unknown task {name!r}. Valid tasks: {', '.join(sorted(TASKS))}.")
    return TASKS[key]


def make_physics(name: str) -> base.ReacherPhysics:
    """A fresh Physics of the task (its own copy of the model: resets edit the target)."""
    entry = task_entry(name)
    return entry.physics_cls.from_xml_path(entry.xml_path)


def make_task(name: str, random=None) -> base.ReacherTask:
    """The task logic, with its own random state (an int seed, a RandomState or None)."""
    return task_entry(name).task_cls(random=random)


def load(name: str, random=None, environment_kwargs: dict | None = None) -> control.Environment:
    """A dm_control ``control.Environment`` of the task: 100 steps of 2 physics steps each."""
    kwargs = {"time_limit": base.EPISODE_STEPS * base.CONTROL_TIMESTEP}
    kwargs.update(environment_kwargs or {})
    return control.Environment(
        make_physics(name),
        make_task(name, random=random),
        n_sub_steps=base.FRAME_SKIP,
        **kwargs,
    )
