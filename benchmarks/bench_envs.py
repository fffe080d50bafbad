"""Environment throughput: our TorchRL reacher envs beside TorchRL's stock dm_control path.

Run: ``python benchmarks/bench_envs.py [--task reacher_vertical] [--steps 2000]``.

All figures are raw environment steps (or rendered frames) per second, measured in this run on
the same task, through the same loop a collector runs (``step_and_maybe_reset``):
- stock: ``DMControlWrapper`` around ``dyne_envs.load(task)`` (a dm_control
  ``control.Environment``) with CatTensors, DoubleToFloat, StepCounter and RewardSum;
- ours: ``make_env(task)``, one env and 8 batched, state and pixels (frames counted per env);
- dm_control's ``physics.render()`` of the same camera at the same size.
"""

from __future__ import annotations

import argparse
import time

import torch

import dyne_envs
from dyne_torchrl.envs import make_env


def stock_env(task: str):
    from torchrl.envs import (
        CatTensors,
        Compose,
        DMControlWrapper,
        DoubleToFloat,
        RewardSum,
        StepCounter,
        TransformedEnv,
    )

    env = DMControlWrapper(dyne_envs.load(task))
    keys = [k for k in env.observation_spec.keys() if k != "pixels"]
    return TransformedEnv(
        env,
        Compose(
            CatTensors(in_keys=keys, out_key="observation"),
            DoubleToFloat(),
            StepCounter(max_steps=100),
            RewardSum(),
        ),
    )


def steps_per_second(env, steps: int) -> float:
    """Raw env steps per second over ``steps`` batched steps (x batch size), after warm-up."""
    batch = max(1, env.batch_size.numel())
    actions = [env.action_spec.rand() for _ in range(64)]
    td = env.reset()
    for i in range(20):
        td["action"] = actions[i % 64]
        _, td = env.step_and_maybe_reset(td)
    start = time.perf_counter()
    for i in range(steps):
        td["action"] = actions[i % 64]
        _, td = env.step_and_maybe_reset(td)
    return steps * batch / (time.perf_counter() - start)


def render_frames_per_second(task: str, size: int, frames: int) -> float:
    physics = dyne_envs.load(task, random=0).physics
    physics.render(size, size, camera_id="track")
    start = time.perf_counter()
    for _ in range(frames):
        physics.render(size, size, camera_id="track")
    return frames / (time.perf_counter() - start)


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--task", default="reacher_vertical")
    parser.add_argument("--steps", type=int, default=1500, help="batched steps per measurement")
    parser.add_argument("--num-envs", type=int, default=8)
    parser.add_argument("--rounds", type=int, default=5, help="best of this many, interleaved")
    args = parser.parse_args()
    torch.set_num_threads(1)  # a rollout worker's setting; these envs are single-threaded

    n, steps = args.num_envs, args.steps
    envs = {
        "stock": (stock_env(args.task), steps),
        "one": (make_env(args.task, seed=0), steps),
        "batched": (make_env(args.task, num_envs=n, seed=0), steps // n * 2),
        "pixels": (make_env(args.task, "pixels", num_envs=n, seed=0), steps // (2 * n)),
    }
    # Interleaved rounds, best of each: other load on the machine hits every path alike.
    best = dict.fromkeys([*envs, "render"], 0.0)
    for _ in range(args.rounds):
        for name, (env, count) in envs.items():
            best[name] = max(best[name], steps_per_second(env, max(1, count)))
        best["render"] = max(best["render"], render_frames_per_second(args.task, 64, 300))
    for env, _ in envs.values():
        env.close()

    stock, render = best["stock"], best["render"]
    print(f"task: {args.task}   (raw env steps or frames per second; higher is better)")
    print(f"{'path':<50}{'per s':>10}{'vs baseline':>14}")
    rows = [
        ("stock DMControlWrapper + 4 transforms [baseline]", stock, stock),
        ("ours, 1 state env", best["one"], stock),
        (f"ours, {n} batched state envs", best["batched"], stock),
        ("dm_control physics.render() 64x64 [baseline]", render, render),
        (f"ours, {n} batched pixel envs (frames)", best["pixels"], render),
    ]
    for name, value, base in rows:
        print(f"{name:<50}{value:>10.0f}{value / base:>13.2f}x")


if __name__ == "__main__":
    main()
