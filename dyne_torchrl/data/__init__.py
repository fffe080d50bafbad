"""Random-behaviour k-step window datasets (SPEC §2), cached on disk."""

from dyne_torchrl.data.windows import WindowDataset, make_window_dataset

__all__ = ["WindowDataset", "make_window_dataset"]
