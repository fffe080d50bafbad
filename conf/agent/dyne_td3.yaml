# DynE-TD3 (eq. 4-5): TD3 on whitened latent actions of the DynE decoder, k-step open-loop plans.
# Every setting is TD3's (td3.yaml): the same agent, acting through the decoder.
defaults:
  - td3
  - _self_

name: dyne_td3
