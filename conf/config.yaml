# DynE-TD3 and TD3 on the DynE reacher tasks (SPEC §5):
#   python sota_scripts/dyne_td3.py env=reacher_turn iso=harmonic
#   python sota_scripts/dyne_td3.py -m seed=0,1,2 iso=none,iso,log,harmonic
defaults:
  - base_config  # the typed schema (dyne_torchrl.config)
  - env: reacher_vertical
  - obs: state
  - agent: dyne_td3
  - iso: none
  - embedding: ${obs}  # state or pixels, as obs (override: embedding=...)
  - logger: csv
  - _self_

seed: 0
total_steps: ${env.total_steps}  # raw env steps: 5e4 Vertical, 1e6 Turn
eval_every: ${env.eval_every}  # raw env steps between evaluations (and checkpoints)
eval_episodes: 10     # deterministic episodes per evaluation
device: auto          # auto: cuda when present, else cpu
resume: false         # continue the run in hydra.run.dir from its last checkpoint
video: false          # write an mp4 of the final policy into the run directory
# Datasets and trained embeddings are cached here, keyed by the settings that determine them.
cache_dir: ${oc.env:DYNE_CACHE,${hydra:runtime.cwd}/.dyne_cache}

hydra:
  run:
    dir: outputs/${env.name}/${obs.name}/${dyne_run:}
  sweep:
    dir: multirun/${now:%Y-%m-%d_%H-%M-%S}
    subdir: ${env.name}/${obs.name}/${dyne_run:}
  job:
    chdir: false
  callbacks:
    check_config:  # refuses bad values before the run or sweep directory is made
      _target_: dyne_torchrl.config.CheckConfig
