"""The data: random-behaviour k-step windows, DynE-TD3's plan remainders, replay sampling.

The window datasets (SPEC §2) are cached on disk; the plan remainders are the data side of
eq. 4; the replay sampler feeds the lean update.
"""

from dyne_torchrl.data.plan_returns import PlanReturns
from dyne_torchrl.data.replay import ReplaySampler
from dyne_torchrl.data.windows import WindowDataset, make_window_dataset

__all__ = ["PlanReturns", "ReplaySampler", "WindowDataset", "make_window_dataset"]
