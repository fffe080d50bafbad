# TD3 on raw pixels (DynE's pixel baseline, SPEC §6-7; needs obs=pixels): TD3's settings, with
# the actor and each twin critic seeing the uint8 frame stack through a conv encoder of its own
# (e_s's conv stack without BatchNorm, then a linear layer, LayerNorm and tanh), trained end to
# end by its loss. See dyne_torchrl.modules.agents.PixelEncoder and dyne_torchrl.agents.pixel_td3.
defaults:
  - td3
  - _self_

name: pixel_td3
features: 100         # encoder output, the size of S-DynE's state embedding
encoder_hidden: 400   # features of the conv stack's last layer, as e_s
# The buffer keeps the uint8 stacks at t and t+1: 2 x 49 kB a step at 64x64, 9.8 GB at 1e5
# steps (on the GPU when there is one), against 1e6 steps of 11-d states for td3.
buffer_size: 100000
# The lean update (dyne_torchrl.lean_update) handles MLP actors and critics only.
update: torchrl
