# No isometric regularization: the DynE baseline. The settings the iso kinds inherit:
# target: which map is regularized: decoder (eq. 10), encoder (eq. 8, on the encoder mean) or both.
# Coefficients are the seed's Table 1 (nu_d, nu_e); sampling: data | mixup | box;
# reduction: mean (the paper's E[.], the seed's code) | sum (x batch size, as DynE's own losses);
# latent_metric: auto | whitened | raw (the latent space's metric; see README, isometry's scale).
defaults:
  - base_iso  # the typed schema (dyne_torchrl.config)
  - _self_

kind: null
target: decoder
decoder_coeff: 1.0e-4
encoder_coeff: 1.0e-3
sampling: data
reduction: mean
latent_metric: auto
