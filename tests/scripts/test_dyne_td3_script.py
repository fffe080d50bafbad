"""``sota_scripts/dyne_td3.py`` end to end on tiny budgets: every agent and iso value, loggers,
resume after SIGKILL, and config errors."""

from pathlib import Path

import numpy as np
import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.errors import HydraException
from run_dirs import script_module

from dyne_torchrl.builders import make_replay_buffer
from dyne_torchrl.checkpoint import load_checkpoint, read_eval_log
from dyne_torchrl.config import ConfigError
from dyne_torchrl.embedding import StateEmbeddingSettings, train_or_load_embedding

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "sota_scripts" / "dyne_td3.py"
TINY_EMBEDDING = [
    "embedding.dataset_size=800",
    "embedding.data_envs=8",
    "embedding.encoder_epochs=1",
    "embedding.windows_per_epoch=256",
    "embedding.decoder_epochs=1",
    "embedding.decoder_steps_per_epoch=5",
    "embedding.stats_batches=2",
]
TINY_AGENT = ["total_steps=200", "eval_every=100", "eval_episodes=2", "device=cpu"]


def _script():
    return script_module("dyne_td3")


def _config(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return compose(config_name="config", overrides=overrides)


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


@pytest.mark.parametrize(
    "overrides",
    [
        ["agent=td3"],
        ["agent=dyne_td3", "iso=none"],
        ["agent=dyne_td3", "iso=iso"],
        ["agent=dyne_td3", "iso=log"],
        ["agent=dyne_td3", "iso=harmonic"],
        ["agent=dyne_td3", "iso=relaxed"],
        ["agent=dyne_td3", "iso=iso", "iso.target=both"],
        ["agent=dyne_td3", "iso=none", "agent.latent_box=quantile"],  # issue 28
        ["agent=dyne_td3", "iso=none", "embedding.behaviour=ou"],
    ],
    ids=lambda o: "-".join(v.split("=")[1] for v in o),
)
def test_tiny_runs_train_and_evaluate(overrides, tmp_path, cache_dir):
    cfg = _config([*overrides, *TINY_AGENT, *TINY_EMBEDDING, f"cache_dir={cache_dir}"])
    final = _script().run(cfg, tmp_path)
    history = read_eval_log(tmp_path)
    assert [step for step, _ in history] == [0, 100, 200]
    assert np.mean([value for _, value in history[1:]]) == pytest.approx(final)  # step 0 apart
    assert -400 < final < 0  # a real return of the task, not a placeholder
    scalars = tmp_path / "logs"
    logged = {p.name for p in scalars.rglob("*.csv")}
    assert {"return.csv", "critic_loss.csv", "steps_per_s.csv"} <= logged


def test_wandb_logs_offline(tmp_path, monkeypatch):
    monkeypatch.setenv("WANDB_MODE", "offline")
    cfg = _config(["agent=td3", "logger=wandb", "video=true", *TINY_AGENT, f"cache_dir={tmp_path}"])
    _script().run(cfg, tmp_path)
    runs = list((tmp_path / "wandb").glob("offline-run-*"))
    assert list(runs[0].rglob("media/videos/**/*.mp4"))  # the final video went to wandb too
    assert runs and any(runs[0].glob("*.wandb"))
    # The offline run holds its group (the variant: its seeds aggregate on a dashboard), its
    # job type and the resolved config (wandb's record file keeps strings as they are).
    record = next(runs[0].glob("*.wandb")).read_bytes()
    assert b"reacher_vertical/state/TD3" in record  # the variant name, as in the tables
    assert b"train" in record and b"eval_episodes" in record


def test_tensorboard_logger_and_final_video(tmp_path):
    cfg = _config(["agent=td3", "logger=tensorboard", "video=true", *TINY_AGENT])
    cfg.cache_dir = str(tmp_path)
    _script().run(cfg, tmp_path)
    (events,) = (tmp_path / "logs").rglob("events.out.tfevents.*")
    assert b"eval/final_video" in events.read_bytes()  # the video went to TensorBoard too
    video = tmp_path / "final.mp4"
    assert video.exists() and video.stat().st_size > 10_000


def test_unknown_config_values_list_the_options():
    with pytest.raises(HydraException, match="reacher_turn"):
        _config(["env=reacher_sideways"])
    with pytest.raises(HydraException, match="dyne_td3"):
        _config(["agent=ppo"])


def test_existing_run_is_not_overwritten_without_resume(tmp_path):
    cfg = _config(["agent=td3", *TINY_AGENT, "total_steps=100"])
    _script().run(cfg, tmp_path)
    with pytest.raises(ConfigError, match="resume=true"):
        _script().run(cfg, tmp_path)


@pytest.mark.parametrize(
    "overrides", [["env=hopper", "agent=dyne_td3"], ["env=halfcheetah", "agent=td3"]]
)
def test_gym_tasks_run_the_whole_pipeline_after_a_random_warmup(overrides, tmp_path, cache_dir):
    # 100-step episodes keep the evaluations short; the warm-up is the first 100 raw steps.
    tiny = ["env.max_episode_steps=100", "agent.init_random_steps=100", "agent.batch_size=64"]
    cfg = _config([*overrides, *tiny, *TINY_AGENT, *TINY_EMBEDDING, f"cache_dir={cache_dir}"])
    assert tuple(cfg.agent.hidden) == (256, 256)  # the env option's TD3 MuJoCo settings
    _script().run(cfg, tmp_path)
    assert [step for step, _ in read_eval_log(tmp_path)] == [0, 100, 200]
    buffer = make_replay_buffer(cfg, torch.device("cpu"))
    state = load_checkpoint(tmp_path, buffer, torch.device("cpu"))
    assert state["updates"] == 100  # none during the warm-up batch, 100 after it
    key = "action" if cfg.agent.name == "td3" else "latent_action"
    warm = buffer.storage[:100][key]
    bound = 1.0  # uniform in the box: std bound / sqrt(3), well above the untrained actor's
    if key == "latent_action":  # the latent box of the run's decoder; plans as usual
        config = StateEmbeddingSettings.from_hydra(cfg)
        bound = float(train_or_load_embedding(config, cache_dir).decoder.max_embedding)
        assert set(buffer.storage[:100]["plan_step"].flatten().tolist()) == {0, 1, 2, 3}
    assert warm.std() > 0.45 * bound and warm.abs().max() <= bound
