# Observe 4 stacked 64x64 RGB frames of the track camera (12x64x64 uint8).
defaults:
  - base_obs  # the typed schema (dyne_torchrl.config)
  - _self_

name: pixels
frame_stack: 4
image_size: 64
