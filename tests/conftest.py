"""Shared fixtures. Real TUM files are read from ../shared/tum at run time (never copied into the repo)."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = Path(os.environ.get("PAPER_REPRO_SHARED", REPO.parent / "shared"))
TUM = SHARED / "tum"

TUM_MISSING = (
    None
    if (TUM / "README.md").is_file()
    else f"the real TUM files are expected at {TUM} (the read-only ../shared beside the checkout); "
    "set PAPER_REPRO_SHARED to the folder holding tum/"
)


@pytest.fixture(scope="session")
def tum() -> Path:
    """The real TUM files; a test that needs them (directly or through a fixture) is skipped without them."""
    if TUM_MISSING:
        pytest.skip(TUM_MISSING)
    return TUM


@pytest.fixture
def rng():
    import numpy as np

    return np.random.default_rng(12345)
