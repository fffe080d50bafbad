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

Every file is verified before it is used: the checkpoint's ``manifest.json`` records the SHA-256
of ``state.pt`` and of every replay chunk the checkpoint needs, the resolved config of the run
(for :func:`config_differences`, so that a resume with other settings is refused), the code
revision each part of the run came from (``code``; a resume under other code is refused too)
and, for a run that ended between two checkpoints, its final evaluation
(:func:`record_final_evaluation`). A manifest without ``code`` (written before it was recorded)
reads as code unknown.
"""

from __future__ import annotations

import csv
import hashlib
import itertools
import json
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
MANIFEST = "manifest.json"
FORMAT = 2  # 1: no manifest (no checksums, no config, resumes that were not exact)


class CheckpointError(RuntimeError):
    """A checkpoint cannot be used."""


def file_sha256(file: Path) -> str:
    """The SHA-256 of a file's bytes, read in 1 MiB blocks."""
    digest = hashlib.sha256()
    with open(file, "rb") as handle:
        for block in iter(lambda: handle.read(1 << 20), b""):
            digest.update(block)
    return digest.hexdigest()


def _replace_dir(tmp: Path, final: Path) -> None:
    old = final.with_name(final.name + ".old")
    if final.exists():
        # A leftover of a swap killed after its second rename: ``final`` is complete.
        shutil.rmtree(old, ignore_errors=True)
        os.replace(final, old)
    os.replace(tmp, final)
    shutil.rmtree(old, ignore_errors=True)


def save_checkpoint(
    run_dir: Path,
    state: dict[str, Any],
    replay_buffer,
    config: dict[str, Any] | None = None,
    code: list[list] | None = None,
) -> None:
    """Atomically write ``state`` (tensors and plain containers), the replay rows added since
    the last checkpoint (``state`` gains ``replay_written``, the buffer's write count) and the
    manifest: the checksums of both, ``config``, the run's resolved settings, and ``code``,
    ``[[from_step, revision], ...]``: the code each part of the run ran
    (:mod:`dyne_torchrl.provenance`; "" where unknown)."""
    run_dir = Path(run_dir)
    previous = read_manifest(run_dir) if checkpoint_dir(run_dir) is not None else None
    saved = int(previous["replay_written"]) if previous else 0
    written, chunk = save_replay_rows(run_dir, replay_buffer, saved)
    state = {**state, "replay_written": written}
    capacity = int(replay_buffer.storage.max_size)
    start = _replay_start(written, capacity)
    sums = {**(previous["replay"] if previous else {}), **chunk}
    needed = {name: sha for name, sha in sums.items() if _chunk_range(name)[1] > start}
    tmp = run_dir / f".{CHECKPOINT}.tmp"
    shutil.rmtree(tmp, ignore_errors=True)
    tmp.mkdir(parents=True)
    torch.save(state, tmp / "state.pt")
    manifest = {
        "format": FORMAT,
        "state_sha256": file_sha256(tmp / "state.pt"),
        "replay_written": written,
        "replay": needed,
        "config": config,
        "code": code or [],
        "final_evaluation": None,
    }
    _write_manifest(tmp, manifest)
    _replace_dir(tmp, run_dir / CHECKPOINT)
    write_eval_log(run_dir, state["eval_history"])
    _drop_unneeded_chunks(run_dir, written, capacity)


def _write_manifest(folder: Path, manifest: dict[str, Any]) -> None:
    with atomic_file(folder / MANIFEST) as tmp:
        tmp.write_text(json.dumps(manifest, indent=1, sort_keys=True))


def read_manifest(run_dir: Path) -> dict[str, Any]:
    """The manifest of ``run_dir``'s checkpoint (see the module docstring); a
    :class:`CheckpointError` naming the fix when there is none or it cannot be read."""
    path = checkpoint_dir(Path(run_dir))
    if path is None:
        raise CheckpointError(f"{run_dir} holds no checkpoint.")
    file = path / MANIFEST
    fix = (
        f"Delete {path} and {Path(run_dir) / REPLAY} to start the run over, or point "
        "hydra.run.dir at another run."
    )
    if not file.exists():
        raise CheckpointError(
            f"{path} has no {MANIFEST}: it was written by an earlier version of dyne-torchrl, "
            f"without the checksums and settings that a resume verifies. {fix}"
        )
    try:
        manifest = json.loads(file.read_text())
        if manifest.get("format") != FORMAT:
            raise ValueError(f"format {manifest.get('format')!r}, this version reads {FORMAT}")
        manifest["replay_written"] = int(manifest["replay_written"])
        if not isinstance(manifest["state_sha256"], str) or not isinstance(
            manifest["replay"], dict
        ):
            raise ValueError("state_sha256 must be a string and replay a mapping")
        code = manifest.get("code") or []
        if not isinstance(code, list) or not all(
            isinstance(part, list)
            and len(part) == 2
            and isinstance(part[0], int)
            and isinstance(part[1], str)
            for part in code
        ):
            raise ValueError("code must be a list of [step, revision] pairs")
    except (ValueError, KeyError, TypeError, AttributeError) as error:
        raise CheckpointError(f"{file} cannot be read ({error}). {fix}") from error
    return manifest


def record_final_evaluation(
    run_dir: Path, history: list[tuple[int, float]], code: list[list] | None = None
) -> None:
    """Record the last evaluation of ``history``, that of a run that ended between two
    checkpoints, without moving its checkpoint: a longer ``total_steps`` later continues from
    that checkpoint, where the same run with the longer budget from the start also went on, and
    drops this record. ``eval.csv`` gets the whole ``history``; ``code``, where given, replaces
    the manifest's record of the code (the run's last part ran after the checkpoint)."""
    path = checkpoint_dir(Path(run_dir))
    manifest = read_manifest(run_dir)
    step, value = history[-1]
    manifest["final_evaluation"] = [int(step), float(value)]
    if code is not None:
        manifest["code"] = code
    _write_manifest(path, manifest)
    write_eval_log(run_dir, history)


def verify_checkpoint(run_dir: Path) -> dict[str, Any]:
    """Check ``state.pt`` and every replay chunk the checkpoint needs against the manifest's
    SHA-256 (before anything is loaded); return the manifest. A mismatch or a missing file is
    a :class:`CheckpointError` naming the file and the fix."""
    run_dir = Path(run_dir)
    manifest = read_manifest(run_dir)
    path = checkpoint_dir(run_dir)
    files = [(path / "state.pt", manifest["state_sha256"])]
    files += [(run_dir / REPLAY / name, sha) for name, sha in sorted(manifest["replay"].items())]
    for file, expected in files:
        if not file.exists():
            raise CheckpointError(
                f"{file} is missing: the checkpoint in {path} needs it. Delete {path} and "
                f"{run_dir / REPLAY} to start the run over."
            )
        if file_sha256(file) != expected:
            raise CheckpointError(
                f"{file} is corrupt: its SHA-256 differs from the one recorded in "
                f"{path / MANIFEST} when it was written. The run cannot resume from it (this "
                f"version keeps one checkpoint): delete {path} and {run_dir / REPLAY} to start "
                "the run over."
            )
    return manifest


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


def checkpoint_dir(run_dir: Path) -> Path | None:
    """The directory of ``run_dir``'s last complete checkpoint, or None if it has none."""
    run_dir = Path(run_dir)
    for path in (run_dir / CHECKPOINT, run_dir / f"{CHECKPOINT}.old"):
        if (path / "state.pt").exists():
            return path  # .old: killed between the two renames of a swap
    return None


def load_checkpoint(
    run_dir: Path, replay_buffer, device: torch.device, verify: bool = True
) -> dict[str, Any] | None:
    """The last complete checkpoint of ``run_dir`` (its buffer loaded), or None if there is none.

    Its files are checked against the manifest first (:func:`verify_checkpoint`); ``verify=False``
    skips that for a caller that has just verified them. ``state["final_evaluation"]`` is the
    manifest's record of :func:`record_final_evaluation` (None when the run ended on its
    checkpoint), ``state["code"]`` its record of the code each part ran (``[]``: none).
    """
    run_dir = Path(run_dir)
    path = checkpoint_dir(run_dir)
    if path is None:
        return None
    manifest = verify_checkpoint(run_dir) if verify else read_manifest(run_dir)
    try:
        state = torch.load(path / "state.pt", map_location=device, weights_only=True)
        if state.get("replay_written"):
            load_replay_rows(run_dir, replay_buffer, int(state["replay_written"]))
    except CheckpointError:
        raise
    except Exception as error:
        raise CheckpointError(
            f"The checkpoint in {path} cannot be read ({type(error).__name__}: {error}). Delete "
            f"that directory and {run_dir / REPLAY} to start the run over, or point "
            "hydra.run.dir at another run."
        ) from error
    state["final_evaluation"] = manifest.get("final_evaluation")
    state["code"] = manifest.get("code") or []
    return state


def _chunk_name(start: int, end: int) -> str:
    return f"rows-{start:012d}-{end:012d}.pt"


def _chunk_range(name: str) -> tuple[int, int]:
    _, start, end = Path(name).stem.split("-")
    return int(start), int(end)


def _chunks(run_dir: Path) -> list[tuple[int, int, Path]]:
    """``(start, end, file)`` of every replay chunk, by start."""
    found = [(*_chunk_range(f.name), f) for f in (run_dir / REPLAY).glob("rows-*-*.pt")]
    return sorted(found)


def _replay_start(written: int, capacity: int) -> int:
    # Replaying from a multiple of the capacity puts row r at index r % capacity, where the
    # buffer had it; the rows still stored are the last `capacity` ones.
    return capacity * (max(0, written - capacity) // capacity)


def save_replay_rows(run_dir: Path, replay_buffer, saved: int) -> tuple[int, dict[str, str]]:
    """Write the rows the buffer received after its first ``saved`` ones as one chunk (atomic);
    return its write count and ``{chunk name: SHA-256}`` of the chunk written (empty if none).
    Rows already overwritten (more than a capacity since ``saved``) are gone: the chunk starts
    at the oldest row still stored."""
    written, capacity = int(replay_buffer.write_count), int(replay_buffer.storage.max_size)
    start = max(saved, written - capacity)
    for first, _, file in _chunks(Path(run_dir)):
        if first >= saved:  # written by a checkpoint that was killed before its swap
            file.unlink()
    if written <= start:
        return written, {}
    rows = replay_buffer.storage.get(torch.arange(start, written) % capacity)
    folder = Path(run_dir) / REPLAY
    folder.mkdir(parents=True, exist_ok=True)
    file = folder / _chunk_name(start, written)
    atomic_save(rows.cpu().to_dict(), file)
    return written, {file.name: file_sha256(file)}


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


def read_replay_rows(run_dir: Path, since: int = 0) -> TensorDict:
    """The rows the replay buffer of ``run_dir``'s checkpoint received from write count
    ``since`` on, in write order, after every file of the checkpoint is checked against its
    manifest (:func:`verify_checkpoint`): what the run's collector stored, read back to see
    what the agent did. Rows a wrapped-around buffer overwrote are gone: asking for them, or a
    chunk missing between ``since`` and the checkpoint's count, is a :class:`CheckpointError`."""
    run_dir = Path(run_dir)
    manifest = verify_checkpoint(run_dir)
    written = manifest["replay_written"]
    chunks = sorted((*_chunk_range(name), run_dir / REPLAY / name) for name in manifest["replay"])
    chunks = [(a, b, file) for a, b, file in chunks if b > since]
    covered = [(a, b) for a, b, _ in chunks]
    contiguous = all(b == a for (_, b), (a, _) in itertools.pairwise(covered))
    complete = bool(chunks) and chunks[0][0] <= since and chunks[-1][1] == written
    if since >= written or not complete or not contiguous:
        raise CheckpointError(
            f"{run_dir / REPLAY} does not hold the replay rows [{since}, {written}) (its "
            f"checkpoint's chunks hold {covered}): a buffer smaller than the run overwrote them, "
            "or the run has not reached that step. Ask for rows the buffer still holds."
        )
    parts = []
    for a, b, file in chunks:
        rows = TensorDict(torch.load(file, weights_only=True), batch_size=[b - a])
        parts.append(rows[max(0, since - a) :])
    return torch.cat(parts)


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
