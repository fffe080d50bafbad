# DynE-SAC: TorchRL's SAC, unchanged, acting in DynE's latent action space through
# envs.ActionSequenceDecode (each latent action is k raw steps). Not a variant of the seed or of
# the DynE paper: a demonstration that the decoder composes with other TorchRL algorithms.
#   python sota_scripts/dyne_sac.py
#   python sota_scripts/dyne_sac.py -m seed=0,1,2
defaults:
  - base_sac_config  # the typed schema (dyne_torchrl.config)
  - env: reacher_vertical
  - obs: state
  - iso: none        # the decoder's regularizer, as for DynE-TD3
  - embedding: ${obs}  # state or pixels, as obs (override: embedding=...)
  - logger: csv
  - _self_

agent:
  name: dyne_sac
  hidden: [256, 256]
  lr: 3.0e-4              # Adam, actor, critics and entropy weight
  batch_size: 256
  gamma: 0.99             # per raw step
  tau: 0.005
  alpha_init: 1.0
  buffer_size: 1000000
  frames_per_batch: 25    # latent steps a batch (one 100-step episode at k = 4)
  init_random_steps: 1000 # raw steps of uniform latent actions before the policy acts
  utd_ratio: 1.0          # updates per raw step: DynE-TD3's schedule
  target: semi_mdp        # semi_mdp: sum_j g^j r_j + g^n Q(s',a'); latent: sum_j r_j + g^k Q(s',a')

seed: 0
total_steps: 25000    # raw env steps
eval_every: ${env.eval_every}  # raw env steps between evaluations (and checkpoints)
eval_episodes: 10     # deterministic episodes per evaluation, the same as dyne_td3.py's
device: auto
resume: false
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
