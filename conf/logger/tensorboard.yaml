# TensorBoard event files under <run dir>/logs: tensorboard --logdir outputs
defaults:
  - base_logger  # the typed schema (dyne_torchrl.config)
  - _self_

backend: tensorboard
