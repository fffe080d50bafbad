"""``hydra/sweeper=optuna_nu``: the Hydra Optuna sweeper tunes the iso kind, its target and nu on
the run's score (its mean evaluation return after learning begins) on the tuning seed, end to end
on a tiny budget, and ``sota_scripts/study.py`` reads the study back."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from run_dirs import script_module
from test_dyne_td3_script import TINY_AGENT, TINY_EMBEDDING

from dyne_torchrl.checkpoint import read_eval_log
from dyne_torchrl.results.study import read_study

ROOT = Path(__file__).resolve().parents[2]


def test_a_tiny_study_runs_maximizes_the_score_and_reads_back(tmp_path, capsys):
    sweep = tmp_path / "sweep"
    done = subprocess.run(
        [
            sys.executable,
            str(ROOT / "sota_scripts" / "dyne_td3.py"),
            "-m",
            "hydra/sweeper=optuna_nu",
            "hydra.sweeper.n_trials=3",
            *TINY_AGENT,
            *TINY_EMBEDDING,
            f"cache_dir={tmp_path / 'cache'}",
            f"hydra.sweep.dir={sweep}",
            "hydra.sweep.subdir=trial${hydra.job.num}",
        ],
        capture_output=True,
        text=True,
        timeout=600,
        env={**os.environ, "OMP_NUM_THREADS": "1"},
    )
    assert done.returncode == 0, done.stderr[-3000:]
    trial_dirs = sorted(sweep.glob("trial*"))
    assert len(trial_dirs) == 3
    scores, params = [], []
    for trial in trial_dirs:
        scores.append(np.mean([value for step, value in read_eval_log(trial) if step > 0]))
        overrides = yaml.safe_load((trial / ".hydra" / "overrides.yaml").read_text())
        params.append(dict(item.split("=", 1) for item in overrides if item.startswith("iso")))
    for chosen in params:
        assert chosen["iso"] in ("iso", "log", "harmonic")
        assert chosen["iso.target"] in ("decoder", "both")
        for key in ("iso.decoder_coeff", "iso.encoder_coeff"):
            assert 1e-5 <= float(chosen[key]) <= 1.0
    result = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert result["best_value"] == pytest.approx(max(scores))  # the score it maximized

    trials = read_study(sweep)  # checks its best against optimization_results.yaml too
    assert [trial.run_dir for trial in trials] == [trial.name for trial in trial_dirs]
    for trial, chosen in zip(trials, params, strict=True):
        assert trial.complete and trial.seed == 100  # the sweeper's tuning seed
        assert (trial.kind, trial.target) == (chosen["iso"], chosen["iso.target"])
        assert trial.nu_d == float(chosen["iso.decoder_coeff"])
        assert trial.nu_e == float(chosen["iso.encoder_coeff"])
    assert max(trial.score for trial in trials) == pytest.approx(result["best_value"], rel=1e-12)
    out = tmp_path / "docs" / "nu_study"
    script_module("study").main([str(sweep), "--out", str(out)])
    assert "Best overall" in capsys.readouterr().out
    assert out.with_suffix(".csv").is_file() and out.with_suffix(".png").is_file()
