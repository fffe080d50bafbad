"""The TD3 settings of the gymnasium tasks (``conf/env/td3/``): the code's current ones by
default, the TD3 paper's as ``env/td3=paper_2018``, for TD3 and DynE-TD3 alike (issue 28's
matched baselines), with their values asserted against the sources their YAML names."""

from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir

import dyne_torchrl  # noqa: F401  (registers the typed schema the YAML defaults name)

ROOT = Path(__file__).resolve().parents[1]
SETTINGS = ("hidden", "lr_actor", "lr_critic", "batch_size", "init_random_steps")
CURRENT = ([256, 256], 3e-4, 3e-4, 256, 25_000)  # sfujim/TD3 main.py now; Tianshou's too
PAPER_2018 = ([400, 300], 1e-3, 1e-3, 100, 10_000)  # the paper and its code's first commit


def _agent(*overrides):
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        agent = compose(config_name="config", overrides=list(overrides)).agent
    return tuple(list(agent[name]) if name == "hidden" else agent[name] for name in SETTINGS)


@pytest.mark.parametrize("env", ["hopper", "halfcheetah"])
@pytest.mark.parametrize("agent", ["td3", "dyne_td3"])
def test_the_gym_tasks_take_the_current_settings_or_the_papers(env, agent):
    assert _agent(f"env={env}", f"agent={agent}") == CURRENT
    assert _agent(f"env={env}", f"agent={agent}", "env/td3=paper_2018") == PAPER_2018
    # An agent.* override still wins over the option.
    assert _agent(f"env={env}", "env/td3=paper_2018", "agent.batch_size=64")[3] == 64


def test_the_reacher_tasks_keep_the_dyne_references_settings():
    assert _agent("env=reacher_vertical") == ([400, 300], 1e-3, 1e-3, 100, 0)
