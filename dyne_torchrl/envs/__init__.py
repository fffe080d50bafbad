"""TorchRL glue for the reacher tasks: a natively batched env, the ``make_env`` factory, the
transform that observes through a frozen SA-DynE state encoder and the one that acts through
DynE's decoder."""

from dyne_torchrl.envs.action_sequence import ActionSequenceDecode
from dyne_torchrl.envs.factory import OBSERVATION_KINDS, action_size, make_env
from dyne_torchrl.envs.gym_tasks import GYM_TASKS
from dyne_torchrl.envs.reacher import ReacherEnv
from dyne_torchrl.envs.state_encoder import StateEncoderTransform

__all__ = [
    "GYM_TASKS",
    "OBSERVATION_KINDS",
    "ActionSequenceDecode",
    "ReacherEnv",
    "StateEncoderTransform",
    "action_size",
    "make_env",
]
