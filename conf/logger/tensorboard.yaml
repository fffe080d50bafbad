# TensorBoard event files under <run dir>/logs: tensorboard --logdir outputs
backend: tensorboard
