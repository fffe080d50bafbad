"""``sota_scripts/dyne_sac.py``: TorchRL's SAC through ``ActionSequenceDecode`` on a tiny budget
(raw-step budget, update schedule, evaluations, resume), and ``make_sac``'s TD targets."""

from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from run_dirs import script_module
from test_dyne_td3_script import TINY_EMBEDDING
from torchrl.objectives import SACLoss

from dyne_torchrl.agents.dyne_sac import make_sac
from dyne_torchrl.builders import make_latent_env
from dyne_torchrl.checkpoint import read_eval_log
from dyne_torchrl.config import ConfigError
from dyne_torchrl.modules.action_embedding import ActionDecoder
from dyne_torchrl.results.runs import read_run

ROOT = Path(__file__).resolve().parents[2]
TINY = [
    *TINY_EMBEDDING,
    "agent.hidden=[32,32]",
    "agent.batch_size=32",
    "agent.init_random_steps=100",
    "agent.utd_ratio=0.25",
    "eval_every=200",
    "eval_episodes=2",
    "device=cpu",
]


def _config(overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        return compose(config_name="dyne_sac", overrides=overrides)


def _run(overrides, run_dir):
    return script_module("dyne_sac").run(_config(overrides), run_dir)


def test_a_tiny_run_counts_raw_steps_and_resumes(tmp_path):
    run_dir = tmp_path / "run"
    run_dir.mkdir()
    common = [*TINY, f"cache_dir={tmp_path / 'cache'}"]
    score = _run([*common, "total_steps=400"], run_dir)
    history = read_eval_log(run_dir)
    assert [step for step, _ in history] == [0, 200, 400]
    # The score starts after the 100-step warm-up: the evaluations of 200 and 400.
    assert score == pytest.approx(sum(value for _, value in history[1:]) / 2)
    assert all(-100 < value < 0 for _, value in history)  # returns of real 100-step episodes
    state = torch.load(run_dir / "checkpoint" / "state.pt", weights_only=True)
    # 25 latent steps (100 raw) a batch; the first batch is the random warm-up, then
    # 100 raw steps x 0.25 updates a batch: 3 batches of 25 updates.
    assert (state["steps"], state["frames"], state["updates"]) == (400, 100, 75)

    _run([*common, "total_steps=600", "resume=true"], run_dir)
    assert [step for step, _ in read_eval_log(run_dir)] == [0, 200, 400, 600]
    state = torch.load(run_dir / "checkpoint" / "state.pt", weights_only=True)
    assert (state["steps"], state["updates"]) == (600, 125)
    with pytest.raises(ConfigError, match="resume=true"):
        _run([*common, "total_steps=600"], run_dir)


def test_runs_are_named_dyne_sac_for_the_plots(tmp_path):
    run_dir = tmp_path / "run"
    (run_dir / ".hydra").mkdir(parents=True)
    cfg = _config([f"cache_dir={tmp_path}"])
    (run_dir / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    (run_dir / "eval.csv").write_text("step,return\n0,-30\n1000,-20\n")
    assert read_run(run_dir / "eval.csv").variant == "DynE-SAC"
    cfg.agent.alpha_init = 0.05
    cfg.iso.kind, cfg.iso.decoder_coeff = "iso", 0.01
    (run_dir / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(cfg))
    assert read_run(run_dir / "eval.csv").variant == "iso-SAC (ν_d=0.01, α_0=0.05)"


@pytest.mark.parametrize("target", ["semi_mdp", "latent"])
def test_make_sac_is_torchrl_sac_with_the_chosen_target(tmp_path, target):
    cfg = _config([f"cache_dir={tmp_path}", f"agent.target={target}"])
    decoder = ActionDecoder(2, 4, 2, hidden=16)
    decoder.set_latent_stats(torch.zeros(2), torch.ones(2), 2.0)
    env = make_latent_env(cfg, decoder, seed=0)
    loss, actor = make_sac(cfg, env)
    assert type(loss) is SACLoss
    keys = loss.value_estimator.tensor_keys
    if target == "semi_mdp":
        assert keys.reward == "discounted_reward"
        assert keys.steps_to_next_obs == ("next", "raw_steps")
        assert float(loss.value_estimator.gamma) == pytest.approx(0.99)
    else:
        assert keys.reward == "reward" and keys.steps_to_next_obs == "steps_to_next_obs"
        assert float(loss.value_estimator.gamma) == pytest.approx(0.99**4)
    batched, _ = make_sac(cfg, make_latent_env(cfg, decoder, num_envs=3, seed=0))
    assert float(batched.target_entropy) == float(loss.target_entropy) == -2.0  # -d, any batch
    # The actor's actions lie in the decoder's latent box.
    with torch.no_grad():
        action = actor(env.reset())["action"]
    assert action.abs().max() <= 2.0


def test_from_pixels_through_the_sa_dyne_state_encoder(tmp_path):
    from test_pixel_scripts import TINY_PIXELS

    overrides = [
        *TINY_PIXELS,
        *[o for o in TINY if not o.startswith("embedding.")],
        "total_steps=200",
        "eval_every=100",
        f"cache_dir={tmp_path / 'cache'}",
    ]
    score = _run(overrides, tmp_path / "run")
    history = read_eval_log(tmp_path / "run")
    assert [step for step, _ in history] == [0, 100, 200]
    assert all(-400 < value < 0 for _, value in history) and score < 0
    # The SA-DynE embedding was trained for it (its reconstruction renders are in the run).
    assert sorted((tmp_path / "run" / "renders").glob("recon_epoch*.png"))
