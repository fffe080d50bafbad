"""Random-behaviour k-step window datasets (SPEC §2), cached on disk, and the plan remainders
of DynE-TD3's replay data (eq. 4)."""

from dyne_torchrl.data.plan_returns import PlanReturns
from dyne_torchrl.data.windows import WindowDataset, make_window_dataset

__all__ = ["PlanReturns", "WindowDataset", "make_window_dataset"]
