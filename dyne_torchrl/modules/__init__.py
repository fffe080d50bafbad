"""TensorDictModules: the DynE embedding learners (from states and pixels), TD3 networks (with
conv encoders for pixel TD3) and the plan executor."""

from dyne_torchrl.modules.action_embedding import ActionDecoder, ActionEncoder, DynamicsPredictor
from dyne_torchrl.modules.agents import (
    Actor,
    Critic,
    Encoded,
    PixelEncoder,
    make_actor,
    make_critic,
)
from dyne_torchrl.modules.plan import PlanExecutor, plan_primer
from dyne_torchrl.modules.state_action import (
    ConvTrunk,
    FramePredictor,
    StateActionDynE,
    StateEncoder,
)

__all__ = [
    "ActionDecoder",
    "ActionEncoder",
    "Actor",
    "ConvTrunk",
    "Critic",
    "DynamicsPredictor",
    "Encoded",
    "FramePredictor",
    "PixelEncoder",
    "PlanExecutor",
    "StateActionDynE",
    "StateEncoder",
    "make_actor",
    "make_critic",
    "plan_primer",
]
