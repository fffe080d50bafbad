# Hopper-v5 (gymnasium MuJoCo through TorchRL's GymEnv; the seed's future work).
defaults:
  - base_env  # the typed schema (dyne_torchrl.config)
  - _self_

name: hopper
max_episode_steps: 1000  # gymnasium's time limit
total_steps: 1000000     # raw env steps (the TD3 paper's budget)
eval_every: 5000         # the TD3 paper's cadence: 10 episodes of 1000 steps each time
# TD3's settings for the MuJoCo tasks, which agent/td3.yaml reads (an agent.* override still
# wins): Fujimoto et al.'s code, github.com/sfujim/TD3 (main.py; its README says the TD3 paper
# itself used 400-300 networks, batch 100 and lr 1e-3): 25k uniform start steps without
# updates, batch 256, 256-256 networks, Adam 3e-4. Noise, tau, delay and discount are td3.yaml's
# (the same values in both).
td3:
  hidden: [256, 256]
  lr_actor: 3.0e-4
  lr_critic: 3.0e-4
  batch_size: 256
  init_random_steps: 25000
