"""``hydra/sweeper=optuna_nu``: the Hydra Optuna sweeper tunes the iso kind and nu on the run's
score (its mean evaluation return over the run), end to end on a tiny budget."""

import os
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
import yaml
from test_dyne_td3_script import TINY_AGENT, TINY_EMBEDDING

from dyne_torchrl.checkpoint import read_eval_log

ROOT = Path(__file__).resolve().parents[2]


def test_a_tiny_study_runs_and_maximizes_the_score(tmp_path):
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
    trials = sorted(sweep.glob("trial*"))
    assert len(trials) == 3
    scores, params = [], []
    for trial in trials:
        scores.append(np.mean([value for step, value in read_eval_log(trial) if step > 0]))
        overrides = yaml.safe_load((trial / ".hydra" / "overrides.yaml").read_text())
        params.append(dict(item.split("=", 1) for item in overrides if item.startswith("iso")))
    for chosen in params:
        assert chosen["iso"] in ("iso", "log", "harmonic") and chosen["iso.target"] == "both"
        for key in ("iso.decoder_coeff", "iso.encoder_coeff"):
            assert 1e-5 <= float(chosen[key]) <= 1.0
    result = yaml.safe_load((sweep / "optimization_results.yaml").read_text())
    assert result["best_value"] == pytest.approx(max(scores))  # the score it maximized
