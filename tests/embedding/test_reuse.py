from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from tiny_settings import TINY_EMBEDDING

from dyne_torchrl.embedding import StateEmbeddingSettings, load_embedding, train_or_load_embedding

REPO = Path(__file__).resolve().parents[2]
TINY = TINY_EMBEDDING


def test_the_embedding_of_a_runs_overrides_is_the_scripts_one(tmp_path, monkeypatch):
    """The overrides of a run give the artifacts its script trains, read from the scripts'
    cache ($DYNE_CACHE) unless another is named."""
    overrides = ["env=reacher_turn", "iso=log", "seed=2", *TINY]
    monkeypatch.setenv("DYNE_CACHE", str(tmp_path / "scripts"))
    embedding = load_embedding(*overrides)
    assert embedding.decoder_dir.parent == tmp_path / "scripts"
    with initialize_config_dir(str(REPO / "conf"), version_base=None):
        config = StateEmbeddingSettings.from_hydra(compose("config", overrides=overrides))
    assert embedding.config == config
    assert train_or_load_embedding(config, tmp_path / "scripts").decoder_dir == (
        embedding.decoder_dir
    )
    elsewhere = load_embedding(*overrides, cache_dir=tmp_path / "other")
    assert elsewhere.decoder_dir.parent == tmp_path / "other"
    with pytest.raises(ConfigCompositionException, match=r"embedding\.typo"):
        load_embedding("embedding.typo=1")
    # A cache named as an override would be ignored: refused, pointing at the keyword.
    with pytest.raises(ValueError, match=r"keyword argument cache_dir=\.\.\."):
        load_embedding(f"cache_dir={tmp_path / 'ignored'}")
    with pytest.raises(ValueError, match="total_steps does not change an embedding"):
        load_embedding("total_steps=10")
    # A bad value is refused, named, before anything trains.
    with pytest.raises(ValueError, match=r"iso.decoder_coeff=-1.0 must be a finite number >= 0"):
        load_embedding("iso=iso", "iso.decoder_coeff=-1", cache_dir=tmp_path / "none")
    assert not (tmp_path / "none").exists()
