"""The ν study read back (``dyne_torchrl.results.study``, ``sota_scripts/study.py``) from
hand-built trial directories: scores, unfinished trials, Optuna's record, the CSV and plot,
bad input."""

import csv
import math
import re
from pathlib import Path

import pytest
from hydra import compose, initialize_config_dir
from omegaconf import OmegaConf
from run_dirs import script_module

from dyne_torchrl.checkpoint import write_eval_log
from dyne_torchrl.config.naming import variant_name
from dyne_torchrl.results.study import (
    STUDY_COLUMNS,
    Trial,
    read_study,
    read_study_csv,
    study_summary,
    write_study_csv,
)
from dyne_torchrl.results.study_plot import plot_study
from dyne_torchrl.results.variants import ResultsError

ROOT = Path(__file__).resolve().parents[2]


def write_trial(
    sweep,
    number,
    history,
    kind="log",
    target="both",
    nu_d=1e-3,
    nu_e=1e-2,
    total_steps=300,
    eval_every=100,
    init_random_steps=0,
):
    """A trial directory as the Optuna sweeper leaves it: .hydra/{config,hydra,overrides}.yaml
    and, unless ``history`` is None, eval.csv."""
    trial = sweep / f"trial{number}"
    (trial / ".hydra").mkdir(parents=True)
    config = {
        "env": {"name": "reacher_vertical", "total_steps": 50_000, "eval_every": 1000},
        "agent": {"name": "dyne_td3", "init_random_steps": init_random_steps},
        "iso": {"kind": kind, "target": target, "decoder_coeff": nu_d, "encoder_coeff": nu_e},
        "embedding": {"dataset_size": 100_000, "k": 4, "decoder_seed": None},
        "seed": 100,
        "total_steps": total_steps,
        "eval_every": eval_every,
        # Saved unresolved by Hydra, and unresolvable outside a Hydra run: must not be read.
        "cache_dir": "${hydra:runtime.cwd}/.dyne_cache",
    }
    overrides = [f"iso={kind}", f"iso.target={target}", f"iso.decoder_coeff={nu_d}"]
    overrides += [f"iso.encoder_coeff={nu_e}", "seed=100", f"total_steps={total_steps}"]
    hydra = {"hydra": {"job": {"num": number}, "runtime": {"cwd": "${oc.env:NOWHERE}"}}}
    for name, content in (("config", config), ("hydra", hydra), ("overrides", overrides)):
        (trial / ".hydra" / f"{name}.yaml").write_text(OmegaConf.to_yaml(content))
    if history is not None:
        write_eval_log(trial, history)
    return trial


def write_results(sweep, best_value):
    results = {"name": "optuna", "best_params": {"iso": "log"}, "best_value": best_value}
    (sweep / "optimization_results.yaml").write_text(OmegaConf.to_yaml(results))


def test_a_trial_scores_its_mean_return_after_learning_begins(tmp_path):
    write_trial(tmp_path, 0, [(0, -90.0), (100, -40.0), (200, -30.0), (300, -20.0)])
    write_trial(
        tmp_path,
        1,
        [(0, -5.0), (100, -60.0), (200, -50.0), (300, -10.0)],
        init_random_steps=100,
        kind="iso",
        target="decoder",
    )
    write_results(tmp_path, -30.0)
    first, second = read_study(tmp_path)
    assert first.complete and first.score == pytest.approx(-30.0)  # step 0 apart
    assert first.final_return == -20.0 and first.evaluations == 4
    assert second.score == pytest.approx(-30.0)  # steps after init_random_steps = 100 only
    assert (first.kind, first.target, first.nu_d, first.nu_e) == ("log", "both", 1e-3, 1e-2)
    assert (first.seed, first.total_steps, first.run_dir) == (100, 300, "trial0")
    assert first.overrides() == (
        "iso=log iso.target=both iso.decoder_coeff=0.001 iso.encoder_coeff=0.01"
    )
    assert second.overrides() == "iso=iso iso.target=decoder iso.decoder_coeff=0.001"  # no ν_e


def test_unfinished_trials_are_listed_not_dropped(tmp_path):
    write_trial(tmp_path, 0, [(0, -90.0), (100, -40.0), (200, -30.0), (300, -20.0)])
    write_trial(tmp_path, 1, [(0, -90.0), (100, -40.0)])  # killed after its first segment
    write_trial(tmp_path, 2, None)  # made its directory, never evaluated
    write_trial(tmp_path, 3, [(0, -9.0), (100, -4.0)], total_steps=100, init_random_steps=100)
    trials = read_study(tmp_path)  # no optimization_results.yaml yet: the study is running
    assert [trial.number for trial in trials] == [0, 1, 2, 3]
    assert [trial.status for trial in trials] == [
        "complete",
        "incomplete: 2 of 4 evaluations",
        "not started: no eval.csv",
        "unscored: no evaluation after step 100",
    ]
    assert all(math.isnan(t.score) and math.isnan(t.final_return) for t in trials[1:])
    # Ended: ran its whole budget, scored or not; the two cut short say their study still ran.
    assert [trial.ended for trial in trials] == [True, False, False, True]


def test_a_best_score_that_optuna_did_not_record_is_refused(tmp_path):
    write_trial(tmp_path, 0, [(0, -90.0), (100, -40.0), (200, -30.0), (300, -20.0)])
    write_results(tmp_path, -12.5)
    with pytest.raises(ResultsError, match=r"best_value of -12\.5.*scores -30\.0.*trial 0"):
        read_study(tmp_path)


def test_the_csv_and_the_plot(tmp_path):
    sweep = tmp_path / "sweep"
    for number, (kind, target, nu_d) in enumerate(
        [("iso", "decoder", 1e-4), ("log", "both", 3e-2), ("harmonic", "both", 0.5)]
    ):
        history = [(0, -90.0), (100, -40.0 + number), (200, -30.0 - number), (300, -20.0)]
        write_trial(sweep, number, history, kind=kind, target=target, nu_d=nu_d)
    write_trial(sweep, 3, [(0, -90.0)])
    trials = read_study(sweep)
    csv_file = write_study_csv(trials, tmp_path / "docs" / "nu_study.csv")
    with open(csv_file, newline="") as handle:
        reader = csv.DictReader(handle)
        rows = list(reader)
    assert tuple(reader.fieldnames) == STUDY_COLUMNS
    assert [float(row["nu_d"]) for row in rows] == [1e-4, 3e-2, 0.5, 1e-3]  # exact: repr
    assert rows[0]["score"] == "-30.0" and rows[3]["score"] == ""  # NaN: an empty cell
    png = plot_study(trials, tmp_path / "docs" / "nu_study.png")
    assert png.read_bytes()[:8] == b"\x89PNG\r\n\x1a\n"
    assert sorted(p.name for p in png.parent.iterdir()) == ["nu_study.csv", "nu_study.png"]


def test_the_csv_reads_back_to_the_same_trials(tmp_path):
    sweep = tmp_path / "sweep"
    write_trial(sweep, 0, [(0, -90.0), (100, -40.0), (200, -30.0), (300, -20.0)], nu_d=0.0123)
    write_trial(sweep, 1, [(0, -90.0)], kind="iso", target="decoder")  # incomplete: NaN score
    trials = read_study(sweep, revision="aa6f8c3")
    first = write_study_csv(trials, tmp_path / "a.csv")
    back = read_study_csv(first)
    assert [(t.number, t.status, t.kind, t.target, t.nu_d) for t in back] == [
        (0, "complete", "log", "both", 0.0123),
        (1, "incomplete: 1 of 4 evaluations", "iso", "decoder", 1e-3),
    ]
    assert back[0].score == pytest.approx(-30.0) and math.isnan(back[1].score)
    assert back[0].revision == "aa6f8c3"
    # Every field survives: written again, the file is the same bytes.
    assert write_study_csv(back, tmp_path / "b.csv").read_bytes() == first.read_bytes()


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (lambda text: text.replace("trial,", "trail,", 1), "is not a study file: its header"),
        (lambda text: text.replace(",100,300,", ",100,3e2x,", 1), "line 2: invalid literal"),
        (lambda text: text.replace(",-30.0,", ",,", 1), "line 2: a complete trial without a "),
        (lambda text: text.replace("complete,", "stopped,", 1), "'stopped' with a score"),
        (lambda text: text.replace(",log,", ",logg,", 1), "line 2: kind 'logg' is none of"),
        (lambda text: text.rsplit(",", 1)[0] + "\n", "line 2: 13 cells expected"),
        (lambda text: text.rstrip("\n") + ",extra\n", "line 2: 13 cells expected"),
        (lambda text: text + text.split("\n", 1)[1], "line 3: trial 0 is listed twice"),
        (lambda text: text.split("\n")[0] + "\n", "lists no trial"),
    ],
    ids=[
        "header",
        "number",
        "complete without score",
        "score not complete",
        "kind",
        "short",
        "long",
        "twice",
        "empty",
    ],
)
def test_a_corrupt_study_csv_is_refused_naming_the_line(tmp_path, edit, message):
    write_trial(tmp_path / "sweep", 0, [(0, -90.0), (100, -40.0), (200, -30.0), (300, -20.0)])
    path = write_study_csv(read_study(tmp_path / "sweep"), tmp_path / "nu_study.csv")
    path.write_text(edit(path.read_text()))
    with pytest.raises(ResultsError, match=re.escape(message)):
        read_study_csv(path)


def trial(number, kind, target, nu_d, nu_e=math.nan, score=-12.0):
    return Trial(number, "complete", kind, target, nu_d, nu_e, 100, 25_000, 26, score, score,
                 f"trial{number}")  # fmt: skip


@pytest.mark.parametrize(
    ("tuned", "name"),
    [
        (
            trial(3, "log", "both", 0.012345678, 0.00041),
            "iso-log-enc-TD3 (ν_d=0.0123457, ν_e=0.00041)",
        ),
        (trial(4, "harmonic", "decoder", 0.1, 0.5), "iso-harmonic-TD3 (ν_d=0.1)"),
        (trial(5, "iso", "encoder", 0.2, 3.3e-5), "iso-enc-only-TD3 (ν_e=3.3e-05)"),
        # A hair from Table 1's ν_d: rerun at 0.0001 (6 digits), so named as Table 1's.
        (trial(6, "iso", "decoder", 1e-4 * (1 + 1e-9)), "iso-TD3"),
    ],
    ids=["log both", "harmonic decoder", "iso encoder", "Table 1's"],
)
def test_a_trials_variant_is_the_name_its_reruns_get(tuned, name):
    assert tuned.variant() == name
    # The rerun's config, composed from the overrides study.py writes in its job file.
    overrides = ["agent=dyne_td3", "total_steps=50000", *tuned.overrides().split(), "seed=4"]
    with initialize_config_dir(str(ROOT / "conf"), version_base=None):
        assert variant_name(compose("config", overrides=overrides)) == name


def test_the_summary_names_the_best_of_each_kind_and_its_reruns():
    trials = [
        trial(0, "none", "decoder", 1e-3, score=-11.0),
        trial(1, "log", "both", 0.02, 0.003, score=-10.5),
        trial(2, "log", "decoder", 0.5, score=-13.0),
        trial(3, "harmonic", "decoder", 0.1, score=-12.5),
    ]
    text = study_summary(trials, top=2)
    rows = [line for line in text.splitlines() if line.startswith("| ")]
    assert rows[1].startswith("| 1 | 1 | log | both | 0.02 | 0.003 | -10.50 |")
    assert rows[2].startswith("| 2 | 0 | none |") and len(rows) == 1 + 2 + 1 + 3  # top 2; 3 kinds
    assert "4 of 4 trials complete (seed 100, 25000 steps)" in text
    assert rows[-3] == "| DynE-TD3 (no regularizer) | 0 | -11.00 | DynE-TD3 | `iso=none` |"
    assert rows[-2] == (
        "| iso-log (best overall) | 1 | -10.50 | iso-log-enc-TD3 (ν_d=0.02, ν_e=0.003) "
        "| `iso=log iso.target=both iso.decoder_coeff=0.02 iso.encoder_coeff=0.003` |"
    )
    assert rows[-1].startswith("| iso-harmonic | 3 | -12.50 | iso-harmonic-TD3 (ν_d=0.1) |")


def test_the_script_prints_the_best_as_overrides(tmp_path, capsys):
    write_trial(
        tmp_path, 0, [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)], nu_d=0.0123, nu_e=4e-4
    )
    write_trial(tmp_path, 1, [(0, -9.0), (100, -8.0), (200, -7.0), (300, -6.0)], kind="iso")
    script_module("study").main([str(tmp_path), "--out", str(tmp_path / "out" / "nu_study")])
    printed = capsys.readouterr().out
    assert "| 1 | 0 | log | both | 0.0123 | 0.0004 | -3.00 | -2.00 |" in printed
    best = "iso=log iso.target=both iso.decoder_coeff=0.0123 iso.encoder_coeff=0.0004"
    assert f"Best overall (trial 0, score -3.00): {best}" in printed
    assert "Best of iso=iso (trial 1, score -7.00): iso=iso iso.target=both" in printed
    assert (tmp_path / "out" / "nu_study.csv").is_file()


def test_the_script_writes_the_reruns_of_the_best_of_each_kind(tmp_path, capsys):
    write_trial(tmp_path, 0, [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)], nu_d=0.0123)
    write_trial(tmp_path, 1, [(0, -9.0), (100, -8.0), (200, -7.0), (300, -6.0)], kind="iso")
    write_trial(tmp_path, 2, [(0, -9.0), (100, -5.0), (200, -5.0), (300, -5.0)], kind=None)
    jobs = tmp_path / "tuned.jobs"
    argv = [str(tmp_path), "--out", str(tmp_path / "out" / "nu_study"), "--jobs", str(jobs)]
    with pytest.raises(SystemExit) as exit_:  # --runs-dir missing
        script_module("study").main(argv)
    assert exit_.value.code == 2 and "--jobs and --runs-dir go together" in capsys.readouterr().err
    script_module("study").main([*argv, "--runs-dir", "/runs"])
    lines = jobs.read_text().splitlines()
    assert "Wrote 20 reruns" in capsys.readouterr().out  # 2 kinds (not none) x 10 seeds
    assert lines[0] == (
        "dyne_td3 /runs/tuned_iso/seed0 env=reacher_vertical obs=state agent=dyne_td3 "
        "total_steps=50000 iso=iso iso.target=both iso.decoder_coeff=0.001 "
        "iso.encoder_coeff=0.01 seed=0"
    )
    assert lines[19].startswith("dyne_td3 /runs/tuned_log/seed9 ")
    assert "iso=log iso.target=both iso.decoder_coeff=0.0123" in lines[19]


def test_the_reruns_from_the_committed_history_are_those_from_the_trials(tmp_path, capsys):
    """On a machine without the trials (a new one), the reruns come from the study's CSV: the
    same best of each kind to the last digit of ν, the CSV read and never rewritten."""
    sweep = tmp_path / "sweep"
    nu = 3.563491324493146e-05  # trial 8's: a ν that a short float format would change
    write_trial(sweep, 0, [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)], nu_d=0.0123)
    write_trial(sweep, 1, [(0, -9.0), (100, -7.0), (200, -7.0), (300, -7.0)], kind="iso", nu_d=nu)
    # iso's runner-up by 3e-9: a score rounded on the way through the CSV would tie or swap them.
    late = [(0, -9.0), (100, -7.000000003), (200, -7.0), (300, -7.0)]
    write_trial(sweep, 2, late, kind="iso", nu_d=3.563491324493147e-05)
    study = script_module("study")
    from_trials, from_csv = tmp_path / "a.jobs", tmp_path / "b.jobs"
    history = tmp_path / "docs" / "nu_study"
    study.main([str(sweep), "--out", str(history), "--jobs", str(from_trials), "--runs-dir", "/r"])
    capsys.readouterr()
    history.with_name("nu_study.png").unlink()  # the CSV's copy alone, as docs/ commits it
    csv_file = history.with_name("nu_study.csv")
    written, inode = csv_file.read_bytes(), csv_file.stat().st_ino
    study.main([str(csv_file), "--jobs", str(from_csv), "--runs-dir", "/r"])
    assert from_csv.read_text() == from_trials.read_text()
    assert f"iso=iso iso.target=both iso.decoder_coeff={nu:g} " in from_csv.read_text()
    assert "Best of iso=iso (trial 1, score -7.00)" in capsys.readouterr().out
    assert csv_file.stat().st_ino == inode and csv_file.read_bytes() == written  # not rewritten
    alias = tmp_path / "docs" / ".." / "docs" / "nu_study"
    for extra, message in (
        (["--ledger", str(tmp_path / "l.csv")], "give its sweep directory, not a CSV"),
        (["--revision", "abc1234"], "a study CSV records each"),
        (["--out", str(alias)], "would write over its input"),
    ):
        with pytest.raises(SystemExit) as exit_:
            study.main([str(csv_file), *extra])
        assert exit_.value.code == 2 and message in capsys.readouterr().err
    assert csv_file.stat().st_ino == inode and not history.with_name("nu_study.png").exists()
    with pytest.raises(SystemExit) as exit_:  # a mistyped path is not taken for a sweep directory
        study.main([str(tmp_path / "docs" / "nu_stdy.csv"), "--jobs", "x", "--runs-dir", "/r"])
    assert exit_.value.code == 2 and "no such study CSV" in capsys.readouterr().err


def test_a_history_written_while_the_study_ran_gives_no_reruns(tmp_path, capsys):
    """A CSV with a trial cut short is not an ended study's: its best may not be the study's."""
    write_trial(tmp_path / "sweep", 0, [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)])
    write_trial(tmp_path / "sweep", 1, [(0, -9.0), (100, -4.0)], kind="iso")
    study = script_module("study")
    study.main([str(tmp_path / "sweep"), "--out", str(tmp_path / "nu_study")])
    capsys.readouterr()
    jobs = tmp_path / "tuned.jobs"
    with pytest.raises(SystemExit) as exit_:
        study.main([str(tmp_path / "nu_study.csv"), "--jobs", str(jobs), "--runs-dir", "/r"])
    err = capsys.readouterr().err
    assert exit_.value.code == 2 and "was written while its study ran (trial 1: incomplete" in err
    assert "once the study has ended" in err and not jobs.exists()


@pytest.mark.parametrize(
    ("make", "message"),
    [
        (lambda sweep: None, r"holds no trial: .*hydra/sweeper=optuna_nu"),
        (
            lambda sweep: (write_trial(sweep, 0, None) / "eval.csv").write_text("step,ret\n0,1\n"),
            r"trial0/eval\.csv is corrupt .*Remove that run or run it again",
        ),
    ],
    ids=["not a sweep", "corrupt eval.csv"],
)
def test_the_script_refuses_bad_input_with_status_2(tmp_path, capsys, make, message):
    make(tmp_path)
    with pytest.raises(SystemExit) as exit_:
        script_module("study").main([str(tmp_path), "--out", str(tmp_path / "nu_study")])
    assert exit_.value.code == 2
    assert re.search(message, capsys.readouterr().err)
    assert not (tmp_path / "nu_study.csv").exists()


def test_the_ledger_keeps_complete_trials_and_refuses_a_study_that_replays_otherwise(
    tmp_path, capsys
):
    sweep, ledger = tmp_path / "study", tmp_path / "ledger.csv"
    done = [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)]
    write_trial(sweep, 0, done, nu_d=0.0123)
    write_trial(sweep, 1, done[:2], kind="iso")  # still running: not in the ledger yet
    argv = [str(sweep), "--out", str(tmp_path / "progress"), "--ledger", str(ledger)]
    script_module("study").main(argv)
    assert "Ledger " in capsys.readouterr().out
    first = read_study_csv(ledger)
    assert [t.number for t in first] == [0] and first[0].score == -3.0
    # A new machine: trial 0's directory is gone, the study replays from the start. A replayed
    # trial that has not finished yet only has to agree on its settings; once both trials end,
    # trial 0 must score as recorded and trial 1 joins.
    for name in ("trial0", "trial1"):
        for path in sorted((sweep / name).rglob("*"), reverse=True):
            path.rmdir() if path.is_dir() else path.unlink()
        (sweep / name).rmdir()
    write_trial(sweep, 0, done[:1], nu_d=0.0123)
    script_module("study").main(argv)
    assert "No trial under" in capsys.readouterr().out  # none complete here: not an error
    assert read_study_csv(ledger) == first
    (sweep / "trial0" / "eval.csv").unlink()
    write_eval_log(sweep / "trial0", done)
    write_trial(sweep, 1, done, kind="iso")
    script_module("study").main(argv)
    assert [t.number for t in read_study_csv(ledger)] == [0, 1]
    assert read_study_csv(ledger)[0] == first[0]


@pytest.mark.parametrize(
    ("history", "nu_d", "message"),
    [
        (None, 0.02, r"nu_d 0\.02 here, 0\.0123 recorded"),  # another draw, not yet run
        (
            [(0, -9.0), (100, -4.0), (200, -3.5), (300, -2.0)],
            0.0123,
            r"score -3\.16+\d* here, -3\.0 recorded",
        ),
    ],
    ids=["other settings", "other result"],
)
def test_a_replay_that_is_not_the_recorded_study_is_refused(
    tmp_path, capsys, history, nu_d, message
):
    ledger = tmp_path / "ledger.csv"
    write_trial(tmp_path / "a", 0, [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)], nu_d=0.0123)
    write_study_csv(read_study(tmp_path / "a"), ledger)
    before = ledger.read_text()
    write_trial(tmp_path / "b", 0, history, nu_d=nu_d)
    argv = [str(tmp_path / "b"), "--out", str(tmp_path / "progress"), "--ledger", str(ledger)]
    with pytest.raises(SystemExit) as exit_:
        script_module("study").main(argv)
    assert exit_.value.code == 2
    err = capsys.readouterr().err
    assert re.search(message, err) and "replays another study" in err
    assert ledger.read_text() == before


@pytest.mark.parametrize(
    ("edit", "message"),
    [
        (
            lambda text: text.replace(",complete,", ",incomplete: 2 of 4 evaluations,").replace(
                ",-3.0,-2.0,", ",,,"
            ),
            r"holds trials that are not complete \(\[0\]\).*git checkout -- ",
        ),
        (
            lambda text: text.replace(",complete,", ",complete,extra,"),
            r"cells expected.*git checkout",
        ),
    ],
    ids=["an unfinished row", "a corrupt row"],
)
def test_a_ledger_that_study_py_did_not_write_is_refused_with_the_fix(
    tmp_path, capsys, edit, message
):
    ledger = tmp_path / "ledger.csv"
    write_trial(tmp_path / "a", 0, [(0, -9.0), (100, -4.0), (200, -3.0), (300, -2.0)])
    write_study_csv(read_study(tmp_path / "a"), ledger)
    ledger.write_text(edit(ledger.read_text()))
    before = ledger.read_text()
    argv = [str(tmp_path / "a"), "--out", str(tmp_path / "progress"), "--ledger", str(ledger)]
    with pytest.raises(SystemExit) as exit_:
        script_module("study").main(argv)
    assert exit_.value.code == 2 and re.search(message, capsys.readouterr().err)
    assert ledger.read_text() == before
