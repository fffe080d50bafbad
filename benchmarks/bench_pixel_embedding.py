"""Throughput of the SA-DynE pixel pipeline (SPEC §6): data generation, batch assembly, training.

Run: ``python benchmarks/bench_pixel_embedding.py [--steps 5] [--batch 128] [--device cpu]``.

Rows (windows per second, each the median over ``--steps`` timed repetitions after one warm-up):
(a) generation: uniform-random episodes of ReacherVertical rendered at 64x64 and written into a
    memory-mapped dataset (``--episodes`` episodes of 100 steps, ``--envs`` batched envs);
(b) assembly: one batch of windows gathered from that memory map (input stacks, actions,
    target stacks);
(c) training: one SA-DynE step at the reference sizes (12x64x64 input, 100-d z_s, two frame
    decoders), forward + backward + Adam (amsgrad), assembly included;
plus the per-100k-window dataset size of :func:`pixel_dataset_bytes`.
"""

from __future__ import annotations

import argparse
import statistics
import tempfile
import time

import torch
from tensordict import TensorDict

from dyne_torchrl.data.pixel_windows import make_pixel_window_dataset, pixel_dataset_bytes
from dyne_torchrl.embedding.fit import total_loss
from dyne_torchrl.modules.state_action import StateActionDynE
from dyne_torchrl.objectives.state_action import StateActionDynELoss
from dyne_torchrl.run_loop import configure_torch


def median_seconds(fn, repeats: int) -> float:
    fn()
    times = []
    for _ in range(repeats):
        start = time.perf_counter()
        fn()
        times.append(time.perf_counter() - start)
    return statistics.median(times)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--steps", type=int, default=5, help="timed repetitions per row")
    parser.add_argument("--batch", type=int, default=128)
    parser.add_argument("--episodes", type=int, default=4, help="episodes generated for (a)")
    parser.add_argument("--envs", type=int, default=4, help="batched envs for (a)")
    parser.add_argument("--device", default="cpu")
    args = parser.parse_args()
    configure_torch()
    device = torch.device(args.device)
    print(f"torch threads: {torch.get_num_threads()}, device: {device}")

    with tempfile.TemporaryDirectory() as cache:
        size = args.episodes * 25
        start = time.perf_counter()
        data = make_pixel_window_dataset(
            "reacher_vertical", size=size, num_envs=args.envs, cache_dir=cache
        )
        seconds = time.perf_counter() - start
        print(f"(a) generation: {size / seconds:8.1f} windows/s ({101 * args.episodes} frames)")

        generator = torch.Generator().manual_seed(0)

        def batch() -> TensorDict:
            index = torch.randint(0, len(data), (args.batch,), generator=generator)
            return data[index].to(device)

        seconds = median_seconds(batch, args.steps)
        print(f"(b) assembly:   {args.batch / seconds:8.1f} windows/s ({seconds * 1e3:.1f} ms)")

        torch.manual_seed(0)
        model = StateActionDynE(data.action_dim).to(device)
        loss = StateActionDynELoss(model)
        optimizer = torch.optim.Adam(model.parameters(), lr=3e-4, amsgrad=True)

        def step() -> None:
            optimizer.zero_grad(set_to_none=True)
            total_loss(loss(batch())).backward()
            optimizer.step()
            if device.type == "cuda":
                torch.cuda.synchronize()

        seconds = median_seconds(step, args.steps)
        epoch = 10_000 // args.batch * seconds
        print(f"(c) training:   {args.batch / seconds:8.1f} windows/s ({seconds:.3f} s/step)")
        print(f"    10k-window epoch: {epoch:.0f} s; 200 epochs: {200 * epoch / 3600:.1f} h")

    sizes = {name: value / 1e9 for name, value in pixel_dataset_bytes().items()}
    print(
        f"100k windows: {sizes['total']:.2f} GB on disk and in RAM "
        f"(reference float32 layout: {sizes['reference_float32']:.1f} GB)"
    )


if __name__ == "__main__":
    main()
