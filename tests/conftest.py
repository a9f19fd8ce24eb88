"""Shared fixtures: a seeded RNG, and the real test material in ../shared/data (skipped when absent)."""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
import pytest

REPO = Path(__file__).resolve().parents[1]


def _shared_data() -> Path | None:
    env = os.environ.get("FISHMOCAP_SHARED_DATA")
    candidates = [Path(env)] if env else []
    candidates += [REPO.parent / "shared" / "data", REPO / "shared" / "data"]
    for c in candidates:
        if c.is_dir():
            return c
    return None


SHARED_DATA = _shared_data()


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(12345)


@pytest.fixture(scope="session")
def shared_data() -> Path:
    """Folder of real clips, pictures and the Blub fish; skips the test when absent."""
    if SHARED_DATA is None:
        pytest.skip("../shared/data is absent (a user's clone has no shared test material)")
    return SHARED_DATA
