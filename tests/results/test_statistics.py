"""Run scores and rliable's aggregates of them (``dyne_torchrl.results.scores``,
``dyne_torchrl.results.aggregates``) against hand-computed cases, and the variant names that keep
runs at other weights apart."""

import numpy as np
import pytest
from run_dirs import write_run

from dyne_torchrl.evaluation import learning_score
from dyne_torchrl.results.aggregates import (
    interval_estimates,
    paired_difference,
    probability_of_improvement,
    statistics_table,
)
from dyne_torchrl.results.runs import find_runs, truncated
from dyne_torchrl.results.scores import (
    final_return,
    run_score,
    scores_by_variant,
    step0_return,
)
from dyne_torchrl.results.variants import ResultsError

REPS = 300


def test_run_score_is_the_mean_return_after_learning_begins(tmp_path):
    write_run(tmp_path / "a", "reacher_vertical", "td3", 0, [-40.0, -20.0, -10.0, -6.0])
    (run,) = find_runs([tmp_path / "a"])
    assert run_score(run) == pytest.approx(-12.0)  # steps 1000-3000: step 0 is not scored
    assert run_score(run, include_untrained=True) == pytest.approx(-19.0)  # the old score
    assert run_score(run, until=1000) == pytest.approx(-20.0)
    assert run_score(run, until=1000, include_untrained=True) == pytest.approx(-30.0)
    assert step0_return(run) == -40.0 and final_return(run) == -6.0
    # Uniform actions and no update to step 1000: the actor evaluated there is untrained too.
    write_run(tmp_path / "b", "hopper", "td3", 0, [1.0, 2.0, 5.0, 7.0], init_random_steps=1000)
    (late,) = find_runs([tmp_path / "b"])
    assert run_score(late) == pytest.approx(6.0)
    assert np.isnan(step0_return(truncated(late, since=1000)))
    with pytest.raises(ResultsError, match="no evaluation after learning begins"):
        run_score(truncated(late, until=1000))
    assert learning_score(np.array([0, 5, 10]), np.array([1.0, 2.0, 4.0]), 5) == 4.0
    assert np.isnan(learning_score(np.array([0]), np.array([1.0])))


def test_a_seed_with_several_draws_scores_their_mean(tmp_path):
    for draw, last in ((1, -10.0), (2, -20.0), (3, -60.0)):
        write_run(tmp_path, "reacher_vertical", "dyne_td3", 0, [-50.0, last], decoder_seed=draw)
    write_run(tmp_path, "reacher_vertical", "dyne_td3", 1, [-50.0, -4.0], decoder_seed=1)
    scores = scores_by_variant(find_runs([tmp_path]), "reacher_vertical")
    assert scores == {"DynE-TD3 (null)": {0: pytest.approx(-30.0), 1: -4.0}}


def test_iqm_and_mean_with_their_intervals():
    scores = {"A": {0: 1.0, 1: 2.0, 2: 3.0, 3: 4.0}, "B": {0: 5.0, 1: 5.0, 2: 5.0, 3: 5.0}}
    estimates = interval_estimates(scores, reps=REPS)
    # The IQM of 4 runs drops the lowest and the highest: mean(2, 3).
    assert estimates["A"]["IQM"][0] == pytest.approx(2.5)
    assert estimates["A"]["mean"][0] == pytest.approx(2.5)
    low, high = estimates["A"]["mean"][1:]
    assert 1.0 <= low < 2.5 < high <= 4.0
    assert estimates["B"]["IQM"] == pytest.approx((5.0, 5.0, 5.0))  # no spread, no interval


def test_rliable_intervals_are_the_same_each_time_and_leave_numpy_alone():
    scores = {"A": {0: 1.0, 1: 2.0, 2: 7.0}, "B": {0: 3.0, 1: 5.0, 2: 4.0}}
    np.random.seed(5)  # noqa: NPY002
    before = np.random.get_state()[1].copy()  # noqa: NPY002
    first = (
        interval_estimates(scores, reps=REPS),
        probability_of_improvement(scores, "B", reps=REPS),
    )
    assert (np.random.get_state()[1] == before).all()  # noqa: NPY002
    again = (
        interval_estimates(scores, reps=REPS),
        probability_of_improvement(scores, "B", reps=REPS),
    )
    assert first == again
    # Another seed, another stream (at 3 seeds the interval is [min, max] for any: use 8).
    wide = {"A": {s: float(s * s) for s in range(8)}}
    assert interval_estimates(wide, seed=1, reps=REPS) != interval_estimates(wide, reps=REPS)


def test_a_variants_intervals_do_not_depend_on_the_other_variants_of_the_table():
    # A number cited in docs from a table stays right when a variant joins the table.
    scores = {"base": {0: 0.0, 1: 1.0, 2: 5.0}, "A": {0: 1.0, 1: 2.0, 2: 7.0}}
    joined = {"base": scores["base"], "new": {0: 9.0, 1: 3.0, 2: 4.0}, "A": scores["A"]}
    for stats in (
        lambda s: interval_estimates(s, reps=REPS)["A"],
        lambda s: probability_of_improvement(s, "base", reps=REPS)["A"],
        lambda s: paired_difference(s, "base", reps=REPS)["A"],
    ):
        assert stats(joined) == stats(scores)


def test_probability_of_improvement_closed_forms():
    scores = {
        "base": {0: 0.0, 1: 1.0, 2: 2.0},
        "better": {0: 10.0, 1: 11.0, 2: 12.0},  # beats every base run
        "same": {0: 0.0, 1: 1.0, 2: 2.0},  # ties count one half: 3 ties + 3 wins of 9 pairs
    }
    out = probability_of_improvement(scores, "base", reps=REPS)
    assert out["better"] == pytest.approx((1.0, 1.0, 1.0))
    assert out["same"][0] == pytest.approx(0.5)
    assert out["same"][1] < 0.5 < out["same"][2]
    assert "base" not in out


def test_paired_difference_uses_the_shared_seeds():
    scores = {"base": {0: 1.0, 1: 2.0, 2: 3.0}, "x": {0: 2.0, 1: 2.0, 2: 6.0, 7: 100.0}}
    mean, low, high, n = paired_difference(scores, "base", reps=REPS)["x"]
    assert n == 3 and mean == pytest.approx((1 + 0 + 3) / 3)
    assert 0.0 <= low <= mean <= high <= 3.0  # a bootstrap over the per-seed differences


def test_statistics_table_names_the_baseline_and_the_runs(tmp_path):
    for seed in range(3):
        write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-30.0, -10.0 - seed])
        write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-30.0, -5.0], kind="iso")
    runs = find_runs([tmp_path])
    table = statistics_table(runs, "DynE-TD3", reps=REPS)
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines() if "|" in line}
    assert "P(X > DynE-TD3)" in table
    assert rows["iso-TD3"].split(" | ")[5] == "1.00 [1.00, 1.00]"  # every iso run is better
    assert rows["DynE-TD3"].split(" | ")[5] == "-"
    # Scored from step 1000 on: -10 - seed, whose IQM over 3 seeds is their mean, -11.
    assert rows["DynE-TD3"].split(" | ")[2].startswith("-11.00 [")
    assert rows["iso-TD3"].split(" | ")[2] == "-5.00 [-5.00, -5.00]"
    # The untrained actor's return is reported apart: -30 at step 0 on every seed.
    assert rows["iso-TD3"].endswith("| -30.0 [-30.0, -30.0] |")
    assert "step 0 is reported apart" in table
    assert set(scores_by_variant(runs, "reacher_vertical")) == {"DynE-TD3", "iso-TD3"}
    # 3 complete runs per variant: the caption says the intervals are about [min, max] and
    # calls none of them a confidence interval.
    assert "Where a row has n = 3 runs, each interval is about [min, max]" in table
    assert " CI" not in table
    old = statistics_table(runs, "DynE-TD3", reps=REPS, include_untrained=True)
    rows = {line.split(" | ")[0].strip("| "): line for line in old.splitlines() if "|" in line}
    assert rows["iso-TD3"].split(" | ")[2] == "-17.50 [-17.50, -17.50]"  # (-30 - 5) / 2
    assert "the untrained actor's at step 0 included" in old


def test_unfinished_runs_are_left_out_and_named(tmp_path):
    for seed in range(2):
        write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-30.0, -10.0, -8.0])
    write_run(tmp_path, "reacher_vertical", "dyne_td3", 0, [-30.0, -20.0], kind="iso")
    runs = find_runs([tmp_path])
    assert set(scores_by_variant(runs, "reacher_vertical")) == {"DynE-TD3"}
    table = statistics_table(runs, reps=REPS)
    assert "Left out, shorter than the others: iso-TD3 seed 0 (to 1000)." in table
