"""TorchRL LossModules, one per equation group of the paper."""

from dyne_torchrl.objectives.decoder import DecoderLoss
from dyne_torchrl.objectives.dyne import DynELoss
from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss
from dyne_torchrl.objectives.iso_settings import IsoSettings
from dyne_torchrl.objectives.isometric import IsometricLoss
from dyne_torchrl.objectives.state_action import StateActionDynELoss

__all__ = [
    "DecoderLoss",
    "DynELoss",
    "DynETD3Loss",
    "IsoSettings",
    "IsometricLoss",
    "StateActionDynELoss",
]
