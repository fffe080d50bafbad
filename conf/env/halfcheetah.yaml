# HalfCheetah-v5 (gymnasium MuJoCo through TorchRL's GymEnv; the seed's future work).
defaults:
  - base_env  # the typed schema (dyne_torchrl.config)
  - td3: current
  - _self_

name: halfcheetah
max_episode_steps: 1000  # gymnasium's time limit
total_steps: 1000000     # raw env steps (the TD3 paper's budget)
eval_every: 5000         # the TD3 paper's cadence: 10 episodes of 1000 steps each time
# TD3's settings for the MuJoCo tasks, which agent/td3.yaml reads: env/td3/current.yaml
# (Fujimoto et al.'s code now), or env/td3=paper_2018 (the TD3 paper's).
