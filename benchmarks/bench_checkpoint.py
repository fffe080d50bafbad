"""What verifying a run checkpoint costs: the SHA-256 of ``state.pt`` and of every replay chunk
(``dyne_torchrl.checkpoint.verify_checkpoint``, run before a resume loads anything) beside the
checkpoint's own write and load, measured in the same run on the same files.

Run: ``python benchmarks/bench_checkpoint.py [--rows 4000] [--pixels | --states]``.

The buffer holds pixel TD3's rows (``pixels`` and ``("next", "pixels")``: 4 stacked 64x64 RGB
frames, uint8, 98 KB a row; its 1e5-step buffer is 9.8 GB) or state rows (ReacherVertical's
11-d observation). Figures are seconds for this buffer and GB/s, and the verification's time
extrapolated to a 1e5-row buffer at the measured rate (this machine's page cache holds the
files just written: a cold disk reads slower, and then the load is slower by as much).
"""

from __future__ import annotations

import argparse
import tempfile
import time
from pathlib import Path

import torch
from tensordict import TensorDict
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

from dyne_torchrl.checkpoint import load_checkpoint, save_checkpoint, verify_checkpoint

CPU = torch.device("cpu")


def rows(count: int, pixels: bool) -> TensorDict:
    if pixels:
        frames = torch.randint(0, 256, (count, 12, 64, 64), dtype=torch.uint8)
        return TensorDict({"pixels": frames, ("next", "pixels"): frames.roll(1, 0)}, [count])
    obs = torch.randn(count, 11)
    return TensorDict({"observation": obs, ("next", "observation"): obs + 1}, [count])


def buffer(capacity: int) -> TensorDictReplayBuffer:
    return TensorDictReplayBuffer(storage=LazyTensorStorage(capacity), batch_size=100)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--rows", type=int, default=4000)
    kind = parser.add_mutually_exclusive_group()
    kind.add_argument("--pixels", dest="pixels", action="store_true", default=True)
    kind.add_argument("--states", dest="pixels", action="store_false")
    args = parser.parse_args()
    state = {"eval_history": [(0, 0.0)], "weights": torch.randn(400_000)}  # ~ TD3's networks
    with tempfile.TemporaryDirectory() as folder:
        run_dir = Path(folder)
        replay = buffer(args.rows)
        half = args.rows // 2
        data = rows(args.rows, args.pixels)
        replay.extend(data[:half])
        save_checkpoint(run_dir, state, replay, {})
        replay.extend(data[half:])
        start = time.perf_counter()
        save_checkpoint(run_dir, state, replay, {})  # the second chunk
        write = time.perf_counter() - start
        size = sum(f.stat().st_size for f in run_dir.rglob("*") if f.is_file())
        start = time.perf_counter()
        verify_checkpoint(run_dir)
        verify = time.perf_counter() - start
        start = time.perf_counter()
        load_checkpoint(run_dir, buffer(args.rows), CPU, verify=False)
        load = time.perf_counter() - start
    gb = size / 1e9
    label = "pixel" if args.pixels else "state"
    print(f"{label} buffer of {args.rows} rows: {gb:.2f} GB in state.pt and 2 replay chunks")
    print(f"{'':24}{'seconds':>10}{'GB/s':>8}")
    print(f"{'write (second chunk)':24}{write:>10.2f}{'':>8}")
    print(f"{'verify (SHA-256)':24}{verify:>10.2f}{gb / verify:>8.2f}")
    print(f"{'load (verify=False)':24}{load:>10.2f}{gb / load:>8.2f}")
    print(f"verify / load: {verify / load:.2f}x")
    print(f"verify at 1e5 rows: {verify * 1e5 / args.rows:.2f} s (extrapolated at this rate)")


if __name__ == "__main__":
    main()
