"""The geometry of the trained maps against nu: one table, a CSV and a plot.

    python sota_scripts/nu_sweep.py kinds=[iso,log,harmonic] coeffs=[1e-4,1e-3,1e-2,1e-1,1]
    python sota_scripts/nu_sweep.py iso.target=encoder coeffs=[1e-3,1e-2,1e-1,1] out=docs/geo

Each row is an embedding of ``embedding`` / ``env`` trained once (or reused from ``cache_dir``,
shared with the RL runs) with ``iso.kind`` = one of ``kinds`` and the weight of ``iso.target``'s
map = one of ``coeffs``, beside the ``nu = 0`` row of the same seed. Prints the markdown table and
the acting nu of each kind (the smallest that halves its own distortion on data at a latent error
of at most ``max_latent_error``); with ``out``, writes geometry.md, geometry.csv, geometry.png.
"""

from __future__ import annotations

import logging
from dataclasses import replace
from pathlib import Path

import hydra
from omegaconf import DictConfig, OmegaConf

from dyne_torchrl.config import check_config
from dyne_torchrl.embedding import StateEmbeddingSettings
from dyne_torchrl.embedding.nu_sweep import (
    acting_nu,
    geometry_rows,
    markdown_table,
    plot_rows,
    write_rows,
)
from dyne_torchrl.run_loop import configure_torch

log = logging.getLogger("geometry")


@hydra.main(config_path="../conf", config_name="nu_sweep", version_base=None)
def main(cfg: DictConfig) -> str:
    check_config(cfg)
    configure_torch()
    base = StateEmbeddingSettings.from_hydra(cfg)
    kinds, coeffs = list(cfg.kinds), [float(nu) for nu in cfg.coeffs]
    rows = []
    for seed in cfg.seeds:
        rows += geometry_rows(
            replace(base, seed=int(seed)), kinds, coeffs, cfg.iso.target, cfg.cache_dir, cfg.device
        )
    chosen = acting_nu(rows, cfg.max_latent_error)
    settings = OmegaConf.to_container(cfg.iso, resolve=True)
    settings.pop("kind", None)
    text = "\n".join(
        [
            f"Geometry of the {cfg.iso.target} map(s) against nu ({cfg.env.name}, seeds "
            f"{list(cfg.seeds)}; iso settings {settings}):",
            "",
            markdown_table(rows),
            "",
            "Acting nu (own distortion on data <= half its nu = 0 value, latent error <= "
            f"{cfg.max_latent_error}): "
            + ", ".join(
                f"{kind} {'none' if nu is None else f'{nu:g}'}" for kind, nu in chosen.items()
            ),
        ]
    )
    print(text)
    if cfg.out is not None:
        out = Path(cfg.out)
        out.mkdir(parents=True, exist_ok=True)
        (out / "geometry.md").write_text(text + "\n")
        write_rows(rows, out / "geometry.csv")
        plot_rows(rows, out / "geometry.png")
        log.info(
            "Wrote %s", ", ".join(str(out / f"geometry.{ext}") for ext in ("md", "csv", "png"))
        )
    return text


if __name__ == "__main__":
    main()
