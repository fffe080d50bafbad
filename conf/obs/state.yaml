# Observe the 11-d state vector.
defaults:
  - base_obs  # the typed schema (dyne_torchrl.config)
  - _self_

name: state
