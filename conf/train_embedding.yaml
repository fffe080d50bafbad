# Train (or reuse from the cache) a DynE action embedding and its decoder:
#   python sota_scripts/train_embedding.py env=reacher_turn iso=iso
defaults:
  - env: reacher_vertical
  - obs: state        # unused by the embedding (it sees qpos ++ qvel); kept for a uniform CLI
  - iso: none
  - embedding: default
  - _self_

seed: 0
device: cpu
# Datasets and trained embeddings are cached here, keyed by the settings that determine them.
cache_dir: ${oc.env:DYNE_CACHE,${hydra:runtime.cwd}/.dyne_cache}
