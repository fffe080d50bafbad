"""A killed run resumes as the same run, bit for bit (``dyne_torchrl.run_loop``), for TD3,
DynE-TD3 and DynE-SAC; a resume with other settings is refused; a longer ``total_steps`` on a
finished run continues it as if it had been set from the start; corrupt files are refused.

The kills are real SIGKILLs of the script's process, at an exact step: a small launcher
(``KILLER``) wraps the script's logging or checkpoint call and kills its own process there, so
the test needs no hook in the code under test. Every comparison is of whole ``eval.csv`` files,
byte for byte.
"""

import json
import logging
import subprocess
import sys
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from run_dirs import script_module
from test_dyne_td3_script import TINY_EMBEDDING

from dyne_torchrl.checkpoint import CheckpointError
from dyne_torchrl.config import ConfigError
from dyne_torchrl.run_loop import RESUME_FREE_KEYS, config_differences

ROOT = Path(__file__).resolve().parents[2]
SCRIPTS = {"td3": "dyne_td3.py", "dyne_td3": "dyne_td3.py", "dyne_sac": "dyne_sac.py"}

KILLER = """
import os, runpy, signal, sys
from dyne_torchrl import checkpoint, monitoring
kind, at, script = sys.argv[1], int(sys.argv[2]), sys.argv[3]
sys.argv = [script, *sys.argv[4:]]
if kind == "checkpoint":  # just after the checkpoint of step `at` is written
    save = checkpoint.save_checkpoint
    def killing_save(run_dir, state, *args, **kwargs):
        save(run_dir, state, *args, **kwargs)
        if state["steps"] == at:
            os.kill(os.getpid(), signal.SIGKILL)
    checkpoint.save_checkpoint = killing_save
else:  # once the loop has logged the batch that reaches step `at`, its updates done
    log = monitoring.log_metrics
    def killing_log(logger, metrics, step):
        log(logger, metrics, step)
        if step == at and step > 0:
            os.kill(os.getpid(), signal.SIGKILL)
    monitoring.log_metrics = killing_log
runpy.run_path(script, run_name="__main__")
"""

BUDGET = ["total_steps=600", "eval_every=200", "eval_episodes=2", "device=cpu"]
SMALL = ["agent.hidden=[32,32]", "agent.batch_size=32"]  # updates of a few ms each
AGENTS = {
    "td3": ["agent=td3", *SMALL],
    "dyne_td3": ["agent=dyne_td3", "iso=iso", *SMALL, *TINY_EMBEDDING],
    "dyne_sac": [*SMALL, *TINY_EMBEDDING, "agent.init_random_steps=100", "agent.utd_ratio=0.25"],
}


@pytest.fixture(scope="module")
def cache_dir(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def _command(agent, run_dir, cache_dir, *extra):
    script = ROOT / "sota_scripts" / SCRIPTS[agent]
    overrides = [*AGENTS[agent], *BUDGET, f"cache_dir={cache_dir}", f"hydra.run.dir={run_dir}"]
    return [str(script), *overrides, *extra]


def _in_process(agent, run_dir, cache_dir, *extra):
    """The same run as ``_command`` describes, through the script's ``run`` in this process."""
    module = script_module(Path(SCRIPTS[agent]).stem)
    name = "dyne_sac" if agent == "dyne_sac" else "config"
    overrides = [*AGENTS[agent], *BUDGET, f"cache_dir={cache_dir}", *extra]
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(config_name=name, overrides=overrides)
    return module.run(cfg, Path(run_dir))


def _run(command, kill=None):
    """Run a script's command line, killed by SIGKILL at ``kill = (kind, step)`` if given."""
    prefix = [sys.executable] if kill is None else [sys.executable, "-c", KILLER, *map(str, kill)]
    done = subprocess.run([*prefix, *command], capture_output=True, text=True, cwd=ROOT)
    expected = 0 if kill is None else -9
    assert done.returncode == expected, done.stderr[-3000:]
    return done


@pytest.mark.parametrize("agent", list(AGENTS))
def test_a_run_killed_twice_resumes_bit_for_bit(agent, tmp_path, cache_dir):
    whole, killed = tmp_path / "whole", tmp_path / "killed"
    _in_process(agent, whole, cache_dir)  # in this process: the digits depend on nothing else
    # Killed between two checkpoints (300: the run goes back to 200), resumed, killed again just
    # after a checkpoint (400), resumed again to the end.
    _run(_command(agent, killed, cache_dir), kill=("log", 300))
    _run(_command(agent, killed, cache_dir, "resume=true"), kill=("checkpoint", 400))
    _run(_command(agent, killed, cache_dir, "resume=true"))
    expected = (whole / "eval.csv").read_bytes()
    assert len(expected.splitlines()) == 5  # the header, then steps 0, 200, 400, 600
    assert (killed / "eval.csv").read_bytes() == expected


def test_a_longer_budget_continues_a_finished_run_exactly(tmp_path, cache_dir, caplog):
    whole, extended = tmp_path / "whole", tmp_path / "extended"
    _in_process("td3", whole, cache_dir)
    # 500 ends between the checkpoints of 400 and 600: its last evaluation is recorded beside
    # the checkpoint of 400, from which the longer budget goes on.
    _in_process("td3", extended, cache_dir, "total_steps=500")
    steps = [line.split(",")[0] for line in (extended / "eval.csv").read_text().splitlines()]
    assert steps == ["step", "0", "200", "400", "500"]
    with caplog.at_level(logging.INFO):
        _in_process("td3", extended, cache_dir, "total_steps=500", "resume=true")
    assert "at step 500" in caplog.text  # finished: nothing more to run
    assert "Wall clock" in caplog.text and "training_s" not in caplog.text
    _in_process("td3", extended, cache_dir, "resume=true")  # total_steps=600
    assert (extended / "eval.csv").read_bytes() == (whole / "eval.csv").read_bytes()


def test_a_resume_with_other_settings_is_refused_before_any_work(tmp_path, cache_dir):
    run_dir = tmp_path / "run"
    _in_process("dyne_td3", run_dir, cache_dir, "total_steps=200")
    before = (run_dir / "eval.csv").read_bytes()
    command = _command("dyne_td3", run_dir, cache_dir, "resume=true", "iso=harmonic")
    done = subprocess.run(
        [sys.executable, *command, "agent.gamma=0.9", "total_steps=400", "device=auto"],
        capture_output=True,
        text=True,
    )
    assert done.returncode == 2, done.stderr[-3000:]
    assert "iso.kind: checkpoint 'iso', now 'harmonic'" in done.stderr
    assert "agent.gamma: checkpoint 0.99, now 0.9" in done.stderr
    assert "total_steps" not in done.stderr.split("Only")[0]  # a setting a resume may change
    assert "Traceback" not in done.stderr
    assert (run_dir / "eval.csv").read_bytes() == before  # nothing was run or relabelled


def test_a_resume_under_other_code_is_refused_and_each_part_is_recorded(
    tmp_path, cache_dir, monkeypatch, caplog
):
    from dyne_torchrl import provenance

    run_dir = tmp_path / "run"

    def under(revision, why=""):
        monkeypatch.setattr(provenance, "code_revision", lambda: revision)
        monkeypatch.setattr(provenance, "unknown_reason", lambda: why)

    under("a" * 40)
    _in_process("td3", run_dir, cache_dir, "total_steps=200")
    manifest = run_dir / "checkpoint" / "manifest.json"
    assert json.loads(manifest.read_text())["code"] == [[0, "a" * 40]]
    before = (run_dir / "eval.csv").read_bytes()
    under("b" * 40)
    with pytest.raises(ConfigError, match=r"made by code revision a{40} and this is b{40}: .*"
                       r"git worktree add \.\./dyne-aaaaaaa a{40}"):  # fmt: skip
        _in_process("td3", run_dir, cache_dir, "total_steps=400", "resume=true")
    assert (run_dir / "eval.csv").read_bytes() == before  # refused before any work
    with caplog.at_level(logging.INFO):  # finished, nothing to run: it only exits
        _in_process("td3", run_dir, cache_dir, "total_steps=200", "resume=true")
    assert "is finished (step 200); made by code revision" in caplog.text
    under("", "/x is not a git checkout")  # nothing to compare: said, and recorded as unknown
    with caplog.at_level(logging.WARNING):
        _in_process("td3", run_dir, cache_dir, "total_steps=400", "resume=true")
    assert "cannot be compared (/x is not a git checkout)" in caplog.text
    assert json.loads(manifest.read_text())["code"] == [[0, "a" * 40], [200, ""]]


def test_resume_without_a_checkpoint_starts_fresh_and_says_so(tmp_path, cache_dir, caplog):
    with caplog.at_level(logging.INFO):
        _in_process("td3", tmp_path / "new", cache_dir, "resume=true", "total_steps=200")
    assert "holds no checkpoint, so the run starts from step 0" in caplog.text
    assert len((tmp_path / "new" / "eval.csv").read_text().splitlines()) == 3


@pytest.mark.parametrize("target", ["checkpoint/state.pt", "checkpoint/manifest.json", "replay"])
def test_a_flipped_byte_is_refused_naming_the_file(target, tmp_path, cache_dir):
    run_dir = tmp_path / "run"
    _in_process("td3", run_dir, cache_dir, "total_steps=400")
    file = run_dir / target
    if target == "replay":
        file = sorted(file.iterdir())[-1]
    data = bytearray(file.read_bytes())
    data[len(data) // 2 if target != "checkpoint/manifest.json" else 0] ^= 0x01
    file.write_bytes(bytes(data))
    before = (run_dir / "eval.csv").read_bytes()
    with pytest.raises(CheckpointError) as error:
        _in_process("td3", run_dir, cache_dir, "resume=true", "total_steps=600")
    message = str(error.value)
    assert str(file) in message and ("is corrupt" in message or "cannot be read" in message)
    assert "start the run over" in message and "lr_" not in message  # the fix, no training advice
    assert (run_dir / "eval.csv").read_bytes() == before


def test_only_the_listed_settings_may_change_on_a_resume():
    assert set(RESUME_FREE_KEYS) == {
        "total_steps", "resume", "device", "logger", "video", "cache_dir"
    }  # fmt: skip
    recorded = {"seed": 0, "total_steps": 10, "logger": {"backend": "csv"}, "agent": {"tau": 0.1}}
    now = OmegaConf.create(
        {"seed": 1, "total_steps": 20, "logger": {"backend": "wandb"}, "agent": {}, "video": True}
    )
    assert config_differences(recorded, now) == [
        "agent.tau: checkpoint 0.1, now (not set)",
        "seed: checkpoint 0, now 1",
    ]
    # A setting added since the checkpoint was made, at the value that runs the old code, is
    # no change; at another value it is.
    older = {"agent": {"tau": 0.1}, "embedding": {"k": 4}}
    newer = {"agent": {"tau": 0.1, "latent_box": "max"}, "embedding": {"k": 4, "embed_dim": None}}
    assert config_differences(older, OmegaConf.create(newer)) == []
    newer["agent"]["latent_box"] = "quantile"
    assert config_differences(older, OmegaConf.create(newer)) == [
        "agent.latent_box: checkpoint (not set), now 'quantile'"
    ]
