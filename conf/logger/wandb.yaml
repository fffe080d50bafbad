# Weights & Biases. Offline by default (sync later with `wandb sync <run dir>/wandb`);
# logger.mode=online after `wandb login`.
backend: wandb
project: dyne-torchrl
mode: offline
