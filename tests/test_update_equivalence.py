"""The DynE-TD3 update as the script runs it (TorchRL TD3Loss, vmapped twin critics, fused Adam,
foreach soft update) against a straightforward eager one written from eq. 4-5."""

import copy
from pathlib import Path

import torch
import torch.nn.functional as F
from hydra import compose, initialize_config_dir
from tensordict import TensorDict

from dyne_torchrl.builders import make_agent, make_optimizers, make_rl_env
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.modules.agents import Critic
from dyne_torchrl.training import make_update

B, OBS, LATENT, K, MAX_E = 64, 11, 2, 4, 3.0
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


def test_optimized_update_matches_a_straightforward_one():
    with initialize_config_dir(config_dir=CONF_DIR, version_base=None):
        cfg = compose(config_name="config", overrides=["cache_dir=."])
    decoder = ActionDecoder(2, K)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), MAX_E)
    torch.manual_seed(0)
    agent = make_agent(cfg, make_rl_env(cfg, decoder), decoder)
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
    sigma, clip = cfg.agent.policy_noise * MAX_E / K, cfg.agent.noise_clip

    def plain_update(batch, index):
        s, w, i = batch["observation"], batch["latent_action"], batch["plan_step"].float()
        noise = (torch.randn_like(w) * sigma).clamp(-clip, clip)
        with torch.no_grad():  # eq. 4, bootstrapping at the plan boundary with i = 0
            s2 = batch["next", "observation"]
            w2 = (actor_t(s2) + noise).clamp(-MAX_E, MAX_E)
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

    critic_optimizer, actor_optimizer = make_optimizers(cfg, loss)
    update = make_update(loss, critic_optimizer, actor_optimizer, agent.target_updater, 2)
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
