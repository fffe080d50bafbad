"""TensorDictModules: the DynE embedding learners, TD3 networks and the plan executor."""

from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder, DynamicsPredictor
from dyne_torchrl.modules.agents import Actor, Critic, make_actor, make_critic
from dyne_torchrl.modules.plan import PlanExecutor, plan_primer

__all__ = [
    "ActionDecoder",
    "ActionEncoder",
    "Actor",
    "Critic",
    "DynamicsPredictor",
    "PlanExecutor",
    "make_actor",
    "make_critic",
    "plan_primer",
]
