"""Regenerate the marked tables of markdown files from the curves files they name.

    python sota_scripts/tables.py                    # every marked table under docs/
    python sota_scripts/tables.py docs/RESULTS.md
    python sota_scripts/tables.py --check            # exit 1 if any table would change

Both exit 1 when the prose of a section with marked tables cites an interval (``0.28 [-0.07,
0.63]``) that none of the file's marked tables prints: a number copied from an older table; and,
over all of docs/ (no files given), when a file under docs/ is reached by no link from README.md
or docs/RESULTS.md (:mod:`dyne_torchrl.results.doc_links`): a section deleted by mistake leaves
its figure and curves file behind.

A table is marked ``<!-- table:NAME kind=... source=... -->`` ... ``<!-- /table:NAME -->`` and
computed from the committed curves files it names (written by ``plot.py --export``); the kinds
and their options: :mod:`dyne_torchrl.results.report`. For example, after

    python sota_scripts/plot.py /work/runs/null26 --export docs/curves/vertical_50k.csv \\
        --revision aa6f8c3

a markdown file with the two lines

    <!-- table:vertical_null kind=null source=curves/vertical_50k.csv reps=2000 -->
    <!-- /table:vertical_null -->

gets the null table between them from this command.
"""

from __future__ import annotations

import argparse
from pathlib import Path

from dyne_torchrl.results.anchors import AnchorError
from dyne_torchrl.results.doc_links import unreached_files
from dyne_torchrl.results.report import stale_intervals, update_tables
from dyne_torchrl.results.variants import ResultsError

ROOT = Path(__file__).resolve().parents[1]
DOCS = ROOT / "docs"
#: Where a reader starts: every file under docs/ must be reachable by links from these.
ENTRY_POINTS = (ROOT / "README.md", DOCS / "RESULTS.md")


def main(argv: list[str] | None = None) -> None:
    parser = argparse.ArgumentParser(description=__doc__.split("\n")[0])
    parser.add_argument(
        "files", nargs="*", type=Path, help="markdown files (default: every one under docs/)"
    )
    parser.add_argument(
        "--check", action="store_true", help="change nothing; exit 1 if a table would change"
    )
    args = parser.parse_args(argv)
    files = args.files or sorted(DOCS.rglob("*.md"))
    try:
        changed = update_tables(files, check=args.check)
    except (AnchorError, ResultsError) as err:
        raise SystemExit(f"error: {err}") from err
    for path in changed:
        print(f"{'differs' if args.check else 'updated'}: {path}")
    # Prose must cite the tables as they are on disk (after the update; with --check, a file
    # whose tables differ has already failed, and its prose is checked against the old ones).
    stale = [(path, *cited) for path in files for cited in stale_intervals(path.read_text())]
    for path, heading, interval in stale:
        print(f"stale: {path}: {heading}: {interval} is in no marked table; copy it anew")
    unreached = [] if args.files else unreached_files(DOCS, ENTRY_POINTS)
    starts = " or ".join(path.name for path in ENTRY_POINTS)
    for path in unreached:
        print(
            f"unreached: {path.relative_to(ROOT)}: no link from {starts} leads to it; link it "
            "from the section it belongs to, or delete it"
        )
    if (args.check and changed) or stale or unreached:
        raise SystemExit(1)


if __name__ == "__main__":
    main()
