# ReacherVertical-v2 (SPEC §1): reach a target in the arm's vertical plane.
defaults:
  - base_env  # the typed schema (dyne_torchrl.config)
  - _self_

name: reacher_vertical
max_episode_steps: 100
total_steps: 50000  # raw env steps (SPEC §5: the DynE notebook's budget)
