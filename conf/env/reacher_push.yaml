# ReacherPush-v2 (SPEC §1, in DynE, not in the seed): push a box to a target on the floor.
defaults:
  - base_env  # the typed schema (dyne_torchrl.config)
  - _self_

name: reacher_push
max_episode_steps: 100
total_steps: 1000000  # raw env steps (no budget in SPEC §5; Turn's)
