"""The action embeddings, from states (DynE, SPEC §2-3) and from pixels (SA-DynE, SPEC §6).

- :mod:`~dyne_torchrl.embedding.config`: the settings, one family (what both share, then each
  one's) and their cache keys;
- :mod:`~dyne_torchrl.embedding.fit`: the training loop every stage runs (batches, epochs, hooks);
- :mod:`~dyne_torchrl.embedding.stages`: DynE's encoder stage (eq. 1-2, 8) and the decoder stage
  both embeddings use (eq. 3, 10);
- :mod:`~dyne_torchrl.embedding.state` / :mod:`~dyne_torchrl.embedding.pixels`: train, cache and
  reload each embedding (``train_or_load_*``);
- :mod:`~dyne_torchrl.embedding.artifact`: what an artifact holds, and the decoder artifact
  both embeddings share; :mod:`~dyne_torchrl.embedding.diagnostics`: the geometry every encoder and
  decoder artifact records; :mod:`~dyne_torchrl.embedding.nu_sweep`: its ν sweep;
- :mod:`~dyne_torchrl.embedding.reuse`: :func:`load_embedding`, the embedding of a run's settings
  (its overrides, as on the scripts' command lines) for code outside the scripts.
"""

from dyne_torchrl.embedding.config import (
    ActionEmbeddingSettings,
    PixelEmbeddingSettings,
    StateEmbeddingSettings,
)
from dyne_torchrl.embedding.diagnostics import embedding_figures
from dyne_torchrl.embedding.pixels import TrainedPixelEmbedding, train_or_load_pixel_embedding
from dyne_torchrl.embedding.reuse import load_embedding
from dyne_torchrl.embedding.state import TrainedEmbedding, train_or_load_embedding

__all__ = [
    "ActionEmbeddingSettings",
    "PixelEmbeddingSettings",
    "StateEmbeddingSettings",
    "TrainedEmbedding",
    "TrainedPixelEmbedding",
    "embedding_figures",
    "load_embedding",
    "train_or_load_embedding",
    "train_or_load_pixel_embedding",
]
