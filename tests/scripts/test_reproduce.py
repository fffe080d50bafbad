"""``sota_scripts/reproduce.py`` (its commands, then the plot), the joblib and submitit launchers on
tiny runs, and one embedding shared by concurrent runs that need it."""

import functools
import os
import subprocess
import sys
from pathlib import Path

import pytest
import torch
from run_dirs import script_module, write_run
from test_dyne_td3_script import TINY_AGENT, TINY_EMBEDDING

from dyne_torchrl.checkpoint import read_eval_log
from dyne_torchrl.results.runs import find_runs

ROOT = Path(__file__).resolve().parents[2]
SCRIPT = ROOT / "sota_scripts" / "dyne_td3.py"
# Parallel jobs on a shared 2-core machine: one thread each.
ENV = {**os.environ, "OMP_NUM_THREADS": "1"}


def _multirun(command):
    done = subprocess.run(command, capture_output=True, text=True, env=ENV, timeout=300)
    assert done.returncode == 0, done.stderr[-4000:]


def _run(env, variant, total_steps, sweep, tail=""):
    return (
        f"python sota_scripts/dyne_td3.py -m env={env} {variant} seed=0,1,2 "
        f"total_steps={total_steps} eval_every=1000 hydra.sweep.dir={sweep}{tail}"
    )


def _plot(out, steps, figure):
    return f"python sota_scripts/plot.py {out} --steps {steps} --name figure{figure}"


TD3 = ("td3", "agent=td3")
FIG4 = [TD3, ("dyne_td3", "agent=dyne_td3 iso=none,iso,log,harmonic")]
FIG5 = [
    TD3,
    ("dyne_td3", "agent=dyne_td3 iso=none,iso"),
    ("dyne_td3-iso_enc", "agent=dyne_td3 iso=iso iso.target=both"),
]
QUICK = [("reacher_vertical", 25000)]
PAPER = [("reacher_vertical", 50000), ("reacher_turn", 1000000)]
QUICK_STEPS = "1000,9000,24000"
PAPER_STEPS = "1000,9000,24000,49000,499000,999000"
OMP = "OMP_NUM_THREADS=1 "


def _expected(out, figure, budget, prefix="", tail="", resume=False):
    lines = [
        prefix + _run(env, variant, steps, f"{out}/{env}-{name}", tail)
        for env, steps in budget
        for name, variant in figure
    ]
    if resume:
        lines = [line.replace(" hydra.sweep.dir", " resume=true hydra.sweep.dir") for line in lines]
    return lines


@pytest.mark.parametrize(
    ("argv", "expected"),
    [
        (
            ["--figure", "4", "--budget", "quick"],
            lambda out: [*_expected(out, FIG4, QUICK), _plot(out, QUICK_STEPS, 4)],
        ),
        (
            ["--figure", "5", "--budget", "quick", "--launcher", "joblib", "--n-jobs", "3"],
            lambda out: [
                *_expected(out, FIG5, QUICK, OMP, " hydra/launcher=joblib hydra.launcher.n_jobs=3"),
                _plot(out, QUICK_STEPS, 5),
            ],
        ),
        (
            ["--figure", "4", "--budget", "paper", "--launcher", "submitit_local"],
            lambda out: [
                *_expected(
                    out,
                    FIG4,
                    PAPER,
                    OMP,
                    " hydra/launcher=submitit_local hydra.launcher.timeout_min=4320",
                ),
                _plot(out, PAPER_STEPS, 4),
            ],
        ),
        (
            [
                *("--figure", "5", "--budget", "paper", "--launcher", "submitit_slurm"),
                *("--resume", "--", "hydra.launcher.partition=cpu"),
            ],
            lambda out: [
                *_expected(
                    out,
                    FIG5,
                    PAPER,
                    tail=" hydra/launcher=submitit_slurm hydra.launcher.timeout_min=4320"
                    " hydra.launcher.partition=cpu",
                    resume=True,
                ),
                _plot(out, PAPER_STEPS, 5),
            ],
        ),
    ],
    ids=["fig4-quick-basic", "fig5-quick-joblib", "fig4-paper-submitit_local", "fig5-paper-slurm"],
)
def test_dry_run_prints_the_commands(argv, expected, tmp_path, capsys):
    script_module("reproduce").main(["--dry-run", "--out", str(tmp_path), *argv])
    assert capsys.readouterr().out.splitlines() == expected(tmp_path)
    assert not any(tmp_path.iterdir())  # nothing ran


def test_dry_run_defaults_to_the_multirun_folder(capsys):
    script_module("reproduce").main(["--figure", "4", "--dry-run"])
    first = capsys.readouterr().out.splitlines()[0]
    assert f"hydra.sweep.dir={ROOT}/multirun/figure4-quick/reacher_vertical-td3" in first


class FakeMultirun:
    """Stands in for ``subprocess.Popen`` of a multirun: writes the runs its sweep asks for."""

    def __init__(self, calls, fail, args, cwd, env):
        calls.append((args, cwd, env))
        self.args, self.returncode, self.fail = args, None, fail
        overrides = dict(arg.split("=", 1) for arg in args[3:])
        draws = overrides.get("embedding.decoder_seed")
        for iso in overrides.get("iso", "none").split(","):
            for draw in [None] if draws is None else map(int, draws.split(",")):
                for seed in overrides["seed"].split(","):
                    write_run(
                        Path(overrides["hydra.sweep.dir"]),
                        overrides["env"],
                        overrides["agent"],
                        int(seed),
                        [-50.0, -20.0 - int(seed) - (draw or 0)],
                        kind=None if iso == "none" else iso,
                        target=overrides.get("iso.target", "decoder"),
                        decoder_seed=draw,
                    )

    def wait(self):
        self.returncode = int(self.fail)
        return self.returncode


def test_runs_the_multiruns_then_plots(tmp_path, capsys, monkeypatch):
    # The fake is handed to main() only: nothing shared (subprocess itself, which matplotlib's
    # first import uses to build its font cache) is patched.
    monkeypatch.delenv("OMP_NUM_THREADS", raising=False)  # the script must set it itself
    module, calls = script_module("reproduce"), []
    module.main(
        ["--figure", "5", "--seeds", "2", "--launcher", "joblib", "--out", str(tmp_path)],
        start=functools.partial(FakeMultirun, calls, False),
    )
    assert [args[3:5] for args, _, _ in calls] == [
        ["env=reacher_vertical", "agent=td3"],
        ["env=reacher_vertical", "agent=dyne_td3"],
        ["env=reacher_vertical", "agent=dyne_td3"],
    ]
    for args, cwd, env in calls:
        assert args[:3] == [sys.executable, "sota_scripts/dyne_td3.py", "-m"]
        assert cwd == ROOT and env["OMP_NUM_THREADS"] == "1"
    table = (tmp_path / "figure5.md").read_text()
    for variant in ("TD3", "DynE-TD3", "iso-TD3", "iso-enc-TD3"):
        assert f"| {variant} | -20.5 [-21.0, -20.0] (n=2) |" in table  # seeds' -20, -21 at 1000
    assert (tmp_path / "figure5.png").stat().st_size > 0
    assert table in capsys.readouterr().out


def test_null_draws_add_their_multirun_and_their_table(tmp_path, capsys):
    script_module("reproduce").main(
        ["--figure", "4", "--null-draws", "3", "--dry-run", "--out", str(tmp_path)]
    )
    lines = capsys.readouterr().out.splitlines()
    assert lines[:2] == _expected(tmp_path, FIG4, QUICK)
    assert lines[2] == (
        "python sota_scripts/dyne_td3.py -m env=reacher_vertical agent=dyne_td3 iso=none "
        "embedding.decoder_seed=1,2,3 "
        "'hydra.sweep.subdir=seed${seed}_dseed${embedding.decoder_seed}' "
        "seed=0,1,2 total_steps=25000 eval_every=1000 "
        f"hydra.sweep.dir={tmp_path}/reacher_vertical-dyne_td3-null"
    )
    calls = []
    script_module("reproduce").main(
        ["--figure", "4", "--seeds", "2", "--null-draws", "2", "--out", str(tmp_path / "run")],
        start=functools.partial(FakeMultirun, calls, False),
    )
    assert len(calls) == 3
    table = (tmp_path / "run" / "figure4.md").read_text()
    assert "## Against the decoder-noise null" in table
    assert "Null: 3 draws per seed." in table  # DynE-TD3's own run and 2 redraws
    assert "| DynE-TD3 (null) | -22.0 [" in table  # seeds' means of -21, -22 and -22, -23


def test_a_failed_multirun_stops_before_the_next(tmp_path):
    module, calls = script_module("reproduce"), []
    with pytest.raises(SystemExit, match="agent=td3"):
        module.main(
            ["--figure", "4", "--out", str(tmp_path)],
            start=functools.partial(FakeMultirun, calls, True),
        )
    assert len(calls) == 1
    assert not (tmp_path / "figure4.png").exists()


def test_joblib_multirun_shares_one_embedding(tmp_path):
    """Two DynE-TD3 runs with the same seed in parallel: one embedding, trained once."""
    cache = tmp_path / "cache"
    sweep = tmp_path / "sweep"
    command = [
        sys.executable,
        str(SCRIPT),
        "-m",
        "agent=dyne_td3",
        *TINY_AGENT,
        *TINY_EMBEDDING,
        "eval_episodes=1,2",  # after TINY_AGENT's eval_episodes, so the sweep wins
        f"cache_dir={cache}",
        "hydra/launcher=joblib",
        "hydra.launcher.n_jobs=2",
        f"hydra.sweep.dir={sweep}",
        # The default subdirectory does not name eval_episodes: both runs would get the same one.
        "hydra.sweep.subdir=job${hydra.job.num}",
    ]
    _multirun(command)
    for job in ("job0", "job1"):
        assert [step for step, _ in read_eval_log(sweep / job)] == [0, 100, 200]
    logs = "".join((sweep / job / "dyne_td3.log").read_text() for job in ("job0", "job1"))
    for kind in ("encoder", "decoder"):
        assert logs.count(f"Building {kind}") == 1 and logs.count(f"Reusing {kind}") == 1
    built = sorted(p.name.split("-")[0] for p in cache.iterdir() if p.is_dir())
    assert built == ["decoder", "encoder", "windows"]


def test_submitit_local_multirun(tmp_path):
    sweep = tmp_path / "sweep"
    command = [
        sys.executable,
        str(SCRIPT),
        "-m",
        "agent=td3",
        "seed=0",
        *TINY_AGENT,
        "total_steps=100",
        f"cache_dir={tmp_path / 'cache'}",
        "hydra/launcher=submitit_local",
        "hydra.launcher.timeout_min=10",
        f"hydra.sweep.dir={sweep}",
    ]
    _multirun(command)
    (run,) = find_runs([sweep])
    assert (run.variant, run.seed, run.steps.tolist()) == ("TD3", 0, [0, 100])
    assert any((sweep / ".submitit").rglob("*_log.out"))  # it ran as a submitit job


# Loads (or trains) the embedding of a config as dyne_td3.py does, and saves its decoder. Both
# children wait for each other first (a file each in a shared folder), so that they ask for the
# embedding within milliseconds, well inside the tiny build's ~0.5 s: the second must wait on the
# lock and reuse the first one's build.
CHILD = """
import logging, sys, time
from pathlib import Path
import torch
from hydra import compose, initialize_config_dir
from dyne_torchrl.embedding import StateEmbeddingSettings, train_or_load_embedding

logging.basicConfig(level=logging.INFO, force=True)  # an import already added a handler
with initialize_config_dir(config_dir=sys.argv[1], version_base=None):
    cfg = compose(config_name="config", overrides=sys.argv[4:])
out = Path(sys.argv[3])
out.with_suffix(".ready").touch()
while len(list(out.parent.glob("*.ready"))) < 2:
    time.sleep(0.005)
embedding = train_or_load_embedding(StateEmbeddingSettings.from_hydra(cfg), sys.argv[2])
torch.save(embedding.decoder.state_dict(), out)
"""


def test_concurrent_runs_train_a_shared_embedding_once(tmp_path):
    cache = tmp_path / "cache"
    config = str(ROOT / "conf")
    overrides = ["iso=log", *TINY_EMBEDDING]
    children = [
        subprocess.Popen(
            [
                sys.executable,
                "-c",
                CHILD,
                config,
                str(cache),
                str(tmp_path / f"{i}.pt"),
                *overrides,
            ],
            stderr=subprocess.PIPE,
            text=True,
            env=ENV,
        )
        for i in range(2)
    ]
    logs = "".join(child.communicate(timeout=300)[1] for child in children)
    assert [child.returncode for child in children] == [0, 0], logs
    # The first child builds the data, the encoder, the iso decoder and the nu_d = 0 decoder its
    # geometry is measured against (reusing the encoder); the second reuses the iso decoder.
    for kind, builds in (("windows", 1), ("encoder", 1), ("decoder", 2)):
        assert logs.count(f"Building {kind}") == builds, logs
    assert logs.count("Reusing encoder") == 2 and logs.count("Reusing decoder") == 1
    assert sorted(p.name.split("-")[0] for p in cache.iterdir() if p.is_dir()) == [
        "decoder",
        "decoder",
        "encoder",
        "windows",
    ]  # and no temporary build directory left behind
    first, second = (torch.load(tmp_path / f"{i}.pt", weights_only=True) for i in range(2))
    assert first.keys() == second.keys()
    assert all(torch.equal(first[name], second[name]) for name in first)
