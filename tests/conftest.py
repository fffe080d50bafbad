"""Shared test fixtures."""

import os

import pytest

SHARED_REFERENCE = os.path.join(
    os.path.dirname(__file__), "..", "..", "shared", "reference", "reacher_family"
)


@pytest.fixture(scope="session")
def reference_dir() -> str:
    """The DynE reference MJCF models (../shared/reference/reacher_family), or skip."""
    if not os.path.isdir(SHARED_REFERENCE):
        pytest.skip("../shared/reference/reacher_family is absent: no reference model to compare")
    return SHARED_REFERENCE
