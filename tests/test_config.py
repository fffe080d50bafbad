"""The typed schema of the Hydra config (``dyne_torchrl.config``): every class of bad value is
refused before any work, naming the key, the value and what it may be."""

import subprocess
import sys
import time
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import ConfigCompositionException
from omegaconf.errors import ValidationError

from dyne_torchrl.config import ConfigError, check_config, warn_ignored_settings

ROOT = Path(__file__).resolve().parents[1]


def _compose(*overrides, config_name="config"):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return compose(config_name=config_name, overrides=list(overrides))


@pytest.mark.parametrize("config_name", ["config", "train_embedding", "nu_sweep"])
def test_the_defaults_pass(config_name):
    check_config(_compose("device=cpu", config_name=config_name))


@pytest.mark.parametrize(
    "override",
    ["iso.decoder_coeff=abc", "agent.compile=maybe"],
)
def test_a_value_of_the_wrong_type_is_refused_while_composing(override):
    with pytest.raises((ConfigCompositionException, ValidationError)) as error:
        _compose("iso=iso", override)
    cause = f"{error.value} {error.value.__cause__}"
    assert override.split("=")[0].split(".")[-1] in cause  # the key is named


@pytest.mark.parametrize("override", ["env.typo=3", "agent.lr=0.1", "iso.kinds=iso"])
def test_a_key_the_schema_lacks_is_refused(override):
    with pytest.raises((ConfigCompositionException, ValidationError)):
        _compose(override)


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["iso=iso", "iso.target=sideways"],
            "iso.target=sideways is not one of the valid values: decoder, encoder, both",
        ),
        (["iso=iso", "iso.sampling=grid"], "iso.sampling=grid is not one of the valid values"),
        (["iso=iso", "iso.reduction=max"], "iso.reduction=max is not one of the valid values"),
        (["agent.update=fast"], "agent.update=fast is not one of the valid values: auto, lean"),
        (["logger=wandb", "logger.mode=sometimes"], "logger.mode=sometimes is not one of"),
        (["embedding.norm=l1"], "embedding.norm=l1 is not one of the valid values"),
        (["device=gpu"], "device=gpu is not one of auto, cpu, cuda, cuda:N, mps"),
    ],
)
def test_a_value_outside_its_choices_is_refused(overrides, message):
    with pytest.raises(ConfigError) as error:
        check_config(_compose(*overrides))
    assert message in str(error.value)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("total_steps=-5", "total_steps=-5 must be > 0"),
        ("eval_every=0", "eval_every=0 must be > 0"),
        ("eval_episodes=0", "eval_episodes=0 must be > 0"),
        ("iso.decoder_coeff=-1", "iso.decoder_coeff=-1.0 must be >= 0"),
        ("iso.encoder_coeff=-0.5", "iso.encoder_coeff=-0.5 must be >= 0"),
        ("embedding.encoder_epochs=0", "embedding.encoder_epochs=0 must be > 0"),
        ("embedding.dataset_size=-1", "embedding.dataset_size=-1 must be > 0"),
        ("embedding.eta=-1e-4", "embedding.eta=-0.0001 must be >= 0"),
        ("agent.batch_size=0", "agent.batch_size=0 must be > 0"),
        ("seed=-1", "seed=-1 must be >= 0"),
        # Counts are whole numbers (1e6 is one), refused by the check rather than the schema.
        ("eval_every=often", "eval_every=often must be a whole number"),
        ("embedding.k=2.5", "embedding.k=2.5 must be a whole number"),
    ],
)
def test_a_number_out_of_its_range_is_refused(override, message):
    with pytest.raises(ConfigError) as error:
        check_config(_compose("iso=iso", override))
    assert message in str(error.value)


def test_every_problem_is_named_at_once():
    with pytest.raises(ConfigError) as error:
        check_config(_compose("total_steps=-5", "agent.update=fast"))
    assert "total_steps=-5" in str(error.value) and "agent.update=fast" in str(error.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this torch has CUDA")
@pytest.mark.parametrize("device", ["cuda", "cuda:1"])
def test_cuda_without_cuda_is_refused(device):
    with pytest.raises(
        ConfigError,
        match=f"device={device} but this torch has no CUDA; use device=cpu or device=auto",
    ):
        check_config(_compose(f"device={device}"))


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (
            ["obs=pixels", "agent=pixel_td3", "agent.update=lean"],
            "agent.update=lean with agent=pixel_td3: the lean update takes MLP actors and critics "
            "only",
        ),
        (
            ["agent.update=torchrl", "agent.compile=true"],
            "agent.compile=true with agent.update=torchrl: these flags apply to the lean update",
        ),
        (  # pixel_td3's auto update is TorchRL's
            ["obs=pixels", "agent=pixel_td3", "agent.compile=true"],
            "agent.compile=true with agent=pixel_td3: these flags apply to the lean update only",
        ),
        (
            ["agent.cudagraphs=true", "device=cpu"],
            "agent.cudagraphs=true needs a CUDA device and device=cpu is not one",
        ),
        (
            ["env=hopper", "video=true"],
            "video=true with env=hopper: the final video renders the dm_control tasks only",
        ),
    ],
)
def test_settings_that_would_fail_after_the_embedding_are_refused(overrides, message):
    with pytest.raises(ConfigError) as error:
        check_config(_compose(*overrides))
    assert message in str(error.value)


@pytest.mark.skipif(torch.cuda.is_available(), reason="this torch has CUDA")
def test_cuda_graphs_on_a_machine_without_cuda_are_refused():
    with pytest.raises(ConfigError, match="device=auto resolves to cpu here"):
        check_config(_compose("agent.cudagraphs=true"))
    check_config(_compose("agent.compile=true"))  # the lean update compiles anywhere
    check_config(_compose("env=reacher_turn", "video=true"))


@pytest.mark.parametrize(
    ("overrides", "ignored"),
    [
        (["agent=td3", "iso.decoder_coeff=0.5"], ["iso.decoder_coeff"]),
        (["iso=none", "iso.target=both", "iso.sampling=box"], ["iso.target", "iso.sampling"]),
        (["iso=iso", "iso.decoder_coeff=0.5"], []),
    ],
)
def test_a_setting_the_variant_ignores_is_warned_about(overrides, ignored, caplog):
    with caplog.at_level("WARNING", logger="dyne_torchrl.config"):
        assert warn_ignored_settings(_compose(*overrides), overrides) == ignored
    assert len(caplog.records) == len(ignored)
    for key in ignored:
        assert any(key in record.getMessage() for record in caplog.records)


@pytest.mark.parametrize(
    ("override", "message"),
    [
        ("total_steps=-5", "total_steps=-5 must be > 0"),
        ("iso.target=sideways", "iso.target=sideways is not one of the valid values"),
    ],
)
def test_the_script_refuses_before_making_anything(tmp_path, override, message):
    run_dir, cache = tmp_path / "run", tmp_path / "cache"
    start = time.perf_counter()
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "sota_scripts" / "dyne_td3.py"),
            "iso=iso",
            override,
            f"cache_dir={cache}",
            f"hydra.run.dir={run_dir}",
        ],
        capture_output=True,
        text=True,
        timeout=120,
    )
    seconds = time.perf_counter() - start
    assert done.returncode == 2, done.stderr[-2000:]
    assert message in done.stderr
    assert not run_dir.exists() and not cache.exists()  # nothing made
    assert seconds < 60  # about 10 s here, imports included (a loose bound: shared CI machine)


def test_every_registered_task_has_an_env_option():
    from dyne_envs import TASKS
    from dyne_torchrl.envs import GYM_TASKS

    options = {path.stem for path in (ROOT / "conf" / "env").glob("*.yaml")}
    assert options == set(TASKS) | set(GYM_TASKS)
    assert _compose("env=reacher_push").env.name == "reacher_push"
    hopper = _compose("env=hopper")  # the option sets TD3's MuJoCo settings too
    assert hopper.env.name == "hopper" and hopper.agent.init_random_steps == 25000
    assert _compose("env=hopper", "agent.batch_size=64").agent.batch_size == 64


@pytest.mark.parametrize("config_name", ["config", "dyne_sac"])
def test_the_evaluation_cadence_is_the_envs(config_name):
    # 10 episodes of 1000 steps every 1000 steps would cost ten times the training steps.
    assert _compose(config_name=config_name).eval_every == 1000
    assert _compose("env=hopper", config_name=config_name).eval_every == 5000
    overridden = _compose("env=halfcheetah", "eval_every=2000", config_name=config_name)
    assert overridden.eval_every == 2000


def test_the_embedding_group_follows_obs():
    assert _compose().embedding.name == "state"
    assert _compose("obs=pixels").embedding.name == "pixels"
    assert _compose("obs=pixels", "embedding=state").embedding.name == "state"
