"""The code a run comes from: the git commit of the checkout this package is imported from.

A run records it in its checkpoints (``dyne_torchrl.checkpoint``'s manifest, ``code``: the step
from which each revision ran), so that a resume under other code is refused like a resume with
other settings (``dyne_torchrl.run_loop.check_resume``), and the curves files name the commit
each run came from instead of taking a caller's word for it (``dyne_torchrl.runs``).

The revision is the checkout's ``HEAD`` when the package lives at the top of a git work tree (an
editable install, ``pip install -e .``, or a frozen ``git worktree`` of a commit), with
:data:`DIRTY` appended when tracked files differ from that commit: such a run's code is no commit,
and two dirty runs of the same ``HEAD`` may differ. It is "" (unknown) when the package is not a
checkout's (a wheel in site-packages) or git cannot be run; unknown is never taken for a match.
"""

from __future__ import annotations

import functools
import os
import subprocess
from pathlib import Path

#: The folder above the package: the work tree's top when the package is a checkout's.
PACKAGE_ROOT = Path(__file__).resolve().parents[1]

#: Appended to the revision of a work tree whose tracked files differ from its ``HEAD``.
DIRTY = "-dirty"


def _git(root: Path, *args: str) -> str | None:
    """``git -C root ARGS``'s output, or None if git is missing or fails."""
    # No optional locks: reading the status must not write the index of a tree others use.
    env = {**os.environ, "GIT_OPTIONAL_LOCKS": "0"}
    try:
        done = subprocess.run(
            ["git", "-C", str(root), *args],
            capture_output=True,
            text=True,
            timeout=60,
            env=env,
            check=False,
        )
    except (OSError, subprocess.SubprocessError):
        return None
    return done.stdout.strip() if done.returncode == 0 else None


@functools.cache
def code_revision(root: Path = PACKAGE_ROOT) -> str:
    """The revision of the code under ``root`` (see the module docstring): ``HEAD``'s commit,
    with :data:`DIRTY` if tracked files differ from it, or "" if ``root`` is not the top of a
    git work tree. Untracked files (build outputs, logs) do not make a tree dirty."""
    top = _git(root, "rev-parse", "--show-toplevel")
    # A site-packages inside some other repository (a venv in a project) is not its checkout.
    if top is None or Path(top).resolve() != Path(root).resolve():
        return ""
    commit = _git(root, "rev-parse", "--verify", "HEAD")
    if not commit:
        return ""  # a repository without a commit yet
    status = _git(root, "status", "--porcelain", "--untracked-files=no")
    return commit + (DIRTY if status is None or status else "")


def same_code(recorded: str, current: str) -> bool:
    """Whether a run recorded under ``recorded`` may go on under ``current``: the same commit,
    or either unknown (nothing to compare; the caller says so)."""
    return not recorded or not current or recorded == current
