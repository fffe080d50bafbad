# Train (or reuse from the cache) a DynE action embedding and its decoder, from states or pixels:
#   python sota_scripts/train_embedding.py env=reacher_turn iso=iso
#   python sota_scripts/train_embedding.py obs=pixels    # SA-DynE (embedding=pixels follows obs)
defaults:
  - base_embedding_job  # the typed schema (dyne_torchrl.config)
  - env: reacher_vertical
  - obs: state        # obs=pixels: SA-DynE (the embedding group follows obs)
  - iso: none
  - embedding: ${obs}  # state or pixels, as obs (override: embedding=...)
  - logger: csv      # the geometry goes to it under embedding/ (wandb: a dashboard)
  - _self_

seed: 0
device: cpu         # cuda for the pixel embedding (SPEC §6: 1-2 hours on a GPU)
# Datasets and trained embeddings are cached here, keyed by the settings that determine them.
cache_dir: ${oc.env:DYNE_CACHE,${hydra:runtime.cwd}/.dyne_cache}

hydra:
  callbacks:
    check_config:  # refuses bad values before the run or sweep directory is made
      _target_: dyne_torchrl.config.CheckConfig
