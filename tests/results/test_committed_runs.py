"""The committed curves files agree wherever they hold the same run: a run rerun from step 0 on
another machine (TD3 to 150k, 2026-12-17) is the sweep's run, bit for bit, over their common
steps, and the baselines copied beside new runs are the sweep's rows."""

from pathlib import Path

import numpy as np

from dyne_torchrl.results.runs import read_curves, run_key

CURVES = Path(__file__).resolve().parents[2] / "docs" / "curves"


def by_key(name):
    return {run_key(run): run for run in read_curves(CURVES / name)}


def test_td3_to_150k_reproduces_the_sweeps_td3_runs_over_their_first_50k_steps():
    sweep, longer = by_key("vertical_null_50k.csv"), by_key("vertical_interaction.csv")
    td3 = [key for key in longer if key[1] == "TD3"]
    assert td3, "vertical_interaction.csv holds no TD3 run"
    for key in td3:
        mine, theirs = longer[key], sweep[key]
        assert mine.steps[-1] > theirs.steps[-1]  # it ran on, past the sweep's 50k
        common = mine.steps <= theirs.steps[-1]
        np.testing.assert_array_equal(mine.steps[common], theirs.steps)
        np.testing.assert_array_equal(mine.returns[common], theirs.returns)  # bit for bit


def test_the_baselines_beside_new_runs_are_the_sweeps_rows():
    sweep = by_key("vertical_null_50k.csv")
    for name, variants in (
        ("vertical_interaction.csv", {"DynE-TD3", "DynE-TD3 (null)"}),
        ("vertical_sac_25k.csv", {"TD3", "DynE-TD3"}),
    ):
        copied = [run for key, run in by_key(name).items() if key[1] in variants]
        # All of the sweep's runs of those variants (10 seeds; the null, 3 draws of each).
        assert len(copied) == sum(key[1] in variants for key in sweep), name
        for run in copied:
            np.testing.assert_array_equal(run.returns, sweep[run_key(run)].returns)
            assert run.revision == sweep[run_key(run)].revision == "aa6f8c3"
