"""The marked tables of markdown files (``dyne_torchrl.results.report``,
``sota_scripts/tables.py``): every table in docs/ is what its committed curves files make, and the
machinery on synthetic runs."""

from pathlib import Path

import pytest
from run_dirs import script_module, write_run

from dyne_torchrl.results.aggregates import statistics_table
from dyne_torchrl.results.curve_table import markdown_table
from dyne_torchrl.results.curves import learning_curves
from dyne_torchrl.results.decoder_null import null_table
from dyne_torchrl.results.report import (
    TABLE_OPTIONS,
    marked_tables,
    marker_options,
    regenerate,
    stale_intervals,
    update_tables,
)
from dyne_torchrl.results.runs import find_runs, shifted, write_curves
from dyne_torchrl.results.study import Trial, study_summary, write_study_csv
from dyne_torchrl.results.variants import ResultsError
from dyne_torchrl.results.verdicts import Claim, equivalence_table, verdict_table

ROOT = Path(__file__).resolve().parents[2]
REPS = 200


def test_every_marked_table_in_docs_is_what_its_curves_files_make():
    for path in sorted((ROOT / "docs").rglob("*.md")):
        text = path.read_text()
        assert regenerate(text, path.parent) == text, (
            f"{path}: a marked table differs from what its curves files make; run "
            "python sota_scripts/tables.py and commit the result (or the curves file)."
        )
        assert stale_intervals(text) == [], (
            f"{path}: its prose cites intervals that no marked table prints (copied from an "
            "older table): copy them anew from the tables (python sota_scripts/tables.py)."
        )


@pytest.fixture
def doc(tmp_path):
    """A markdown file with a table of each kind over a committed curves file of 3 seeds."""
    for seed in range(3):
        write_run(tmp_path / "runs", "reacher_vertical", "td3", seed, [-90.0, -20.0 - seed])
        for draw in (None, 1, 2):
            last = -12.0 - seed + (draw or 0) / 2
            write_run(
                tmp_path / "runs", "reacher_vertical", "dyne_td3", seed, [-50.0, last],
                decoder_seed=draw,
            )  # fmt: skip
        write_run(
            tmp_path / "runs", "reacher_vertical", "dyne_td3", seed, [-40.0, -9.0], kind="iso"
        )
    write_curves(find_runs([tmp_path / "runs"]), tmp_path / "docs" / "curves" / "v.csv", "aa6f8c3")
    path = tmp_path / "docs" / "RESULTS.md"
    path.write_text(
        "# Results\n\nProse stays.\n\n"
        "<!-- table:v_curves kind=curves source=curves/v.csv steps=0,1000 -->\n"
        "<!-- /table:v_curves -->\n\nMore prose.\n\n"
        f"<!-- table:v_stats kind=statistics source=curves/v.csv reps={REPS} -->\n"
        "stale text\n<!-- /table:v_stats -->\n\n"
        f"<!-- table:v_null kind=null source=curves/v.csv reps={REPS} baseline=DynE-TD3 -->\n"
        "<!-- /table:v_null -->\n"
    )
    return tmp_path, path


def test_marked_tables_are_made_from_their_curves_file(doc):
    root, path = doc
    assert update_tables([path]) == [path]
    text = path.read_text()
    assert marked_tables(text) == ["v_curves", "v_stats", "v_null"]
    assert text.startswith("# Results\n\nProse stays.\n\n") and "\n\nMore prose.\n\n" in text
    assert "stale text" not in text
    runs = find_runs([root / "runs"])  # the same tables as from the run directories
    source = "From curves/v.csv: 15 runs (code revision aa6f8c3).\n\n"
    curves = markdown_table(learning_curves(runs), [0, 1000])
    assert f"kind=curves source=curves/v.csv steps=0,1000 -->\n\n{source}{curves}\n<!--" in text
    assert f"{source}{statistics_table(runs, reps=REPS)}\n<!-- /table:v_stats -->" in text
    assert f"{source}{null_table(runs, reps=REPS)}\n<!-- /table:v_null -->" in text
    # Made again, nothing changes; a number typed over is found and put back.
    assert update_tables([path], check=True) == []
    path.write_text(text.replace("| -9.00 [-9.00, -9.00] |", "| -8.00 [-9.00, -9.00] |"))
    assert update_tables([path], check=True) == [path]
    assert update_tables([path]) == [path] and path.read_text() == text


def test_a_curves_table_can_count_interaction(doc):
    root, path = doc
    path.write_text(
        "<!-- table:c kind=curves source=curves/v.csv steps=1000,401000 interaction=true -->\n"
        "<!-- /table:c -->\n"
    )
    update_tables([path])
    runs = [shifted(run) for run in find_runs([root / "runs"])]
    assert markdown_table(learning_curves(runs), [1000, 401000]) in path.read_text()
    assert "TD3's at 0" in path.read_text()


def test_a_marker_can_take_some_of_its_files_variants(doc):
    root, path = doc
    path.write_text(
        "<!-- table:c kind=curves source=curves/v.csv steps=0,1000 'variants=TD3; iso-TD3' -->\n"
        "<!-- /table:c -->\n"
        f"<!-- table:n kind=null source=curves/v.csv reps={REPS} baseline=DynE-TD3 "
        "'variants=iso-TD3;DynE-TD3;DynE-TD3 (null)' -->\n<!-- /table:n -->\n"
    )
    update_tables([path])
    text = path.read_text()
    runs = find_runs([root / "runs"])
    some = [run for run in runs if run.variant in ("TD3", "iso-TD3")]
    assert "From curves/v.csv: 6 runs" in text
    assert markdown_table(learning_curves(some), [0, 1000]) in text
    curves_part, null_part = text.split("<!-- table:n")
    assert "| DynE-TD3 |" not in curves_part
    # Without TD3 the null table has no TD3 row; with all of DynE-TD3's draws, the same effects.
    nulls = [run for run in runs if run.variant != "TD3"]
    assert null_table(nulls, reps=REPS) in null_part and "| TD3 |" not in null_part
    path.write_text(
        "<!-- table:c kind=curves source=curves/v.csv variants=TD4 -->\n<!-- /table:c -->\n"
    )
    with pytest.raises(
        ResultsError, match=r"variants=TD4: no such variant in curves/v.csv; it holds TD3;"
    ):
        update_tables([path])


def test_a_statistics_table_at_equal_interaction_scores_one_span_of_env_steps(tmp_path):
    # TD3 evaluated at raw steps 0-402k, DynE-TD3 at 0-2k after its 400k random steps: over env
    # steps 400k-402k TD3 scores its three evaluations there, DynE-TD3 its two after learning
    # began (its untrained actor, at env step 400k, stays unscored).
    runs = tmp_path / "runs"
    td3 = [[-30.0, -20.0, -16.0], [-34.0, -22.0, -18.0]]
    dyne = [[-70.0, -18.0, -12.0], [-60.0, -16.0, -10.0]]
    for seed in range(2):
        steps = [0, 400_000, 401_000, 402_000]
        write_run(runs, "reacher_vertical", "td3", seed, [-90.0, *td3[seed]], steps=steps)
        write_run(runs, "reacher_vertical", "dyne_td3", seed, dyne[seed])
    write_curves(find_runs([runs]), tmp_path / "v.csv", "aa6f8c3")
    path = tmp_path / "R.md"
    path.write_text(
        f"<!-- table:s kind=statistics source=v.csv interaction=true since=400000 "
        f"until=402000 baseline=TD3 reps={REPS} -->\n<!-- /table:s -->\n"
    )
    update_tables([path])
    text = path.read_text()
    assert "At equal interaction" in text
    assert "Scores over evaluations from step 400000 to 402000." in text
    # Scores: TD3 -22 and -24.67, DynE-TD3 -15 and -13; paired Δ +7 and +11.67: mean +9.33.
    row = next(line for line in text.splitlines() if line.startswith("| DynE-TD3 |"))
    assert "| 9.33 [7.00, 11.67] (n=2) |" in row
    assert "| -14.00 [-15.00, -13.00] |" in row  # the mean score; the IQM of two is their mean
    assert "a pair shares its seed, not its evaluation episodes" in text
    assert "same dataset and evaluation episodes" not in text
    # In RL steps, the default, TD3 runs to 402k and DynE-TD3 to 2k: the shorter are left out.
    path.write_text(path.read_text().replace(" since=400000 until=402000", ""))
    update_tables([path])
    assert "Scores over" not in path.read_text()  # no span given: none said
    path.write_text(path.read_text().replace(" interaction=true", ""))
    update_tables([path])
    text = path.read_text()
    assert "At equal interaction" not in text and "same dataset and evaluation episodes" in text
    assert "Left out, shorter than the others" in text and "| DynE-TD3 |" not in text


def test_a_study_table_and_its_tuned_claims(doc):
    root, path = doc
    trials = [
        Trial(0, "complete", "iso", "decoder", 0.02, float("nan"), 100, 300, 2, -9.5, -9.0, "t0"),
        Trial(1, "complete", "log", "both", 0.3, 1e-4, 100, 300, 2, -11.0, -10.0, "t1"),
    ]
    write_study_csv(trials, root / "docs" / "study" / "nu_study.csv")
    path.write_text(
        "<!-- table:s kind=study source=study/nu_study.csv top=1 -->\n<!-- /table:s -->\n"
        f"<!-- table:v kind=verdict source=curves/v.csv reps={REPS} study=study/nu_study.csv "
        '"claims=iso-TD3: Fig. 4" -->\n<!-- /table:v -->\n'
    )
    update_tables([path])
    text = path.read_text()
    # The summary's table starts a line (markdown renders no table after text on its line).
    assert f"From study/nu_study.csv.\n\n{study_summary(trials, 1)}\n<!-- /table:s -->" in text
    claims = [
        Claim("iso-TD3", "Fig. 4"),  # the typed claims first, then the study's
        Claim("iso-TD3 (ν_d=0.02)", "tuned iso (study trial 0, best overall)"),
        Claim("iso-log-enc-TD3 (ν_d=0.3, ν_e=0.0001)", "tuned iso-log-enc (study trial 1)"),
    ]
    verdicts = verdict_table(find_runs([root / "runs"]), claims, reps=REPS)
    assert f"(code revision aa6f8c3).\n\n{verdicts}\n<!-- /table:v -->" in text


def test_an_equivalence_table_is_made_from_its_marker(doc):
    root, path = doc
    path.write_text(
        f"<!-- table:e kind=equivalence source=curves/v.csv reps={REPS} "
        '"pairs=iso-TD3 ~ DynE-TD3: Fig. 5" -->\n<!-- /table:e -->\n'
    )
    update_tables([path])
    table = equivalence_table(find_runs([root / "runs"]), "iso-TD3 ~ DynE-TD3: Fig. 5", reps=REPS)
    assert "| Fig. 5 | iso-TD3 − DynE-TD3 | 3 |" in table and "3 < 5 seeds" in table
    assert f"(code revision aa6f8c3).\n\n{table}\n<!-- /table:e -->" in path.read_text()


@pytest.mark.parametrize(
    ("options", "message"),
    [
        ("kind=plot source=a.csv", "kind must be one of curves, statistics, null"),
        ("kind=curves", "a curves table takes source="),
        ("kind=null source=a.csv interaction=true", "not interaction"),
        ("kind=null source=a.csv include_baseline=yes", "expected true or false"),
        ("kind=curves source=a.csv steps=1k", "could not convert"),
        ("kind=verdict source=a.csv", "a verdict table needs claims="),
        ("kind=equivalence source=a.csv", "an equivalence table needs pairs="),
        ("kind=equivalence source=a.csv claims=x", "not claims"),
        ("kind=study source=a.csv claims=x", "a study table takes source= and top; not claims"),
        ("kind=verdict source=a.csv claims=x include_baseline=true", "not include_baseline"),
    ],
)
def test_a_bad_marker_is_named(options, message):
    with pytest.raises(ResultsError, match=message):
        marker_options("t", options)


def test_marker_options_are_read_by_kind():
    options = marker_options("t", "kind=null source=a.csv,b.csv 'baseline=DynE-SAC (α_0=0.05)'")
    assert options == {"kind": "null", "source": "a.csv,b.csv", "baseline": "DynE-SAC (α_0=0.05)"}
    options = marker_options("t", "kind=curves source=a.csv steps=1e3,5000 since=1000")
    assert options["steps"] == [1000, 5000] and options["since"] == 1000
    assert set(TABLE_OPTIONS["null"]) > set(TABLE_OPTIONS["statistics"]) - {"interaction"}


def test_a_missing_curves_file_or_closing_marker_names_the_markdown_file(tmp_path):
    path = tmp_path / "a.md"
    path.write_text("<!-- table:t kind=curves source=gone.csv -->\n<!-- /table:t -->\n")
    with pytest.raises(ResultsError, match=f"{path}: Cannot read the curves file"):
        update_tables([path])
    path.write_text("<!-- table:t kind=curves source=gone.csv -->\n<!-- /table:u -->\n")
    with pytest.raises(ResultsError, match=f"{path}: table t: no closing"):
        update_tables([path])


def test_prose_that_cites_an_interval_no_table_prints_is_found():
    table = (
        "<!-- table:t kind=curves source=c.csv -->\n| -0.03 [-0.38, +0.31] | 13.6 [10.4, 15.6] |"
        "\n<!-- /table:t -->"
    )
    text = (
        "# Results\n\nBefore any section: 9.9 [1.0, 2.0] is not checked.\n\n"
        "## Checked\n\nThe effect is -0.03 [-0.38, 0.31] (+ aside), \u22120.03 [\u22120.38,\n"
        "+0.31] (wrapped, a Unicode minus) and 13.6 [10.4, 15.6]; it was -0.05 [-0.38,\n+0.31]"
        " and not +0.03 [-0.38, +0.31] (a sign flip).\n\n"
        f"{table}\n\n## A copied table, not checked\n\nIt said 1.5 [1.0, 2.0].\n"
    )
    assert stale_intervals(text) == [
        ("## Checked", "-0.05 [-0.38, 0.31]"),
        ("## Checked", "0.03 [-0.38, 0.31]"),
    ]
    # The table's own cells are not prose, and fixed citations clear it.
    fixed = text.replace("was -0.05", "was -0.03").replace("not +0.03", "not -0.03")
    assert stale_intervals(fixed) == []


def test_the_tables_script(doc, capsys):
    _, path = doc
    script = script_module("tables")
    with pytest.raises(SystemExit) as stopped:
        script.main([str(path), "--check"])
    assert stopped.value.code == 1 and f"differs: {path}" in capsys.readouterr().out
    script.main([str(path)])
    assert f"updated: {path}" in capsys.readouterr().out
    script.main([str(path), "--check"])  # nothing differs: no exit
    # Prose citing an interval the tables no longer print fails the check, naming it.
    path.write_text(path.read_text().replace("More prose.", "## Cited\n\nIt was 1.0 [0.5, 2.0]."))
    with pytest.raises(SystemExit) as stopped:
        script.main([str(path), "--check"])
    out = capsys.readouterr().out
    assert stopped.value.code == 1 and "stale: " in out and "1.0 [0.5, 2.0] is in no marked" in out
    path.write_text("<!-- table:t kind=curves -->\n<!-- /table:t -->\n")
    with pytest.raises(SystemExit, match="takes source="):
        script.main([str(path)])
