# iso (seed eq. 11): sum_i (lambda_i - 1)^2.
# Every other setting is none.yaml's (target, nu_d, nu_e, sampling, reduction, latent_metric).
defaults:
  - none
  - _self_

kind: iso
