"""Run checkpoints (``dyne_torchrl.checkpoint``): the replay buffer is written incrementally, a
resume restores it exactly (wrapped around too), and a kill at any point of a checkpoint write
leaves the previous checkpoint usable."""

import pytest
import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from dyne_torchrl import checkpoint
from dyne_torchrl.checkpoint import CheckpointError, load_checkpoint, save_checkpoint

CPU = torch.device("cpu")


def buffer(capacity):
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=4)


def add(replay, start, n=4):
    rows = torch.arange(start, start + n, dtype=torch.float32)
    replay.extend(TensorDict({"obs": rows, ("next", "obs"): rows + 0.5}, [n]))


def contents(replay):
    return replay.storage.get(torch.arange(len(replay)))


def state(step):
    return {"eval_history": [(step, -float(step))], "weights": torch.full((3,), float(step))}


@pytest.mark.parametrize("capacity", [100, 10], ids=["no-wrap", "wrapped"])
def test_resume_restores_the_buffer_exactly(tmp_path, capacity):
    replay = buffer(capacity)
    for step in range(6):
        add(replay, 4 * step)
        save_checkpoint(tmp_path, state(step), replay)
    restored = buffer(capacity)
    loaded = load_checkpoint(tmp_path, restored, CPU)
    assert loaded["replay_written"] == 24 and torch.equal(loaded["weights"], torch.full((3,), 5.0))
    assert len(restored) == len(replay) and restored.write_count == replay.write_count
    assert (contents(restored) == contents(replay)).all()  # every row at its index
    # Both continue alike: the writer's cursor was restored.
    add(replay, 100)
    add(restored, 100)
    assert (contents(restored) == contents(replay)).all()


def test_a_checkpoint_writes_only_the_new_rows(tmp_path):
    replay = buffer(1000)
    add(replay, 0, n=40)
    save_checkpoint(tmp_path, state(0), replay)
    add(replay, 40, n=8)
    save_checkpoint(tmp_path, state(1), replay)
    chunks = sorted(p.name for p in (tmp_path / "replay").iterdir())
    assert chunks == ["rows-000000000000-000000000040.pt", "rows-000000000040-000000000048.pt"]
    assert not (tmp_path / "checkpoint" / "replay").exists()  # the state holds no rows


def test_rows_no_checkpoint_needs_are_deleted(tmp_path):
    replay = buffer(8)
    for step in range(10):
        add(replay, 4 * step)
        save_checkpoint(tmp_path, state(step), replay)
    chunks = sorted(p.name for p in (tmp_path / "replay").iterdir())
    # 40 rows written, capacity 8: the replay starts at row 32, the chunks before it are gone.
    assert chunks == ["rows-000000000032-000000000036.pt", "rows-000000000036-000000000040.pt"]


class Killed(BaseException):
    """Stands for SIGKILL: nothing after it runs."""


@pytest.mark.parametrize("stage", ["after the rows", "between the renames"])
def test_a_kill_during_a_checkpoint_write_keeps_the_previous_one(tmp_path, monkeypatch, stage):
    replay = buffer(100)
    add(replay, 0)
    save_checkpoint(tmp_path, state(0), replay)
    snapshot = contents(replay).clone()
    add(replay, 4)
    if stage == "after the rows":  # the new chunk is on disk, the state swap never happens
        monkeypatch.setattr(checkpoint, "_replace_dir", lambda tmp, final: _raise())
    else:  # the old checkpoint was moved aside, the new one not yet moved in

        def half_swap(tmp, final):
            final.rename(final.with_name(final.name + ".old"))
            raise Killed

        monkeypatch.setattr(checkpoint, "_replace_dir", half_swap)
    with pytest.raises(Killed):
        save_checkpoint(tmp_path, state(1), replay)
    monkeypatch.undo()
    restored = buffer(100)
    loaded = load_checkpoint(tmp_path, restored, CPU)
    assert loaded["eval_history"] == [(0, -0.0)]
    assert (contents(restored) == snapshot).all()  # the rows of the unfinished write ignored
    # The resumed run writes other rows at the same place; the next resume sees those.
    add(restored, 50)
    save_checkpoint(tmp_path, state(1), restored)
    again = buffer(100)
    load_checkpoint(tmp_path, again, CPU)
    assert again.storage.get(torch.arange(4, 8))["obs"].tolist() == [50.0, 51.0, 52.0, 53.0]


def _raise():
    raise Killed


def test_missing_rows_are_reported(tmp_path):
    replay = buffer(100)
    add(replay, 0)
    save_checkpoint(tmp_path, state(0), replay)
    for file in (tmp_path / "replay").iterdir():
        file.unlink()
    with pytest.raises(CheckpointError, match=r"rows-000000000000-000000000004\.pt is missing"):
        load_checkpoint(tmp_path, buffer(100), CPU)
