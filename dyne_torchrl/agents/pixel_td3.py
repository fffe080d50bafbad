"""Pixel TD3 (SPEC §6's baseline): its builder, TD3 with conv encoders on raw pixels.

The actor and each twin critic see the uint8 pixels through a conv encoder of their own, trained
end to end by their own loss.

Its runtime object and update are TD3's (:mod:`dyne_torchrl.agents.td3`); ``agent.update=auto``
takes TorchRL's ``TD3Loss`` path, as the lean update computes MLPs alone.
"""

from __future__ import annotations

import torch
from omegaconf import DictConfig
from torchrl.data import ReplayBuffer
from torchrl.envs import EnvBase

from dyne_torchrl.agents.td3 import TD3Agent, td3_agent
from dyne_torchrl.modules.agents import PixelEncoder


def make_pixel_td3_agent(
    cfg: DictConfig, env: EnvBase, replay_buffer: ReplayBuffer, device: torch.device, decoder=None
) -> TD3Agent:
    """TD3 on ``env``'s ``pixels`` (SPEC §6's pixel baseline); ``decoder`` is unused.

    Each network has its own encoder (:class:`~dyne_torchrl.modules.agents.PixelEncoder`),
    rather than SAC-AE/DrQ's critic encoder shared (detached) with the actor, because TorchRL's
    ``TD3Loss`` shares parameters the other way round (parameters of the actor that the critic
    also uses enter the critic detached, so the critic loss would never train a shared
    encoder): separate ones keep ``TD3Loss``, the optimizers, the target update and the update
    step as they are, for about three times the convolutions of a shared encoder. ``TD3Loss``
    draws the two critics' encoders independently.
    """
    channels, _, size = env.observation_spec["pixels"].shape[-3:]
    agent_cfg = cfg.agent

    def encoder() -> PixelEncoder:
        return PixelEncoder(channels // 3, size, agent_cfg.features, agent_cfg.encoder_hidden)

    return td3_agent(
        cfg,
        env,
        replay_buffer,
        device,
        obs_key="pixels",
        features=agent_cfg.features,
        encoder=encoder,
    )
