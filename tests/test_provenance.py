"""The code revision a run records (``dyne_torchrl.provenance``) and what reads it back: a git
work tree's commit, dirty or not; a run directory's record in its curves file; a caller's name
for the revision checked against the record (``dyne_torchrl.runs``)."""

import json
import os
import shutil
import subprocess

import pytest
from test_results import write_run

from dyne_torchrl.provenance import DIRTY, code_revision, same_code
from dyne_torchrl.runs import find_runs, names_revision, read_curves, write_curves
from dyne_torchrl.variants import ResultsError

needs_git = pytest.mark.skipif(shutil.which("git") is None, reason="git is not installed")


def git(root, *args):
    names = {
        f"GIT_{who}_{what}": "t" for who in ("AUTHOR", "COMMITTER") for what in ("NAME", "EMAIL")
    }
    env = {**os.environ, **names, "GIT_CONFIG_GLOBAL": "/dev/null"}
    done = subprocess.run(["git", "-C", str(root), *args], capture_output=True, text=True,
                          check=True, env=env)  # fmt: skip
    return done.stdout.strip()


@needs_git
def test_a_checkout_names_its_commit_and_says_when_it_is_dirty(tmp_path):
    root = tmp_path / "repo"
    root.mkdir()
    git(root, "init", "-q")
    # code_revision caches its answer per folder (a run asks once); __wrapped__ asks again.
    revision = code_revision.__wrapped__
    assert revision(root) == ""  # no commit yet: nothing to name
    (root / "module.py").write_text("x = 1\n")
    git(root, "add", "module.py")
    git(root, "commit", "-qm", "first")
    head = git(root, "rev-parse", "HEAD")
    assert len(head) == 40 and revision(root) == head
    (root / "build.log").write_text("untracked output\n")  # untracked files are not the code
    assert revision(root) == head
    (root / "module.py").write_text("x = 2\n")  # a tracked file edited: no commit holds it
    assert revision(root) == head + DIRTY
    # A folder inside a work tree (a venv's site-packages in a project) is not its checkout.
    (root / "site-packages").mkdir()
    assert revision(root / "site-packages") == ""
    assert revision(tmp_path) == ""  # not a repository at all


def test_unknown_code_is_never_a_mismatch_and_never_a_match():
    assert same_code("abc", "abc") and not same_code("abc", "abd")
    assert same_code("", "abc") and same_code("abc", "")
    head = "aa6f8c3" + "0" * 33
    assert names_revision(head, "aa6f8c3") and names_revision(head, "AA6F8C3")
    assert not names_revision(head, "aa6f8c") and not names_revision(head, "bb6f8c3")
    assert not names_revision(head + DIRTY, "aa6f8c3")  # a dirty tree is not that commit
    assert names_revision(head + DIRTY, head + DIRTY)
    assert names_revision("", "aa6f8c3") and not names_revision(head, "")


def _record(run_dir, code):
    """A checkpoint directory whose manifest records ``code``, as the run loop writes it."""
    (run_dir / "checkpoint").mkdir()
    (run_dir / "checkpoint" / "state.pt").write_bytes(b"")
    manifest = {"format": 2, "code": code, "config": {}, "replay": {}, "replay_written": 0}
    (run_dir / "checkpoint" / "manifest.json").write_text(json.dumps(manifest))


def test_a_curves_file_takes_each_runs_revision_from_its_checkpoint(tmp_path):
    head, other = "aa6f8c3" + "1" * 33, "bb" * 20
    recorded = write_run(tmp_path / "runs", "reacher_vertical", "td3", 0, [-90.0, -20.0])
    _record(recorded, [[0, head]])
    old = write_run(tmp_path / "runs", "reacher_vertical", "td3", 1, [-90.0, -21.0])  # no record
    runs = find_runs([tmp_path / "runs"])
    assert [run.revision for run in runs] == [head, ""]
    # The old run needs a name; a name is the recorded run's only where it names its record.
    with pytest.raises(ResultsError, match=r"No code revision for TD3 seed 1"):
        write_curves(runs, tmp_path / "a.csv")
    back = read_curves(write_curves(runs, tmp_path / "a.csv", "aa6f8c3"))
    assert [run.revision for run in back] == ["aa6f8c3", "aa6f8c3"]
    back = read_curves(write_curves(runs, tmp_path / "a.csv", "bb6f8c3"))
    assert [run.revision for run in back] == [head, "bb6f8c3"]  # the record wins
    # A run resumed under other code records both, and a short name names neither.
    _record(old, [[0, head], [1000, other]])
    runs = find_runs([tmp_path / "runs"])
    assert runs[1].revision == f"{head}+{other}"
    back = read_curves(write_curves(runs, tmp_path / "b.csv", "aa6f8c3"))
    assert [run.revision for run in back] == ["aa6f8c3", f"{head}+{other}"]


def test_an_unreadable_record_is_refused_naming_the_file(tmp_path):
    run_dir = write_run(tmp_path, "reacher_vertical", "td3", 0, [-90.0, -20.0])
    _record(run_dir, [[0, "x"]])
    (run_dir / "checkpoint" / "manifest.json").write_text('{"code": [[0, "x"]')
    with pytest.raises(ResultsError, match=r"checkpoint/manifest\.json cannot be read"):
        find_runs([tmp_path])
