"""Time per TD3 / DynE-TD3 update, beside a plain eager PyTorch TD3 measured in the same run.

Run: ``python benchmarks/bench_update.py [--updates 300] [--rounds 3] [--device cuda]
[--compile] [--cudagraphs]``.

Shapes (SPEC §8): batch 100, 400-300 ReLU networks, twin critics, actor every 2nd update,
11-d states, 2-d (latent) actions, k = 4. Rows, each the best of the per-round medians of
interleaved rounds:
(a) baseline: TD3 in the style of the TD3 authors' reference code, written here: nn.Sequential
    MLPs, torch.optim.Adam with default options, targets updated by a Python loop over
    parameters, a tensor replay buffer sampled by index;
(b) TorchRL's stock TD3Loss + SoftUpdate (eager, default options);
(c) our TD3 update and (d) our DynE-TD3 update, exactly as ``sota_scripts/dyne_td3.py`` builds
    and runs them with the default ``agent.update=auto`` (the lean update and its replay
    sampler); (d') the same DynE-TD3 agent with ``agent.update=torchrl`` (TD3Loss + SoftUpdate
    on TensorDicts), with ``--compile`` (e) ``agent.compile=true`` and with ``--cudagraphs``
    (CUDA only) (f) ``agent.cudagraphs=true``;
plus the compute floor (the forward and backward matrix products of one update alone), and
one optimizer step of each embedding stage as ``train_or_load_embedding`` runs it: the DynE
encoder step (eq. 1-2) with and without iso on the encoder (eq. 8), the decoder step (eq. 3)
with and without iso / iso-log / iso-harmonic on the decoder (eq. 10-13).
All rows run with the scripts' process settings (``configure_torch``) and the same threads, on
``--device`` (on CUDA every timed call ends with a synchronize).
The last line reads ``dyne_td3/eager ratio: X`` with X = (d) / (a).
"""

from __future__ import annotations

import argparse
import copy
import dataclasses
import statistics
import time
from pathlib import Path

import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from torch import nn
from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer
from torchrl.objectives import SoftUpdate, TD3Loss, ValueEstimators

from dyne_torchrl.agents import make_agent
from dyne_torchrl.builders import make_replay_buffer, make_rl_env
from dyne_torchrl.data.windows import make_window_dataset
from dyne_torchrl.embedding import StateEmbeddingSettings
from dyne_torchrl.embedding.fit import fit_step
from dyne_torchrl.embedding.stages import decoder_stage, encoder_stage
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.agents import make_actor, make_critic
from dyne_torchrl.run_loop import configure_torch

BATCH, OBS, ACT, K, BUFFER = 100, 11, 2, 4, 50_000
CONF = str(Path(__file__).resolve().parents[1] / "conf")


DEVICE = torch.device("cpu")  # set by --device


def random_steps(n: int) -> TensorDict:
    """Stored steps in the layout the script's replay buffer holds (both agents' keys)."""
    return _random_steps(n).to(DEVICE)


def _random_steps(n: int) -> TensorDict:
    return TensorDict(
        {
            "observation": torch.randn(n, OBS),
            "action": torch.rand(n, ACT) * 2 - 1,
            "latent_action": torch.randn(n, ACT),
            "plan_step": torch.randint(0, K, (n, 1)),
            "steps_to_next_obs": torch.randint(1, K + 1, (n, 1)),
            "next": {
                "observation": torch.randn(n, OBS),
                "reward": torch.randn(n, 1),
                "done": torch.zeros(n, 1, dtype=torch.bool),
                "terminated": torch.zeros(n, 1, dtype=torch.bool),
            },
        },
        [n],
    )


# -- (a) the eager baseline ------------------------------------------------------------------
def mlp(i: int, o: int) -> nn.Sequential:
    return nn.Sequential(
        nn.Linear(i, 400), nn.ReLU(), nn.Linear(400, 300), nn.ReLU(), nn.Linear(300, o)
    )


class EagerTD3:
    """Fujimoto-style TD3: separate Q1/Q2 modules, default Adam, Python-loop target update."""

    def __init__(self):
        self.actor = mlp(OBS, ACT).to(DEVICE)
        self.q1, self.q2 = mlp(OBS + 2 * ACT, 1).to(DEVICE), mlp(OBS + 2 * ACT, 1).to(DEVICE)
        self.actor_t, self.q1_t, self.q2_t = map(copy.deepcopy, (self.actor, self.q1, self.q2))
        self.actor_opt = torch.optim.Adam(self.actor.parameters(), lr=1e-3)
        self.critic_opt = torch.optim.Adam([*self.q1.parameters(), *self.q2.parameters()], lr=1e-3)
        data = random_steps(BUFFER)
        self.s, self.a = data["observation"], data["action"]
        self.r, self.s2 = data["next", "reward"], data["next", "observation"]
        self.nd = 1.0 - data["next", "terminated"].float()
        self.it = 0

    def pi(self, net, s):
        return torch.tanh(net(s))

    def q(self, net, s, a):
        return net(torch.cat([s, a.repeat(1, 2)], 1))  # the reference's action repeat

    def update(self):
        idx = torch.randint(0, BUFFER, (BATCH,), device=DEVICE)
        s, a, r, s2, nd = self.s[idx], self.a[idx], self.r[idx], self.s2[idx], self.nd[idx]
        with torch.no_grad():
            noise = (torch.randn_like(a) * 0.2).clamp(-0.5, 0.5)
            a2 = (self.pi(self.actor_t, s2) + noise).clamp(-1, 1)
            q_t = torch.min(self.q(self.q1_t, s2, a2), self.q(self.q2_t, s2, a2))
            y = r + nd * 0.99 * q_t
        loss = F.mse_loss(self.q(self.q1, s, a), y) + F.mse_loss(self.q(self.q2, s, a), y)
        self.critic_opt.zero_grad()
        loss.backward()
        self.critic_opt.step()
        if self.it % 2 == 0:
            actor_loss = -self.q(self.q1, s, self.pi(self.actor, s)).mean()
            self.actor_opt.zero_grad()
            actor_loss.backward()
            self.actor_opt.step()
            for net, target in (
                (self.q1, self.q1_t),
                (self.q2, self.q2_t),
                (self.actor, self.actor_t),
            ):
                for p, tp in zip(net.parameters(), target.parameters(), strict=True):
                    tp.data.copy_(0.005 * p.data + 0.995 * tp.data)
        self.it += 1


# -- (b) TorchRL's stock path ------------------------------------------------------------------
def stock_torchrl():
    actor = make_actor(OBS, ACT, 1.0)
    critic = make_critic(OBS, ACT)
    loss = TD3Loss(actor, critic, bounds=(-1.0, 1.0), loss_function="l2").to(DEVICE)
    loss.make_value_estimator(ValueEstimators.TD0, gamma=0.99)
    updater = SoftUpdate(loss, tau=0.005)
    critic_opt = torch.optim.Adam(loss.qvalue_network_params.values(True, True), lr=1e-3)
    actor_opt = torch.optim.Adam(loss.actor_network_params.values(True, True), lr=1e-3)
    buffer = TensorDictReplayBuffer(
        storage=LazyTensorStorage(BUFFER, device=DEVICE), batch_size=BATCH
    )
    buffer.extend(random_steps(BUFFER).select("observation", "action", "next"))
    state = {"it": 0}

    def update():
        batch = buffer.sample()
        critic_loss, _ = loss.value_loss(batch)
        critic_opt.zero_grad()
        critic_loss.backward()
        critic_opt.step()
        if state["it"] % 2 == 0:
            actor_loss, _ = loss.actor_loss(batch)
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            updater.step()
        state["it"] += 1

    return update


# -- (c), (d) ours, as the script builds them ----------------------------------------------------
def compose_config(*overrides: str):
    with initialize_config_dir(config_dir=CONF, version_base=None):
        return compose(
            config_name="config", overrides=["cache_dir=.", f"device={DEVICE}", *overrides]
        )


def ours(agent_name: str, *overrides: str):
    cfg = compose_config(f"agent={agent_name}", *overrides)
    decoder = None
    if agent_name == "dyne_td3":
        decoder = ActionDecoder(ACT, K)
        decoder.set_latent_stats(torch.zeros(ACT), torch.ones(ACT), 3.0)
        decoder = decoder.to(DEVICE)
    env = make_rl_env(cfg, decoder, device=DEVICE)
    buffer = make_replay_buffer(cfg, DEVICE)
    agent = make_agent(cfg, env, buffer, DEVICE, decoder)
    buffer.extend(random_steps(BUFFER).select(*agent.stored_keys))
    state = {"it": 0}

    def step():
        agent.update(agent.sample(), state["it"])
        state["it"] += 1

    return step


# -- embedding stages, as train_or_load_embedding runs them ----------------------------------------
def embedding_steps() -> dict:
    """One optimizer step of each stage, on a small real window dataset (default sizes)."""
    data = make_window_dataset("reacher_vertical", k=K, size=2_000, num_envs=20)
    rows = {}
    for iso in ("none", "iso", "log", "harmonic"):
        target = "both" if iso != "none" else "decoder"
        config = StateEmbeddingSettings.from_hydra(
            compose_config(f"iso={iso}", f"iso.target={target}")
        )
        config = dataclasses.replace(config, stats_batches=10)
        encoder, _, stage = encoder_stage(config, data, DEVICE)
        if iso in ("none", "iso"):
            label = "embedding step (eq. 1-2)" + (" + iso-enc" if iso == "iso" else "")
            rows[label] = stage_step(stage)
        decoder_name = {"none": "", "iso": " + iso", "log": " + iso-log", "harmonic": " + iso-harm"}
        _, stage = decoder_stage(config, encoder, data, DEVICE)
        rows["decoder step (eq. 3)" + decoder_name[iso]] = stage_step(stage)
    return rows


def stage_step(stage):
    def step():
        fit_step(stage.losses, stage.optimizer, stage.sample())

    return step


def floor():
    """The matrix products of one update alone (forward + backward of every network pass)."""
    x_critic = torch.randn(BATCH, OBS + 2 * ACT, device=DEVICE, requires_grad=True)
    x_actor = torch.randn(BATCH, OBS, device=DEVICE, requires_grad=True)
    q = mlp(OBS + 2 * ACT, 1).to(DEVICE)
    pi = mlp(OBS, ACT).to(DEVICE)

    def step():
        with torch.no_grad():  # target actor and 2 target critics
            pi(x_actor)
            q(x_critic)
            q(x_critic)
        (q(x_critic).sum() + q(x_critic).sum()).backward()  # 2 critics, forward + backward
        # Every 2nd update: actor forward + critic forward, backward through both (halved).
        if step.odd:
            q(torch.cat([x_actor, pi(x_actor).repeat(1, 2)], 1)).sum().backward()
        step.odd = not step.odd

    step.odd = True
    return step


def median_ms(fn, updates: int) -> float:
    sync = torch.cuda.synchronize if DEVICE.type == "cuda" else (lambda: None)
    for _ in range(20):
        fn()
    times = []
    for _ in range(updates):
        sync()
        start = time.perf_counter()
        fn()
        sync()  # a GPU step is timed when it has run, not when it was queued
        times.append(time.perf_counter() - start)
    return statistics.median(times) * 1e3


def main() -> None:
    parser = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    parser.add_argument("--updates", type=int, default=300)
    parser.add_argument("--rounds", type=int, default=3)
    parser.add_argument("--compile", action="store_true", help="add agent.compile=true")
    parser.add_argument(
        "--cudagraphs", action="store_true", help="add agent.cudagraphs=true (CUDA only)"
    )
    parser.add_argument("--device", default="cpu", help="cpu, cuda or cuda:N")
    args = parser.parse_args()
    global DEVICE
    DEVICE = torch.device(args.device)
    if args.cudagraphs and DEVICE.type != "cuda":
        parser.error("--cudagraphs needs --device cuda")
    configure_torch()
    baseline = EagerTD3()
    rows = {
        "(a) eager TD3 baseline": baseline.update,
        "(b) TorchRL TD3Loss + SoftUpdate": stock_torchrl(),
        "(c) ours: td3": ours("td3"),
        "(d) ours: dyne_td3": ours("dyne_td3"),
        "(d') dyne_td3, update=torchrl": ours("dyne_td3", "agent.update=torchrl"),
        "compute floor (matmuls only)": floor(),
    }
    if args.compile:
        rows["(e) dyne_td3, compile=true"] = ours("dyne_td3", "agent.compile=true")
    if args.cudagraphs:
        rows["(f) dyne_td3, cudagraphs=true"] = ours("dyne_td3", "agent.cudagraphs=true")
    rows.update(embedding_steps())
    best = {name: float("inf") for name in rows}
    for _ in range(args.rounds):  # interleaved, best median: outside load hits all rows alike
        for name, fn in rows.items():
            best[name] = min(best[name], median_ms(fn, args.updates))
    base = best["(a) eager TD3 baseline"]
    print(
        f"device: {DEVICE}, threads: {torch.get_num_threads()}, batch {BATCH}, 400-300, "
        "twin critics"
    )
    print(f"{'step':<36}{'ms':>8}{'vs (a)':>9}")
    for name, value in best.items():
        print(f"{name:<36}{value:>8.2f}{value / base:>8.2f}x")
    print(f"dyne_td3/eager ratio: {best['(d) ours: dyne_td3'] / base:.2f}")


if __name__ == "__main__":
    main()
