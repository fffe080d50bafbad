# TD3 on raw actions, with the same networks, noise, optimizers and schedule as DynE-TD3.
defaults:
  - base_agent  # the typed schema (dyne_torchrl.config)
  - _self_

name: td3
hidden: [400, 300]
lr_actor: 1.0e-3
lr_critic: 1.0e-3
batch_size: 100
gamma: 0.99
tau: 0.005
policy_delay: 2
exploration_noise: 0.1
policy_noise: 0.2
noise_clip: 0.5
loss_function: l2
buffer_size: 1000000
frames_per_batch: 100
utd_ratio: 1.0
# The update step (SPEC §8): lean = the same maths written on plain tensors (about 1.8x faster
# here); torchrl = TD3Loss + SoftUpdate on TensorDicts; auto = lean when the networks allow.
update: auto
compile: false           # torch.compile the lean update's losses (no gain on this 2-core CPU)
cudagraphs: false        # CUDA only: record the lean update as CUDA graphs and replay them
