# The nu sweep of the geometry (issue: does isometry act?). Trains or reuses each embedding:
#   python sota_scripts/nu_sweep.py kinds=[iso,log,harmonic] coeffs=[1e-4,1e-3,1e-2,1e-1,1]
#   python sota_scripts/nu_sweep.py iso.target=encoder coeffs=[1e-3,1e-2,1e-1,1]
#   python sota_scripts/nu_sweep.py seeds=[0,1] out=docs/geometry
defaults:
  - base_nu_sweep_job  # the typed schema (dyne_torchrl.config)
  - env: reacher_vertical
  - iso: iso          # the settings every row shares (target, sampling, reduction, ...)
  - embedding: state  # DynE from states
  - _self_

kinds: [iso, log, harmonic]           # iso.kind of the rows
coeffs: [1.0e-4, 1.0e-3, 1.0e-2, 1.0e-1, 1.0]  # nu of iso.target's map (nu_e for both)
seeds: [0]
max_latent_error: 0.1                 # acceptable latent error when naming the acting nu
out: null                             # folder for geometry.md / .csv / .png (null: print only)
seed: 0                               # unused: the rows' seeds are `seeds`
device: cpu
cache_dir: ${oc.env:DYNE_CACHE,${hydra:runtime.cwd}/.dyne_cache}

hydra:
  run:
    dir: outputs/geometry/${now:%Y-%m-%d_%H-%M-%S}
  job:
    chdir: false
  callbacks:
    check_config:  # refuses bad values before the run or sweep directory is made
      _target_: dyne_torchrl.config.CheckConfig
