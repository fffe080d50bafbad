"""Checkpoints of a training run, written atomically so that a killed run resumes (``resume=true``).

A checkpoint is a directory ``<run_dir>/checkpoint`` with ``state.pt`` (networks, optimizers,
counters, RNG state and the evaluation history, loadable with ``torch.load(weights_only=True)``)
and the replay buffer in TorchRL's own ``dumps`` format. It is written to a temporary sibling and
swapped in with renames, so at every instant either the old or the new checkpoint is complete.
The evaluation log ``eval.csv`` is rewritten from the checkpointed history at the same time: after
a resume it continues with no gap and no duplicated step.
"""

from __future__ import annotations

import csv
import os
import shutil
from pathlib import Path
from typing import Any

import torch

CHECKPOINT = "checkpoint"
EVAL_LOG = "eval.csv"


class CheckpointError(RuntimeError):
    """A checkpoint cannot be used."""


def _replace_dir(tmp: Path, final: Path) -> None:
    old = final.with_name(final.name + ".old")
    if final.exists():
        # A leftover of a swap killed after its second rename: ``final`` is complete.
        shutil.rmtree(old, ignore_errors=True)
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def save_checkpoint(run_dir: Path, state: dict[str, Any], replay_buffer) -> None:
    """Atomically write ``state`` (tensors and plain containers) and the replay buffer."""
    run_dir = Path(run_dir)
    tmp = run_dir / f".{CHECKPOINT}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    torch.save(state, tmp / "state.pt")
    if len(replay_buffer):
        replay_buffer.dumps(tmp / "replay")
    _replace_dir(tmp, run_dir / CHECKPOINT)
    write_eval_log(run_dir, state["eval_history"])


def load_checkpoint(run_dir: Path, replay_buffer, device: torch.device) -> dict[str, Any] | None:
    """The last complete checkpoint of ``run_dir`` (its buffer loaded), or None if there is none."""
    run_dir = Path(run_dir)
    path = run_dir / CHECKPOINT
    if not path.exists() and (run_dir / f"{CHECKPOINT}.old").exists():
        path = run_dir / f"{CHECKPOINT}.old"  # killed between the two renames of a swap
    if not path.exists():
        return None
    try:
        state = torch.load(path / "state.pt", map_location=device, weights_only=True)
        if (path / "replay").exists():
            replay_buffer.loads(path / "replay")
    except Exception as error:
        raise CheckpointError(
            f"The checkpoint in {path} cannot be read ({type(error).__name__}: {error}). Delete "
            "that directory to start the run over, or point hydra.run.dir at another run."
        ) from error
    return state


def write_eval_log(run_dir: Path, history: list[tuple[int, float]]) -> None:
    """Rewrite ``eval.csv`` (columns ``step,return``) atomically from the full history."""
    tmp = Path(run_dir) / f".{EVAL_LOG}.tmp"
    with open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["step", "return"])
        writer.writerows((int(step), float(value)) for step, value in history)
    os.replace(tmp, Path(run_dir) / EVAL_LOG)


def read_eval_log(run_dir: Path) -> list[tuple[int, float]]:
    """The ``(step, return)`` rows of a run's ``eval.csv``."""
    with open(Path(run_dir) / EVAL_LOG, newline="") as handle:
        return [(int(row["step"]), float(row["return"])) for row in csv.DictReader(handle)]
