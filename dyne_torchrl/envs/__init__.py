"""TorchRL glue for the reacher tasks: a natively batched env and the ``make_env`` factory."""

from dyne_torchrl.envs.factory import OBSERVATION_KINDS, make_env
from dyne_torchrl.envs.reacher import ReacherEnv

__all__ = ["OBSERVATION_KINDS", "ReacherEnv", "make_env"]
