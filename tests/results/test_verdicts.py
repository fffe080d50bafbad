"""The verdicts on the seed's claims (``dyne_torchrl.results.verdicts``): the rule on hand-made
cases, and the table from runs."""

import re
from pathlib import Path

import numpy as np
import pytest
from run_dirs import write_run

from dyne_torchrl.config.naming import PAPER_COEFFS
from dyne_torchrl.results.anchors import PUBLISHED
from dyne_torchrl.results.decoder_null import NullComparison
from dyne_torchrl.results.runs import Run, find_runs
from dyne_torchrl.results.study import Trial
from dyne_torchrl.results.variants import ResultsError
from dyne_torchrl.results.verdicts import (
    CANNOT_TELL,
    NOT_SUPPORTED,
    SUPPORTED,
    Claim,
    SameClaim,
    combined,
    equivalence_table,
    holm_adjusted,
    null_part,
    parse_claims,
    parse_same_claims,
    same_part,
    tuned_claims,
    verdict_table,
    versus_part,
)


def comparison(effect, low, high, p_above=0.01, n=6):
    seeds = dict.fromkeys(range(n), 1.0)
    sizes, differences = dict.fromkeys(seeds, 3), dict.fromkeys(seeds, effect)
    return NullComparison(effect, low, high, seeds, sizes, p_above, 1 - p_above, differences)


def judged(comparison, margin):
    """The null part with the comparison's own p as the Holm p (a family of one claim)."""
    return null_part(comparison, margin, comparison.p_above)


def test_holm_adjusts_in_step_down_order_by_hand():
    # sorted: 0.005 x 4 = 0.02, 0.01 x 3 = 0.03, 0.03 x 2 = 0.06, 0.04 x 1 = 0.04 -> max 0.06
    assert holm_adjusted([0.01, 0.04, 0.03, 0.005]) == pytest.approx([0.03, 0.06, 0.06, 0.02])
    assert holm_adjusted([0.3, 0.9]) == [0.6, 0.9]  # capped at 1 only where needed
    assert holm_adjusted([0.6, 0.9]) == [1.0, 1.0]
    assert holm_adjusted([0.02]) == [0.02]  # one claim: its own p
    assert holm_adjusted([]) == []


def test_a_claim_passes_rule_1_on_its_holm_p_not_its_raw_p():
    # p = 0.01 passes alone; as one of 6 claims (x 6 = 0.06) it does not.
    strong = comparison(0.8, 0.3, 1.2, p_above=0.01)
    assert null_part(strong, 0.5, 0.01)[0] == SUPPORTED
    word, reason = null_part(strong, 0.5, holm_adjusted([0.01, *[1.0] * 5])[0])
    assert word == CANNOT_TELL and reason == "interval above 0 but Holm p = 0.06"


def test_the_null_part_follows_the_rule_in_its_order():
    margin = 0.5
    # Rule 1: above 0 and above the null by the rank test, even when smaller than δ.
    assert judged(comparison(0.8, 0.3, 1.2), margin) == (
        SUPPORTED, "interval above 0, Holm p = 0.01"
    )  # fmt: skip
    word, reason = judged(comparison(0.2, 0.1, 0.4), margin)
    assert word == SUPPORTED and reason.endswith("smaller than δ = 0.50")
    # Above 0 but the rank test does not put it above the null, and it reaches δ.
    word, reason = judged(comparison(0.8, 0.3, 1.2, p_above=0.2), margin)
    assert word == CANNOT_TELL and "Holm p = 0.2" in reason
    # Rule 2: the upper end below δ excludes a gain of one redraw's noise.
    word, reason = judged(comparison(0.1, -0.2, 0.4), margin)
    assert word == NOT_SUPPORTED and reason.endswith("upper end < δ = 0.50")
    word, reason = judged(comparison(-1.0, -1.5, -0.4), margin)
    assert word == NOT_SUPPORTED and reason.endswith("below the null")
    # Rule 3: holds 0 and reaches δ; at δ itself it reaches it.
    assert judged(comparison(0.3, -0.2, 0.7), margin)[0] == CANNOT_TELL
    assert judged(comparison(0.2, -0.1, 0.5), margin)[0] == CANNOT_TELL
    # The rule reads the numbers as printed: an upper end of 0.499 prints as δ's 0.50.
    assert judged(comparison(0.2, -0.1, 0.499), margin)[0] == CANNOT_TELL
    # ... and a lower end of 0.004 prints as 0.00, not above 0.
    assert judged(comparison(0.3, 0.004, 0.6), margin)[0] == CANNOT_TELL
    # Without δ only rule 1 can decide.
    assert judged(comparison(0.8, 0.3, 1.2), None)[0] == SUPPORTED
    word, reason = judged(comparison(0.1, -0.2, 0.4), None)
    assert word == CANNOT_TELL and reason.startswith("no δ yet")


def test_the_versus_part_and_the_claim():
    assert versus_part(1.0, 3.0, "TD3")[0] == SUPPORTED
    assert versus_part(-3.0, 0.0, "TD3")[0] == NOT_SUPPORTED
    assert versus_part(-3.0, 0.004, "TD3")[0] == NOT_SUPPORTED  # prints as 0.00
    assert versus_part(-1.0, 2.0, "TD3")[0] == CANNOT_TELL
    assert combined(SUPPORTED, SUPPORTED) == SUPPORTED
    assert combined(SUPPORTED, CANNOT_TELL) == CANNOT_TELL
    assert combined(CANNOT_TELL, NOT_SUPPORTED) == NOT_SUPPORTED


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
    TD3 far below; iso-harmonic-TD3 on two seeds only; iso-enc-TD3 on a seed without a null."""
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
    write_run(tmp_path, "reacher_vertical", "dyne_td3", 7, [-60.0, -9.0], kind="iso",
              target="both")  # fmt: skip
    return find_runs([tmp_path])


def test_the_verdict_table(claim_sweep):
    claims = (
        "iso-TD3: Fig. 4; iso-log-TD3: Fig. 4 log; iso-harmonic-TD3: two seeds; "
        "iso-TD3 (ν_d=0.01): not run; iso-enc-TD3: elsewhere"
    )
    table = verdict_table(claim_sweep, claims, versus="TD3", reps=500)
    rows = {line.split(" | ")[1]: line.split(" | ") for line in table.splitlines() if " | " in line}
    iso = rows["iso-TD3"]
    # Effect +3 on every seed, above both draws and the baseline's run on all 6: p = 4^-6; its
    # interval carries the resampled null means only (each within ±0.4 of the seed's).
    assert iso[2] == "6" and iso[4] == f"{4.0**-6:.3g}"
    # The smallest of the 5 claims' p: Holm multiplies it by 5.
    assert iso[5] == f"{5 * 4.0**-6:.3g}"
    low, high = map(float, iso[3].removeprefix("+3.00 [").rstrip("]").split(", "))
    assert 2.6 < low < 3.0 < high < 3.4
    # Against TD3 (-20): 11 - 0.1 s over seeds 0-5.
    assert iso[6].startswith("+10.75 [") and iso[6].endswith("(n=6)")
    assert iso[7].startswith("**supported**") and "Holm p = " in iso[7]
    # δ: draws 0 and ±0.4 around each seed's mean, 2 degrees of freedom a seed: sqrt(0.32 / 2).
    assert "pooled within-seed SD of 18 null draws on 6 seeds) = 0.40." in table
    log = rows["iso-log-TD3"]
    assert log[7].startswith("**not supported**: no gain as large as one redrawn decoder's noise")
    assert float(log[3].split(", ")[1].rstrip("]")) < 0.40
    harmonic = rows["iso-harmonic-TD3"]
    assert harmonic[2] == "2" and harmonic[7].startswith(f"**{CANNOT_TELL}**")
    assert "2 < 5 seeds" in harmonic[7]
    assert rows["iso-TD3 (ν_d=0.01)"][2:] == ["0", "-", "-", "-", "-", "no runs yet |"]
    assert rows["iso-enc-TD3"][7] == "no seed it shares with the null yet |"
    # Against TD3 on 3 seeds only: a 3-seed interval decides nothing, however far apart.
    fewer = [r for r in claim_sweep if not (r.variant == "TD3" and r.seed > 2)]
    rows = {
        line.split(" | ")[1]: line.split(" | ")
        for line in verdict_table(fewer, "iso-TD3: Fig. 4", versus="TD3", reps=200).splitlines()
        if " | " in line
    }
    assert (
        rows["iso-TD3"][7].startswith(f"**{CANNOT_TELL}**") and "3 < 5 seeds" in rows["iso-TD3"][7]
    )
    # Without a null there is nothing to judge against.
    plain = [run for run in claim_sweep if run.variant != "DynE-TD3 (null)"]
    assert verdict_table(plain, claims, reps=100) == ""


def test_no_difference_follows_its_rule_on_the_printed_numbers():
    margin = 0.5
    assert same_part(-0.3, 0.3, margin) == (SUPPORTED, "interval inside ±δ = ±0.50")
    assert same_part(0.1, 0.3, margin)[0] == SUPPORTED  # apart from 0, by less than δ
    # Not supported: the runs exclude every difference smaller than δ, on either side.
    word, reason = same_part(0.6, 0.9, margin)
    assert word == NOT_SUPPORTED and reason == "interval at or beyond ±δ = ±0.50: they differ"
    assert same_part(-0.9, -0.5, margin)[0] == NOT_SUPPORTED  # at -δ itself
    assert same_part(0.496, 0.9, margin)[0] == NOT_SUPPORTED  # 0.496 prints as δ's 0.50
    # Apart from 0 but holding differences under δ: not a difference of δ or more, not alike.
    word, reason = same_part(0.2, 0.8, margin)
    assert word == CANNOT_TELL and reason.endswith("and holds smaller differences")
    assert same_part(-0.6, -0.1, margin)[0] == CANNOT_TELL
    assert same_part(0.1, 0.5, margin)[0] == CANNOT_TELL  # reaches δ itself
    assert same_part(-0.5, -0.1, margin)[0] == CANNOT_TELL  # and -δ itself
    assert same_part(-0.2, 0.8, margin)[0] == CANNOT_TELL
    assert same_part(-0.499, 0.2, margin)[0] == CANNOT_TELL  # -0.499 prints as -0.50
    assert same_part(-0.1, 0.5, 0.504)[0] == CANNOT_TELL  # δ prints as 0.50 too
    assert same_part(-0.1, 0.1, None)[0] == CANNOT_TELL


def test_claims_of_no_difference_are_read_from_a_marker():
    assert parse_same_claims("iso-enc-TD3 ~ iso-TD3: Fig. 5; a ~ b: c") == [
        SameClaim("iso-enc-TD3", "iso-TD3", "Fig. 5"),
        SameClaim("a", "b", "c"),
    ]
    for bad in ("iso-enc-TD3 iso-TD3: Fig. 5", "iso-enc-TD3 ~ iso-TD3", " ~ iso-TD3: x"):
        with pytest.raises(ResultsError, match="is not 'VARIANT ~ OTHER: LABEL'"):
            parse_same_claims(bad)
    with pytest.raises(ResultsError, match="none given"):
        parse_same_claims(";")


def test_the_equivalence_table(claim_sweep):
    pairs = (
        "iso-log-TD3 ~ DynE-TD3: on the null; iso-TD3 ~ iso-log-TD3: 3 apart; "
        "iso-TD3 ~ iso-harmonic-TD3: two seeds; iso-TD3 (ν_d=0.01) ~ iso-TD3: not run; "
        "iso-enc-TD3 ~ iso-TD3: other seeds"
    )
    table = equivalence_table(claim_sweep, pairs, reps=500)
    rows = {line.split(" | ")[0][2:]: line.split(" | ") for line in table.splitlines()
            if line.startswith("| ") and " | " in line}  # fmt: skip
    # iso-log - DynE-TD3 = ±0.05 alternating over 6 seeds: mean 0, inside ±δ = ±0.40.
    same = rows["on the null"]
    assert same[1] == "iso-log-TD3 − DynE-TD3" and same[2] == "6"
    assert same[3].startswith("+0.00 [") and same[4].startswith("**supported**: interval inside")
    # iso - iso-log = 3 -/+ 0.05: apart, far beyond δ.
    apart = rows["3 apart"]
    assert apart[3].startswith("+3.00 [") and apart[4].startswith("**not supported**")
    two = rows["two seeds"]
    assert two[2] == "2" and two[4].startswith(f"**{CANNOT_TELL}**") and "2 < 5 seeds" in two[4]
    assert rows["not run"][2:] == ["0", "-", "no runs of iso-TD3 (ν_d=0.01) yet |"]
    assert rows["other seeds"][2:] == ["0", "-", "no shared seed yet |"]
    assert "= 0.40." in table and "inside (-δ, δ)" in table
    plain = [run for run in claim_sweep if run.variant != "DynE-TD3 (null)"]
    assert equivalence_table(plain, pairs, reps=100) == ""  # no null, no δ
    with pytest.raises(ResultsError, match="names one variant twice"):
        equivalence_table(claim_sweep, "iso-TD3 ~ iso-TD3: x", reps=10)
    with pytest.raises(
        ResultsError, match=re.escape("DynE-TD3 (null) is the null itself; name DynE-TD3")
    ):
        equivalence_table(claim_sweep, "iso-TD3 ~ DynE-TD3 (null): x", reps=10)
    published = Run(Path("p.csv"), "reacher_vertical", "TD3 paper (v1)", 0, np.array([0, 1000]),
                    np.array([0.0, 1.0]), revision=PUBLISHED)  # fmt: skip
    with pytest.raises(ResultsError, match=re.escape("TD3 paper (v1) is a published run")):
        equivalence_table([*claim_sweep, published], "TD3 paper (v1) ~ iso-TD3: x", reps=10)


@pytest.mark.parametrize(
    ("claims", "versus", "message"),
    [
        ("DynE-TD3 (null): x", None, "is the null itself"),
        ("DynE-TD3: x", None, "is the null itself"),
        ("TD3 paper (v1): x", None, "is a published run"),
        ("iso-TD3: x", "TD3 paper (v1)", "versus: TD3 paper (v1) is a published run"),
    ],
)
def test_a_claim_that_cannot_be_judged_is_refused(claim_sweep, claims, versus, message):
    published = Run(Path("p.csv"), "reacher_vertical", "TD3 paper (v1)", 0, np.array([0, 1000]),
                    np.array([0.0, 1.0]), revision=PUBLISHED)  # fmt: skip
    with pytest.raises(ResultsError, match=re.escape(message)):
        verdict_table([*claim_sweep, published], claims, versus=versus, reps=10)


def test_a_study_makes_the_claims_of_its_best_of_each_kind(claim_sweep):
    def trial(number, kind, nu_d, score, status="complete"):
        return Trial(number, status, kind, "decoder", nu_d, float("nan"), 100, 25_000, 26, score,
                     score, f"trial{number}")  # fmt: skip

    trials = [
        trial(0, "none", 1e-3, -10.0),  # the best overall: DynE-TD3 itself, no claim
        trial(1, "iso", PAPER_COEFFS["decoder"], -11.0),  # tuned back to Table 1's ν_d
        trial(2, "iso", 0.5, -14.0),
        trial(3, "log", 0.3, -12.0),
        trial(4, "harmonic", 0.1, float("nan"), status="incomplete: 2 of 26 evaluations"),
    ]
    claims = tuned_claims(trials)
    assert claims == [
        Claim("iso-TD3", "tuned iso (study trial 1)"),
        Claim("iso-log-TD3 (ν_d=0.3)", "tuned iso-log (study trial 3)"),
    ]
    rows = {
        line.split(" | ")[0]: line.split(" | ")
        for line in verdict_table(claim_sweep, claims, reps=200).splitlines()
        if " | " in line
    }
    assert rows["| tuned iso (study trial 1)"][-1].startswith("**supported**")
    assert rows["| tuned iso-log (study trial 3)"][2:] == ["0", "-", "-", "-", "no runs yet |"]
    with pytest.raises(ResultsError, match="claims: none given"):
        verdict_table(claim_sweep, tuned_claims(trials[:1]), reps=10)
