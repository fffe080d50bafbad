# DynE action embedding and decoder (SPEC §2-3), with the reference's settings.
defaults:
  - base_state_embedding  # the typed schema (dyne_torchrl.config)
  - _self_

name: default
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
layers: 1                   # hidden layers after the input layer, e_a and f
# decoder d_a (eq. 3)
stats_batches: 1000         # batches encoded for the latent mean / std / max |w|
dec_layers: 1
decoder_epochs: 10
decoder_steps_per_epoch: 1000
eta: 1e-4                   # norm weight
norm: reference             # reference: sum of per-step L2 norms; squared: eq. 3's E||d(w)||^2
