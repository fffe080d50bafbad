# TorchRL's CSVLogger: scalars under <run dir>/logs (works offline).
defaults:
  - base_logger  # the typed schema (dyne_torchrl.config)
  - _self_

backend: csv
