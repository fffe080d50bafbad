"""Train a DynE action embedding and decoder, or reuse the cached one (SPEC §2-3).

python sota_scripts/train_embedding.py                      # ReacherVertical, no iso
python sota_scripts/train_embedding.py env=reacher_turn iso=iso seed=1
"""

from __future__ import annotations

import logging

import hydra
from omegaconf import DictConfig

from dyne_torchrl.embedding_training import EmbeddingConfig, train_or_load_embedding
from dyne_torchrl.training import configure_torch

logger = logging.getLogger(__name__)


@hydra.main(config_path="../conf", config_name="train_embedding", version_base=None)
def main(cfg: DictConfig) -> None:
    configure_torch()
    embedding = train_or_load_embedding(
        EmbeddingConfig.from_hydra(cfg), cache_dir=cfg.cache_dir, device=cfg.device
    )
    for stage, metrics in embedding.metrics.items():
        logger.info(
            "%s: %s", stage, ", ".join(f"{key}={value:.6g}" for key, value in metrics.items())
        )
    logger.info("encoder: %s", embedding.encoder_dir)
    logger.info(
        "decoder: %s (max_embedding=%.4f)", embedding.decoder_dir, embedding.decoder.max_embedding
    )


if __name__ == "__main__":
    main()
