"""The order of variants in legends and tables, and the ids of tasks.

A variant's name comes from its run's config (:func:`dyne_torchrl.config.naming.variant_name`,
read by :func:`dyne_torchrl.results.runs.read_run`), the same name as its wandb group and
run directory.
"""

from __future__ import annotations

from dyne_envs import TASKS
from dyne_torchrl.config.naming import VARIANTS
from dyne_torchrl.envs.gym_tasks import GYM_TASKS


class ResultsError(RuntimeError):
    """The runs of a sweep cannot be read or combined."""


def variant_sort_key(variant: str) -> tuple[int, str]:
    """Table and legend order: the seed's variants in ``VARIANTS`` order, each kind's weights
    after its paper-weight run."""
    base = variant.split(" (")[0]
    return (VARIANTS.index(base) if base in VARIANTS else len(VARIANTS), variant)


def env_title(env: str) -> str:
    """The id of a task (``ReacherVertical-v2``, ``Hopper-v5``), or ``env`` itself if it is not
    ours."""
    if env in TASKS:
        return TASKS[env].gym_id
    return GYM_TASKS.get(env, env)


def env_order(env: str) -> tuple[int, str]:
    """Environments sort as ours in the registry's order (ReacherVertical first), others last."""
    return (list(TASKS).index(env) if env in TASKS else len(TASKS), env)
