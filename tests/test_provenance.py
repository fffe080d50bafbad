"""The code revision a run records (``dyne_torchrl.provenance``) and what reads it back: a git
work tree's commit, dirty or not; a run directory's record in its curves file; a caller's name
for the revision checked against the record (``dyne_torchrl.results.runs``)."""

import json
import os
import re
import shutil
import subprocess

import pytest
from run_dirs import write_run

from dyne_torchrl.checkpoint import file_sha256
from dyne_torchrl.provenance import DIRTY, _revision, is_commit, same_code
from dyne_torchrl.results.runs import find_runs, names_revision, read_curves, write_curves
from dyne_torchrl.results.variants import ResultsError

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
def test_a_checkout_names_its_commit_and_how_its_code_differs_from_it(tmp_path):
    root = tmp_path / "repo"
    (root / "dyne_torchrl").mkdir(parents=True)
    git(root, "init", "-q")
    # _revision caches its answer per folder (a run asks once); __wrapped__ asks again.
    revision = _revision.__wrapped__
    assert revision(root)[0] == "" and "has no commit yet" in revision(root)[1]
    code, notes = root / "dyne_torchrl" / "module.py", root / "RESULTS.md"
    code.write_text("x = 1\n")
    notes.write_text("results\n")
    git(root, "add", ".")
    git(root, "commit", "-qm", "first")
    head = git(root, "rev-parse", "HEAD")
    assert len(head) == 40 and revision(root) == (head, "")
    notes.write_text("more results\n")  # docs are not the code a run executes
    (root / "build.log").write_text("untracked output\n")
    assert revision(root) == (head, "")
    code.write_text("x = 2\n")  # the code edited: no commit holds it; the edit is named
    edited, _ = revision(root)
    assert re.fullmatch(rf"{head}{re.escape(DIRTY)}[0-9a-f]{{12}}", edited)
    assert revision(root)[0] == edited  # the same edit, the same code
    code.write_text("x = 3\n")
    assert revision(root)[0] not in (edited, head)
    code.write_text("x = 1\n")  # back to the commit
    (root / "dyne_torchrl" / "new.py").write_text("y = 1\n")  # a new module is code too
    assert revision(root)[0].startswith(head + DIRTY)
    # A folder inside a work tree (a venv's site-packages in a project) is not its checkout.
    (root / "site-packages").mkdir()
    assert revision(root / "site-packages")[0] == ""
    assert "is not the top of a git work tree" in revision(root / "site-packages")[1]
    assert revision(tmp_path)[0] == "" and "is not a git checkout" in revision(tmp_path)[1]


@needs_git
def test_git_is_asked_about_the_package_not_an_inherited_repository(tmp_path, monkeypatch):
    other, package = tmp_path / "other", tmp_path / "package"
    other.mkdir()
    package.mkdir()
    git(other, "init", "-q")
    git(other, "commit", "-q", "--allow-empty", "-m", "another project")
    monkeypatch.setenv("GIT_DIR", str(other / ".git"))  # e.g. set by a git hook or alias
    assert _revision.__wrapped__(package)[0] == ""  # not that project's commit


def test_unknown_code_is_never_a_mismatch_and_never_a_match():
    assert same_code("abc", "abc") and not same_code("abc", "abd")
    assert same_code("", "abc") and same_code("abc", "")
    head = "aa6f8c3" + "0" * 33
    assert names_revision(head, "aa6f8c3") and names_revision(head, "AA6F8C3")
    assert not names_revision(head, "aa6f8c") and not names_revision(head, "bb6f8c3")
    dirty = f"{head}{DIRTY}0123456789ab"
    assert not names_revision(dirty, "aa6f8c3")  # an edited tree is not that commit
    assert names_revision(dirty, dirty) and not names_revision("", "aa6f8c3")
    assert is_commit(head) and not is_commit(dirty) and not is_commit("")


def _record(run_dir, code):
    """A checkpoint directory whose manifest records ``code``, as the run loop writes it."""
    (run_dir / "checkpoint").mkdir(exist_ok=True)
    (run_dir / "checkpoint" / "state.pt").write_bytes(b"")
    manifest = {"format": 2, "code": code, "config": {}, "replay": {}, "replay_written": 0,
                "state_sha256": file_sha256(run_dir / "checkpoint" / "state.pt")}  # fmt: skip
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
    # A run resumed under other code records both; the short name names its own part only.
    _record(old, [[0, head], [1000, other]])
    runs = find_runs([tmp_path / "runs"])
    assert runs[1].revision == f"{head}+{other}"
    back = read_curves(write_curves(runs, tmp_path / "b.csv", "aa6f8c3"))
    assert [run.revision for run in back] == ["aa6f8c3", f"aa6f8c3+{other}"]
    # A part of unknown code (resumed from a checkpoint older than the record) needs a name.
    _record(old, [[0, ""], [1000, other]])
    runs = find_runs([tmp_path / "runs"])
    assert runs[1].revision == f"?+{other}"
    with pytest.raises(ResultsError, match=r"No code revision for TD3 seed 1: .*whole run"):
        write_curves(runs, tmp_path / "c.csv")
    back = read_curves(write_curves(runs, tmp_path / "c.csv", "cc6f8c3"))
    assert back[1].revision == f"cc6f8c3+{other}"


def test_an_unreadable_record_is_refused_naming_the_file(tmp_path):
    run_dir = write_run(tmp_path, "reacher_vertical", "td3", 0, [-90.0, -20.0])
    _record(run_dir, [[0, "x"]])
    (run_dir / "checkpoint" / "manifest.json").write_text('{"code": [[0, "x"]')
    with pytest.raises(ResultsError, match=r"checkpoint/manifest\.json cannot be read"):
        find_runs([tmp_path])


def test_an_edited_tree_is_not_sent_to_a_checkout(tmp_path, monkeypatch):
    from omegaconf import OmegaConf

    from dyne_torchrl import provenance
    from dyne_torchrl.checkpoint import write_eval_log
    from dyne_torchrl.config import ConfigError
    from dyne_torchrl.run_loop import check_code

    write_eval_log(tmp_path, [(0, -50.0), (200, -40.0)])
    cfg = OmegaConf.create({"total_steps": 400})
    edited = f"{'a' * 40}{DIRTY}0123456789ab"
    manifest = {"code": [[0, edited]]}
    monkeypatch.setattr(provenance, "code_revision", lambda: "b" * 40)
    with pytest.raises(ConfigError, match="Restore the code it ran") as error:
        check_code(manifest, tmp_path, cfg)
    assert "git worktree" not in str(error.value)
    check_code(manifest, tmp_path, OmegaConf.create({"total_steps": 200}))  # finished: exits
