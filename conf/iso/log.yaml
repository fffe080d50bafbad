# iso-log (seed eq. 12): sum_i log^2 lambda_i.
# Every other setting is none.yaml's (target, nu_d, nu_e, sampling, reduction, latent_metric).
defaults:
  - none
  - _self_

kind: log
