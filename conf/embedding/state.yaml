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
# encoder e_a and predictor f (eq. 1-2)
encoder_epochs: 50
windows_per_epoch: 10000    # windows_per_epoch // batch_size steps an epoch
batch_size: 128
lr: 1e-4                    # Adam (amsgrad for the encoder), both stages
alpha: 1e-4                 # KL weight
hidden: 400
embed_dim: null             # latent size; null: the action dimension (DynE), up to k x A
layers: 1                   # hidden layers after the input layer, e_a and f
