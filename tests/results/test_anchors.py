"""Published curves beside ours (``dyne_torchrl.results.anchors``, ``plot.py --anchors``)."""

import re
from pathlib import Path

import numpy as np
import pytest

from dyne_torchrl.results.anchors import (
    PUBLISHED,
    AnchorError,
    anchors_for,
    read_anchors,
    read_seed_curves,
)
from dyne_torchrl.results.report import marked_table
from dyne_torchrl.results.runs import load_runs

ANCHORS = Path(__file__).resolve().parents[2] / "docs" / "anchors"
TD3_PAPER = ANCHORS / "td3_fujimoto2018.csv"


def test_an_anchor_file_reads_as_one_sorted_curve_per_task_and_label(anchor_file):
    anchors = {anchor.env: anchor for anchor in read_anchors(anchor_file)}
    hopper = anchors["hopper"]
    assert hopper.label == "TD3 paper" and hopper.seeds == 10
    assert hopper.steps.tolist() == [0, 5000, 10000]
    assert hopper.mean.tolist() == [10.0, 300.0, 900.5]
    assert hopper.std.tolist() == [2.0, 50.0, 120.25]
    assert hopper.at(7000) == (5000, 300.0, 50.0)  # the last point at or before
    assert hopper.at(-1) is None
    assert hopper.between(0, 5000).steps.tolist() == [0, 5000]
    assert hopper.between(1, 10000).mean.tolist() == [300.0, 900.5]
    assert anchors["halfcheetah"].steps.tolist() == [0]


def test_the_td3_paper_anchors_are_its_published_figures():
    anchors = {anchor.env: anchor for anchor in read_anchors(TD3_PAPER)}
    assert set(anchors) == {"halfcheetah", "hopper"}
    for anchor in anchors.values():  # 201 evaluations, every 5,000 steps to 1e6, 10 seeds
        assert anchor.steps.tolist() == list(range(0, 1_000_001, 5000)) and anchor.seeds == 10
    # The TD3 repository's learning_curves at 200k (index 40): mean and sample std of 10 seeds.
    assert anchors["halfcheetah"].at(200_000)[1:] == pytest.approx((6833.1, 719.5))
    assert anchors["hopper"].at(200_000)[1:] == pytest.approx((2441.1, 786.5))


def test_the_tianshou_anchors_are_its_published_seeds():
    """Tianshou's 10-seed TD3 (current settings) on the v3 tasks: the anchor's mean and sample
    std are those of the per-seed file beside it, and the figures issue 28 quotes."""
    anchors = {a.env: a for a in read_anchors(ANCHORS / "td3_tianshou2021.csv")}
    rows = np.loadtxt(ANCHORS / "td3_tianshou2021_seeds.csv", delimiter=",", skiprows=1,
                      usecols=(2, 3, 4))  # fmt: skip
    envs = np.loadtxt(ANCHORS / "td3_tianshou2021_seeds.csv", delimiter=",", skiprows=1,
                      usecols=0, dtype=str)  # fmt: skip
    for env, anchor in anchors.items():
        assert anchor.seeds == 10 and anchor.steps[-1] == 1_250_000
        mine = rows[envs == env]
        for step, mean, std in zip(anchor.steps, anchor.mean, anchor.std, strict=True):
            seeds = mine[mine[:, 0] == step, 2]
            assert len(seeds) == 10
            assert mean == pytest.approx(seeds.mean(), abs=1e-4)
            assert std == pytest.approx(seeds.std(ddof=1), abs=1e-4)
    hopper = anchors["hopper"]
    assert [round(hopper.at(s)[1]) for s in (100_000, 200_000, 300_000)] == [597, 887, 1583]
    assert round(anchors["halfcheetah"].at(200_000)[1]) == 6721


def test_the_td3_paper_seeds_make_its_published_means():
    """The paper's 10 runs one by one (the learning_curves arrays of sfujim/TD3): their mean and
    sample std are the anchor file's, which rounds them to 0.1."""
    curves = read_seed_curves(ANCHORS / "td3_fujimoto2018_seeds.csv")
    for anchor in read_anchors(TD3_PAPER):
        seeds = [curves[anchor.env, anchor.label, s] for s in range(10)]
        assert all(steps.tolist() == anchor.steps.tolist() for steps, _ in seeds)
        returns = np.array([values for _, values in seeds])
        np.testing.assert_allclose(returns.mean(0), anchor.mean, atol=0.051)
        np.testing.assert_allclose(returns.std(0, ddof=1), anchor.std, atol=0.051)
    # Hopper at 200k, the lowest seed that issue 28 quotes.
    assert round(min(curves["hopper", "TD3 paper (v1)", s][1][40] for s in range(10))) == 903


def test_published_runs_compare_with_ours_unpaired():
    runs = load_runs([ANCHORS / "td3_fujimoto2018_seeds.csv"])
    assert len(runs) == 20 and {r.revision for r in runs} == {PUBLISHED}
    table = marked_table(
        {"kind": "statistics", "source": "td3_tianshou2021_seeds.csv,td3_fujimoto2018_seeds.csv",
         "env": "hopper", "until": 300_000, "baseline": "TD3 paper (v1)", "reps": 200},
        ANCHORS,
    )  # fmt: skip
    row = next(line for line in table.splitlines() if line.startswith("| TD3 Tianshou (v3) |"))
    assert row.split(" | ")[6] == "-"  # two publications' seed numbers pair nothing
    assert "compared by IQM and P(X > Y), never paired" in table
    assert "40 runs" not in table and "20 runs (code revision published)" in table


def test_our_runs_pair_with_ours_and_never_with_published_ones(tmp_path):
    from run_dirs import write_run

    steps = list(range(0, 300_001, 5000))
    for seed in range(3):
        for agent, level in (("td3", 500.0), ("dyne_td3", 900.0)):
            returns = [level + seed] * len(steps)
            write_run(tmp_path, "hopper", agent, seed, returns, steps=steps)
    table = marked_table(
        {"kind": "statistics", "source": f"{tmp_path},{ANCHORS / 'td3_tianshou2021_seeds.csv'}",
         "env": "hopper", "until": 300_000, "since": 30_000, "baseline": "TD3", "reps": 200},
        ANCHORS,
    )  # fmt: skip
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in table.splitlines()}
    assert rows["DynE-TD3"][6] == "400.00 [400.00, 400.00] (n=3)"  # ours, paired by seed
    assert rows["TD3 Tianshou (v3)"][6] == "-"  # published: never paired


def test_a_bad_per_seed_file_is_named(tmp_path):
    path = tmp_path / "seeds.csv"
    path.write_text("env,label,step,seed,return\nhopper,x,0,zero,1.0\n")
    with pytest.raises(AnchorError, match="line 2: not a per-seed row"):
        read_seed_curves(path)
    path.write_text("env,label,step,seed,return\nhopper,x,0,0,1.0\nhopper,x,0,0,2.0\n")
    with pytest.raises(AnchorError, match="repeats a step"):
        read_seed_curves(path)


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("env,label,step,mean\nhopper,x,0,1.0\n", "lacks the column(s) std, seeds"),
        ("env,label,step,mean,std,seeds\n", "no rows"),
        ("env,label,step,mean,std,seeds\nhopper,x,0,1.0,oops,10\n", "line 2"),
        ("env,label,step,mean,std,seeds\nhopper,x,0,1,1,10\nhopper,x,0,2,1,10\n", "repeats"),
        ("env,label,step,mean,std,seeds\nhopper,x,0,1,1,10\nhopper,x,5,2,1,5\n", "seeds"),
    ],
    ids=["missing-columns", "no-rows", "not-a-number", "repeated-step", "changing-seeds"],
)
def test_a_malformed_anchor_file_is_named_with_the_problem(tmp_path, content, message):
    path = tmp_path / "bad.csv"
    path.write_text(content)
    with pytest.raises(AnchorError, match=re.escape(message)) as caught:
        read_anchors(path)
    assert str(path) in str(caught.value)
    with pytest.raises(AnchorError, match="Cannot read"):
        read_anchors(tmp_path / "missing.csv")


def test_anchors_of_no_run_environment_are_a_mistake(anchor_file):
    anchors = read_anchors(anchor_file)
    assert [a.env for a in anchors_for(anchors, {"hopper", "reacher_turn"})] == ["hopper"]
    assert anchors_for([], {"hopper"}) == []
    with pytest.raises(AnchorError, match="are for halfcheetah, hopper"):
        anchors_for(anchors, {"reacher_turn"})
