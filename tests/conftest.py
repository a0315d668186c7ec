"""Shared test fixtures. Tests that need ../shared skip with a message when it is absent."""
from __future__ import annotations

from pathlib import Path

import pytest

REPO = Path(__file__).resolve().parents[1]
SHARED = REPO.parent / "shared"
UR10E_DATA = SHARED / "datasets" / "ur10e"


@pytest.fixture(scope="session")
def ur10e_data() -> Path:
    """The paper's real UR10e logs (../shared/datasets/ur10e), or skip."""
    if not UR10E_DATA.is_dir():
        pytest.skip(f"{UR10E_DATA} not found: the real UR10e logs are needed for this test")
    return UR10E_DATA
