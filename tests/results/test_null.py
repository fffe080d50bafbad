"""Effects against the decoder-noise null on hand-computed cases
(``dyne_torchrl.results.decoder_null``)."""

from pathlib import Path

import numpy as np
import pytest
from run_dirs import write_run

from dyne_torchrl.results.anchors import PUBLISHED
from dyne_torchrl.results.decoder_null import (
    compare_with_null,
    decoder_noise_sd,
    draw_lists,
    effect,
    effect_interval,
    has_redraws,
    leave_one_out,
    null_ranks,
    null_scores,
    null_spread,
    null_table,
    rank_test,
    spread_sentence,
)
from dyne_torchrl.results.runs import Run, find_runs

REPS = 2000


def test_the_effect_is_the_mean_over_seeds_of_score_minus_null_mean():
    values = {0: 3.0, 1: 1.0, 7: 100.0}  # seed 7 has no null draw: left out
    null = {0: [1.0, 2.0, 3.0], 1: [0.0, 2.0]}
    assert effect(values, null) == pytest.approx(((3 - 2) + (1 - 1)) / 2)
    found = compare_with_null(values, null, reps=100)
    assert found.differences == {0: pytest.approx(1.0), 1: pytest.approx(0.0)}  # per seed
    assert found.effect == pytest.approx(0.5)


def test_the_interval_carries_the_null_spread_within_a_seed():
    # One seed, null draws 0 and 2: resampled null means 0, 1, 2 with probability 1/4, 1/2,
    # 1/4, so effects of the run scoring 1 are 1, 0, -1; the 95% interval is [-1, 1].
    assert effect_interval({0: 1.0}, {0: [0.0, 2.0]}, reps=REPS) == (-1.0, 1.0)
    # No null spread: a bootstrap over the seeds' effects 1 and 3 (means 1, 2, 3).
    assert effect_interval({0: 1.0, 1: 3.0}, {0: [0.0, 0.0], 1: [0.0]}, reps=REPS) == (1.0, 3.0)
    # Both spreads: wider than either alone.
    both = effect_interval({0: 1.0, 1: 3.0}, {0: [-1.0, 1.0], 1: [-1.0, 1.0]}, reps=REPS)
    assert both[0] < 1.0 and both[1] > 3.0
    assert effect_interval({0: 1.0}, {0: [0.0, 2.0]}, seed=3) == effect_interval(
        {0: 1.0}, {0: [0.0, 2.0]}, seed=3
    )


def test_ranks_count_the_null_draws_below_and_half_the_ties():
    values = {0: 3.0, 1: 1.0, 2: -5.0}
    null = {0: [1.0, 2.0, 3.0], 1: [0.0, 2.0], 2: [0.0, 1.0]}
    assert null_ranks(values, null) == {0: 3.5, 1: 2.0, 2: 1.0}


def test_the_rank_test_is_exact():
    # Two seeds, one null draw each: each rank is 1 or 2 with probability 1/2.
    sizes = {0: 1, 1: 1}
    assert rank_test({0: 2, 1: 2}, sizes) == pytest.approx((0.25, 1.0))
    assert rank_test({0: 1, 1: 1}, sizes) == pytest.approx((1.0, 0.25))
    assert rank_test({0: 2, 1: 1}, sizes) == pytest.approx((0.75, 0.75))
    # Above all three null draws on both seeds: (1/4)^2; on 10 seeds, 4^-10.
    assert rank_test({0: 4, 1: 4}, {0: 3, 1: 3})[0] == pytest.approx(1 / 16)
    assert rank_test(dict.fromkeys(range(10), 4), dict.fromkeys(range(10), 3))[0] == (
        pytest.approx(4.0**-10)
    )
    # A tie on one seed (rank 1.5): P(R >= 3.5) = P(R = 4) for ranks 1-2 on each seed.
    assert rank_test({0: 2, 1: 1.5}, sizes) == pytest.approx((0.25, 0.75))
    # Seeds of different null sizes: ranks 1-2 and 1-3; P(R >= 5) = 1/2 * 1/3.
    assert rank_test({0: 2, 1: 3}, {0: 1, 1: 2})[0] == pytest.approx(1 / 6)


def test_compare_with_null_puts_the_parts_together():
    found = compare_with_null({0: 3.0, 1: 5.0}, {0: [1.0, 2.0], 1: [4.0, 6.0]}, reps=REPS)
    assert found.effect == pytest.approx(((3 - 1.5) + (5 - 5)) / 2)
    assert found.ranks == {0: 3.0, 1: 2.0} and found.sizes == {0: 2, 1: 2}
    # Sum of ranks 5 of two uniform ranks on 1-3: P(R >= 5) = 3/9, P(R <= 5) = 8/9.
    assert (found.p_above, found.p_below) == pytest.approx((3 / 9, 8 / 9))
    assert found.low <= found.effect <= found.high
    assert compare_with_null({3: 1.0}, {0: [1.0]}) is None


def test_the_null_spread_is_each_draw_minus_the_others():
    null = {0: {None: 0.0, 1: 3.0, 2: 6.0}, 1: {None: 1.0, 1: 3.0}, 2: {1: 9.0}}
    # Seed 0: 0 - 4.5, 3 - 3, 6 - 1.5; seed 1: 1 - 3, 3 - 1; seed 2 has no other draw.
    np.testing.assert_allclose(null_spread(null), [-4.5, 0.0, 4.5, -2.0, 2.0])
    values, others = leave_one_out(null, 1)
    assert values == {0: 3.0, 1: 3.0} and others == {0: [0.0, 6.0], 1: [1.0]}
    sd = np.std([-4.5, 0.0, 4.5, -2.0, 2.0], ddof=1)
    sentence = spread_sentence(null)
    assert f"SD {sd:.2f} (largest 4.50; 5 draws on 2 seeds)" in sentence
    assert f"n = 2 such differences, one per seed, has SD about {sd / np.sqrt(2):.2f}" in sentence
    assert "needs a seed with 2 or more" in spread_sentence({0: {1: 1.0}})


def test_decoder_noise_is_the_pooled_within_seed_sd():
    # Seed 0: draws 0, 2 (squares 1 + 1); seed 1: 1, 1 (0); seed 2 one draw: 2 degrees of freedom.
    null = {0: {None: 0.0, 1: 2.0}, 1: {None: 1.0, 1: 1.0}, 2: {None: 5.0}}
    assert decoder_noise_sd(null) == pytest.approx(1.0)
    assert decoder_noise_sd({0: {None: 0.0, 1: 2.0}}) is None  # one degree of freedom
    assert "pooled within-seed SD" in spread_sentence(null)
    assert has_redraws(null) and not has_redraws({0: {None: 1.0}, 1: {None: 2.0}})
    assert draw_lists(null) == {0: [0.0, 2.0], 1: [1.0, 1.0], 2: [5.0]}


@pytest.fixture
def null_sweep(tmp_path):
    """Two seeds: DynE-TD3, three null draws, iso-TD3 above every draw, TD3 below."""
    scores = {
        0: {None: -12.0, 1: -11.0, 2: -13.0, 3: -10.0},
        1: {None: -14.0, 1: -12.0, 2: -12.5, 3: -13.5},
    }
    for seed, draws in scores.items():
        for draw, score in draws.items():
            write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-60.0, score], None,
                      decoder_seed=draw)  # fmt: skip
        write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-60.0, -9.0 - seed], None, "iso")
        write_run(tmp_path, "reacher_vertical", "td3", seed, [-90.0, -20.0])
    return tmp_path, scores


def test_null_scores_count_the_baseline_as_one_more_draw(null_sweep):
    root, scores = null_sweep
    runs = find_runs([root])
    assert null_scores(runs, "reacher_vertical") == scores
    without = null_scores(runs, "reacher_vertical", include_baseline=False)
    assert without == {
        s: {d: v for d, v in ds.items() if d is not None} for s, ds in scores.items()
    }
    assert null_scores(runs, "reacher_turn") == {}


def test_the_null_table(null_sweep):
    root, _ = null_sweep
    runs = find_runs([root])
    table = null_table(runs, reps=REPS)
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in table.splitlines()}
    # iso-TD3 scores -9 and -10 against null means -11.5 and -13: effect (2.5 + 3) / 2.
    iso = rows["iso-TD3"]
    assert iso[1:3] == ["2", "-9.50"] and iso[3].startswith("2.75 [")
    assert iso[4] == "0:5 1:5 (of 5)"  # above all four null draws on both seeds
    assert iso[5].rstrip(" |") == f"{1 / 25:.3g} / 1"
    assert rows["TD3"][4] == "0:1 1:1 (of 5)"
    # The null's own draws, each against the other three of its seed.
    own = rows["DynE-TD3, its own decoder (a null draw, against the others)"]
    assert own[3].startswith(f"{((-12 + 34 / 3) + (-14 + 38 / 3)) / 2:.2f} [")
    assert own[4] == "0:2 1:1 (of 4)"
    assert "null draw, decoder seed 3 (against the others)" in rows
    assert "Null: 4 draws per seed. Decoder noise alone:" in table
    assert "DynE-TD3's own run (one more draw)" in table
    assert "Where a row has n = 2 runs, each interval is about [min, max]" in table
    assert "DynE-TD3 (null)" not in rows  # the null is not a variant against itself
    # Without the baseline in the null, DynE-TD3 is a variant: its rank among three draws.
    apart = null_table(runs, include_baseline=False, reps=200)
    rows = {line.split(" | ")[0].strip("| "): line.split(" | ") for line in apart.splitlines()}
    assert rows["DynE-TD3"][4] == "0:2 1:1 (of 4)" and "own run" not in apart
    assert null_table([r for r in runs if r.variant != "DynE-TD3 (null)"], reps=200) == ""


def test_published_runs_are_not_compared_with_a_null_by_seed(null_sweep):
    root, _ = null_sweep
    published = Run(Path("p.csv"), "reacher_vertical", "TD3 paper (v1)", 0, np.array([0, 1000]),
                    np.array([-50.0, 5.0]), revision=PUBLISHED)  # fmt: skip
    table = null_table([*find_runs([root]), published], reps=100)
    assert "TD3 paper (v1)" not in table and "| iso-TD3 |" in table


def test_the_effects_plot_rows_are_each_seed_against_its_null(null_sweep, tmp_path):
    from dyne_torchrl.results.null_plot import effect_rows, plot_null_effects

    root, _ = null_sweep
    runs = find_runs([root])
    rows = {name: rest for name, *rest in effect_rows(runs, "reacher_vertical", reps=100)}
    # iso-TD3 scores -9 and -10 against null means -11.5 and -13 (four draws each).
    per_seed, effect, low, high = rows["iso-TD3"]
    assert per_seed == pytest.approx([2.5, 3.0]) and effect == pytest.approx(2.75)
    assert low <= effect <= high
    # The baseline's own decoder against the other three draws of its seed.
    own = rows["DynE-TD3, own decoder"][0]
    assert own == pytest.approx([-12 + 34 / 3, -14 + 38 / 3])
    assert "DynE-TD3 (null)" not in rows and "null, decoder seed 3" in rows
    png = plot_null_effects(runs, tmp_path / "null.png", reps=100)
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    no_null = [r for r in runs if r.variant != "DynE-TD3 (null)"]
    assert plot_null_effects(no_null, tmp_path / "none.png", reps=100) is None
    assert not (tmp_path / "none.png").exists()
