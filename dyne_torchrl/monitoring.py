"""What the training loop watches: wall-clock time by phase, the NaN guard, and the metrics sent to
the logger (TorchRL's CSV, wandb or TensorBoard), which it closes at the end."""

from __future__ import annotations

import time

import torch


class PhaseTimer:
    """Wall-clock seconds of a loop, split by phase: ``lap(name)`` charges the time since the
    previous lap to ``name``."""

    def __init__(self) -> None:
        self.seconds: dict[str, float] = {}
        self._last = time.perf_counter()

    def lap(self, phase: str) -> None:
        now = time.perf_counter()
        self.seconds[phase] = self.seconds.get(phase, 0.0) + now - self._last
        self._last = now


class NonFiniteLossError(FloatingPointError):
    """Training produced NaN or inf."""


def check_finite(metrics: dict[str, float], step: int) -> None:
    bad = [name for name, value in metrics.items() if not torch.isfinite(torch.tensor(value))]
    if bad:
        raise NonFiniteLossError(
            f"{', '.join(bad)} became NaN/inf at env step {step}. The last checkpoint is intact: "
            "resume=true continues from it; if it recurs, lower agent.lr_critic/lr_actor."
        )


def close_logger(logger) -> None:
    """Flush and close the logger's backend (a wandb run writes its record as it finishes)."""
    experiment = getattr(logger, "experiment", None)
    for method in ("finish", "close"):  # wandb's run, TensorBoard's SummaryWriter
        if callable(getattr(experiment, method, None)):
            getattr(experiment, method)()
            return


def log_metrics(logger, metrics: dict[str, float], step: int) -> None:
    for name, value in metrics.items():
        logger.log_scalar(name, value, step=step)
