"""Results of sweeps (``dyne_torchrl.results.variants``, ``runs``, ``curves``, ``curve_table``,
``sota_scripts/plot.py``) on synthetic runs."""

import re
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from run_dirs import script_module, write_run

from dyne_torchrl.results.anchors import read_anchors
from dyne_torchrl.results.curve_table import few_seeds_caveat, markdown_table
from dyne_torchrl.results.curves import Curve, bootstrap_ci, learning_curves, step_label
from dyne_torchrl.results.report import summarize
from dyne_torchrl.results.runs import (
    CURVE_COLUMNS,
    embedding_steps,
    find_runs,
    load_runs,
    read_curves,
    run_label,
    shifted,
    truncated,
    write_curves,
)
from dyne_torchrl.results.variants import ResultsError, env_title

ROOT = Path(__file__).resolve().parents[2]


def test_bootstrap_ci_contains_the_mean_and_shrinks_with_more_seeds():
    values = np.random.default_rng(1).normal(-20.0, 5.0, size=(40, 200))
    few_mean, few_low, few_high, few_n = bootstrap_ci(values[:3])
    many_mean, many_low, many_high, many_n = bootstrap_ci(values)
    np.testing.assert_allclose(few_mean, values[:3].mean(axis=0))
    assert (few_low <= few_mean).all() and (few_mean <= few_high).all()
    assert (many_low <= many_mean).all() and (many_mean <= many_high).all()
    # The CI of a mean narrows as 1/sqrt(seeds): about 3.7x from 3 to 40 seeds, on average over
    # steps (3 seeds can happen to agree closely at one step).
    assert (many_high - many_low).mean() < 0.5 * (few_high - few_low).mean()
    assert (few_n == 3).all() and (many_n == 40).all()


def test_bootstrap_ci_is_exact_on_small_cases_and_reproducible():
    same = np.tile([[-30.0, -20.0, -10.0]], (3, 1))
    mean, low, high, _ = bootstrap_ci(same)
    np.testing.assert_allclose(mean, same[0])
    np.testing.assert_allclose(high - low, 0.0, atol=1e-12)
    # Two seeds 0 and 1: resampled means are 0, 0.5, 1 with probability 1/4, 1/2, 1/4.
    _, low, high, _ = bootstrap_ci(np.array([[0.0], [1.0]]))
    assert (low[0], high[0]) == (0.0, 1.0)
    values = np.random.default_rng(2).normal(size=(3, 4))
    for first, second in zip(bootstrap_ci(values), bootstrap_ci(values), strict=True):
        np.testing.assert_array_equal(first, second)


def test_bootstrap_ci_uses_the_seeds_a_step_has():
    values = np.array([[1.0, 2.0, 5.0], [3.0, np.nan, 7.0]])
    mean, low, high, seeds = bootstrap_ci(values)
    np.testing.assert_allclose(mean, [2.0, 2.0, 6.0])
    assert seeds.tolist() == [2, 1, 2]
    assert low[1] == high[1] == 2.0
    assert (low[2], high[2]) == (5.0, 7.0)


@pytest.fixture
def sweep(tmp_path):
    """TD3 and DynE-TD3, 3 seeds each, one DynE seed shorter; iso-TD3 on a second env."""
    td3 = {0: [-40.0, -30.0, -20.0, -10.0], 1: [-42.0, -28.0, -18.0, -12.0], 2: [-44, -32, -19, -8]}
    dyne = {0: [-40.0, -20.0, -10.0, -5.0], 1: [-38.0, -22.0, -12.0, -7.0], 2: [-39.0, -21.0]}
    for seed, returns in td3.items():
        write_run(tmp_path / "a", "reacher_vertical", "td3", seed, returns)
    for seed, returns in dyne.items():
        write_run(tmp_path / "b", "reacher_vertical", "dyne_td3", seed, returns)
    write_run(tmp_path / "b", "reacher_turn", "dyne_td3", 0, [-200.0, -150.0], kind="iso")
    return tmp_path, td3, dyne


def test_curves_average_the_seeds_each_step_has(sweep):
    root, _, dyne = sweep
    runs = find_runs([root / "a", root / "b"])
    assert len(runs) == 7
    curves = learning_curves(runs)
    assert [(c.env, c.variant) for c in curves] == [
        ("reacher_vertical", "TD3"),
        ("reacher_vertical", "DynE-TD3"),
        ("reacher_turn", "iso-TD3"),
    ]
    dyne_curve = curves[1]
    assert dyne_curve.steps.tolist() == [0, 1000, 2000, 3000]
    assert dyne_curve.seeds.tolist() == [3, 3, 2, 2]
    assert dyne_curve.mean[1] == pytest.approx(np.mean([r[1] for r in dyne.values()]))
    assert dyne_curve.mean[2] == pytest.approx((dyne[0][2] + dyne[1][2]) / 2)


def test_markdown_table_holds_the_means_at_the_last_evaluation_not_beyond(sweep):
    root, td3, dyne = sweep
    table = markdown_table(learning_curves(find_runs([root])), steps=[1000, 2500, 3000])
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()}
    assert "| variant | step 1000 | step 2500 | step 3000 |" in table
    td3_1000 = np.mean([r[1] for r in td3.values()])
    td3_2000 = np.mean([r[2] for r in td3.values()])
    dyne_3000 = np.mean([dyne[0][3], dyne[1][3]])
    assert f"| {td3_1000:.1f} [" in rows["TD3"] and "(n=3) |" in rows["TD3"]
    assert f"| {td3_2000:.1f} [" in rows["TD3"] and "(n=3, at 2000) |" in rows["TD3"]
    # Two seeds: the percentile bootstrap of their mean spans exactly [min, max].
    low, high = sorted([dyne[0][3], dyne[1][3]])
    assert rows["DynE-TD3"].endswith(f"| {dyne_3000:.1f} [{low:.1f}, {high:.1f}] (n=2) |")
    # ReacherTurn was evaluated up to 1000 steps: later columns say so.
    assert rows["iso-TD3"].endswith("| -150.0 [-150.0, -150.0] (n=1, at 1000) |")
    assert table.index("### ReacherVertical-v2") < table.index("### ReacherTurn-v2")


def test_the_caption_says_what_an_interval_over_so_few_seeds_is(sweep, tmp_path):
    root, _, _ = sweep
    # Rows of 3 seeds and of 1: their intervals are about [min, max].
    table = markdown_table(learning_curves(find_runs([root])), steps=[1000])
    assert "Where a row has n = 1-3 runs, the interval is about [min, max] of the runs" in table
    for seed in range(5):
        write_run(tmp_path / "five", "reacher_vertical", "td3", seed, [-30.0, -10.0 - seed])
    five = markdown_table(learning_curves(find_runs([tmp_path / "five"])), steps=[1000])
    assert "about [min, max]" not in five
    assert "Where a row has n = 5 runs, the interval is a 5-run percentile-bootstrap interval" in (
        five
    )
    assert few_seeds_caveat(1, "the interval", "the mean").startswith("Where a row has n = 1 run,")
    assert few_seeds_caveat(0, "the interval", "the mean") == ""
    assert few_seeds_caveat(30, "the interval", "the mean") == ""
    mixed = few_seeds_caveat([3, 5, 10], "each interval", "the estimate")
    assert "n = 3 runs, each interval is about [min, max]" in mixed
    assert "n = 5-10 runs, each interval is a 5-10-run percentile-bootstrap interval" in mixed


def test_summarize_writes_the_plot_and_the_table(sweep):
    root, _, _ = sweep
    png, table = summarize([root], root / "out", name="fig", reps=200)
    assert png == root / "out" / "fig.png" and png.stat().st_size > 0
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert table.read_text().startswith("![learning curves](fig.png)")


def test_a_late_window_scores_only_its_evaluations(sweep):
    root, td3, _ = sweep
    run = next(r for r in find_runs([root / "a"]) if r.seed == 0)
    assert truncated(run, until=2000, since=1000).steps.tolist() == [1000, 2000]
    assert truncated(run, since=2000).returns.tolist() == td3[0][2:]
    _, table = summarize([root / "a"], root / "late", name="late", reps=200, since=2000)
    text = table.read_text()
    assert "3 runs, evaluations from step 2000." in text
    # The score is the mean over the window: TD3's IQM of 3 runs is their mean.
    late_mean = np.mean([np.mean(returns[2:]) for returns in td3.values()])
    assert f"| TD3 | 3 | {late_mean:.2f} [" in text
    with pytest.raises(ResultsError, match="No run has an evaluation from step 9000"):
        summarize([root / "a"], root / "late", reps=200, since=9000)


def test_runs_of_a_sweep_count_once(sweep):
    root, _, _ = sweep
    assert len(find_runs([root, root / "a"])) == 7  # a directory inside another: same runs
    write_run(root / "c", "reacher_vertical", "td3", 0, [-1.0])
    with pytest.raises(ResultsError, match="both TD3 seed 0"):
        find_runs([root])


def test_no_runs_is_an_error(tmp_path):
    with pytest.raises(ResultsError, match="No runs found"):
        find_runs([tmp_path])
    with pytest.raises(ResultsError, match="not a directory"):
        find_runs([tmp_path / "missing"])


@pytest.mark.parametrize(
    "content",
    [
        "step,return\n0,-10\n1000,oops\n",
        "step,return\n0,-10\n1000\n",
        "a,b\n1,2\n",
        "step,return\n",
    ],
    ids=["not-a-number", "short-row", "other-columns", "no-rows"],
)
def test_a_corrupt_eval_log_is_named(tmp_path, content):
    run = write_run(tmp_path, "reacher_vertical", "td3", 0, [-1.0])
    (run / "eval.csv").write_text(content)
    with pytest.raises(ResultsError, match=re.escape(f"{run / 'eval.csv'} is corrupt")):
        find_runs([tmp_path])


def test_a_run_without_a_readable_hydra_config_is_named(tmp_path):
    run = write_run(tmp_path, "reacher_vertical", "td3", 0, [-1.0])
    config = run / ".hydra" / "config.yaml"
    config.write_text("env: [unclosed\n")
    with pytest.raises(ResultsError, match=re.escape(f"{config} cannot be read")):
        find_runs([tmp_path])
    config.unlink()
    with pytest.raises(ResultsError, match=r"no \.hydra/config\.yaml"):
        find_runs([tmp_path])


def test_plot_script(sweep, capsys):
    root, _, _ = sweep
    script_module("plot").main(
        [str(root / "a"), str(root / "b"), "--out", str(root), "--steps", "1e3", "--reps", "200"]
    )
    printed = capsys.readouterr().out
    assert "| variant | step 1000 |" in printed and "DynE-TD3" in printed
    assert (root / "curves.png").stat().st_size > 0 and (root / "curves.md").exists()
    (root / "empty").mkdir()
    with pytest.raises(SystemExit, match="No runs found"):
        script_module("plot").main([str(root / "empty")])


def test_the_table_puts_the_published_curve_under_ours(tmp_path, anchor_file):
    write_run(tmp_path, "hopper", "td3", 0, [12.0, 250.0, 700.0], steps=[0, 5000, 10000])
    write_run(tmp_path, "hopper", "td3", 1, [8.0, 350.0, 1100.0], steps=[0, 5000, 10000])
    curves = learning_curves(find_runs([tmp_path]))
    table = markdown_table(curves, steps=[5000, 10000, 12000], anchors=read_anchors(anchor_file))
    rows = {line.split(" | ")[0].strip("| "): line for line in table.splitlines()}
    assert "### Hopper-v5" in table and "halfcheetah" not in table.lower()
    assert rows["TD3"].startswith(f"| TD3 | {np.mean([250.0, 350.0]):.1f} [250.0, 350.0] (n=2)")
    assert rows["TD3 paper (published, mean ± std)"] == (
        "| TD3 paper (published, mean ± std) | 300.0 ± 50.0 (n=10) | 900.5 ± 120.2 (n=10) "
        "| 900.5 ± 120.2 (n=10, at 10000) |"
    )


def test_the_plot_script_draws_anchors_and_rejects_a_mistyped_file(tmp_path, anchor_file):
    write_run(tmp_path / "runs", "hopper", "td3", 0, [12.0, 250.0], steps=[0, 5000])
    script = script_module("plot")
    runs, out = str(tmp_path / "runs"), str(tmp_path / "out")
    script.main(
        [runs, "--out", out, "--steps", "5000", "--reps", "100", "--anchors", str(anchor_file)]
    )
    assert (
        "| TD3 paper (published, mean ± std) | 300.0 ± 50.0 (n=10) |"
        in (Path(out) / "curves.md").read_text()
    )
    assert (Path(out) / "curves.png").read_bytes()[:4] == b"\x89PNG"
    with pytest.raises(SystemExit, match="Cannot read the anchor file"):
        script.main([runs, "--out", out, "--anchors", str(tmp_path / "anchor.csv")])


def test_step_axis_labels_are_short():
    labels = [step_label(s) for s in (0, 500, 5000, 50_000, 175_000, 1_000_000, 1_500_000)]
    assert labels == ["0", "500", "5k", "50k", "175k", "1M", "1.5M"]


def test_gym_tasks_are_titled_by_their_gymnasium_id():
    assert env_title("hopper") == "Hopper-v5" and env_title("halfcheetah") == "HalfCheetah-v5"
    assert env_title("reacher_turn") == "ReacherTurn-v2" and env_title("other") == "other"


def test_a_run_reads_its_decoder_seed_embedding_steps_and_learning_start(tmp_path):
    write_run(tmp_path, "hopper", "td3", 0, [1.0, 2.0], init_random_steps=25000)
    write_run(tmp_path, "hopper", "dyne_td3", 0, [1.0, 2.0], decoder_seed=7)
    td3, null = sorted(find_runs([tmp_path]), key=lambda run: run.variant != "TD3")
    assert (td3.decoder_seed, td3.embedding_steps, td3.learning_starts) == (None, 0, 25000)
    assert (null.variant, null.decoder_seed, null.embedding_steps) == (
        "DynE-TD3 (null)",
        7,
        400_000,
    )
    assert run_label(null) == "DynE-TD3 (null) seed 0, decoder seed 7"


def test_null_draws_of_a_seed_count_once_in_its_curve(tmp_path):
    for draw, returns in ((1, [-40.0, -20.0]), (2, [-30.0, -10.0]), (3, [-20.0, -12.0])):
        write_run(tmp_path, "reacher_vertical", "dyne_td3", 0, returns, decoder_seed=draw)
    write_run(tmp_path, "reacher_vertical", "dyne_td3", 1, [-50.0, -30.0], decoder_seed=1)
    (curve,) = learning_curves(find_runs([tmp_path]))
    assert curve.variant == "DynE-TD3 (null)" and curve.seeds.tolist() == [2, 2]
    # Seed 0 is the mean of its three draws (-14 at step 1000), then averaged with seed 1.
    assert curve.mean.tolist() == pytest.approx([(-30.0 - 50.0) / 2, (-14.0 - 30.0) / 2])
    write_run(tmp_path / "again", "reacher_vertical", "dyne_td3", 0, [-1.0], decoder_seed=2)
    with pytest.raises(ResultsError, match=r"both DynE-TD3 \(null\) seed 0, decoder seed 2"):
        find_runs([tmp_path])


def test_interaction_counted_starts_dyne_curves_after_the_embedding_steps(sweep):
    root, _, _ = sweep
    runs = find_runs([root / "a", root / "b"])
    starts = {(run.variant, int(shifted(run).steps[0])) for run in runs}
    assert starts == {("TD3", 0), ("DynE-TD3", 400_000), ("iso-TD3", 400_000)}
    dyne = next(run for run in runs if run.variant == "DynE-TD3")
    np.testing.assert_array_equal(shifted(dyne).returns, dyne.returns)
    get = {"embedding.dataset_size": 10_000, "embedding.k": 4, "embedding.stride": None}.get
    assert embedding_steps(get) == 40_000
    assert embedding_steps({"embedding.dataset_size": 100, "embedding.k": 4}.get) == 400
    no_dataset = replace(dyne, embedding_steps=None)
    with pytest.raises(ResultsError, match="does not say how many random steps"):
        shifted(no_dataset)


def test_the_plot_script_counts_interaction_and_scores_step0_on_request(sweep):
    root, _, _ = sweep
    script, out = script_module("plot"), root / "out"
    script.main([str(root / "a"), str(root / "b"), "--out", str(out), "--reps", "100"])
    default = (out / "curves.md").read_text()
    script.main(
        [str(root / "a"), str(root / "b"), "--out", str(out), "--reps", "100", "--steps", "3000,"
         "401000", "--interaction", "--include-step0", "--name", "counted"]
    )  # fmt: skip
    counted = (out / "counted.md").read_text()
    assert "a DynE run's curve starts after its embedding's random steps" in counted
    assert "| DynE-TD3 | - | -21.0 [-22.0, -20.0] (n=3) |" in counted  # none by 3000 any more
    assert "untrained actor's at step 0 included" in counted
    assert "step 0 is reported apart" in default and "random steps (embedding" not in default


def test_curves_files_hold_the_runs_and_their_revision_exactly(tmp_path):
    write_run(tmp_path / "runs", "reacher_vertical", "td3", 0, [0.1 + 0.2, -1 / 3])
    write_run(tmp_path / "runs", "reacher_vertical", "dyne_td3", 0, [-5.0, 1e-17], decoder_seed=2)
    runs = find_runs([tmp_path / "runs"])
    with pytest.raises(
        ResultsError,
        match=r"No code revision for DynE-TD3 \(null\) seed 0, decoder seed 2, TD3 seed 0",
    ):
        write_curves(runs, tmp_path / "curves.csv")
    path = write_curves(runs, tmp_path / "curves.csv", revision="aa6f8c3")
    lines = path.read_text().splitlines()
    assert lines[0] == ",".join(CURVE_COLUMNS)
    assert lines[1] == "reacher_vertical,TD3,0,,aa6f8c3,0,0,0,0.30000000000000004"
    assert lines[3] == "reacher_vertical,DynE-TD3 (null),0,2,aa6f8c3,400000,0,0,-5.0"
    back = read_curves(path)
    for run, again in zip(sorted(runs, key=run_label), sorted(back, key=run_label), strict=True):
        assert again.revision == "aa6f8c3" and again.path == path
        fields = ("env", "variant", "seed", "decoder_seed", "embedding_steps", "learning_starts")
        assert [getattr(again, f) for f in fields] == [getattr(run, f) for f in fields]
        np.testing.assert_array_equal(again.steps, run.steps)
        np.testing.assert_array_equal(again.returns, run.returns)  # bit for bit
    # A curves file beside run directories; its runs keep their revision when written again.
    write_run(tmp_path / "more", "reacher_vertical", "td3", 1, [-2.0])
    merged = write_curves(load_runs([path, tmp_path / "more"]), tmp_path / "m.csv", "bb12345")
    assert {run.revision for run in read_curves(merged)} == {"aa6f8c3", "bb12345"}
    with pytest.raises(ResultsError, match=r"are both DynE-TD3 \(null\) seed 0, decoder seed 2"):
        load_runs([path, tmp_path / "runs"])


def test_a_merged_curves_file_keeps_the_runs_gone_and_refuses_a_run_that_differs(tmp_path):
    for seed, returns in ((0, [-40.0, -1 / 3]), (1, [-42.0, -20.0])):
        write_run(tmp_path / "old", "reacher_vertical", "td3", seed, returns)
    path = write_curves(find_runs([tmp_path / "old"]), tmp_path / "curves.csv", "aa6f8c3")
    before = path.read_text()
    # Another machine: seed 1 again (the same run) and a new seed 2; seed 0's directory is gone.
    write_run(tmp_path / "new", "reacher_vertical", "td3", 1, [-42.0, -20.0])
    write_run(tmp_path / "new", "reacher_vertical", "td3", 2, [-41.0, -25.0])
    write_curves(find_runs([tmp_path / "new"]), path, "aa6f8c3", merge=True)
    back = {run.seed: run for run in read_curves(path)}
    assert sorted(back) == [0, 1, 2]
    np.testing.assert_array_equal(back[0].returns, [-40.0, -1 / 3])  # kept bit for bit
    assert path.read_text().startswith(before)  # seeds 0-1 first, as before; seed 2 after
    # Without merge the file holds the runs given only.
    write_curves(find_runs([tmp_path / "new"]), tmp_path / "only.csv", "aa6f8c3")
    assert sorted(run.seed for run in read_curves(tmp_path / "only.csv")) == [1, 2]
    # A run that does not reproduce its record (one return, one revision) is refused unwritten.
    merged = path.read_text()
    write_run(tmp_path / "other", "reacher_vertical", "td3", 1, [-42.0, -20.000001])
    with pytest.raises(ResultsError, match=r"TD3 seed 1 \(.*\) is not the run .* records"):
        write_curves(find_runs([tmp_path / "other"]), path, "aa6f8c3", merge=True)
    with pytest.raises(ResultsError, match="revision, steps or returns differ"):
        write_curves(find_runs([tmp_path / "new"]), path, "bb12345", merge=True)
    assert path.read_text() == merged


def test_the_plot_script_merges_into_its_files_and_plots_every_run_they_hold(sweep):
    root, _, _ = sweep
    script, csv_file = script_module("plot"), root / "curves.csv"
    common = ["--out", str(root / "out"), "--reps", "100", "--revision", "aa6f8c3"]
    script.main([str(root / "a"), "--export", str(csv_file), *common])
    script.main([str(root / "b"), "--export", str(csv_file), "--merge", *common])
    assert {run.variant for run in read_curves(csv_file)} == {"TD3", "DynE-TD3", "iso-TD3"}
    assert "7 runs" in (root / "out" / "curves.md").read_text()  # the file's, not b's 4


@pytest.mark.parametrize(
    ("content", "message"),
    [
        ("step,return\n0,1\n", "is not a curves file"),
        (",".join(CURVE_COLUMNS) + "\n", "has a header but no rows"),
        (",".join(CURVE_COLUMNS) + "\nr,TD3,zero,,a,0,0,0,1.0\n", "line 2: not a curves row"),
        (",".join(CURVE_COLUMNS) + "\nr,TD3,0,,a,0,0,9,1\nr,TD3,0,,a,0,0,0,1\n", "do not increase"),
    ],
    ids=["other-header", "no-rows", "not-a-number", "steps-back"],
)
def test_a_bad_curves_file_is_named(tmp_path, content, message):
    path = tmp_path / "curves.csv"
    path.write_text(content)
    with pytest.raises(ResultsError, match=message):
        read_curves(path)
    with pytest.raises(ResultsError, match="Cannot read the curves file"):
        read_curves(tmp_path / "missing.csv")


def test_the_plot_script_exports_the_curves_it_plots(sweep):
    root, _, _ = sweep
    script, csv_file = script_module("plot"), root / "docs" / "curves" / "sweep.csv"
    argv = [str(root / "a"), str(root / "b"), "--out", str(root / "out"), "--reps", "100"]
    with pytest.raises(SystemExit, match="--revision"):
        script.main([*argv, "--export", str(csv_file)])
    script.main([*argv, "--export", str(csv_file), "--revision", "aa6f8c3"])
    from_dirs = (root / "out" / "curves.md").read_text()
    script.main([str(csv_file), "--reps", "100"])  # plots the curves file beside itself
    from_file = (csv_file.parent / "curves.md").read_text()
    assert "7 runs (code revision aa6f8c3)." in from_file
    assert from_file.replace(" (code revision aa6f8c3)", "") == from_dirs


def test_a_sweep_in_progress_exports_and_plots_its_finished_runs_only(tmp_path, capsys):
    done = write_run(tmp_path / "s", "reacher_vertical", "td3", 0, [-60.0, -20.0], total_steps=1000)
    running = write_run(
        tmp_path / "s", "reacher_vertical", "td3", 1, [-60.0, -30.0], total_steps=5000
    )
    unknown = write_run(tmp_path / "s", "reacher_vertical", "td3", 2, [-60.0, -25.0])
    runs = {run.path: run for run in load_runs([tmp_path / "s"])}
    assert runs[done].finished and not runs[running].finished and runs[unknown].finished
    kept = {run.path for run in load_runs([tmp_path / "s"], finished_only=True)}
    assert kept == {done, unknown}
    csv_file = tmp_path / "curves.csv"
    argv = [str(tmp_path / "s"), "--out", str(tmp_path / "out"), "--reps", "100"]
    script_module("plot").main(
        [*argv, "--finished", "--export", str(csv_file), "--revision", "abc"]
    )
    assert f"left out, in progress: {running} (at 1000 of 5000)" in capsys.readouterr().out
    assert sorted(run.seed for run in read_curves(csv_file)) == [0, 2]
    assert "2 runs" in (tmp_path / "out" / "curves.md").read_text()
    # A curves file holds finished runs only.
    with pytest.raises(ResultsError, match="short of its total_steps"):
        write_curves(list(runs.values()), tmp_path / "all.csv", "abc")


def test_a_group_whose_runs_have_only_begun_writes_nothing(tmp_path, capsys):
    running = write_run(tmp_path / "s", "halfcheetah", "td3", 0, [-60.0, -30.0], total_steps=5000)
    curves, geometry, out = tmp_path / "c.csv", tmp_path / "g.csv", tmp_path / "out"
    argv = [str(tmp_path / "s"), "--out", str(out), "--finished", "--merge", "--revision", "abc"]
    script_module("plot").main([*argv, "--export", str(curves), "--geometry", str(geometry)])
    said = capsys.readouterr().out
    assert f"left out, in progress: {running} (at 1000 of 5000)" in said
    assert "no finished runs: no run has reached its total_steps, nothing written" in said
    assert not curves.exists() and not geometry.exists() and not out.exists()
    # A committed curves file to merge into: its runs are still plotted and the file kept.
    done = write_run(tmp_path / "d", "halfcheetah", "td3", 1, [-60.0, -20.0], total_steps=1000)
    script_module("plot").main(
        [str(done.parent), "--export", str(curves), "--revision", "abc", "--out", str(out)]
    )
    before = curves.read_bytes()
    script_module("plot").main([*argv, "--export", str(curves), "--reps", "100"])
    assert curves.read_bytes() == before and "1 runs" in (out / "curves.md").read_text()


def test_tables_say_how_many_random_steps_each_embedding_took():
    steps, values = np.array([0, 1000]), np.array([-50.0, -20.0])
    dyne = Curve(
        "halfcheetah", "DynE-TD3", steps, values, values, values, np.array([3, 3]), 400_000
    )
    td3 = Curve("halfcheetah", "TD3", steps, values, values, values, np.array([3, 3]), 0)
    table = markdown_table([td3, dyne], steps=(1000,))
    assert table.rstrip().endswith(
        "Random env steps before the first RL step (the embedding's dataset, not on the x-axis "
        "above): TD3 0; DynE-TD3 400k."
    )
    assert "Random env steps" not in markdown_table([td3], steps=(1000,))  # nothing to account
