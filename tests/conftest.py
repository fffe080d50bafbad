"""Shared test fixtures."""

import os

import pytest


def pytest_configure(config):
    """Under pytest-xdist (``-n``), every worker and the scripts it starts use one thread.

    The workers already share out the cores: a torch in each taking every core would run
    ``workers x cores`` threads on them, slower than one at a time. Set here, before the workers
    start, so that they inherit it (torch reads it at import); a value the user set is kept.
    """
    if config.getoption("numprocesses", default=None):
        os.environ.setdefault("OMP_NUM_THREADS", "1")


SHARED_REFERENCE = os.path.join(
    os.path.dirname(__file__), "..", "..", "shared", "reference", "reacher_family"
)


@pytest.fixture(scope="session")
def reference_dir() -> str:
    """The DynE reference MJCF models (../shared/reference/reacher_family), or skip."""
    if not os.path.isdir(SHARED_REFERENCE):
        pytest.skip("../shared/reference/reacher_family is absent: no reference model to compare")
    return SHARED_REFERENCE


ANCHOR_CSV = (
    "env,label,step,mean,std,seeds\n"
    # out of order on purpose: a curve is sorted by step
    "hopper,TD3 paper,5000,300.0,50.0,10\n"
    "hopper,TD3 paper,0,10.0,2.0,10\n"
    "hopper,TD3 paper,10000,900.5,120.25,10\n"
    "halfcheetah,TD3 paper,0,-1.0,0.5,10\n"
)


@pytest.fixture
def anchor_file(tmp_path):
    """A small published-curves file (``dyne_torchrl.results.anchors``): Hopper at 0, 5k and
    10k steps."""
    path = tmp_path / "anchors.csv"
    path.write_text(ANCHOR_CSV)
    return path
