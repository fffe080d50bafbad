"""The agents the scripts train, one module per kind; :func:`make_agent` builds the config's.

- ``td3`` (:mod:`~dyne_torchrl.agents.td3`): TD3 on raw actions (Fujimoto et al.), from states or,
  from pixels, through the frozen state encoder of the pixel embedding (S-DynE-TD3);
- ``dyne_td3`` (:mod:`~dyne_torchrl.agents.dyne_td3`): DynE-TD3 (eq. 4-5) on the latent actions
  of a DynE decoder (SA-DynE-TD3 from pixels);
- ``pixel_td3`` (:mod:`~dyne_torchrl.agents.pixel_td3`): TD3 with conv encoders on raw pixels;
- ``dyne_sac`` (:mod:`~dyne_torchrl.agents.dyne_sac`): TorchRL's SAC on an env that decodes
  latent actions (``sota_scripts/dyne_sac.py``).

The TD3 family shares networks, noise, optimizers, schedule, the runtime
:class:`~dyne_torchrl.agents.td3.TD3Agent` and its update.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase

from dyne_torchrl.agents.dyne_sac import DynESACAgent, make_dyne_sac_agent
from dyne_torchrl.agents.dyne_td3 import make_dyne_td3_agent
from dyne_torchrl.agents.pixel_td3 import make_pixel_td3_agent
from dyne_torchrl.agents.td3 import TD3Agent, make_td3_agent
from dyne_torchrl.config.checks import ConfigError, observation_problems, raise_problems

BUILDERS = {
    "td3": make_td3_agent,
    "dyne_td3": make_dyne_td3_agent,
    "pixel_td3": make_pixel_td3_agent,
    "dyne_sac": make_dyne_sac_agent,
}
LATENT_AGENTS = ("dyne_td3", "dyne_sac")  # act through a DynE decoder


def check_agent(cfg: DictConfig) -> str:
    """Checks that ``agent``, ``obs`` and ``embedding`` fit; returns the agent's name."""
    name = cfg.agent.name
    if name not in BUILDERS:
        raise ConfigError(f"Unknown agent {name!r}. Valid agents: {', '.join(BUILDERS)}.")
    raise_problems(observation_problems(cfg, name))
    return name


def make_agent(
    cfg: DictConfig,
    env: EnvBase,
    replay_buffer: ReplayBuffer,
    device: torch.device,
    decoder=None,
) -> TD3Agent | DynESACAgent:
    """The agent of ``cfg.agent.name`` on ``env`` (the train env), ``device`` and
    ``replay_buffer``, which it samples; ``decoder``: the DynE decoder of ``dyne_td3``."""
    return BUILDERS[check_agent(cfg)](cfg, env, replay_buffer, device, decoder)


__all__ = [
    "BUILDERS",
    "LATENT_AGENTS",
    "DynESACAgent",
    "TD3Agent",
    "check_agent",
    "make_agent",
]
