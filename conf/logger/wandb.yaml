# Weights & Biases. Offline by default (sync later with `wandb sync <run dir>/wandb`);
# logger.mode=online after `wandb login`.
defaults:
  - base_logger  # the typed schema (dyne_torchrl.config)
  - _self_

backend: wandb
project: dyne-torchrl
mode: offline
