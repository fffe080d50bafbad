"""Run and study directories as the scripts leave them, built by hand for the tests of
``dyne_torchrl.results`` and of the scripts that read them (a module of tests/, which pytest
puts on sys.path with tests/conftest.py: every test directory can import it, run alone or
together)."""

import importlib.util
from pathlib import Path

from omegaconf import OmegaConf

from dyne_torchrl.checkpoint import write_eval_log

ROOT = Path(__file__).resolve().parents[1]


def write_run(
    sweep,
    env,
    agent,
    seed,
    returns,
    steps=None,
    kind=None,
    target="decoder",
    decoder_seed=None,
    coeffs=None,
    init_random_steps=0,
    total_steps=None,
):
    """A run directory as dyne_td3.py leaves it: eval.csv and .hydra/config.yaml."""
    draw = "" if decoder_seed is None else f"_dseed{decoder_seed}"
    run = sweep / env / agent / f"iso-{kind}-{target}" / f"seed{seed}{draw}"
    (run / ".hydra").mkdir(parents=True)
    config = {
        "env": {"name": env},
        "agent": {"name": agent, "init_random_steps": init_random_steps},
        "iso": {"kind": kind, "target": target, **(coeffs or {})},
        "embedding": {"dataset_size": 100_000, "k": 4, "decoder_seed": decoder_seed},
        "seed": seed,
        **({} if total_steps is None else {"total_steps": total_steps}),
        # Saved unresolved by Hydra, and unresolvable outside a Hydra run: must not be read.
        "cache_dir": "${hydra:runtime.cwd}/.dyne_cache",
    }
    (run / ".hydra" / "config.yaml").write_text(OmegaConf.to_yaml(OmegaConf.create(config)))
    steps = range(0, 1000 * len(returns), 1000) if steps is None else steps
    write_eval_log(run, list(zip(steps, returns, strict=True)))
    return run


def script_module(name: str):
    """``sota_scripts/<name>.py`` as a module (its ``main`` and helpers)."""
    path = ROOT / "sota_scripts" / f"{name}.py"
    spec = importlib.util.spec_from_file_location(f"{name}_script", path)
    module = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(module)
    return module
