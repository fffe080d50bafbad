# Tuning nu as the seed asks ("tune nu_e, nu_d for a fair evaluation"), with the Hydra Optuna
# sweeper (the optuna extra): TPE over the iso kind and log-uniform nu_d, nu_e in [1e-5, 1],
# regularizing decoder and encoder (iso-enc), maximizing the run's score (its mean evaluation
# return after learning began, step 0 apart: what dyne_td3.py returns). One seed per trial (the `seed` of the command):
# a trial is one run, so rerun the best trials with 5 seeds before reading anything into them.
#   python sota_scripts/dyne_td3.py -m hydra/sweeper=optuna_nu hydra.sweeper.n_trials=30 \
#       'hydra.sweep.subdir=trial${hydra.job.num}'
# (the subdir override gives each trial its own run directory: two trials may share a kind).
defaults:
  - optuna

direction: maximize
study_name: dyne_nu
n_trials: 20
n_jobs: 1
sampler:
  seed: 0
params:
  iso: choice(iso, log, harmonic)
  iso.target: choice(both)
  iso.decoder_coeff: tag(log, interval(1e-5, 1.0))
  iso.encoder_coeff: tag(log, interval(1e-5, 1.0))
