"""From pixels (issue 8): the pixel RL env, the config checks, and ``sota_scripts/dyne_td3.py``
and ``train_embedding.py`` on tiny budgets for S-DynE-TD3, SA-DynE-TD3 and pixel TD3."""

import logging
import math
import re
from types import SimpleNamespace

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from PIL import Image
from run_dirs import script_module
from test_dyne_td3_script import ROOT, TINY_AGENT, _config, _script
from torchrl.envs.utils import check_env_specs

from dyne_torchrl.agents import check_agent, make_agent
from dyne_torchrl.builders import make_replay_buffer, make_rl_env
from dyne_torchrl.checkpoint import read_eval_log
from dyne_torchrl.embedding import pixels, stages
from dyne_torchrl.modules.state_action import StateEncoder

# 32x32 frames, two episodes of data, small SA-DynE networks, one epoch: seconds on one core.
TINY_PIXELS = [
    "obs=pixels",
    "obs.image_size=32",
    "embedding=pixels",
    "embedding.dataset_size=50",
    "embedding.data_envs=2",
    "embedding.encoder_epochs=1",
    "embedding.windows_per_epoch=32",
    "embedding.batch_size=8",
    "embedding.hidden=32",
    "embedding.render_windows=2",
    "embedding.decoder_epochs=1",
    "embedding.decoder_steps_per_epoch=5",
    "embedding.stats_batches=2",
]
# The conv encoders of pixel TD3 cost about 0.1 s an update at batch 16 on one core: 50 updates.
TINY_PIXEL_TD3 = ["agent.batch_size=16", "agent.utd_ratio=0.25"]


def _encoder():
    return StateEncoder(image_size=32, embed_dim=100, hidden=32).eval()


def test_pixel_env_observes_the_state_encoder_before_the_plan():
    cfg = _config(["agent=dyne_td3", *TINY_PIXELS])
    decoder = SimpleNamespace(k=4, embed_dim=2, action_dim=2)  # all plan_primer reads
    env = make_rl_env(cfg, decoder, num_envs=2, state_encoder=_encoder())
    spec = env.observation_spec
    assert spec["observation"].shape == (2, 100) and spec["observation"].dtype == torch.float32
    assert "pixels" not in spec.keys()
    check_env_specs(env)
    rollout = env.rollout(3)
    assert "pixels" not in rollout.keys(True) and rollout["next", "observation"].shape == (
        2,
        3,
        100,
    )
    # The observation changes as the arm moves: it is the encoding of the rendered frames.
    assert not torch.allclose(rollout["observation"][:, 0], rollout["next", "observation"][:, -1])
    assert type(env.transform[-1]).__name__ == "TensorDictPrimer"  # plan_primer stays last
    with pytest.raises(ValueError, match="pass state_encoder"):
        make_rl_env(cfg, decoder)
    with pytest.raises(ValueError, match="frame_stack and image_size, 4 and 64"):
        make_rl_env(cfg, decoder, state_encoder=StateEncoder(hidden=32))


def test_pixel_td3_sees_uint8_pixels_through_trained_encoders():
    cfg = _config(["agent=pixel_td3", *TINY_PIXELS])
    env = make_rl_env(cfg, num_envs=2)
    pixels = env.observation_spec["pixels"]
    assert pixels.shape == (2, 12, 32, 32) and pixels.dtype == torch.uint8
    check_env_specs(env)
    cpu = torch.device("cpu")
    agent = make_agent(cfg, env, make_replay_buffer(cfg, cpu), cpu)
    assert agent.stored_keys[:2] == ("pixels", "action")
    batch = env.rollout(3, agent.exploration_policy)
    # The conv encoders of the actor and of each critic get gradients from their own loss.
    samples = batch.reshape(-1)
    for loss, params in [
        (agent.loss.actor_loss(samples)[0], agent.loss.actor_network_params),
        (agent.loss.value_loss(samples)[0], agent.loss.qvalue_network_params),
    ]:
        weight = params["module", "encoder", "trunk", "0", "weight"]
        (grad,) = torch.autograd.grad(loss, weight)
        # (32, 12, 4, 4) for the actor, (2, 32, 12, 4, 4) for the twin critics
        assert (grad.abs().flatten(grad.dim() - 4).sum(-1) > 0).all()
    critic_weight = agent.loss.qvalue_network_params["module", "encoder", "trunk", "0", "weight"]
    assert not torch.equal(critic_weight[0], critic_weight[1])  # two independent encoders


@pytest.mark.parametrize(
    ("overrides", "message"),
    [
        (["obs=pixels", "agent=td3", "embedding=state"], "add embedding=pixels"),
        (["obs=pixels", "agent=dyne_td3", "embedding=state"], "add embedding=pixels"),
        (["embedding=pixels", "agent=dyne_td3"], "add obs=pixels"),
        (["agent=pixel_td3"], "agent=pixel_td3 is TD3 on raw pixels: add obs=pixels"),
        # The script's typed schema check (dyne_torchrl.config) refuses these first, naming
        # the choices; check_agent alone names them too.
        (
            ["obs=pixels", "agent.name=ppo"],
            "Valid agents: td3, dyne_td3, pixel_td3|agent.name=ppo is not one of the valid",
        ),
        (["obs.name=depth"], "Valid values: state, pixels|obs.name=depth is not one of the valid"),
        (["embedding.name=other"], "Valid values: state, pixels"),
    ],
)
def test_config_checks_name_the_fix(overrides, message, tmp_path):
    cfg = _config([*overrides, *TINY_AGENT, f"cache_dir={tmp_path}"])
    with pytest.raises(ValueError, match=message):
        check_agent(cfg)
    with pytest.raises(ValueError, match=message):
        _script().run(cfg, tmp_path)
    assert not any(tmp_path.iterdir())  # refused before any work


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("pixel_cache")


@pytest.mark.parametrize(
    ("agent", "extra"),
    [("dyne_td3", []), ("td3", ["video=true"]), ("pixel_td3", TINY_PIXEL_TD3)],
    ids=["SA-DynE-TD3", "S-DynE-TD3", "pixel_td3"],
)
def test_tiny_pixel_runs(agent, extra, tmp_path, cache_dir, monkeypatch):
    cfg = _config([f"agent={agent}", *TINY_PIXELS, *TINY_AGENT, *extra, f"cache_dir={cache_dir}"])
    final = _script().run(cfg, tmp_path / "run")
    history = read_eval_log(tmp_path / "run")
    assert [step for step, _ in history] == [0, 100, 200]
    assert all(math.isfinite(value) and -400 < value < 0 for _, value in history)
    assert np.mean([value for _, value in history[1:]]) == pytest.approx(final)  # the score
    if "video=true" in extra:  # the video env observes through the encoder too
        import imageio.v3 as iio

        video = iio.imread(tmp_path / "run" / "final.mp4")  # one 100-step episode, rendered
        assert video.shape[1:] == (256, 256, 3) and len(video) >= 99 and video.std() > 10
    renders = sorted((tmp_path / "run" / "renders").glob("recon_epoch*.png"))
    if agent == "pixel_td3":
        assert not renders  # no embedding
        return
    # Both embedding agents share one cached embedding: whichever runs first trains it.
    if renders:
        with Image.open(renders[0]) as image:  # 2 windows: 4 input, 2 target, 2 predicted frames
            assert image.size == (8 * 32, 2 * 32)

    def no_training(*args, **kwargs):
        raise AssertionError("the cached pixel embedding should have been reused")

    monkeypatch.setattr(pixels, "train_state_action_dyne", no_training)
    monkeypatch.setattr(stages, "train_decoder", no_training)
    again = _script().run(cfg, tmp_path / "again")
    assert again == pytest.approx(final)  # same seed, same embedding: the same run
    assert not (tmp_path / "again" / "renders").exists()


def test_train_embedding_script_trains_then_reuses_the_pixel_embedding(tmp_path, caplog):
    script = script_module("train_embedding")
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            config_name="train_embedding", overrides=[*TINY_PIXELS, f"cache_dir={tmp_path}"]
        )
    with caplog.at_level(logging.INFO):
        script.main(cfg)
    pngs = list(tmp_path.rglob("sa_dyne*/**/renders/recon_epoch0001.png"))
    assert len(pngs) == 1
    assert f"reconstruction PNGs: {pngs[0].parent}" in caplog.text
    assert re.search(r"SA-DynE \(last epoch\): .*loss_reconstruction=[0-9.]+", caplog.text)
    caplog.clear()
    with caplog.at_level(logging.INFO):
        script.main(cfg)  # reused: same directories, no new epoch
    assert f"reconstruction PNGs: {pngs[0].parent}" in caplog.text
    assert "SA-DynE epoch" not in caplog.text
