# DynE action embedding and decoder (SPEC §2-3), with the reference's settings.
defaults:
  - base_state_embedding  # the typed schema (dyne_torchrl.config)
  - /embedding_parts/decoder@_here_  # decoder d_a (eq. 3), shared with pixels.yaml
  - _self_

name: state
k: 4                        # actions per window (traj_len)
dataset_size: 100000        # random-behaviour windows
data_envs: 100              # batched envs generating them
predictor_state: reference  # reference: whitened delta row 0 (a constant); real: whitened s_t
# The windows' random behaviour: uniform actions (the reference), or ou: an Ornstein-Uhlenbeck
# process per env and action dimension, x' = x - ou_theta x + ou_sigma N(0, 1) a step, clipped
# to the action box and restarted at each episode start (dyne_torchrl/data/windows.py).
behaviour: uniform
ou_theta: 0.25              # 1 / k: an action keeps its sign for about a window
ou_sigma: 1.0               # stationary std 1.51: about half the actions at the box's bounds
# encoder e_a and predictor f (eq. 1-2)
encoder_epochs: 50
windows_per_epoch: 10000    # windows_per_epoch // batch_size steps an epoch
batch_size: 128
lr: 1e-4                    # Adam (amsgrad for the encoder), both stages
alpha: 1e-4                 # KL weight
hidden: 400
embed_dim: null             # latent size; null: the action dimension (DynE), up to k x A
layers: 1                   # hidden layers after the input layer, e_a and f
