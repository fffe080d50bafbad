# SA-DynE from pixels (SPEC §6) and its action decoder (SPEC §3), with the reference's settings.
# Read by PixelEmbeddingSettings.from_hydra together with env (task, episode length) and
# obs=pixels (image_size, frame_stack). obs=pixels selects it (the group follows obs).
defaults:
  - base_pixel_embedding  # the typed schema (dyne_torchrl.config)
  - /embedding_parts/decoder@_here_  # decoder d_a (eq. 3), shared with state.yaml
  - _self_

name: pixels
k: 4                        # actions per window (traj_len)
dataset_size: 100000        # windows; stored as frames once: about 5 GB at 64x64
stride: null                # window starts every `stride` steps; null: k (consecutive windows)
data_envs: 100              # batched envs generating the episodes
warmup_steps: 0             # 0: stacks at t < 3 repeat the first frame (as CatFrames); 3: reference
# state encoder e_s, action encoder e_a, two frame decoders
encoder_epochs: 200
windows_per_epoch: 10000    # windows_per_epoch // batch_size steps an epoch
batch_size: 128
lr: 3e-4                    # Adam (amsgrad); the decoder stage uses it too, as in the reference
state_kl: 5e-7
action_kl: 5e-7
kl_period: 100              # sawtooth ((epoch - 1) mod period) / period ...
kl_constant_after: 400      # ... then 1 from this epoch on
state_embed_dim: 100
hidden: 400
layers: 1                   # hidden layers of e_a after its input layer
predicted_frames: 2         # last frames of the stack at t+k that are predicted
render_windows: 8           # rows of the per-epoch reconstruction PNG
