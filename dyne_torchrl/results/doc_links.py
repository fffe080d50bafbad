"""The files under docs/ that no document reaches: a section deleted by mistake leaves its figure,
its table's curves file or its driver behind, unlinked, and nothing else would notice.

A file is reached when a markdown file that is reached links it (``[text](path)``,
``![alt](path "title")``, ``<path>`` targets, reference definitions ``[name]: path``) or names it
in a marked table's file options (``source=``, ``anchors=``, ``study=``:
:mod:`dyne_torchrl.results.report`), starting from the entry points (the README and
docs/RESULTS.md). Links inside code (fenced blocks, inline spans) are not links; neither are web
addresses, anchors within a page, or a folder (it reaches nothing in it).
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from pathlib import Path
from urllib.parse import unquote

from dyne_torchrl.results.report import MARKED_TABLE, marker_options

#: An inline link's target (``](target "title")``, the target optionally in angle brackets).
LINK = re.compile(r"\]\(\s*(?:<([^>]*)>|([^)\s]+))")
#: A reference-style link's definition, at the start of a line: ``[name]: target``.
DEFINITION = re.compile(r"^ {0,3}\[[^\]]+\]:\s*<?([^>\s]+)", re.MULTILINE)
#: Code, where ``](`` is text: fenced blocks first, then inline spans.
CODE = re.compile(r"^(```|~~~).*?^\1[^\n]*$|`[^`\n]+`", re.MULTILINE | re.DOTALL)
#: The marker options that name files, comma-separated, relative to the markdown file.
FILE_OPTIONS = ("source", "anchors", "study")


def _local(target: str) -> str | None:
    """The file part of a link target, or None for a web address or an anchor in the page."""
    if re.match(r"[a-zA-Z][a-zA-Z0-9+.-]*:", target) or target.startswith("#"):
        return None
    return unquote(re.split(r"[?#]", target)[0]) or None


def linked_paths(markdown: Path) -> list[Path]:
    """The local files that ``markdown`` links or reads its tables from, resolved."""
    text = Path(markdown).read_text()
    # Marked tables first: their options are read as tables.py reads them, so no second grammar.
    targets = [
        name
        for match in MARKED_TABLE.finditer(text)
        for key, value in marker_options(match["name"], match["options"]).items()
        if key in FILE_OPTIONS
        for name in str(value).split(",")
    ]
    prose = CODE.sub("", text)
    targets += [angled or bare for angled, bare in LINK.findall(prose)]
    targets += DEFINITION.findall(prose)
    local = (_local(target) for target in targets)
    return [(Path(markdown).parent / target).resolve() for target in local if target]


def reached_files(entry_points: Iterable[Path]) -> set[Path]:
    """Every file reached from ``entry_points`` through the links of the markdown files on the
    way (a file named by no link but an entry point is reached too)."""
    reached: set[Path] = set()
    todo = [Path(path).resolve() for path in entry_points]
    while todo:
        path = todo.pop()
        if path in reached or not path.is_file():
            continue
        reached.add(path)
        if path.suffix == ".md":
            todo.extend(linked_paths(path))
    return reached


def unreached_files(folder: Path, entry_points: Iterable[Path]) -> list[Path]:
    """The files under ``folder`` that no link from ``entry_points`` reaches, sorted. Every file
    counts, untracked ones too: a stray output in docs/ is named, to be linked or deleted."""
    reached = reached_files(entry_points)
    files = (path.resolve() for path in Path(folder).rglob("*") if path.is_file())
    return sorted(path for path in files if path not in reached)
