"""The DynE-TD3 and TD3 updates as the script runs them (the lean update: stacked twin critics,
fused Adam, foreach soft update; and TorchRL's TD3Loss path) against a straightforward eager one
written from eq. 4-5, on fixed batches and seeds."""

import copy
from pathlib import Path

import pytest
import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from tensordict import TensorDict

from dyne_torchrl.agents import make_agent
from dyne_torchrl.builders import make_replay_buffer, make_rl_env
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.agents import Critic
from dyne_torchrl.modules.latent_box import latent_quantiles

B, OBS, LATENT, K, MAX_E = 64, 11, 2, 4, 3.0
CPU = torch.device("cpu")
CONF_DIR = str(Path(__file__).resolve().parents[1] / "conf")


def _batch(seed):
    g = torch.Generator().manual_seed(seed)
    return TensorDict(
        {
            "observation": torch.randn(B, OBS, generator=g),
            "latent_action": (torch.rand(B, LATENT, generator=g) * 2 - 1) * MAX_E,
            "plan_step": torch.randint(0, K, (B, 1), generator=g),
            "steps_to_next_obs": torch.randint(1, K + 1, (B, 1), generator=g),
            "next": {
                "observation": torch.randn(B, OBS, generator=g),
                "reward": torch.randn(B, 1, generator=g),
                "done": torch.zeros(B, 1, dtype=torch.bool),
                "terminated": torch.rand(B, 1, generator=g) < 0.1,
            },
        },
        [B],
    )


def _asymmetric_latent_quantiles():
    """The quantile table of a latent sample whose dimensions differ in spread and centre."""
    g = torch.Generator().manual_seed(7)
    latents = torch.randn(5000, LATENT, generator=g) * torch.tensor([0.5, 1.5])
    return latent_quantiles(latents + torch.tensor([0.4, -0.3]))


@pytest.mark.parametrize("box", ["max", "quantile"])
@pytest.mark.parametrize("implementation", ["lean", "torchrl"])
def test_optimized_update_matches_a_straightforward_one(implementation, box):
    """Both updates against eq. 4-5 written out, in the reference's box [-max_e, max_e]^d and
    in a per-dimension, asymmetric quantile box (agent.latent_box=quantile)."""
    overrides = ["cache_dir=.", f"agent.update={implementation}", f"agent.latent_box={box}"]
    with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=[*overrides, "agent.latent_quantile=0.9"])
    decoder = ActionDecoder(2, K)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), MAX_E, _asymmetric_latent_quantiles())
    low, high = torch.full((LATENT,), -MAX_E), torch.full((LATENT,), MAX_E)
    if box == "quantile":  # the levels 0.05 and 0.95: rows 100 and 1900 of the table
        low, high = decoder.latent_quantiles[100], decoder.latent_quantiles[1900]
        assert (high - low < 2 * MAX_E).all() and not torch.allclose(low, -high)
    torch.manual_seed(0)
    agent = make_agent(cfg, make_rl_env(cfg, decoder), make_replay_buffer(cfg, CPU), CPU, decoder)
    loss = agent.loss
    # The straightforward twin: plain modules holding the same initial weights.
    actor = copy.deepcopy(loss.actor_network[0].module)
    critics = []
    for twin in range(2):
        critic = Critic(OBS, LATENT, plan_step=True)
        params = loss.qvalue_network_params[twin]
        critic.load_state_dict(
            {k.replace("module.", ""): v for k, v in params.flatten_keys(".").items()}
        )
        critics.append(critic)
    actor_t, critics_t = copy.deepcopy(actor), copy.deepcopy(critics)
    actor_opt = torch.optim.Adam(actor.parameters(), lr=cfg.agent.lr_actor)
    critic_opt = torch.optim.Adam(
        [p for c in critics for p in c.parameters()], lr=cfg.agent.lr_critic
    )
    gamma, tau = cfg.agent.gamma, cfg.agent.tau
    # The target smoothing std: policy_noise times the box's half-width (max_e), over k.
    sigma, clip = cfg.agent.policy_noise * (high - low) / 2 / K, cfg.agent.noise_clip

    def plain_update(batch, index):
        s, w, i = batch["observation"], batch["latent_action"], batch["plan_step"].float()
        noise = (torch.randn_like(w) * sigma).clamp(-clip, clip)
        with torch.no_grad():  # eq. 4, bootstrapping at the plan boundary with i = 0
            s2 = batch["next", "observation"]
            w2 = torch.max(torch.min(actor_t(s2) + noise, high), low)
            assert ((actor_t(s2) >= low) & (actor_t(s2) <= high)).all()
            zero = torch.zeros(B, 1)
            q2 = torch.min(critics_t[0](s2, w2, zero), critics_t[1](s2, w2, zero))
            alive = 1 - batch["next", "terminated"].float()
            y = batch["next", "reward"] + gamma ** batch["steps_to_next_obs"] * alive * q2
        critic_loss = sum(F.mse_loss(c(s, w, i), y) for c in critics)
        critic_opt.zero_grad()
        critic_loss.backward()
        critic_opt.step()
        if index % 2 == 0:  # eq. 5 at i = 0
            actor_loss = -critics[0](s, actor(s), torch.zeros(B, 1)).mean()
            actor_opt.zero_grad()
            actor_loss.backward()
            actor_opt.step()
            for net, target in ((actor, actor_t), *zip(critics, critics_t, strict=True)):
                for p, tp in zip(net.parameters(), target.parameters(), strict=True):
                    tp.data.mul_(1 - tau).add_(tau * p.data)
        return critic_loss

    update = agent.update
    assert type(update).__name__ == ("LeanTD3Update" if implementation == "lean" else "function")
    for index in range(4):
        batch = _batch(index)
        torch.manual_seed(100 + index)
        ours = update(batch.clone(), index)["critic_loss"]
        torch.manual_seed(100 + index)
        plain = plain_update(batch, index)
        torch.testing.assert_close(ours, plain.detach(), rtol=1e-4, atol=1e-5)
    for ours, plain in zip(
        loss.actor_network[0].module.parameters(), actor.parameters(), strict=True
    ):
        torch.testing.assert_close(ours, plain, rtol=1e-4, atol=1e-5)
    for twin in range(2):
        ours = loss.qvalue_network_params[twin].flatten_keys(".")
        for name, plain in critics[twin].state_dict().items():
            torch.testing.assert_close(ours["module." + name], plain, rtol=1e-4, atol=1e-5)


def _td3_agent(overrides):
    with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=["cache_dir=.", "agent=td3", *overrides])
    torch.manual_seed(0)
    agent = make_agent(cfg, make_rl_env(cfg), make_replay_buffer(cfg, CPU), CPU)
    return cfg, agent


def test_lean_td3_update_matches_torchrls_td3loss():
    """Raw-action TD3: the lean update and TD3Loss + SoftUpdate give the same losses and
    parameters, update after update (critic, actor and target networks)."""
    runs = {}
    for implementation in ("lean", "torchrl"):
        _, agent = _td3_agent([f"agent.update={implementation}"])
        losses = []
        for index in range(6):
            batch = _batch(index).rename_key_("latent_action", "action")
            batch["action"] = batch["action"].clamp(-1, 1)
            torch.manual_seed(200 + index)
            losses.append(agent.update(batch, index))
        runs[implementation] = losses, agent.loss.state_dict()
    (lean_losses, lean_state), (ref_losses, ref_state) = runs["lean"], runs["torchrl"]
    for lean, ref in zip(lean_losses, ref_losses, strict=True):
        assert lean.keys() == ref.keys()
        for key in lean:
            torch.testing.assert_close(lean[key], ref[key], rtol=1e-4, atol=1e-5)
    assert lean_state.keys() == ref_state.keys()
    for key in lean_state:
        torch.testing.assert_close(lean_state[key], ref_state[key], rtol=1e-4, atol=1e-5)
    initial = _td3_agent([])[1].loss.state_dict()
    moved = [key for key in lean_state if not torch.equal(lean_state[key], initial[key])]
    assert any("target_actor" in key for key in moved) and any("target_q" in key for key in moved)


def test_replay_sampler_draws_what_the_buffer_would():
    from torchrl.data import LazyTensorStorage, TensorDictReplayBuffer

    from dyne_torchrl.data.replay import ReplaySampler

    buffer = TensorDictReplayBuffer(storage=LazyTensorStorage(500), batch_size=32)
    buffer.extend(_batch(0))  # 64 of 500 slots filled
    roles = {"obs": "observation", "reward": ("next", "reward")}
    sampler = ReplaySampler(buffer, roles, 32)
    torch.manual_seed(3)
    reference = buffer.sample()
    torch.manual_seed(3)
    sample = sampler()
    assert sample.keys() == roles.keys()
    torch.testing.assert_close(sample["obs"], reference["observation"], rtol=0, atol=0)
    torch.testing.assert_close(sample["reward"], reference["next", "reward"], rtol=0, atol=0)
    buffer.extend(_batch(1))  # later writes are seen: rows 64..127 now exist
    torch.manual_seed(4)
    rows = torch.randint(0, 128, (32,))
    torch.manual_seed(4)
    torch.testing.assert_close(sampler()["obs"], buffer.storage[rows]["observation"])


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["agent.update=fast"], "Unknown agent.update 'fast'"),
        (["agent.update=torchrl", "agent.compile=true"], "agent.compile apply to the lean"),
        (["agent.cudagraphs=true"], "agent.cudagraphs=true needs the networks on a CUDA"),
    ],
)
def test_update_options_fail_clearly(overrides, message):
    with pytest.raises(ValueError, match=message):
        _td3_agent(overrides)


def test_compiled_lean_update_matches_the_eager_one(monkeypatch):
    """agent.compile=true: the same losses and parameters as eager (inductor told to draw the
    target-policy noise from torch's generator, as eager does)."""
    import torch._inductor.config

    from dyne_torchrl.lean_update import LeanTD3Update
    from dyne_torchrl.modules.agents import make_actor, make_critic
    from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss

    monkeypatch.setattr(torch._inductor.config, "fallback_random", True)
    runs = []
    for compiled in (False, True):
        torch.manual_seed(0)
        actor = make_actor(OBS, LATENT, MAX_E, action_key="latent_action", hidden=(16, 16))
        critic = make_critic(
            OBS, LATENT, action_key="latent_action", plan_step_key="plan_step", hidden=(16, 16)
        )
        loss = DynETD3Loss(actor, critic, max_latent=MAX_E, k=K)
        optimizers = [
            torch.optim.Adam([p for p in params.values(True, True) if p.requires_grad])
            for params in (loss.qvalue_network_params, loss.actor_network_params)
        ]
        update = LeanTD3Update(loss, *optimizers, tau=0.1, compile=compiled)
        losses = []
        for index in range(4):
            torch.manual_seed(index)
            losses.append(update(_batch(index), index)["critic_loss"])
        runs.append((torch.stack(losses), loss.state_dict()))
    torch.testing.assert_close(runs[1][0], runs[0][0], rtol=1e-5, atol=1e-6)
    for key, value in runs[0][1].items():
        torch.testing.assert_close(runs[1][1][key], value, rtol=1e-5, atol=1e-6)


def test_auto_update_leaves_encoder_networks_to_torchrl(tmp_path):
    """pixel_td3's actor and critics hold conv encoders the lean update does not compute:
    ``auto`` must take TorchRL's path for them and ``lean`` must refuse them."""
    overrides = ["agent=pixel_td3", "obs=pixels", "obs.image_size=32", "agent.buffer_size=100"]
    with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=[f"cache_dir={tmp_path}", *overrides])
    cfg.agent.update = "auto"
    env, buffer = make_rl_env(cfg), make_replay_buffer(cfg, CPU)
    agent = make_agent(cfg, env, buffer, CPU)
    assert type(agent.update).__name__ == "function" and agent.sample == buffer.sample
    cfg.agent.update = "lean"
    with pytest.raises(TypeError, match=r"Use agent\.update=torchrl"):
        make_agent(cfg, env, buffer, CPU)


def _lean_update_of(actor):
    """LeanTD3Update on a DynE-TD3 loss of ``actor`` and a small plan-step critic."""
    from dyne_torchrl.lean_update import LeanTD3Update
    from dyne_torchrl.modules.agents import make_critic
    from dyne_torchrl.objectives.dyne_td3 import DynETD3Loss

    critic = make_critic(
        OBS, LATENT, action_key="latent_action", plan_step_key="plan_step", hidden=(8,)
    )
    loss = DynETD3Loss(actor, critic, max_latent=MAX_E, k=K)
    optimizers = [torch.optim.Adam(loss.parameters()), torch.optim.Adam(loss.parameters())]
    return LeanTD3Update(loss, *optimizers, tau=0.1)


def test_lean_update_refuses_wrappers_it_does_not_compute():
    """A parameter-free module in front of the MLP (here a Tanh squashing the observation)
    changes the maths: the lean update must refuse it rather than skip it."""
    from tensordict.nn import TensorDictModule
    from torch import nn

    from dyne_torchrl.lean_update import UnsupportedNetworkError
    from dyne_torchrl.modules.agents import Actor, Encoded

    squashed = Encoded(nn.Tanh(), Actor(OBS, LATENT, MAX_E, hidden=(8,)))
    actor = TensorDictModule(squashed, in_keys=["observation"], out_keys=["latent_action"])
    with pytest.raises(UnsupportedNetworkError, match=r"also holds a (Encoded|Tanh)"):
        _lean_update_of(actor)


def test_lean_update_refuses_an_mlp_with_other_layers():
    """A LayerNorm inside the actor's MLP: the lean update computes Linear/ReLU stacks only."""
    from torch import nn

    from dyne_torchrl.lean_update import UnsupportedNetworkError
    from dyne_torchrl.modules.agents import make_actor

    actor = make_actor(OBS, LATENT, MAX_E, action_key="latent_action", hidden=(8,))
    actor.module.net.insert(1, nn.LayerNorm(8))
    with pytest.raises(UnsupportedNetworkError, match=r"LayerNorm.*agent\.update=torchrl"):
        _lean_update_of(actor)
