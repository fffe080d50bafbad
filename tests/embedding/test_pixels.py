from pathlib import Path

import torch
from hydra import compose, initialize_config_dir
from PIL import Image

from dyne_torchrl.data.pixel_windows import make_pixel_window_dataset
from dyne_torchrl.embedding import pixels, stages
from dyne_torchrl.embedding.pixels import (
    PixelEmbeddingConfig,
    train_or_load_pixel_embedding,
    train_state_action_dyne,
)
from dyne_torchrl.objectives.state_action import StateActionDynELoss

# Two episodes of 12 steps at 32x32, small networks, a few steps: seconds on one core.
TINY = PixelEmbeddingConfig(
    task="reacher_vertical",
    dataset_size=6,
    data_envs=2,
    episode_steps=12,
    image_size=32,
    epochs=1,
    windows_per_epoch=48,
    batch_size=4,
    state_embed_dim=8,
    hidden=32,
    render_windows=3,
    decoder_epochs=1,
    decoder_steps_per_epoch=2,
    stats_batches=2,
)


def _dataset():
    return make_pixel_window_dataset(
        TINY.task, size=6, num_envs=2, episode_steps=12, image_size=32, seed=0
    )


def test_one_epoch_lowers_the_loss_and_writes_a_png(tmp_path):
    data = _dataset()
    batch = data[torch.arange(6)]

    def reconstruction(model):
        model.train()  # BatchNorm on the batch's statistics, as during training
        torch.manual_seed(0)
        with torch.no_grad():
            return StateActionDynELoss(model)(batch)["loss_reconstruction"].item()

    torch.manual_seed(TINY.seed)
    before = reconstruction(pixels.make_model(TINY, data.action_dim))
    model, history = train_state_action_dyne(TINY, data, torch.device("cpu"), tmp_path)
    assert reconstruction(model) < before
    assert len(history) == 1 and history[0]["epoch"] == 1
    assert history[0]["kl_scale"] == 0.0  # the sawtooth starts at 0
    assert history[0]["windows_per_second"] > 0
    with Image.open(tmp_path / "recon_epoch0001.png") as image:
        # 3 windows, one a row: 4 input frames, 2 target frames, 2 predicted frames
        assert image.size == (8 * 32, 3 * 32) and image.mode == "RGB"


def test_artifacts_are_built_once_and_reloaded(tmp_path, monkeypatch):
    first = train_or_load_pixel_embedding(TINY, tmp_path)
    assert (first.model_dir / "renders" / "recon_epoch0001.png").exists()
    assert (first.model_dir / "model.pt").exists() and (first.decoder_dir / "decoder.pt").exists()
    assert len(first.metrics["model"]["history"]) == 1
    assert first.decoder.has_latent_stats and first.decoder.k == 4
    assert not first.model.training
    assert not any(p.requires_grad for p in first.model.parameters())

    def no_training(*args, **kwargs):
        raise AssertionError("the cached model should have been used")

    monkeypatch.setattr(pixels, "train_state_action_dyne", no_training)
    monkeypatch.setattr(stages, "train_decoder", no_training)
    again = train_or_load_pixel_embedding(TINY, tmp_path)
    assert again.model_dir == first.model_dir and again.decoder_dir == first.decoder_dir
    for name, value in first.model.state_dict().items():
        torch.testing.assert_close(again.model.state_dict()[name], value)
    torch.testing.assert_close(again.decoder.max_embedding, first.decoder.max_embedding)
    # The decoder artifact records both maps' geometry; a reload reads it back.
    assert (first.decoder_dir / "geometry.json").exists()
    assert {"data/iso", "box/iso", "latent_error"} <= set(first.geometry["decoder"])
    assert {"data/iso", "box/cond_p90"} <= set(first.geometry["encoder"])
    assert again.geometry == first.geometry


def test_the_pixels_config_group_holds_the_defaults():
    conf = Path(__file__).resolve().parents[2] / "conf"
    with initialize_config_dir(config_dir=str(conf), version_base=None):
        cfg = compose("config", overrides=["embedding=pixels", "obs=pixels", "env=reacher_turn"])
    config = PixelEmbeddingConfig.from_hydra(cfg)
    assert config == PixelEmbeddingConfig(task="reacher_turn")
    assert config.lr == 3e-4 and config.iso is None


def test_a_killed_training_resumes_after_its_last_epoch(tmp_path):
    """Progress is saved every epoch; a training stopped after epoch 2 of 3 continues with
    epoch 3 (the earlier history and weights kept), and a corrupt progress file is reported."""
    import dataclasses

    import pytest

    from dyne_torchrl.artifacts import ArtifactError

    data, device = _dataset(), torch.device("cpu")
    progress = tmp_path / "progress.pt"
    two = dataclasses.replace(TINY, epochs=2)
    model_two, history_two = train_state_action_dyne(two, data, device, progress_file=progress)
    assert progress.exists() and len(torch.load(progress, weights_only=True)["history"]) == 2

    three = dataclasses.replace(TINY, epochs=3)
    model, history = train_state_action_dyne(three, data, device, progress_file=progress)
    assert [entry["epoch"] for entry in history] == [1, 2, 3]
    assert history[:2] == history_two  # epochs 1-2 were not trained again
    assert any(
        not torch.equal(value, model_two.state_dict()[name])
        for name, value in model.state_dict().items()
        if value.is_floating_point()
    )  # epoch 3 trained from epoch 2's weights

    progress.write_bytes(b"not a checkpoint")
    with pytest.raises(ArtifactError, match="Delete it to train from the first epoch"):
        train_state_action_dyne(three, data, device, progress_file=progress)


def test_the_cached_embedding_leaves_no_progress_file(tmp_path):
    embedding = train_or_load_pixel_embedding(TINY, tmp_path)
    assert not list(tmp_path.glob("*.progress.pt*"))
    assert embedding.model_dir.exists()
