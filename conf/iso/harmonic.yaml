# iso-harmonic (seed eq. 13): Tr M, a smoothness penalty (a constant map minimizes it).
# Every other setting is none.yaml's (target, nu_d, nu_e, sampling, reduction, latent_metric).
defaults:
  - none
  - _self_

kind: harmonic
