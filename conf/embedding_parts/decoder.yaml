# The action decoder d_a (eq. 3, SPEC §3), trained against the frozen e_a: the settings both
# embeddings (embedding/state.yaml, embedding/pixels.yaml) include, with the reference's values.
# Not a config group to select: override its keys through the embedding, e.g. embedding.eta=1e-3.
stats_batches: 1000         # batches encoded for the latent mean / std / max |w| / quantiles
dec_layers: 1
decoder_epochs: 10
decoder_steps_per_epoch: 1000
eta: 1e-4                   # norm weight
norm: reference             # reference: sum of per-step L2 norms; squared: eq. 3's E||d(w)||^2
decoder_seed: null           # an integer redraws d_a alone (init, batches): the nu = 0 null
