# DynE-TD3 (eq. 4-5): TD3 on whitened latent actions of the DynE decoder, k-step open-loop plans.
# Every other setting is TD3's (td3.yaml): the same agent, acting through the decoder.
defaults:
  - td3
  - _self_

name: dyne_td3
# The box of the actor's latents, its noise and eq. 4's target clamp: max = [-max_e, max_e]^d, the
# reference's (max_e = max |w| of the data's whitened latents); quantile = per dimension, the
# data latents' quantiles at (1 - q) / 2 and (1 + q) / 2, q = latent_quantile (a multiple of
# 0.001), where the noise std scales with each dimension's half-width instead of max_e.
latent_box: max
latent_quantile: 0.99
