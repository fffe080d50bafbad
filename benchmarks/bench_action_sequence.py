"""What ``ActionSequenceDecode`` costs per latent step, beside stepping the same raw actions.

Run: ``python benchmarks/bench_action_sequence.py [--steps 500] [--rounds 3] [--num-envs 1 8]``.

For each batch size, interleaved rounds of (a) the baseline: the plain env stepped k times by
hand with the decoded actions (decode once, then ``env.step`` / ``env.step_mdp`` per raw step,
what a user writes without the transform), and (b) the env with the transform, one ``env.step``
and ``env.step_mdp`` per latent step. Both run the same decoder and the same MuJoCo steps; rows
are the best of the per-round medians, in microseconds per latent step (k = 4 raw steps), and
the last column is (b) / (a).
"""

from __future__ import annotations

import argparse
import statistics
import time

import torch

from dyne_torchrl.envs import ActionSequenceDecode, make_env
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.run_loop import configure_torch

K = 4


def _decoder() -> ActionDecoder:
    decoder = ActionDecoder(2, K, 2)  # the default DynE decoder's shape: 400 hidden, k = 4
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 2.5)
    return decoder.eval()


def _by_hand(decoder, num_envs, steps) -> list[float]:
    env = make_env("reacher_vertical", num_envs=num_envs, seed=0)
    td, times = env.reset(), []
    shape = () if num_envs is None else (num_envs,)
    for _ in range(steps):
        latent = torch.rand(*shape, 2) * 5 - 2.5
        start = time.perf_counter()
        with torch.no_grad():
            actions = decoder.module(latent)
        for i in range(K):
            td = env.step_mdp(env.step(td.set("action", actions[..., i, :])))
        times.append(time.perf_counter() - start)
        if td["done"].any():
            td = env.reset()
    return times


def _transformed(decoder, num_envs, steps) -> list[float]:
    env = make_env("reacher_vertical", num_envs=num_envs, seed=0)
    env.append_transform(ActionSequenceDecode(decoder, gamma=0.99))
    td, times = env.reset(), []
    shape = () if num_envs is None else (num_envs,)
    for _ in range(steps):
        latent = torch.rand(*shape, 2) * 5 - 2.5
        start = time.perf_counter()
        td = env.step_mdp(env.step(td.set("action", latent)))
        times.append(time.perf_counter() - start)
        if td["done"].any():
            td = env.reset()
    return times


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument("--steps", type=int, default=500, help="latent steps per round")
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--num-envs", type=int, nargs="+", default=[1, 8])
    args = parser.parse_args(argv)
    configure_torch()
    decoder = _decoder()
    print(f"threads {torch.get_num_threads()}, {args.steps} latent steps x {args.rounds} rounds")
    print(f"{'envs':>5} | {'(a) by hand, us':>16} | {'(b) transform, us':>18} | (b)/(a)")
    for num_envs in args.num_envs:
        batch = None if num_envs == 1 else num_envs
        hand, transformed = [], []
        for _ in range(args.rounds):
            hand.append(statistics.median(_by_hand(decoder, batch, args.steps)))
            transformed.append(statistics.median(_transformed(decoder, batch, args.steps)))
        a, b = min(hand) * 1e6, min(transformed) * 1e6
        print(f"{num_envs:>5} | {a:>16.0f} | {b:>18.0f} | {b / a:.2f}")


if __name__ == "__main__":
    main()
