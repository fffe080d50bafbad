"""Replay sampling for the lean update: uniform batches of a replay buffer as plain tensors.

Only the entries the update reads are copied.
"""

from __future__ import annotations

import torch
from tensordict import NestedKey
from torchrl.data import TensorDictReplayBuffer


class ReplaySampler:
    """Uniform samples of a TorchRL replay buffer, as a dict of the tensors an update reads.

    The same distribution as the buffer's ``RandomSampler`` (``randint`` over the filled
    length), indexing the storage's tensors directly instead of building a TensorDict of every
    stored entry: about 25 us instead of 115 us per batch of 100 here.

    Args:
        buffer: the replay buffer (a ``LazyTensorStorage``), filled or not yet.
        roles: the name of each tensor the update reads, and its key in the stored entries.
        batch_size: rows a sample.
    """

    def __init__(
        self, buffer: TensorDictReplayBuffer, roles: dict[str, NestedKey], batch_size: int
    ):
        self.buffer, self.roles, self.batch_size = buffer, dict(roles), int(batch_size)
        self._source = None
        self._leaves: dict[str, torch.Tensor] = {}

    def __call__(self) -> dict[str, torch.Tensor]:
        storage = self.buffer.storage
        # TorchRL has no public handle on the storage's TensorDict: `storage.get(slice(None))`
        # builds a new view each call, which costs what this sampler saves. `_storage` is
        # allocated once by LazyTensorStorage and then written in place.
        data = storage._storage
        if data is not self._source:  # first call, or storage reloaded (resume)
            self._leaves = {role: data.get(key) for role, key in self.roles.items()}
            self._source = data
        filled = len(storage)
        index = torch.randint(0, filled, (self.batch_size,), device=data.device)
        return {role: tensor.index_select(0, index) for role, tensor in self._leaves.items()}


__all__ = ["ReplaySampler"]
