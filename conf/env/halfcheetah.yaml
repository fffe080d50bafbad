# @package _global_
# HalfCheetah-v5 (gymnasium MuJoCo, TorchRL's GymEnv; the seed's future work). Its TD3 settings are
# Fujimoto et al.'s for the MuJoCo tasks as in github.com/sfujim/TD3 (main.py; its README: the
# TD3 paper itself used 400-300 networks, batch 100 and lr 1e-3): 25k uniform start steps
# without updates, batch 256, 256-256 networks, Adam 3e-4; noise, tau, delay and discount are
# td3.yaml's (the same values). The option sets agent.* as well, so config.yaml lists env after
# agent.
defaults:
  - base_env@env  # the typed schema (dyne_torchrl.config)
  - _self_

env:
  name: halfcheetah
  max_episode_steps: 1000  # gymnasium's time limit
  total_steps: 1000000     # raw env steps (the TD3 paper's budget)

agent:
  hidden: [256, 256]
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  batch_size: 256
  init_random_steps: 25000
