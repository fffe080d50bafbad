"""The code a run comes from: the git commit of the checkout this package is imported from.

A run records it in its checkpoints (``dyne_torchrl.checkpoint``'s manifest, ``code``: the step
from which each revision ran), so that a resume under other code is refused like a resume with
other settings (``dyne_torchrl.run_loop.check_resume``), and the curves files name the commit
each run came from instead of taking a caller's word for it (``dyne_torchrl.results.runs``).

The revision is the checkout's ``HEAD`` when the package lives at the top of a git work tree (an
editable install, ``pip install -e .``, or a frozen ``git worktree`` of a commit). When the code
under :data:`CODE_PATHS` differs from that commit (edited or new files; docs and results do not
count), :data:`DIRTY` and a digest of the difference follow it: such a run's code is no commit,
and two runs are the same code only if their differences are. It is "" (unknown) when the
package is not a checkout's (a wheel in site-packages) or git cannot say;
:func:`unknown_reason` says why. Unknown is never taken for a match.
"""

from __future__ import annotations

import functools
import hashlib
import os
import subprocess
from pathlib import Path

#: The folder above the package: the work tree's top when the package is a checkout's.
PACKAGE_ROOT = Path(__file__).resolve().parents[1]

#: What a run executes, relative to the work tree's top: an edit here changes the run's code,
#: an edit elsewhere (docs/, RESULTS, tests) does not.
CODE_PATHS = ("dyne_torchrl", "envs", "sota_scripts", "conf", "pyproject.toml", "constraints.txt")

#: Between a commit and the digest of the code's difference from it.
DIRTY = "-dirty."

#: Variables that would point git at another repository than the package's.
_GIT_REDIRECTS = ("GIT_DIR", "GIT_WORK_TREE", "GIT_INDEX_FILE", "GIT_COMMON_DIR")


def _git(root: Path, *args: str) -> tuple[str | None, str]:
    """``git -C root ARGS``: ``(output, "")``, or ``(None, why)`` if git is missing or fails."""
    # No optional locks: reading the status must not write the index of a tree others use.
    env = {k: v for k, v in os.environ.items() if k not in _GIT_REDIRECTS}
    env["GIT_OPTIONAL_LOCKS"] = "0"
    try:
        done = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            timeout=60,
            env=env,
            check=False,
        )
    except (OSError, subprocess.SubprocessError) as err:
        return None, f"git could not be run ({type(err).__name__}: {err})"
    if done.returncode != 0:
        message = done.stderr.decode(errors="replace").strip().splitlines()
        return None, f"git {args[0]} failed: {message[0] if message else done.returncode}"
    return done.stdout.decode(errors="surrogateescape"), ""


@functools.cache
def _revision(root: Path) -> tuple[str, str]:
    """``(revision, "")`` or ``("", why it is unknown)``."""
    top, why = _git(root, "rev-parse", "--show-toplevel")
    if top is None:
        return "", f"{root} is not a git checkout ({why})"
    # A site-packages inside some other repository (a venv in a project) is not its checkout.
    if Path(top.strip()).resolve() != Path(root).resolve():
        return "", f"{root} is not the top of a git work tree (that is {top.strip()})"
    commit, why = _git(root, "rev-parse", "--verify", "HEAD")
    if commit is None:
        return "", f"{root} has no commit yet ({why})"
    status, why = _git(root, "status", "--porcelain", "--", *CODE_PATHS)
    if status is None:
        return "", f"the status of {root} is unknown ({why})"
    if not status.strip():
        return commit.strip(), ""
    digest = _difference_digest(root)
    if digest is None:
        return "", f"{root}'s code differs from {commit.strip()} and git cannot show how"
    return f"{commit.strip()}{DIRTY}{digest}", ""


def _difference_digest(root: Path) -> str | None:
    """12 hex digits of the code's difference from ``HEAD``: the diff of tracked files and the
    names and bytes of new (untracked, not ignored) ones."""
    diff, _ = _git(root, "diff", "HEAD", "--binary", "--", *CODE_PATHS)
    new, _ = _git(root, "ls-files", "--others", "--exclude-standard", "-z", "--", *CODE_PATHS)
    if diff is None or new is None:
        return None
    hasher = hashlib.sha256(diff.encode(errors="surrogateescape"))
    for name in sorted(filter(None, new.split("\0"))):
        hasher.update(b"\0" + name.encode(errors="surrogateescape") + b"\0")
        try:
            hasher.update((Path(root) / name).read_bytes())
        except OSError:
            return None
    return hasher.hexdigest()[:12]


def code_revision(root: Path = PACKAGE_ROOT) -> str:
    """The revision of the code under ``root`` (see the module docstring): ``HEAD``'s commit,
    followed by :data:`DIRTY` and a digest if the code differs from it, or "" if unknown. Asked
    once per process and folder (a run's code does not change under it)."""
    return _revision(root)[0]


def unknown_reason(root: Path = PACKAGE_ROOT) -> str:
    """Why :func:`code_revision` is "" for ``root`` ("" when it is known)."""
    return _revision(root)[1]


def is_commit(revision: str) -> bool:
    """Whether ``revision`` names a commit that can be checked out (known, and not dirty)."""
    return bool(revision) and DIRTY not in revision


def same_code(recorded: str, current: str) -> bool:
    """Whether a run recorded under ``recorded`` may go on under ``current``: the same commit
    (or the same difference from one), or either unknown (nothing to compare; the caller says
    so)."""
    return not recorded or not current or recorded == current
