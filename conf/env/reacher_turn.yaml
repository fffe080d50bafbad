# ReacherTurn-v2 (SPEC §1): turn a spinner until its tip reaches the target.
defaults:
  - base_env  # the typed schema (dyne_torchrl.config)
  - _self_

name: reacher_turn
max_episode_steps: 100
total_steps: 1000000  # raw env steps (SPEC §5: the DynE notebook's budget)
