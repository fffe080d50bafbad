import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from PIL import Image

from dyne_torchrl.cache import ArtifactError, config_hash
from dyne_torchrl.checkpoint import rng_state
from dyne_torchrl.data.pixel_windows import make_pixel_window_dataset
from dyne_torchrl.embedding import pixels, stages
from dyne_torchrl.embedding.pixels import (
    PixelEmbeddingSettings,
    train_or_load_pixel_embedding,
    train_state_action_dyne,
)
from dyne_torchrl.objectives.state_action import StateActionDynELoss

# Two episodes of 12 steps at 32x32, small networks, a few steps: seconds on one core.
TINY = PixelEmbeddingSettings(
    task="reacher_vertical",
    dataset_size=6,
    data_envs=2,
    episode_steps=12,
    image_size=32,
    encoder_epochs=1,
    windows_per_epoch=48,
    batch_size=4,
    state_embed_dim=8,
    hidden=32,
    render_windows=3,
    decoder_epochs=1,
    decoder_steps_per_epoch=2,
    stats_batches=2,
)


REPO = Path(__file__).resolve().parents[2]


def _dataset(cache_dir=None):
    return make_pixel_window_dataset(
        TINY.task, size=6, num_envs=2, episode_steps=12, image_size=32, seed=0, cache_dir=cache_dir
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
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("config", overrides=["embedding=pixels", "obs=pixels", "env=reacher_turn"])
    config = PixelEmbeddingSettings.from_hydra(cfg)
    assert config == PixelEmbeddingSettings(task="reacher_turn")
    assert config.lr == 3e-4 and config.iso is None


def test_a_killed_training_resumes_after_its_last_epoch(tmp_path):
    """Progress is saved every epoch; a training stopped after epoch 2 of 3 continues with
    epoch 3 (the earlier history and weights kept), and a corrupt progress file (one flipped
    bit) is reported before it is used."""
    import dataclasses

    data, device = _dataset(), torch.device("cpu")
    progress = tmp_path / "progress.pt"
    two = dataclasses.replace(TINY, encoder_epochs=2)
    model_two, history_two = train_state_action_dyne(two, data, device, progress_file=progress)
    assert set(torch.load(progress, weights_only=True)) == {"sha256", "state"}

    three = dataclasses.replace(TINY, encoder_epochs=3)
    model, history = train_state_action_dyne(three, data, device, progress_file=progress)
    assert [entry["epoch"] for entry in history] == [1, 2, 3]
    assert history[:2] == history_two  # epochs 1-2 were not trained again
    assert any(
        not torch.equal(value, model_two.state_dict()[name])
        for name, value in model.state_dict().items()
        if value.is_floating_point()
    )  # epoch 3 trained from epoch 2's weights

    saved = bytearray(progress.read_bytes())
    saved[len(saved) // 2] ^= 1  # one bit, inside the stored state
    progress.write_bytes(saved)
    with pytest.raises(ArtifactError, match="corrupt") as error:
        train_state_action_dyne(three, data, device, progress_file=progress)
    assert f"rm '{progress}'" in str(error.value)
    progress.write_bytes(b"not a checkpoint")
    with pytest.raises(ArtifactError, match="Delete it to train from the first epoch"):
        train_state_action_dyne(three, data, device, progress_file=progress)
    # A file saved before progress files carried their checksum is still resumed from.
    optimizer = torch.optim.Adam(model_two.parameters())
    state = {"model": model_two.state_dict(), "optimizer": optimizer.state_dict()}
    torch.save({**state, "history": history_two, **rng_state()}, progress)
    assert pixels.load_progress(progress, model_two, optimizer) == history_two


def test_the_cached_embedding_leaves_no_progress_file(tmp_path):
    embedding = train_or_load_pixel_embedding(TINY, tmp_path)
    assert not list(tmp_path.glob("*.progress.pt*"))
    assert embedding.model_dir.exists()


def test_a_flipped_byte_in_the_cached_frames_is_refused(tmp_path):
    frames = _dataset(tmp_path).path / "data" / "frames.memmap"
    data = bytearray(frames.read_bytes())
    data[len(data) // 2] ^= 0x01
    frames.write_bytes(data)
    with pytest.raises(ArtifactError, match="corrupt") as error:
        _dataset(tmp_path)
    assert f"{frames} does not match its recorded SHA-256" in str(error.value)
    assert f"rm -r '{frames.parents[1]}'" in str(error.value)


def test_encoder_epochs_keeps_the_cache_keys_of_epochs():
    """The pixel embedding's training length is ``encoder_epochs``, as the state embedding's; the
    cache keys are those of the artifacts made when it was ``epochs`` (digests taken then)."""
    default = PixelEmbeddingSettings(task="reacher_vertical")
    assert config_hash(default.model_key()) == "9f90989490ef4687"
    assert config_hash(default.decoder_key()) == "25b31244f5a3f4aa"
    iso = {"kind": "iso", "target": "both", "decoder_coeff": 1e-4, "encoder_coeff": 1e-3}
    short = PixelEmbeddingSettings(
        task="reacher_turn", encoder_epochs=3, iso={**iso, "sampling": "data"}
    )
    assert config_hash(short.model_key()) == "4e5f1f799560045c"
    assert config_hash(short.decoder_key()) == "977c2f474e71acf1"


def test_the_old_spelling_epochs_is_refused_with_the_new_name(tmp_path):
    run_dir = tmp_path / "run"
    overrides = ["obs=pixels", "embedding.epochs=3", f"cache_dir={tmp_path}"]
    result = subprocess.run(
        [sys.executable, "sota_scripts/train_embedding.py", *overrides, f"hydra.run.dir={run_dir}"],
        capture_output=True,
        text=True,
        cwd=REPO,
    )
    assert result.returncode == 2, result.stderr[-3000:]
    assert "embedding.epochs" in result.stderr and "embedding.encoder_epochs" in result.stderr
    assert not run_dir.exists()
    with initialize_config_dir(config_dir=str(REPO / "conf"), version_base=None):
        cfg = compose("train_embedding", overrides=overrides[:2])
    with pytest.raises(ValueError, match=r"use embedding\.encoder_epochs"):
        PixelEmbeddingSettings.from_hydra(cfg)
