# IRVAE's scale-invariant relaxed distortion E[Tr M^2] / E[Tr M]^2 (beyond the seed).
# Every other setting is none.yaml's (target, nu_d, nu_e, sampling, reduction, latent_metric).
defaults:
  - none
  - _self_

kind: relaxed
