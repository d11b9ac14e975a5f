"""Shared test fixtures.

Tests that read the reference data in ``../shared/data`` (beside the repository, or
``$MAVTOOL_SHARED_DATA``) use the ``shared_data`` fixture and skip cleanly when it is absent.
"""

from __future__ import annotations

import os
from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]


def shared_data_dir() -> Path | None:
    env = os.environ.get("MAVTOOL_SHARED_DATA")
    candidates = [Path(env)] if env else []
    candidates.append(REPO.parent / "shared" / "data")
    for c in candidates:
        if c.is_dir():
            return c
    return None


@pytest.fixture(scope="session")
def shared_data() -> Path:
    d = shared_data_dir()
    if d is None:
        pytest.skip("reference data ../shared/data is absent (set MAVTOOL_SHARED_DATA to use it)")
    return d
