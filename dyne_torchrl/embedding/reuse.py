"""The embedding a run of the scripts uses, for code outside them.

:func:`load_embedding` takes the settings as the scripts' command lines spell them: Hydra
overrides of ``conf/train_embedding.yaml`` (``env=reacher_turn``, ``iso=log``, ``obs=pixels``,
``embedding.k=2``, ``seed=1``). The embedding it returns is the one ``dyne_td3.py`` with the same
overrides uses, under the same cache key in the same cache, trained there first if absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import torch
from hydra import compose, initialize_config_dir

from dyne_torchrl.embedding.config import PixelEmbeddingSettings, StateEmbeddingSettings
from dyne_torchrl.embedding.pixels import TrainedPixelEmbedding, train_or_load_pixel_embedding
from dyne_torchrl.embedding.state import TrainedEmbedding, train_or_load_embedding

#: What an override may set: the groups and keys that determine an embedding.
SETTINGS = ("env", "obs", "iso", "embedding", "seed")

#: The project's Hydra configs (the source tree's ``conf/``).
CONF = Path(__file__).resolve().parents[2] / "conf"


def load_embedding(
    *overrides: str,
    cache_dir: str | os.PathLike | None = None,
    device: str | torch.device = "cpu",
) -> TrainedEmbedding | TrainedPixelEmbedding:
    """The trained embedding of these settings: read from the cache, else trained and stored.

    ``load_embedding("env=reacher_turn", "iso=log").decoder`` is the decoder that
    ``python sota_scripts/dyne_td3.py env=reacher_turn iso=log`` acts through.

    Args:
        overrides: Hydra overrides of the ``env``, ``obs``, ``iso`` and ``embedding`` groups and
            ``seed``, as on the scripts' command lines; a key they lack is refused.
        cache_dir: the cache; by default the scripts' own, ``$DYNE_CACHE`` or else
            ``.dyne_cache`` in the working directory.
        device: where to train and return the networks.

    Returns:
        a :class:`~dyne_torchrl.embedding.state.TrainedEmbedding` (``embedding=state``, the
        default) or a :class:`~dyne_torchrl.embedding.pixels.TrainedPixelEmbedding`
        (``obs=pixels``); its ``decoder`` reads ``"latent_action"`` (whitened, within
        ``[-max_embedding, max_embedding]``) and writes ``"action_sequence"``.
    """
    if not CONF.is_dir():
        raise FileNotFoundError(
            f"load_embedding reads the project's configs in {CONF}, which this installation "
            'lacks: install dyne-torchrl from its source tree (pip install -e ".[dev]").'
        )
    for override in overrides:
        key = override.split("=", 1)[0].lstrip("+~")
        if key.split(".", 1)[0] not in SETTINGS:
            raise ValueError(
                f"load_embedding({override!r}): only the embedding's settings are overrides "
                f"({', '.join(SETTINGS)}); "
                + (
                    "pass the cache as the keyword argument cache_dir=..."
                    if key == "cache_dir"
                    else f"{key} does not change an embedding: drop it"
                )
            )
    if cache_dir is None:
        cache_dir = os.environ.get("DYNE_CACHE", ".dyne_cache")
    with initialize_config_dir(str(CONF), version_base=None):
        cfg = compose("train_embedding", overrides=list(overrides))
    if cfg.embedding.name == "pixels":
        config = PixelEmbeddingSettings.from_hydra(cfg)
        return train_or_load_pixel_embedding(config, cache_dir, device)
    return train_or_load_embedding(StateEmbeddingSettings.from_hydra(cfg), cache_dir, device)
