# TD3 on raw actions (the settings DynE-TD3 and pixel TD3 inherit; the reference's values).
# For DynE-TD3 the noise is in latent units: exploration std times max_e, target smoothing
# std times max_e / k, clip in latent units, as the reference.
defaults:
  - base_agent  # the typed schema (dyne_torchrl.config)
  - _self_

name: td3
# These five default to the env option's `td3` settings where it has them (the gymnasium tasks:
# Fujimoto et al.'s MuJoCo values), else to the DynE reference's given here.
hidden: ${oc.select:env.td3.hidden,[400,300]}
lr_actor: ${oc.select:env.td3.lr_actor,1.0e-3}
lr_critic: ${oc.select:env.td3.lr_critic,1.0e-3}
batch_size: ${oc.select:env.td3.batch_size,100}
gamma: 0.99
tau: 0.005
policy_delay: 2          # actor and target updates every 2nd critic update
exploration_noise: 0.1   # std (DynE-TD3: times max_e)
policy_noise: 0.2        # target policy smoothing std (DynE-TD3: times max_e / k)
noise_clip: 0.5
loss_function: l2        # the reference's MSE
buffer_size: 1000000
frames_per_batch: 100    # one episode a batch ...
utd_ratio: 1.0           # ... then as many updates as it had steps (the reference's schedule)
# Uniform actions (latents) and no updates first: none in the reference.
init_random_steps: ${oc.select:env.td3.init_random_steps,0}
# The update step (SPEC §8): lean = the same maths written on plain tensors (about 1.8x faster
# here); torchrl = TD3Loss + SoftUpdate on TensorDicts; auto = lean when the networks allow.
update: auto
compile: false           # torch.compile the lean update's losses (no gain on this 2-core CPU)
cudagraphs: false        # CUDA only: record the lean update as CUDA graphs and replay them
