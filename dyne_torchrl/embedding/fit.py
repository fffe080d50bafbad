"""The training loop of every embedding stage: batches, one optimizer step, epochs with hooks.

A stage (:class:`Stage`) is its loss modules (summed ``loss_*`` entries: DynE's eq. 1-2, SA-DynE's
loss, the decoder's eq. 3, the isometric eq. 8 / 10), its optimizer and its batch sampler;
:func:`fit` runs it for a number of epochs, logging each epoch's mean of every entry, and calls the
stage's per-epoch hooks (SA-DynE: its KL schedule, the reconstruction PNGs, the progress saves).
"""

from __future__ import annotations

import logging
import time
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass

import torch
from tensordict import TensorDict
from torchrl.objectives import LossModule
from tqdm import tqdm
from tqdm.contrib.logging import logging_redirect_tqdm

logger = logging.getLogger(__name__)


def forked_rng(device: torch.device):
    """A context in which training may seed the global RNG: forking it keeps the caller's random
    stream the same whether the embedding was trained or read from the cache."""
    if device.type == "cpu":
        return torch.random.fork_rng(devices=[])
    return torch.random.fork_rng(devices=[device], device_type=device.type)


class WindowBatches:
    """Batches of windows drawn without replacement, reshuffled once the data is exhausted.

    This matches the reference, which iterates a shuffled loader over the cached windows. The
    order is exactly that of TorchRL's ``TensorDictReplayBuffer`` with
    ``SamplerWithoutReplacement(drop_last=True)`` and the same generator (a ``randperm`` of the
    windows, cut into consecutive batches, redrawn when less than a batch is left; a test checks
    it), but a batch is a few index operations on tensors held in memory: 0.05 ms instead of
    about 2.8 ms through the replay buffer here, which was 40% of an embedding training step.
    """

    def __init__(self, windows: TensorDict, batch_size: int, seed: int, device: torch.device):
        # In memory on `device` (a cached dataset is memory-mapped): 100k windows are ~25 MB.
        windows = windows.to(device)
        self.windows = windows.clone() if windows.is_memmap() else windows
        self._leaves = dict(self.windows.items(include_nested=True, leaves_only=True))
        self.batch_size, self.size = int(batch_size), len(self.windows)
        if self.size < self.batch_size:
            raise ValueError(
                f"{self.size} windows cannot fill a batch of {self.batch_size}: lower "
                "embedding.batch_size or raise embedding.dataset_size."
            )
        self.generator = torch.Generator().manual_seed(seed)
        self._order = torch.empty(0, dtype=torch.long)

    def sample(self) -> TensorDict:
        if self._order.numel() < self.batch_size:  # drop_last: the remainder is never used
            self._order = torch.randperm(self.size, generator=self.generator)
        index, self._order = self._order[: self.batch_size], self._order[self.batch_size :]
        index = index.to(self.windows.device)
        batch = {key: value[index] for key, value in self._leaves.items()}
        return TensorDict(batch, batch_size=[self.batch_size], device=self.windows.device)


def total_loss(losses: TensorDict) -> torch.Tensor:
    """The sum of every ``loss_*`` entry: how the DynE, decoder and isometric terms compose."""
    return sum(value for key, value in losses.items() if key.startswith("loss_"))


def fit_step(
    loss_modules: Iterable[LossModule], optimizer: torch.optim.Optimizer, batch: TensorDict
) -> TensorDict:
    """One optimizer step on the summed ``loss_*`` terms; returns every entry the losses wrote."""
    losses = TensorDict()
    for loss_module in loss_modules:
        losses.update(loss_module(batch))
    optimizer.zero_grad(set_to_none=True)
    total_loss(losses).backward()
    optimizer.step()
    return losses


@dataclass
class Stage:
    """One training stage: its losses, optimizer and batch sampler (what :func:`fit` runs).

    Attributes:
        losses, optimizer, sample: one step is ``fit_step(losses, optimizer, sample())``.
        before_epoch: called with the epoch number (from 1) before its steps.
        after_epoch: called with the epoch, its means and its training seconds (steps and
            sampling, nothing else); the entries it adds to the means are logged with them.
    """

    losses: list[LossModule]
    optimizer: torch.optim.Optimizer
    sample: Callable[[], TensorDict]
    before_epoch: Callable[[int], None] | None = None
    after_epoch: Callable[[int, dict[str, float], float], None] | None = None


def fit(
    stage: Stage,
    epochs: int,
    steps_per_epoch: int,
    name: str,
    first_epoch: int = 1,
    shown: Sequence[str] | None = None,
    steps_setting: str = "more steps per epoch",
) -> dict[str, float]:
    """Minimizes the summed ``loss_*`` terms of ``stage`` for epochs ``first_epoch..epochs``.

    Args:
        stage: the losses, optimizer, sampler and hooks.
        epochs, steps_per_epoch: the schedule; ``first_epoch > 1`` continues a stopped one.
        name: the stage's name in the progress bar and the log.
        shown: the entries on the progress bar (default: all).
        steps_setting: the fix named when an epoch has no step (the settings that make it).

    Returns:
        the last epoch's mean of every entry the losses return (and the hook adds).
    """
    if steps_per_epoch < 1:
        raise ValueError(
            f"The {name} stage has {steps_per_epoch} steps an epoch: set {steps_setting}."
        )
    means: dict[str, float] = {}
    # Log lines go through tqdm so that they do not break the progress bar.
    with logging_redirect_tqdm():
        progress = tqdm(
            range(first_epoch, epochs + 1),
            desc=name,
            unit="epoch",
            initial=first_epoch - 1,
            total=epochs,
        )
        for epoch in progress:
            if stage.before_epoch is not None:
                stage.before_epoch(epoch)
            start = time.perf_counter()
            sums = None
            for _ in range(steps_per_epoch):
                losses = fit_step(stage.losses, stage.optimizer, stage.sample())
                # Detached sums, read once an epoch: no graph kept, no device sync per step.
                sums = losses.detach() if sums is None else sums + losses.detach()
            means = {key: value.item() / steps_per_epoch for key, value in sums.items()}
            if stage.after_epoch is not None:
                stage.after_epoch(epoch, means, time.perf_counter() - start)
            keys = means if shown is None else shown
            progress.set_postfix({key: f"{means[key]:.4g}" for key in keys})
            logger.info(
                "%s epoch %d/%d: %s",
                name,
                epoch,
                epochs,
                ", ".join(f"{key}={value:.6g}" for key, value in means.items()),
            )
    return means
