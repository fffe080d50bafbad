"""Every ```python block of README.md is a complete program: each runs here, on tiny budgets.

A block that trains or acts for long exposes its budget as constants at its top (``STEPS = 1000``);
the test puts tiny values in their place and runs the block as a script of its own, in a fresh
directory, against a cache shared by the blocks (the README's embeddings are trained once).
"""

import os
import re
import subprocess
import sys
from pathlib import Path

import pytest
from tiny_settings import TINY_EMBEDDING

README = Path(__file__).resolve().parents[1] / "README.md"
BLOCK = re.compile(r"^```python\n(.*?)^```$", re.DOTALL | re.MULTILINE)
#: PyTorch's warning for an optimizer given a parameter twice, an error in the README's programs.
DUPLICATES = "optimizer contains a parameter group with duplicate parameters"
#: The budget constants a block may expose, and the values the test gives them.
BUDGETS = {"OVERRIDES": repr(TINY_EMBEDDING), "STEPS": "2", "ITERATIONS": "1", "UPDATES": "2"}


def _blocks() -> list[str]:
    return BLOCK.findall(README.read_text())


def _on_tiny_budgets(source: str) -> str:
    for name, value in BUDGETS.items():
        source = re.sub(rf"^{name} = .*$", f"{name} = {value}", source, flags=re.MULTILINE)
    return source


@pytest.fixture(scope="module")
def cache(tmp_path_factory):
    return tmp_path_factory.mktemp("cache")


def test_the_readme_has_its_programs():
    blocks = _blocks()
    assert len(blocks) >= 4
    for source in blocks:
        # An embedding at the README's full budget would train for many minutes.
        if "load_embedding(" in source:
            assert re.search(r"^OVERRIDES = ", source, re.MULTILINE), source


@pytest.mark.parametrize("index", range(len(_blocks())))
def test_a_readme_block_runs(index, cache, tmp_path):
    script = tmp_path / f"readme_block_{index}.py"
    script.write_text(_on_tiny_budgets(_blocks()[index]))
    env = {**os.environ, "DYNE_CACHE": str(cache)}
    result = subprocess.run(
        [sys.executable, "-W", f"error:{DUPLICATES}", str(script)],
        cwd=tmp_path,
        env=env,
        capture_output=True,
        text=True,
        timeout=600,
    )
    assert result.returncode == 0, f"{script.read_text()}\n{result.stderr[-3000:]}"
