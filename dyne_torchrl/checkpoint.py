"""Checkpoints of a training run, written atomically so that a killed run resumes (``resume=true``).

A checkpoint is a directory ``<run_dir>/checkpoint`` with ``state.pt`` (networks, optimizers,
counters, RNG state, the evaluation history and how many rows the replay buffer had received,
loadable with ``torch.load(weights_only=True)``). It is written to a temporary sibling and swapped
in with renames, so at every instant either the old or the new checkpoint is complete. The
evaluation log ``eval.csv`` is rewritten from the checkpointed history at the same time: after a
resume it continues with no gap and no duplicated step.

The replay buffer is not rewritten at each checkpoint (it was: 9.8 GB each time for pixel TD3 at
1e5 steps). ``<run_dir>/replay/`` holds its rows as chunks, each written once (atomically) with the
rows added since the previous checkpoint, before that checkpoint's swap: a checkpoint costs its
small state plus what changed. A resume replays the chunks into the empty buffer in write order,
from the last multiple of the buffer's capacity that still matters, so that every row lands at the
index it had (a buffer that wrapped around included) and sampling continues exactly; chunks no
checkpoint can need any more are deleted after the swap.
"""

from __future__ import annotations

import csv
import os
import shutil
from collections.abc import Iterator
from contextlib import contextmanager
from pathlib import Path
from typing import Any

import torch
from tensordict import TensorDict

CHECKPOINT = "checkpoint"
EVAL_LOG = "eval.csv"
REPLAY = "replay"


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
    """Atomically write ``state`` (tensors and plain containers) and the replay rows added since
    the last checkpoint (``state`` gains ``replay_written``, the buffer's write count)."""
    run_dir = Path(run_dir)
    previous = _checkpoint_path(run_dir)
    saved = 0
    if previous is not None:
        saved = int(torch.load(previous / "state.pt", weights_only=True).get("replay_written", 0))
    state = {**state, "replay_written": save_replay_rows(run_dir, replay_buffer, saved)}
    tmp = run_dir / f".{CHECKPOINT}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    torch.save(state, tmp / "state.pt")
    _replace_dir(tmp, run_dir / CHECKPOINT)
    write_eval_log(run_dir, state["eval_history"])
    _drop_unneeded_chunks(run_dir, state["replay_written"], replay_buffer.storage.max_size)


def refuse_overwrite(run_dir: Path, resume: bool) -> None:
    """Refuse to start over a run that already has a checkpoint, unless it resumes."""
    if not resume and any(
        (Path(run_dir) / name).exists() for name in (CHECKPOINT, f"{CHECKPOINT}.old")
    ):
        raise FileExistsError(
            f"{run_dir} already holds a checkpoint. Pass resume=true to continue that run, or "
            "choose another directory with hydra.run.dir=..."
        )


@contextmanager
def atomic_file(file: Path, suffix: str = ".tmp") -> Iterator[Path]:
    """A temporary sibling of ``file`` to write in the block, renamed onto ``file`` when it ends:
    at every instant ``file`` is the previous version or the new one, whole (a kill mid-write
    leaves the previous). ``suffix`` ends the temporary name (writers that read the format from
    it: ``".tmp.png"``)."""
    file = Path(file)
    tmp = file.with_name(f".{file.name}{suffix}")
    try:
        yield tmp
        os.replace(tmp, file)
    except BaseException:
        tmp.unlink(missing_ok=True)
        raise


def atomic_save(obj: Any, file: Path) -> None:
    """``torch.save`` through :func:`atomic_file`."""
    with atomic_file(file) as tmp:
        torch.save(obj, tmp)


def rng_state() -> dict[str, Any]:
    """The CPU and CUDA RNG states (``rng``, ``cuda_rng``), for :func:`restore_rng`."""
    return {
        "rng": torch.get_rng_state(),
        "cuda_rng": torch.cuda.get_rng_state_all() if torch.cuda.is_available() else None,
    }


def restore_rng(state: dict[str, Any]) -> None:
    """Set the RNG states :func:`rng_state` saved into ``state``."""
    # A checkpoint is read onto the run's device; RNG states must be CPU byte tensors.
    torch.set_rng_state(state["rng"].cpu())
    if state.get("cuda_rng") is not None and torch.cuda.is_available():
        torch.cuda.set_rng_state_all([rng.cpu() for rng in state["cuda_rng"]])


def training_state(
    modules: dict[str, Any], history: list[tuple[int, float]], **counters: int
) -> dict[str, Any]:
    """What a run checkpoints: each of ``modules``' ``state_dict`` under its name (networks,
    optimizers), the CPU and CUDA RNG states, ``counters`` (steps, updates, ...) and the
    evaluation history."""
    return {
        **{name: module.state_dict() for name, module in modules.items()},
        **rng_state(),
        **counters,
        "eval_history": history,
    }


def restore_training_state(
    state: dict[str, Any], modules: dict[str, Any]
) -> list[tuple[int, float]]:
    """Load :func:`training_state`'s ``modules`` and RNG states back; return the history."""
    for name, module in modules.items():
        module.load_state_dict(state[name])
    restore_rng(state)
    return [(int(step), float(value)) for step, value in state["eval_history"]]


def _checkpoint_path(run_dir: Path) -> Path | None:
    for path in (run_dir / CHECKPOINT, run_dir / f"{CHECKPOINT}.old"):
        if (path / "state.pt").exists():
            return path  # .old: killed between the two renames of a swap
    return None


def load_checkpoint(run_dir: Path, replay_buffer, device: torch.device) -> dict[str, Any] | None:
    """The last complete checkpoint of ``run_dir`` (its buffer loaded), or None if there is none."""
    path = _checkpoint_path(Path(run_dir))
    if path is None:
        return None
    try:
        state = torch.load(path / "state.pt", map_location=device, weights_only=True)
        if (path / "replay").exists():  # a checkpoint from before the incremental replay
            replay_buffer.loads(path / "replay")
        elif state.get("replay_written"):
            load_replay_rows(Path(run_dir), replay_buffer, int(state["replay_written"]))
    except Exception as error:
        raise CheckpointError(
            f"The checkpoint in {path} cannot be read ({type(error).__name__}: {error}). Delete "
            f"that directory and {Path(run_dir) / REPLAY} to start the run over, or point "
            "hydra.run.dir at another run."
        ) from error
    return state


def _chunk_name(start: int, end: int) -> str:
    return f"rows-{start:012d}-{end:012d}.pt"


def _chunks(run_dir: Path) -> list[tuple[int, int, Path]]:
    """``(start, end, file)`` of every replay chunk, by start."""
    found = []
    for file in (run_dir / REPLAY).glob("rows-*-*.pt"):
        _, start, end = file.stem.split("-")
        found.append((int(start), int(end), file))
    return sorted(found)


def _replay_start(written: int, capacity: int) -> int:
    # Replaying from a multiple of the capacity puts row r at index r % capacity, where the
    # buffer had it; the rows still stored are the last `capacity` ones.
    return capacity * (max(0, written - capacity) // capacity)


def save_replay_rows(run_dir: Path, replay_buffer, saved: int) -> int:
    """Write the rows the buffer received after its first ``saved`` ones as one chunk (atomic);
    return its write count. Rows already overwritten (more than a capacity since ``saved``)
    are gone: the chunk starts at the oldest row still stored."""
    written, capacity = int(replay_buffer.write_count), int(replay_buffer.storage.max_size)
    start = max(saved, written - capacity)
    for first, _, file in _chunks(Path(run_dir)):
        if first >= saved:  # written by a checkpoint that was killed before its swap
            file.unlink()
    if written > start:
        rows = replay_buffer.storage.get(torch.arange(start, written) % capacity)
        folder = Path(run_dir) / REPLAY
        folder.mkdir(parents=True, exist_ok=True)
        atomic_save(rows.cpu().to_dict(), folder / _chunk_name(start, written))
    return written


def load_replay_rows(run_dir: Path, replay_buffer, written: int) -> None:
    """Refill the empty ``replay_buffer`` with the rows of the chunks up to write count
    ``written``, each at the index it had."""
    capacity = int(replay_buffer.storage.max_size)
    start = _replay_start(written, capacity)
    chunks = [(a, b, f) for a, b, f in _chunks(run_dir) if a < written and b > start]
    expected = max(start, written - capacity)
    covered = [(a, b) for a, b, _ in chunks]
    if not chunks or chunks[0][0] > expected or chunks[-1][1] != written:
        raise CheckpointError(
            f"{Path(run_dir) / REPLAY} lacks replay rows: the checkpoint needs rows "
            f"[{expected}, {written}), the chunks hold {covered}."
        )
    for a, b, file in chunks:
        rows = TensorDict(torch.load(file, weights_only=True), batch_size=[b - a])
        skip = max(0, start - a)
        if rows.numel() > skip:
            replay_buffer.extend(rows[skip:].to(replay_buffer.storage.device))
    # The writer counts what it wrote since the buffer was made: restore the run's count.
    writer = replay_buffer.writer
    writer_state = writer.state_dict()
    writer_state.update({"_write_count": written, "_cursor": written % capacity})
    writer.load_state_dict(writer_state)


def _drop_unneeded_chunks(run_dir: Path, written: int, capacity: int) -> None:
    # After a swap the older checkpoint is gone; its rows below the new replay start too.
    start = _replay_start(written, capacity)
    for _, end, file in _chunks(run_dir):
        if end <= start:
            file.unlink(missing_ok=True)
    for leftover in (Path(run_dir) / REPLAY).glob(".rows-*.tmp"):
        leftover.unlink(missing_ok=True)


def write_eval_log(run_dir: Path, history: list[tuple[int, float]]) -> None:
    """Rewrite ``eval.csv`` (columns ``step,return``) atomically from the full history."""
    with atomic_file(Path(run_dir) / EVAL_LOG) as tmp, open(tmp, "w", newline="") as handle:
        writer = csv.writer(handle)
        writer.writerow(["step", "return"])
        writer.writerows((int(step), float(value)) for step, value in history)


def read_eval_log(run_dir: Path) -> list[tuple[int, float]]:
    """The ``(step, return)`` rows of a run's ``eval.csv``."""
    with open(Path(run_dir) / EVAL_LOG, newline="") as handle:
        return [(int(row["step"]), float(row["return"])) for row in csv.DictReader(handle)]
