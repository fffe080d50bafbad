"""Every bad input the issues list (13 and 25) is refused before any work: one table, each row
a script and its command line, the key its message must name and the exit status.

Each row runs the real script as ``python <script> <args>`` does (``__main__`` with
``sys.argv``): Hydra composes the config, runs the ``CheckConfig`` callback (single runs and
multiruns, the Optuna sweeper included) and exits; the row asserts the status, the key on stderr
and that nothing was written (no run, sweep or cache directory, nothing new in the working
directory). Most rows run in this process, a fraction of a second each (the imports are paid
once), with ``Path.mkdir`` a tripwire, so that a row the checks let through fails at once
instead of making its run directory and training; the ``subprocess`` rows run the script as its
own process (about 10 s each, imports included) to show the real exit status. A value of the
wrong type or an unknown key is refused by Hydra while it composes, before any callback can run:
Hydra's own exit status 1.
"""

import functools
import runpy
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from hydra import compose, initialize_config_dir
from hydra.core.hydra_config import HydraConfig
from run_dirs import script_module

from dyne_torchrl.config import check_config

ROOT = Path(__file__).resolve().parents[1]
FILE = "a_file"  # a regular file in the row's folder, to put a directory under

NO_CUDA = pytest.mark.skipif(torch.cuda.is_available(), reason="this torch has CUDA")


def case(script, args, key, status=2, how="in-process", marks=()):
    return pytest.param(script, args, key, status, how, marks=marks, id=f"{script} {args}")


CASES = [
    # Issue 25: non-finite floats, ranges of rates and coefficients.
    case("dyne_td3", "iso=iso iso.decoder_coeff=nan", "iso.decoder_coeff=nan"),
    case("dyne_td3", "iso=iso iso.decoder_coeff=inf", "iso.decoder_coeff=inf"),
    case("dyne_td3", "agent.gamma=1.5", "agent.gamma=1.5 must be <= 1"),
    case("dyne_td3", "agent.gamma=0", "agent.gamma=0.0 must be > 0"),
    case("dyne_td3", "agent.tau=2", "agent.tau=2.0 must be <= 1"),
    case("dyne_td3", "agent.lr_critic=0", "agent.lr_critic=0.0 must be > 0"),
    case("dyne_td3", "agent.exploration_noise=-0.1", "agent.exploration_noise=-0.1 must be >= 0"),
    case("dyne_td3", "agent.noise_clip=nan", "agent.noise_clip=nan must be a finite number"),
    case("dyne_td3", "agent.utd_ratio=inf", "agent.utd_ratio=inf must be a finite number"),
    case("dyne_td3", "embedding.lr=0", "embedding.lr=0.0 must be > 0"),
    case("dyne_td3", "embedding.eta=nan", "embedding.eta=nan must be a finite number"),
    case("dyne_td3", "agent.hidden=[400,0]", "agent.hidden[1]=0 must be > 0"),
    case("dyne_td3", "seed=2147483648", "seed=2147483648 must be <= 2147483647"),
    # Issue 25: counts are whole numbers (1e6 is one, 2.5 is not).
    case("dyne_td3", "total_steps=2.5", "total_steps=2.5 must be a whole number"),
    case("dyne_td3", "embedding.k=2.5", "embedding.k=2.5 must be a whole number"),
    case("dyne_td3", "eval_every=often", "eval_every=often must be a whole number"),
    case("dyne_td3", "agent.buffer_size=true", "agent.buffer_size=True must be a whole number"),
    # Issue 25: the rules across groups.
    case("dyne_td3", "env=hopper obs=pixels", "env=hopper with obs=pixels"),
    case("dyne_td3", "obs=pixels agent=td3 embedding=state", "add embedding=pixels"),
    case("dyne_td3", "agent=pixel_td3", "agent=pixel_td3 is TD3 on raw pixels: add obs=pixels"),
    case(
        "dyne_td3",
        "iso=iso iso.target=both iso.latent_metric=whitened",
        "iso.latent_metric=whitened cannot apply to the encoder",
    ),
    case("dyne_td3", "embedding.k=200", "embedding.k=200 must be <= env.max_episode_steps=100"),
    case("dyne_td3", "agent.buffer_size=50", "agent.batch_size=100 must be <= agent.buffer_size"),
    case("dyne_td3", "obs=pixels obs.image_size=60", "obs.image_size=60 must be a multiple"),
    case("dyne_td3", "obs=pixels embedding.predicted_frames=5", "embedding.predicted_frames=5"),
    case("dyne_td3", "embedding.windows_per_epoch=64", "embedding.batch_size=128 must be <="),
    # Issue 25: a cache and a run directory that can be made and written.
    case("dyne_td3", f"cache_dir={{tmp}}/{FILE}/cache", f"{FILE}/cache is under"),
    case("dyne_td3", "cache_dir=/proc/dyne-cache", "cache_dir=/proc/dyne-cache: no folder"),
    case("dyne_td3", "cache_dir=/sys/dyne-cache", "cache_dir=/sys/dyne-cache: no folder"),
    case("dyne_td3", f"hydra.run.dir={{tmp}}/{FILE}/run", f"hydra.run.dir={{tmp}}/{FILE}/run"),
    case("dyne_td3", "hydra.run.dir=/proc/dyne-run", "hydra.run.dir=/proc/dyne-run: no folder"),
    # Issue 25: a multirun checks every job before job 0 starts.
    case("dyne_td3", "-m seed=0,-1", "seed=-1 must be >= 0 (job 1: seed=-1)", how="subprocess"),
    case(
        "dyne_td3",
        "-m total_steps=1e3,2.5",
        "must be a whole number > 0, a count such as 1000 or 1e3 (job 1: total_steps=2.5)",
    ),
    case("dyne_td3", "-m iso=iso,log agent.tau=2", "agent.tau=2.0 must be <= 1 (every job)"),
    case("dyne_td3", "-m iso=iso iso.decoder_coeff=abc,0.1", "iso.decoder_coeff=abc"),
    case("dyne_td3", f"-m seed=0,1 hydra.sweep.dir={{tmp}}/{FILE}/s", "hydra.sweep.dir="),
    case(
        "dyne_td3",
        "-m hydra/sweeper=optuna_nu agent.tau=interval(0.001,2)",
        "agent.tau=2.0 must be <= 1",
    ),
    # Issue 25: nu_sweep.py, dyne_sac.py and train_embedding.py go through the same checks.
    case("nu_sweep", "kinds=[isoo]", "kinds[0]=isoo is not one of", how="subprocess"),
    case("nu_sweep", "coeffs=[0.01,nan]", "coeffs[1]=nan must be a finite number"),
    case("nu_sweep", "iso=none", "iso.kind=null (iso=none)"),
    case("nu_sweep", "out=/proc/dyne-geometry", "out=/proc/dyne-geometry: no folder"),
    case("dyne_sac", "agent.tau=2", "agent.tau=2.0 must be <= 1"),
    case("dyne_sac", "agent.gamma=nan", "agent.gamma=nan must be a finite number"),
    case("dyne_sac", "env=hopper obs=pixels", "env=hopper with obs=pixels"),
    case("dyne_sac", "-m seed=0,-1", "seed=-1 must be >= 0 (job 1: seed=-1)"),
    case("train_embedding", "env=hopper obs=pixels", "env=hopper with obs=pixels"),
    case("train_embedding", "iso=iso iso.encoder_coeff=inf", "iso.encoder_coeff=inf"),
    # Issue 13: choices, ranges, device.
    case("dyne_td3", "total_steps=-5", "total_steps=-5 must be > 0"),
    case("dyne_td3", "eval_every=0", "eval_every=0 must be > 0"),
    case("dyne_td3", "eval_episodes=0", "eval_episodes=0 must be > 0"),
    case("dyne_td3", "seed=-1", "seed=-1 must be >= 0"),
    case("dyne_td3", "iso=iso iso.decoder_coeff=-1", "iso.decoder_coeff=-1.0 must be >= 0"),
    case("dyne_td3", "iso=iso iso.target=sideways", "iso.target=sideways is not one of"),
    case("dyne_td3", "iso=iso iso.sampling=grid", "iso.sampling=grid is not one of"),
    case("dyne_td3", "agent.update=fast", "agent.update=fast is not one of"),
    case("dyne_td3", "logger=wandb logger.mode=sometimes", "logger.mode=sometimes is not one"),
    case("dyne_td3", "embedding.norm=l1", "embedding.norm=l1 is not one of"),
    case("dyne_td3", "embedding.encoder_epochs=0", "embedding.encoder_epochs=0 must be > 0"),
    case("dyne_td3", "embedding.dataset_size=-1", "embedding.dataset_size=-1 must be > 0"),
    case("dyne_td3", "agent.batch_size=0", "agent.batch_size=0 must be > 0"),
    case("dyne_td3", "device=gpu", "device=gpu is not one of"),
    case("dyne_td3", "device=cuda", "device=cuda but this torch has no CUDA", marks=NO_CUDA),
    # Issue 28: the windows' random behaviour and DynE-TD3's latent box.
    case("dyne_td3", "embedding.behaviour=brownian", "embedding.behaviour=brownian is not one of"),
    case("dyne_td3", "embedding.ou_theta=0", "embedding.ou_theta=0.0 must be > 0"),
    case("dyne_td3", "embedding.ou_theta=1.5", "embedding.ou_theta=1.5 must be <= 1"),
    case("dyne_td3", "embedding.ou_sigma=0", "embedding.ou_sigma=0.0 must be > 0"),
    case("dyne_td3", "embedding.ou_sigma=nan", "embedding.ou_sigma=nan must be a finite number"),
    case("train_embedding", "embedding.behaviour=ou embedding.ou_theta=-1", "ou_theta=-1.0"),
    case("dyne_td3", "agent.latent_box=median", "agent.latent_box=median is not one of"),
    case("dyne_td3", "agent.latent_quantile=0", "agent.latent_quantile=0.0 must be > 0"),
    case("dyne_td3", "agent.latent_quantile=1.5", "agent.latent_quantile=1.5 must be <= 1"),
    case(
        "dyne_td3",
        "agent.latent_box=quantile agent.latent_quantile=0.9995",
        "agent.latent_quantile=0.9995 must be in (0, 1] and a multiple of 0.001",
    ),
    case(
        "dyne_td3",
        "agent=td3 agent.latent_box=quantile",
        "agent.latent_box=quantile bounds DynE-TD3's latent actions, and agent=td3 has none",
    ),
    # Issue 28: a latent larger than the k-step action sequence it encodes (k x A).
    case(
        "dyne_td3",
        "env=halfcheetah embedding.embed_dim=25",
        "embedding.embed_dim=25 must be <= k x A = 4 x 6 = 24 on env=halfcheetah",
    ),
    case(
        "train_embedding",
        "embedding.k=2 embedding.embed_dim=5",
        "embedding.embed_dim=5 must be <= k x A = 2 x 2 = 4 on env=reacher_vertical",
    ),
    # Issue 13: a wrong type or an unknown key, refused by Hydra while it composes.
    case("dyne_td3", "iso=iso iso.decoder_coeff=abc", "iso.decoder_coeff", status=1),
    case("dyne_td3", "env.typo=3", "typo", status=1),
    case("dyne_td3", "obs=pixels embedding.behaviour=ou", "behaviour", status=1),  # states only
]


@pytest.fixture
def hydra_config():
    """Leave Hydra's config singleton (which the checks set) as it was."""
    before = HydraConfig.instance().cfg
    yield
    HydraConfig.instance().cfg = before


def _tripwire(*args, **kwargs):
    raise AssertionError("the checks let this command through: a directory is being made")


@pytest.mark.parametrize(("script", "args", "key", "status", "how"), CASES)
def test_bad_input_is_refused_before_anything_is_made(
    script, args, key, status, how, tmp_path, monkeypatch, capfd, hydra_config
):
    (tmp_path / FILE).write_text("")
    words = args.replace("{tmp}", str(tmp_path)).split()
    # The flags (-m) first, then each default, so that the row's own value wins.
    argv = [word for word in words if word.startswith("-")]
    argv += [f"cache_dir={tmp_path}/cache", f"hydra.run.dir={tmp_path}/run"]
    argv += [f"hydra.sweep.dir={tmp_path}/sweep", *(word for word in words if word not in argv)]
    key = key.replace("{tmp}", str(tmp_path))
    path = ROOT / "sota_scripts" / f"{script}.py"
    monkeypatch.chdir(tmp_path)  # so that a default relative path would be seen here
    if how == "subprocess":
        done = subprocess.run(
            [sys.executable, str(path), *argv], capture_output=True, text=True, timeout=300
        )
        code, stderr = done.returncode, done.stderr
    else:
        _import_once(path)  # its imports: running it then costs its own lines only
        # Hydra's logging setup would close pytest's log handlers: a setting outside the checks.
        argv += ["hydra/hydra_logging=none", "hydra/job_logging=none"]
        monkeypatch.setattr(sys, "argv", [str(path), *argv])
        # Hydra makes the run and sweep directories with Path.mkdir, after the checks.
        monkeypatch.setattr(Path, "mkdir", _tripwire)
        with pytest.raises(SystemExit) as exit_:
            runpy.run_path(str(path), run_name="__main__")  # as `python <script> ...` does
        code, stderr = exit_.value.code, capfd.readouterr().err
    assert code == status, stderr[-3000:]
    assert key in stderr, stderr[-3000:]
    assert sorted(path.name for path in tmp_path.iterdir()) == [FILE]  # nothing made


@functools.cache
def _import_once(path):
    script_module(path.stem)


def test_a_count_written_as_an_integer_valued_float_is_an_int():
    with initialize_config_dir(config_dir=str(ROOT / "conf"), version_base=None):
        cfg = compose(
            config_name="config", overrides=["total_steps=1e6", "embedding.dataset_size=1e5"]
        )
    check_config(cfg)
    assert cfg.total_steps == 1_000_000 and isinstance(cfg.total_steps, int)
    assert cfg.embedding.dataset_size == 100_000 and isinstance(cfg.embedding.dataset_size, int)
