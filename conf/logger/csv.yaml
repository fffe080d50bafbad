# TorchRL's CSVLogger: scalars under <run dir>/logs (works offline).
backend: csv
