# TD3's settings in the TD3 paper (Fujimoto et al. 2018) and its code's first commit
# (github.com/sfujim/TD3, 32c6d47): 400-300 networks, batch 100, Adam 1e-3, 10k uniform start
# steps; the curves of docs/anchors/td3_fujimoto2018.csv come from it, on gym's v1 tasks.
#   python sota_scripts/dyne_td3.py env=hopper env/td3=paper_2018 agent=td3
# Differences that stay: the tasks are gymnasium's v5 (not gym v1), and updates follow every
# 100-step batch (as many as its steps) where that code trained once per episode, as many
# updates as the episode had steps; evaluation as there: 10 deterministic episodes every 5000.
name: paper_2018  # in the variant name: "(TD3 2018 settings)"
hidden: [400, 300]
lr_actor: 1.0e-3
lr_critic: 1.0e-3
batch_size: 100
init_random_steps: 10000
