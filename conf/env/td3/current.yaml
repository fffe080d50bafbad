# TD3's MuJoCo settings as Fujimoto et al.'s code has them now (github.com/sfujim/TD3, main.py;
# Tianshou's TD3 uses the same): 25k uniform start steps without updates, batch 256, 256-256
# networks, Adam 3e-4. agent/td3.yaml reads them (an agent.* override still wins); noise, tau,
# delay and discount are td3.yaml's (the same values in both). The gymnasium tasks' default.
name: current  # the variant name notes a profile other than the task's default
hidden: [256, 256]
lr_actor: 3.0e-4
lr_critic: 3.0e-4
batch_size: 256
init_random_steps: 25000
