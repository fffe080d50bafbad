import json
import os
import shutil
import subprocess
import sys
from dataclasses import replace
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from tensordict import TensorDict
from tiny_settings import TINY_EMBEDDING

from dyne_torchrl.cache import ArtifactError, config_hash
from dyne_torchrl.data.windows import delta_code, generate_windows, make_window_dataset
from dyne_torchrl.embedding import StateEmbeddingSettings, stages, train_or_load_embedding
from dyne_torchrl.objectives.iso_settings import IsoSettings

REPO = Path(__file__).resolve().parents[2]

ROOT = Path(__file__).resolve().parents[2]

# A few seconds of training on 2,000 windows.
TINY = StateEmbeddingSettings(
    task="reacher_vertical",
    dataset_size=2000,
    data_envs=20,
    encoder_epochs=5,
    windows_per_epoch=2560,
    decoder_epochs=2,
    decoder_steps_per_epoch=250,
    stats_batches=20,
)
ISO = {"kind": "iso", "decoder_coeff": 1e-4, "encoder_coeff": 1e-3, "sampling": "data"}
# Variants only need to run: a handful of steps each.
BRIEF = {"decoder_epochs": 1, "decoder_steps_per_epoch": 10}


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.fixture(scope="module")
def trained(cache):
    return train_or_load_embedding(TINY, cache)


@pytest.fixture(scope="module")
def held_out(trained, cache):
    """Windows from another seed, whitened with the training data's statistics."""
    train = make_window_dataset(
        TINY.task, k=TINY.k, size=TINY.dataset_size, seed=TINY.seed, num_envs=20, cache_dir=cache
    )
    raw = generate_windows(TINY.task, k=TINY.k, size=500, seed=123, num_envs=20)
    window = (delta_code(raw["state"]) - train.stats["delta_mean"]) / train.stats["delta_std"]
    td = TensorDict(
        {
            "action_sequence": raw["action_sequence"],
            "predictor_state": window[:, 0],
            "target_delta": window[:, -1],
        },
        [500],
    )
    return td, train.windows["target_delta"].mean(0)


@torch.no_grad()
def test_predictor_uses_the_latent(trained, held_out):
    windows, train_mean = held_out
    latents = trained.encoder.mean_map(out_key="latent_sample")(windows.clone())
    error = (trained.predictor(latents)["predicted_delta"] - windows["target_delta"]).pow(2).mean()
    # the best predictor that ignores the latent: the training mean of the target
    baseline = (train_mean - windows["target_delta"]).pow(2).mean()
    assert error < 0.9 * baseline


@torch.no_grad()
def test_decoder_round_trip_and_bounds(trained, held_out):
    windows, _ = held_out
    decoder, encoder_mean = trained.decoder, trained.encoder.mean_map()
    latent = decoder.whiten(encoder_mean(windows.clone())["latent_mean"])
    decoded = decoder(TensorDict({"latent_action": latent}, [500]))["action_sequence"]
    reencoded = decoder.whiten(
        encoder_mean(TensorDict({"action_sequence": decoded}, [500]))["latent_mean"]
    )
    assert (reencoded - latent).abs().mean() < 0.1
    box = decoder.max_embedding * (2 * torch.rand(1000, 2) - 1)
    actions = decoder(TensorDict({"latent_action": box}, [1000]))["action_sequence"]
    assert actions.shape == (1000, TINY.k, 2) and actions.abs().max() <= 1.0
    assert 1.0 < decoder.max_embedding < 10.0


def test_artifacts_are_reused(trained, cache, monkeypatch):
    def no_training(*args, **kwargs):
        raise AssertionError("a cached stage was retrained")

    monkeypatch.setattr(stages, "train_encoder", no_training)
    monkeypatch.setattr(stages, "train_decoder", no_training)
    again = train_or_load_embedding(TINY, cache)
    assert (again.encoder_dir, again.decoder_dir) == (trained.encoder_dir, trained.decoder_dir)
    for name in ("encoder", "predictor", "decoder"):
        ours, theirs = getattr(again, name).state_dict(), getattr(trained, name).state_dict()
        assert all(torch.equal(ours[key], theirs[key]) for key in ours)
    assert again.metrics == trained.metrics
    saved = torch.load(trained.decoder_dir / "decoder.pt", weights_only=True)
    assert saved["max_embedding"] == trained.decoder.max_embedding
    assert "task: reacher_vertical" in (trained.decoder_dir / "config.yaml").read_text()


def test_decoder_variants_share_the_encoder(trained, cache, monkeypatch):
    def no_encoder_training(*args, **kwargs):
        raise AssertionError("the DynE encoder should be shared")

    monkeypatch.setattr(stages, "train_encoder", no_encoder_training)
    squared = train_or_load_embedding(replace(TINY, norm="squared", **BRIEF), cache)
    assert squared.encoder_dir == trained.encoder_dir
    assert squared.decoder_dir != trained.decoder_dir


def test_isometric_loss_is_wired_into_both_stages(trained, cache):
    on_decoder = train_or_load_embedding(
        replace(TINY, iso={**ISO, "target": "decoder"}, **BRIEF), cache
    )
    assert on_decoder.encoder_dir == trained.encoder_dir
    assert "loss_iso" in on_decoder.metrics["decoder"]
    on_both = train_or_load_embedding(
        replace(TINY, encoder_epochs=1, iso={**ISO, "target": "both"}, **BRIEF), cache
    )
    assert "loss_iso" in on_both.metrics["encoder"] and "loss_iso" in on_both.metrics["decoder"]
    with pytest.raises(ValueError, match="target"):
        replace(TINY, iso={**ISO, "target": "critic"})


def test_corrupt_or_mismatched_artifacts_raise(cache):
    config = replace(TINY, encoder_epochs=1, **BRIEF)  # artifacts of its own, the data shared
    fresh = train_or_load_embedding(config, cache)
    weights = fresh.decoder_dir / "decoder.pt"
    weights.write_bytes(weights.read_bytes()[:1000])
    with pytest.raises(ArtifactError, match="corrupt") as error:
        train_or_load_embedding(config, cache)
    assert str(fresh.decoder_dir) in str(error.value)
    manifest_file = fresh.encoder_dir / "manifest.json"
    manifest = json.loads(manifest_file.read_text())
    manifest["key"]["encoder"]["alpha"] = 1.0
    manifest_file.write_text(json.dumps(manifest))
    with pytest.raises(ArtifactError, match="other settings") as error:
        train_or_load_embedding(config, cache)
    assert str(fresh.encoder_dir) in str(error.value)


def _flip_a_byte(file: Path) -> None:
    data = bytearray(file.read_bytes())
    data[len(data) // 2] ^= 0x01
    file.write_bytes(data)


def test_one_flipped_byte_is_refused_before_use(tmp_path):
    """One bit changed in the cached decoder.pt (a file torch still loads, with another weight)
    or in the window dataset is refused before it is read, naming the file and the fix."""
    config = replace(
        TINY, dataset_size=500, encoder_epochs=1, windows_per_epoch=256, stats_batches=2, **BRIEF
    )
    embedding = train_or_load_embedding(config, tmp_path)
    weights = embedding.decoder_dir / "decoder.pt"
    _flip_a_byte(weights)
    torch.load(weights, weights_only=True)  # still loads: only the checksum can tell
    with pytest.raises(ArtifactError, match="corrupt") as error:
        train_or_load_embedding(config, tmp_path)
    message = str(error.value)
    assert f"{weights} does not match its recorded SHA-256" in message
    assert f"rm -r '{embedding.decoder_dir}'" in message
    _flip_a_byte(weights)  # back as it was
    train_or_load_embedding(config, tmp_path)

    data = config.dataset(tmp_path)
    states = data.path / "data" / "windows" / "state.memmap"
    del data  # the memory map
    _flip_a_byte(states)
    with pytest.raises(ArtifactError, match="corrupt") as error:
        config.dataset(tmp_path)
    assert f"{states} does not match its recorded SHA-256" in str(error.value)
    assert f"rm -r '{states.parents[2]}'" in str(error.value)


def _compose(*overrides):
    with initialize_config_dir(str(REPO / "conf"), version_base=None):
        return compose("train_embedding", overrides=list(overrides))


def test_config_from_hydra():
    config = StateEmbeddingSettings.from_hydra(_compose())
    assert config == StateEmbeddingSettings(task="reacher_vertical")  # the defaults are SPEC's
    config = StateEmbeddingSettings.from_hydra(
        _compose("env=reacher_turn", "iso=log", "iso.target=both", "seed=3", "embedding.k=2")
    )
    assert (config.task, config.seed, config.k) == ("reacher_turn", 3, 2)
    assert config.iso == IsoSettings(kind="log", target="both")  # typed, from the iso group
    assert config.iso_for("encoder") is config.iso_for("decoder") is config.iso
    with pytest.raises(TypeError):
        StateEmbeddingSettings.from_hydra(_compose("+embedding.typo=1"))


def test_cache_keys_hold_only_the_iso_settings_of_their_stage():
    def config(*overrides):
        return StateEmbeddingSettings.from_hydra(_compose(*overrides))

    plain = config("iso=none")
    iso_dec = config("iso=iso")
    iso_enc_only = config("iso=iso", "iso.target=encoder")
    iso_both = config("iso=iso", "iso.target=both")
    # The encoder is the same whatever the decoder does ...
    assert plain.encoder_key() == iso_dec.encoder_key()
    assert iso_enc_only.encoder_key() == iso_both.encoder_key() != plain.encoder_key()
    assert (
        iso_both.encoder_key()
        == config("iso=iso", "iso.target=both", "iso.decoder_coeff=0.5").encoder_key()
    )
    assert (
        iso_both.encoder_key()
        != config("iso=iso", "iso.target=both", "iso.encoder_coeff=0.5").encoder_key()
    )
    # ... and the decoder key follows the encoder's and its own iso settings.
    assert iso_dec.decoder_key() != plain.decoder_key()
    assert iso_dec.decoder_key() != iso_both.decoder_key()  # other encoder
    plain_key = {"kind": "iso", "decoder_coeff": 1.0e-4, "sampling": "data"}
    assert iso_dec.iso_key("decoder") == plain_key
    # iso-enc measures both maps in the raw latent metric (latent_metric=auto).
    assert iso_both.iso_key("decoder") == {**plain_key, "latent_metric": "raw"}
    # Settings at their defaults stay out of the keys (artifacts made before they existed
    # keep theirs); away from them they enter.
    assert config("iso=iso", "iso.latent_metric=whitened").iso_key("decoder") == plain_key
    assert config("iso=iso", "iso.reduction=sum").iso_key("decoder") == {
        **plain_key,
        "reduction": "sum",
    }
    assert iso_dec.decoder_key() == config("iso=iso", "iso.encoder_coeff=0.5").decoder_key()


def test_hydra_script_smoke(tmp_path):
    overrides = [
        f"cache_dir={tmp_path}",
        *TINY_EMBEDDING,
        f"hydra.run.dir={tmp_path / 'run'}",
    ]
    script = REPO / "sota_scripts" / "train_embedding.py"
    # The second run reuses the first's embedding and logs to wandb (offline): an embedding job
    # has no agent, and its wandb group names the variant that acts through the embedding.
    env = {**os.environ, "WANDB_MODE": "offline"}
    for logger in ([], ["logger=wandb"]):
        result = subprocess.run(
            [sys.executable, str(script), *overrides, *logger],
            capture_output=True, text=True, cwd=REPO, env=env,
        )  # fmt: skip
        assert result.returncode == 0, result.stderr[-3000:]
    assert "Reusing decoder" in result.stderr + result.stdout
    assert len(list(tmp_path.glob("decoder-*/decoder.pt"))) == 1
    (record,) = (tmp_path / "run" / "wandb").glob("offline-run-*/*.wandb")
    assert b"reacher_vertical/state/embedding/DynE-TD3" in record.read_bytes()


def test_window_batches_follow_torchrls_sampler_without_replacement():
    """The same batches, in the same order, as TorchRL's replay buffer with
    SamplerWithoutReplacement(drop_last=True) and the same generator, across reshuffles."""
    from tensordict import TensorDict
    from torchrl.data import SamplerWithoutReplacement, TensorDictReplayBuffer, TensorStorage

    from dyne_torchrl.embedding.fit import WindowBatches

    windows = TensorDict(
        {"index": torch.arange(300), "nested": {"x": torch.randn(300, 4, 2)}}, batch_size=[300]
    )
    reference = TensorDictReplayBuffer(
        storage=TensorStorage(windows),
        sampler=SamplerWithoutReplacement(drop_last=True),
        batch_size=64,
        generator=torch.Generator().manual_seed(5),
    )
    ours = WindowBatches(windows, 64, seed=5, device=torch.device("cpu"))
    seen = []
    for _ in range(12):  # 4 batches a pass (44 windows dropped), 3 passes
        expected, batch = reference.sample(), ours.sample()
        assert batch.batch_size == (64,)
        assert torch.equal(batch["index"], expected["index"])
        assert torch.equal(batch["nested", "x"], expected["nested", "x"])
        seen.append(batch["index"])
    first_pass = torch.cat(seen[:4])
    assert first_pass.unique().numel() == 256  # without replacement within a pass
    with pytest.raises(ValueError, match="cannot fill a batch"):
        WindowBatches(windows[:10], 64, seed=0, device=torch.device("cpu"))


def test_artifacts_record_geometry_and_a_large_nu_acts(trained, cache):
    """A decoder trained at nu_d = 1 (tiny budget, deterministic) is clearly more isometric
    than the nu_d = 0 one of the same encoder, and records how far it moved from it."""
    assert (trained.decoder_dir / "geometry.json").exists()
    assert (trained.encoder_dir / "geometry.json").exists()
    plain = trained.geometry["decoder"]
    assert "delta_action_mean" not in plain  # nothing to compare a nu_d = 0 decoder with
    strong = train_or_load_embedding(
        replace(TINY, iso={**ISO, "target": "decoder", "decoder_coeff": 1.0}), cache
    )
    geometry = strong.geometry["decoder"]
    assert geometry["data/iso"] < 0.5 * plain["data/iso"]
    assert geometry["delta_action_mean"] > 0.05 and geometry["delta_action_max"] > 0.1
    assert strong.geometry["encoder"] == trained.geometry["encoder"]  # the same encoder
    # Read back from the artifact, not measured again.
    again = train_or_load_embedding(
        replace(TINY, iso={**ISO, "target": "decoder", "decoder_coeff": 1.0}), cache
    )
    assert again.geometry == strong.geometry


def test_latent_metric_is_one_for_both_maps_of_iso_enc():
    both = replace(TINY, iso={**ISO, "target": "both"})
    assert both.latent_metric() == "raw"
    assert replace(TINY, iso={**ISO, "target": "decoder"}).latent_metric() == "whitened"
    assert both.without_decoder_iso().iso_for("decoder") is None
    assert both.without_decoder_iso().encoder_key() == both.encoder_key()
    with pytest.raises(ValueError, match="latent_metric=whitened cannot apply to the encoder"):
        replace(TINY, iso={**ISO, "target": "both", "latent_metric": "whitened"})
    with pytest.raises(ValueError, match=r"iso\.latent_metric='cosine' is not one of"):
        replace(TINY, iso={**ISO, "target": "decoder", "latent_metric": "cosine"})


def test_a_decoder_seed_redraws_the_decoder_alone(cache, trained):
    # The keys of the default decoders are those of the artifacts made before the setting
    # existed (digests of the full-size defaults, computed at 91e22b9).
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        default = StateEmbeddingSettings.from_hydra(compose(config_name="config"))
    assert config_hash(default.decoder_key()) == "3b969a4865ae5a99"
    first, second = (replace(TINY, **BRIEF, decoder_seed=n) for n in (1, 2))
    plain = replace(TINY, **BRIEF)
    keys = [c.decoder_key() for c in (plain, first, second)]
    assert len({config_hash(key) for key in keys}) == 3  # three decoders...
    assert plain.encoder_key() == first.encoder_key() == second.encoder_key()  # ...one encoder
    runs = [train_or_load_embedding(c, cache) for c in (plain, first, second)]
    assert len({run.encoder_dir for run in runs}) == 1
    decoders = [run.decoder for run in runs]
    # The latent box and whitening are the seed's (statistics of the same encoder and batches).
    for name in ("latent_mean", "latent_std", "max_embedding"):
        assert all(torch.equal(getattr(d, name), getattr(decoders[0], name)) for d in decoders)
    weights = [torch.cat([p.flatten() for p in d.parameters()]) for d in decoders]
    assert not torch.equal(weights[0], weights[1]) and not torch.equal(weights[1], weights[2])
    # Derived from (seed, decoder_seed): no redraw repeats another seed's default draw.
    assert first.decoder_draw_seed() not in (replace(TINY, seed=1).decoder_draw_seed(), 0, 1)
    again = train_or_load_embedding(replace(TINY, **BRIEF, decoder_seed=1), cache)
    assert again.decoder_dir == runs[1].decoder_dir  # cached under its own key


def test_the_latent_size_is_a_setting_that_keeps_the_default_keys(cache):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        default = StateEmbeddingSettings.from_hydra(compose(config_name="config"))
        wide = StateEmbeddingSettings.from_hydra(
            compose(config_name="config", overrides=["embedding.embed_dim=8"])
        )
    assert default.embed_dim is None and wide.embed_dim == 8
    assert config_hash(default.encoder_key()) == "bd367ff5a9cda711"  # as at 91e22b9
    assert wide.encoder_key()["encoder"]["embed_dim"] == 8

    assert wide.data_key() == default.data_key()
    # k x A = 4 x 2 on ReacherVertical: a latent of 8 compresses nothing.
    embedding = train_or_load_embedding(replace(TINY, **BRIEF, embed_dim=8), cache)
    assert embedding.decoder.embed_dim == 8 and embedding.decoder.latent_mean.shape == (8,)
    latent = torch.zeros(3, 8)
    decoded = embedding.decoder(TensorDict({"latent_action": latent}, [3]))
    assert decoded["action_sequence"].shape == (3, 4, 2)


@pytest.mark.parametrize(
    ("overrides", "encoder", "decoder"),
    [
        # The digests of the regularized variants' artifacts when the iso settings were a dict
        # (computed at cfce0a2): typed settings must find the same artifacts.
        (["iso=iso"], "bd367ff5a9cda711", "3cb106456b89b7ef"),
        (["iso=log", "iso.decoder_coeff=0.01"], "bd367ff5a9cda711", "cefd0a2e5732c0fc"),
        (
            ["iso=harmonic", "iso.target=both", "iso.encoder_coeff=0.01", "iso.reduction=sum"],
            "326b93d3d592adb2",
            "c005f2bb0268952a",
        ),
        (
            ["iso=iso", "iso.target=encoder", "iso.sampling=box"],
            "cdf202fbc8eeb94d",
            "4e7f78fd641836ad",
        ),
        (
            ["iso=relaxed", "iso.latent_metric=raw", "iso.sampling=mixup"],
            "bd367ff5a9cda711",
            "dcbfe12eeb8c2f2c",
        ),
    ],
)
def test_typed_iso_settings_keep_the_cache_keys(overrides, encoder, decoder):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        config = StateEmbeddingSettings.from_hydra(
            compose(config_name="config", overrides=overrides)
        )
    assert isinstance(config.iso, IsoSettings)
    assert (config_hash(config.encoder_key()), config_hash(config.decoder_key())) == (
        encoder,
        decoder,
    )


def test_the_windows_behaviour_changes_the_keys_only_away_from_uniform():
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        default, unused, ou = (
            StateEmbeddingSettings.from_hydra(compose(config_name="config", overrides=extra))
            for extra in ([], ["embedding.ou_sigma=0.5"], ["embedding.behaviour=ou"])
        )
    assert default.behaviour == "uniform" and ou.behaviour == "ou"
    # Uniform windows: the keys of the artifacts made before the behaviour was a setting.
    assert config_hash(default.encoder_key()) == "bd367ff5a9cda711"
    assert config_hash(default.decoder_key()) == "3b969a4865ae5a99"
    assert unused.decoder_key() == default.decoder_key()  # OU parameters, uniform windows
    data = ou.data_key()
    assert (data["policy"], data["ou_theta"], data["ou_sigma"]) == ("ou", 0.25, 1.0)
    assert ou.encoder_key() == {**default.encoder_key(), "data": data}  # the data alone differs
    assert ou.decoder_key() != default.decoder_key()
    windows = replace(TINY, behaviour="ou").dataset(None).windows["action_sequence"]
    lag1 = (windows[:, 1:] * windows[:, :-1]).mean() / windows.square().mean()
    assert lag1 > 0.6  # the settings reach the generated windows


def test_the_decoder_records_its_latents_quantiles_and_older_artifacts_still_load(
    trained, cache, tmp_path, monkeypatch
):
    decoder = trained.decoder
    table = decoder.latent_quantiles
    assert decoder.has_latent_quantiles and table.shape == (2001, 2)
    assert (table[1:] >= table[:-1]).all()
    # max_e's own sample: its minimum and maximum rows reach max |w|.
    assert torch.maximum(-table[0], table[-1]).max() == decoder.max_embedding
    assert (trained.decoder_dir / "latent_quantiles.pt").is_file()
    assert "latent_quantiles" not in torch.load(trained.decoder_dir / "decoder.pt")
    # An artifact made before the table was stored (no file, none in its manifest) loads, and
    # the table is computed again from its encoder and the cached windows: the same one.
    old = tmp_path / "cache"
    shutil.copytree(cache, old)
    old_dir = old / trained.decoder_dir.name
    (old_dir / "latent_quantiles.pt").unlink()
    manifest = json.loads((old_dir / "manifest.json").read_text())
    del manifest["files"]["latent_quantiles.pt"]
    (old_dir / "manifest.json").write_text(json.dumps(manifest))

    def no_training(*args, **kwargs):
        raise AssertionError("a cached stage was retrained")

    monkeypatch.setattr(stages, "train_encoder", no_training)
    monkeypatch.setattr(stages, "train_decoder", no_training)
    again = train_or_load_embedding(TINY, old)
    assert again.decoder_dir == old_dir and torch.equal(again.decoder.latent_quantiles, table)
