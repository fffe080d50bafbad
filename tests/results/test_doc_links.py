"""Which files under docs/ no document reaches (``dyne_torchrl.results.doc_links``): on a
hand-made tree, and on the repository's own docs."""

from pathlib import Path

from run_dirs import script_module

from dyne_torchrl.results.doc_links import linked_paths, reached_files, unreached_files

ROOT = Path(__file__).resolve().parents[2]


def tree(root: Path, files: dict[str, str]) -> None:
    for name, text in files.items():
        (root / name).parent.mkdir(parents=True, exist_ok=True)
        (root / name).write_text(text)


def test_files_are_reached_through_links_and_table_files_only(tmp_path):
    tree(
        tmp_path,
        {
            "README.md": "See [results](docs/RESULTS.md#top) and <https://example.org>.\n",
            "docs/RESULTS.md": (
                '![plot](fig.png "title")\n[web](https://example.org/x.md) [here](#top)\n'
                "<!-- table:t kind=statistics source=curves/a.csv,curves/b.csv reps=9 -->\n"
                "<!-- /table:t -->\n"
                "<!-- table:c kind=curves source=curves/a.csv anchors=anchor.csv -->\n"
                "<!-- /table:c -->\n[more](<sub/more.md>) and [a folder](sub/)\n"
            ),
            "docs/fig.png": "",
            "docs/anchor.csv": "",
            "docs/curves/a.csv": "",
            "docs/curves/b.csv": "",
            "docs/sub/more.md": (
                "[back](../RESULTS.md), [data](data%20set.csv?raw=true)\n[ref]: ref.png\n"
                "Code is no link: `[x](driver.sh)` and\n```bash\necho '[y](orphan.md)'\n```\n"
            ),
            "docs/sub/data set.csv": "",
            "docs/sub/ref.png": "",
            "docs/sub/driver.sh": "",
            "docs/orphan.md": "[its figure](orphan.png)\n",
            "docs/orphan.png": "",
        },
    )
    docs = tmp_path / "docs"
    assert linked_paths(docs / "sub" / "more.md") == [
        docs / "RESULTS.md",
        docs / "sub" / "data set.csv",
        docs / "sub" / "ref.png",
    ]
    reached = reached_files([tmp_path / "README.md"])
    assert {docs / "curves" / "b.csv", docs / "anchor.csv", docs / "sub" / "ref.png"} <= reached
    # A file linked only from an unreached page, or named only in code, stays unreached.
    assert unreached_files(docs, [tmp_path / "README.md"]) == [
        docs / "orphan.md",
        docs / "orphan.png",
        docs / "sub" / "driver.sh",
    ]
    with (docs / "sub" / "more.md").open("a") as more:
        more.write("[driver](driver.sh), [orphan](../orphan.md)\n")
    assert unreached_files(docs, [tmp_path / "README.md"]) == []


def test_every_file_under_docs_is_reached_from_the_readme_or_results():
    tables = script_module("tables")
    assert [
        path.relative_to(ROOT) for path in unreached_files(tables.DOCS, tables.ENTRY_POINTS)
    ] == []
