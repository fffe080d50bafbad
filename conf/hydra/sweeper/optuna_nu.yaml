# Tuning nu as the seed asks ("tune nu_e, nu_d for a fair evaluation"), with the Hydra Optuna
# sweeper (the optuna extra): seeded TPE over the iso kind, the maps it regularizes and log-uniform
# nu_d, nu_e in [1e-5, 1]. iso.target=decoder (eq. 10 alone) reuses the seed's nu = 0 encoder from
# the cache, so its trials are cheap, and ignores nu_e (drawn in every trial all the same);
# iso.target=both is the seed's iso-enc (eq. 8 and 10). The objective is the run's score, its mean
# evaluation return after learning began (step 0 apart): what dyne_td3.py's main returns.
#
# Tune on a seed the reported runs never use (they use 0-4): `seed: 100` below, so that the nu
# picked is not scored again on the runs it was picked from. At 25k steps on ReacherVertical:
#   python sota_scripts/dyne_td3.py -m hydra/sweeper=optuna_nu total_steps=25000 \
#       hydra.sweep.dir=multirun/nu_study 'hydra.sweep.subdir=trial${hydra.job.num}'
#   python sota_scripts/study.py multirun/nu_study --out docs/study/nu_study
# (the subdir gives each trial its own run directory, trial<number>, the number study.py lists;
# hydra.sweeper.n_trials=N for another number of trials; iso.target=both on the command line
# searches iso-enc alone). A trial is one run of one seed: rerun the best configurations that
# study.py prints on the reported seeds before reading anything into them.
defaults:
  - optuna

direction: maximize
study_name: dyne_nu
n_trials: 30
n_jobs: 1
sampler:
  seed: 0
params:
  seed: 100  # a tuning seed: a command-line seed=... replaces it
  iso: choice(iso, log, harmonic)
  iso.target: choice(decoder, both)
  iso.decoder_coeff: tag(log, interval(1e-5, 1.0))
  iso.encoder_coeff: tag(log, interval(1e-5, 1.0))
