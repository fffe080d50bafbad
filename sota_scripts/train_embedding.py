"""Train a DynE action embedding and decoder, or reuse the cached one (SPEC §2-3); with
``obs=pixels`` (which selects ``embedding=pixels``), the SA-DynE embedding from pixels and its
decoder (SPEC §6).

python sota_scripts/train_embedding.py                      # ReacherVertical, no iso
python sota_scripts/train_embedding.py env=reacher_turn iso=iso seed=1
python sota_scripts/train_embedding.py obs=pixels
"""

from __future__ import annotations

import logging
from pathlib import Path

import hydra
from hydra.core.hydra_config import HydraConfig
from omegaconf import DictConfig

from dyne_torchrl import run_loop
from dyne_torchrl.builders import check_observation, make_logger
from dyne_torchrl.config import check_config
from dyne_torchrl.embedding import (
    PixelEmbeddingSettings,
    StateEmbeddingSettings,
    embedding_figures,
    train_or_load_embedding,
    train_or_load_pixel_embedding,
)
from dyne_torchrl.monitoring import close_logger, log_metrics
from dyne_torchrl.run_loop import configure_torch

logger = logging.getLogger(__name__)


def _log_metrics(stage: str, metrics: dict) -> None:
    logger.info("%s: %s", stage, ", ".join(f"{key}={value:.6g}" for key, value in metrics.items()))


@hydra.main(config_path="../conf", config_name="train_embedding", version_base=None)
def main(cfg: DictConfig) -> None:
    with run_loop.exit_on_bad_input():
        train(cfg)


def train(cfg: DictConfig) -> None:
    """Train (or read from the cache) the embedding of ``cfg`` and log its figures."""
    check_config(cfg)
    configure_torch()
    if check_observation(cfg) == "pixels":
        embedding = train_or_load_pixel_embedding(
            PixelEmbeddingSettings.from_hydra(cfg), cache_dir=cfg.cache_dir, device=cfg.device
        )
        model = embedding.metrics["model"]
        _log_metrics("SA-DynE (last epoch)", {**model["history"][-1], "seconds": model["seconds"]})
        _log_metrics("decoder", embedding.metrics["decoder"])
        logger.info("SA-DynE: %s", embedding.model_dir)
        renders = embedding.model_dir / "renders"
        # An embedding first trained by dyne_td3.py left its PNGs in that run's renders/.
        where = renders if renders.exists() else "the renders/ folder of the run that trained it"
        logger.info("reconstruction PNGs: %s", where)
    else:
        embedding = train_or_load_embedding(
            StateEmbeddingSettings.from_hydra(cfg), cache_dir=cfg.cache_dir, device=cfg.device
        )
        for stage, metrics in embedding.metrics.items():
            _log_metrics(stage, metrics)
        for stage, geometry in embedding.geometry.items():
            _log_metrics(f"{stage} geometry", geometry)
        run_dir = Path(HydraConfig.get().runtime.output_dir)
        metrics_logger = make_logger(cfg, run_dir, "embedding", job_type="embedding")
        log_metrics(metrics_logger, embedding_figures(embedding.geometry), 0)
        close_logger(metrics_logger)
        logger.info("encoder: %s", embedding.encoder_dir)
    logger.info(
        "decoder: %s (max_embedding=%.4f)", embedding.decoder_dir, embedding.decoder.max_embedding
    )


if __name__ == "__main__":
    main()
