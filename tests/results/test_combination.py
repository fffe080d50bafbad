"""HalfCheetah's best combination: the pre-registered rule on hand-made Δs, the factor scores
from a curves file against hand sums, and the factors named as phase3.sh runs them."""

import re
from pathlib import Path

import gymnasium as gym
import numpy as np
import pytest
from hydra import compose, initialize_config_dir
from run_dirs import script_module

import dyne_torchrl  # noqa: F401  (registers the schema and the dyne_run resolver)
from dyne_torchrl.config.naming import variant_name
from dyne_torchrl.results.combination import (
    HALFCHEETAH_ACTION_DIM,
    HALFCHEETAH_FACTORS,
    choose_combination,
    decision_table,
    factor_deltas,
)
from dyne_torchrl.results.report import regenerate
from dyne_torchrl.results.runs import Run, load_runs, write_curves
from dyne_torchrl.results.variants import ResultsError
from tests.test_config import ROOT

COMBINE = script_module("combine_factors")
fresh_jobs, main = COMBINE.fresh_jobs, COMBINE.main

NAMES = {factor.name: factor.variant for factor in HALFCHEETAH_FACTORS}


def deltas(**means):
    """Δs by factor name (every factor; 0 unless given), as paired_difference returns them."""
    return {
        variant: (means.get(name, 0.0), means.get(name, 0.0) - 1, means.get(name, 0.0) + 1, 3)
        for name, variant in NAMES.items()
    }


def test_positive_factors_join_the_better_latent_only_and_the_latent_is_capped_at_k_a():
    chosen = choose_combination(deltas(latent12=50, latent24=80, k2=10, ou=-5, quantile_box=0))
    # latent24 beats latent12; quantile_box at exactly 0 is not positive; ou is negative.
    assert [factor.name for factor in chosen.joined] == ["latent24", "k2"]
    # k = 2 joins: 24 > k x A = 2 x 6, so the latent becomes 12 (no compression, no more).
    assert chosen.settings == {"embedding.embed_dim": 12, "embedding.k": 2}
    assert chosen.capped == 24
    assert chosen.overrides() == "embedding.embed_dim=12 embedding.k=2"
    assert "latent 24 capped at k x A = 12" in decision_table(chosen)


def test_the_better_latent_joins_only_when_positive_and_the_default_k_needs_no_cap():
    chosen = choose_combination(deltas(latent12=-3, latent24=7, ou=2))
    assert chosen.overrides() == "embedding.embed_dim=24 embedding.behaviour=ou"  # 24 = 4 x 6
    assert chosen.capped is None
    worse_best = choose_combination(deltas(latent12=-3, latent24=-1, quantile_box=4))
    assert [factor.name for factor in worse_best.joined] == ["quantile_box"]
    assert worse_best.overrides() == "agent.latent_box=quantile"
    # A tie (the rule did not foresee one) goes to the factor listed first, the smaller latent.
    tie = choose_combination(deltas(latent12=5, latent24=5))
    assert tie.overrides() == "embedding.embed_dim=12"


def test_no_positive_factor_means_no_combination_and_no_runs(tmp_path):
    chosen = choose_combination(deltas(latent12=-1, latent24=-2, k2=-3, ou=0, quantile_box=-4))
    assert chosen.joined == () and chosen.settings == {}
    assert "no combination is run" in decision_table(chosen)
    assert fresh_jobs(chosen, tmp_path) == []


def test_a_missing_factor_is_an_error_naming_it():
    partial = deltas(latent12=1)
    del partial[NAMES["ou"]]
    with pytest.raises(ResultsError, match=r"DynE-TD3 \(OU data\).*let phase3.sh finish"):
        choose_combination(partial)


def test_the_fresh_jobs_run_the_combination_and_td3_on_seeds_3_to_5(tmp_path):
    jobs = fresh_jobs(choose_combination(deltas(k2=1)), tmp_path)
    assert len(jobs) == 6
    assert jobs[0] == (
        f"dyne_td3 {tmp_path / 'combination' / 'seed3'} env=halfcheetah total_steps=200000 "
        "agent=dyne_td3 embedding.k=2 seed=3"
    )
    assert jobs[1] == (
        f"dyne_td3 {tmp_path / 'td3' / 'seed3'} env=halfcheetah total_steps=200000 agent=td3 seed=3"
    )
    assert [job.rsplit("seed=", 1)[1] for job in jobs] == ["3", "3", "4", "4", "5", "5"]


STEPS = np.array([0, 50_000, 100_000, 150_000, 200_000])


def factor_returns(v, seed, steps):
    """Variant index v, seed s: 1000 + 40 v + s at 100k, 1000 + 10 v + s after, so a score since
    100k is 1000 + 20 v + s; before 100k 1100 - 37 v (outside the window, unlike it per
    variant); seed 3 (not a factor seed) 1000 v higher everywhere."""
    values = np.where(steps < 100_000, 1100.0 - 37 * v, 1000.0 + 10 * v + seed)
    values = values + np.where(steps == 100_000, 30.0 * v, 0.0)
    return values + (1000.0 * v if seed == 3 else 0.0)


def factor_runs(path, skip=(), steps=STEPS):
    """A curves file of DynE-TD3 (v = 0) and every factor (v = 1...) on seeds 0-3."""
    variants = ["DynE-TD3", *NAMES.values()]
    runs = [
        Run(
            Path("run"),
            "halfcheetah",
            variant,
            seed,
            steps,
            factor_returns(v, seed, steps),
            embedding_steps=400_000,
            learning_starts=25_000,
        )
        for v, variant in enumerate(variants)
        for seed in (0, 1, 2, 3)
        if (variant, seed) not in skip
    ]
    return write_curves(runs, path, revision="abc1234")


def test_factor_scores_count_from_100k_against_dyne_td3_on_the_factor_seeds(tmp_path):
    runs = load_runs([factor_runs(tmp_path / "curves.csv")])
    found = factor_deltas(runs, "halfcheetah", (0, 1, 2))
    # Factor index v scores 20 v above DynE-TD3 on seeds 0-2: step 100k counts, the steps before
    # it and seed 3 do not (either would change the difference).
    for v, variant in enumerate(NAMES.values(), start=1):
        mean, low, high, n = found[variant]
        assert n == 3
        assert (mean, low, high) == pytest.approx((20 * v, 20 * v, 20 * v))


def test_runs_short_of_the_budget_do_not_count_even_when_all_stop_at_one_step(tmp_path):
    runs = load_runs([factor_runs(tmp_path / "curves.csv", steps=STEPS[:4])])  # all to 150k
    with pytest.raises(ResultsError, match=r"to step 200000; short: DynE-TD3 \(none\)"):
        factor_deltas(runs)


def test_a_factor_short_of_a_seed_stops_the_rule_before_any_job_is_written(tmp_path, capsys):
    curves = factor_runs(tmp_path / "curves.csv", skip={(NAMES["k2"], 2)})
    jobs = tmp_path / "best.jobs"
    with pytest.raises(SystemExit) as stop:
        main([str(curves), "--jobs", str(jobs), "--runs-dir", str(tmp_path / "fresh")])
    assert stop.value.code == 2
    assert re.search(r"short: DynE-TD3 \(k=2\) \(seeds \[0, 1, 3\]\)\.", capsys.readouterr().err)
    assert not jobs.exists()


def test_the_script_prints_the_decision_and_writes_the_jobs(tmp_path, capsys):
    curves = factor_runs(tmp_path / "curves.csv")
    jobs = tmp_path / "best.jobs"
    main([str(curves), "--jobs", str(jobs), "--runs-dir", str(tmp_path / "fresh")])
    out = capsys.readouterr().out
    # Every factor is positive (20 v); latent24 (v = 2) beats latent12; d_z = 24 > 2 x 6.
    assert "| latent24 | DynE-TD3 (d_z=24) | 3 | +40.00 [+40.00, +40.00] | yes |" in out
    assert "| latent12 | DynE-TD3 (d_z=12) | 3 | +20.00 [+20.00, +20.00] | no |" in out
    combination = (
        "embedding.embed_dim=12 embedding.k=2 embedding.behaviour=ou agent.latent_box=quantile"
    )
    assert f"Combination: {combination} (latent 24 capped" in out
    lines = jobs.read_text().splitlines()
    assert len(lines) == 6 and f"agent=dyne_td3 {combination} seed=3" in lines[0]


def _phase3_factors():
    """``{name: overrides}`` of the FACTORS block of docs/experiments/phase3.sh."""
    text = (ROOT / "docs" / "experiments" / "phase3.sh").read_text()
    block = text.split("<<'FACTORS'\n", 1)[1].split("\nFACTORS\n", 1)[0]
    return dict(line.split(" ", 1) for line in block.splitlines())


def test_the_factors_are_phase3s_runs_and_carry_the_names_their_runs_get():
    phase3 = _phase3_factors()
    assert set(phase3) - {"td3", "dyne"} == set(NAMES)
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        for factor in HALFCHEETAH_FACTORS:
            overrides = [f"{key}={value}" for key, value in factor.settings.items()]
            assert phase3[factor.name].split() == ["agent=dyne_td3", *overrides]
            cfg = compose("config", overrides=["env=halfcheetah", "agent=dyne_td3", *overrides])
            assert variant_name(cfg) == factor.variant


def test_phase3s_diagnosis_is_outside_the_rule_and_named_apart_from_dyne_td3():
    """The eta=0 runs: a directory the rule's halfcheetah_* glob misses, a variant of its own."""
    text = (ROOT / "docs" / "experiments" / "phase3.sh").read_text()
    job = re.search(r'"dyne_td3 \$OUT/(\S+)/seed\$seed (.*)" \\\n\s*"seed=\$seed (.*)"', text)
    assert job is not None, "phase3.sh's diagnosis job line moved: update this test"
    directory, overrides = job[1], [*job[2].split(), *job[3].split()]
    assert directory == "diag_halfcheetah_eta0" and not directory.startswith("halfcheetah_")
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        cfg = compose("config", overrides=overrides)
    assert cfg.embedding.eta == 0 and cfg.total_steps == 200_000
    assert variant_name(cfg) == "DynE-TD3 (η=0)"
    assert variant_name(cfg) not in {factor.variant for factor in HALFCHEETAH_FACTORS}


def test_the_latent_cap_uses_halfcheetahs_action_size():
    env = gym.make("HalfCheetah-v5")
    try:
        assert env.action_space.shape == (HALFCHEETAH_ACTION_DIM,)
    finally:
        env.close()


def test_a_combination_table_in_docs_is_the_scripts_decision(tmp_path, capsys):
    factor_runs(tmp_path / "curves" / "factors.csv")
    marker = "<!-- table:best kind=combination source=curves/factors.csv -->"
    text = regenerate(f"{marker}\n<!-- /table:best -->\n", tmp_path)
    main([str(tmp_path / "curves" / "factors.csv")])
    assert decision_table_of(text) == capsys.readouterr().out.strip()
    assert text.startswith(f"{marker}\n\nFrom curves/factors.csv: 24 runs (code revision abc1234).")
    with pytest.raises(ResultsError, match="takes source= only; not since"):
        regenerate(marker.replace("-->", "since=1 -->") + "\n<!-- /table:best -->\n", tmp_path)


def decision_table_of(text):
    """The decision of a regenerated combination table: from its caption to the marker's end."""
    return text[text.index("Paired Δ") : text.index("<!-- /table:best")].strip()
