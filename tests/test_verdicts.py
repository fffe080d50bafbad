"""The verdicts on the seed's claims (``dyne_torchrl.verdicts``): the rule on hand-made cases,
and the table from runs."""

import pytest
from test_results import write_run

from dyne_torchrl.decoder_null import NullComparison
from dyne_torchrl.runs import find_runs
from dyne_torchrl.variants import ResultsError
from dyne_torchrl.verdicts import (
    CANNOT_TELL,
    NOT_SUPPORTED,
    SUPPORTED,
    Claim,
    combined,
    margin_of,
    null_part,
    parse_claims,
    verdict_table,
    versus_part,
)


def comparison(effect, low, high, p_above=0.01):
    return NullComparison(effect, low, high, {0: 1.0}, {0: 3}, p_above, 1 - p_above)


def test_the_null_part_follows_the_rule():
    margin = 0.5
    assert null_part(comparison(0.8, 0.3, 1.2), margin)[0] == SUPPORTED
    # Above 0 but the rank test does not put it above the null: cannot tell.
    word, reason = null_part(comparison(0.8, 0.3, 1.2, p_above=0.2), margin)
    assert word == CANNOT_TELL and "p above = 0.2" in reason
    # The interval excludes a gain of the margin: not supported, below the null or not.
    word, reason = null_part(comparison(0.1, -0.2, 0.4), margin)
    assert word == NOT_SUPPORTED and "upper end < δ = 0.50" in reason
    word, reason = null_part(comparison(-1.0, -1.5, -0.4), margin)
    assert word == NOT_SUPPORTED and "below the null" in reason
    # Holds both 0 and the margin.
    assert null_part(comparison(0.3, -0.2, 0.7), margin)[0] == CANNOT_TELL
    # The margin's edge is "cannot tell": the interval reaches a gain of the margin.
    assert null_part(comparison(0.2, -0.1, 0.5), margin)[0] == CANNOT_TELL


def test_the_versus_part_and_the_claim():
    assert versus_part(1.0, 3.0, "TD3")[0] == SUPPORTED
    assert versus_part(-3.0, 0.0, "TD3")[0] == NOT_SUPPORTED
    assert versus_part(-1.0, 2.0, "TD3")[0] == CANNOT_TELL
    assert combined(SUPPORTED, SUPPORTED) == SUPPORTED
    assert combined(SUPPORTED, CANNOT_TELL) == CANNOT_TELL
    assert combined(CANNOT_TELL, NOT_SUPPORTED) == NOT_SUPPORTED


def test_the_margin_is_the_null_per_draw_sd():
    # Seed 0: draws 0, 2 (differences -2, 2); seed 1: draws 1, 1 (0, 0): SD of [-2, 2, 0, 0].
    null = {0: {None: 0.0, 1: 2.0}, 1: {None: 1.0, 1: 1.0}, 2: {None: 5.0}}
    assert margin_of(null) == pytest.approx((8 / 3) ** 0.5)
    assert margin_of({0: {None: 0.0}}) is None


def test_claims_are_read_from_a_marker():
    claims = parse_claims("iso-TD3: Fig. 4, the paper's ν; iso-TD3 (ν_d=0.01): Fig. 4, acting ν")
    assert claims == [
        Claim("iso-TD3", "Fig. 4, the paper's ν"),
        Claim("iso-TD3 (ν_d=0.01)", "Fig. 4, acting ν"),
    ]
    with pytest.raises(ResultsError, match="is not 'VARIANT: LABEL'"):
        parse_claims("iso-TD3 Fig. 4")
    with pytest.raises(ResultsError, match="none given"):
        parse_claims(" ; ")


@pytest.fixture
def claim_sweep(tmp_path):
    """Six seeds: DynE-TD3 and two null draws; iso-TD3 3 above the null, iso-log-TD3 on it,
    TD3 far below; iso-harmonic-TD3 on two seeds only."""
    for seed in range(6):
        base = -12.0 - 0.1 * seed
        for draw, offset in {None: 0.0, 1: 0.4, 2: -0.4}.items():
            write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-60.0, base + offset],
                      decoder_seed=draw)  # fmt: skip
        write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-60.0, base + 3.0], kind="iso")
        jitter = 0.05 * (-1) ** seed  # around the null's mean, never a whole draw away
        write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-60.0, base + jitter],
                  kind="log")  # fmt: skip
        write_run(tmp_path, "reacher_vertical", "td3", seed, [-90.0, -20.0])
        if seed < 2:
            write_run(tmp_path, "reacher_vertical", "dyne_td3", seed, [-60.0, base + 3.0],
                      kind="harmonic")  # fmt: skip
    return find_runs([tmp_path])


def test_the_verdict_table(claim_sweep):
    claims = (
        "iso-TD3: Fig. 4; iso-log-TD3: Fig. 4 log; iso-harmonic-TD3: two seeds; "
        "iso-TD3 (ν_d=0.01): not run"
    )
    table = verdict_table(claim_sweep, claims, versus="TD3", reps=500)
    rows = {line.split(" | ")[1]: line.split(" | ") for line in table.splitlines() if " | " in line}
    iso = rows["iso-TD3"]
    # Effect +3 on every seed, above both draws and the baseline's run on all 6: p = 4^-6; its
    # interval carries the resampled null means only (each within ±0.4 of the seed's).
    assert iso[2] == "6" and iso[4] == f"{4.0**-6:.3g}"
    low, high = map(float, iso[3].removeprefix("+3.00 [").rstrip("]").split(", "))
    assert 2.6 < low < 3.0 < high < 3.4
    # Against TD3 (-20): 11 - 0.1 s over seeds 0-5.
    assert iso[5].startswith("+10.75 [") and iso[5].endswith("(n=6)")
    assert iso[6].startswith("**supported**")
    # The null's per-draw SD: each draw minus the others' mean, 0 and ±0.6 on each of 6 seeds.
    assert f"δ (the null's per-draw SD) = {(12 * 0.36 / 17) ** 0.5:.2f}." in table
    log = rows["iso-log-TD3"]
    assert log[6].startswith("**not supported**: no gain as large as decoder noise")
    harmonic = rows["iso-harmonic-TD3"]
    assert harmonic[2] == "2" and harmonic[6].startswith(f"**{CANNOT_TELL}**")
    assert "2 < 5 seeds" in harmonic[6]
    assert rows["iso-TD3 (ν_d=0.01)"][2:] == ["0", "-", "-", "-", "no runs yet |"]
    # Without a null there is nothing to judge against.
    plain = [run for run in claim_sweep if run.variant != "DynE-TD3 (null)"]
    assert verdict_table(plain, claims, reps=100) == ""
