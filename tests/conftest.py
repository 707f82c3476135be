"""Shared test fixtures.

Tests that need the genuine iCub_SIM recording in ``../shared`` use the ``real_recording`` fixture,
which skips cleanly when the folder is absent (as in a user's clone).
"""

from __future__ import annotations

from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]
REAL_RECORDING = ROOT.parent / "shared" / "icub-logs" / "icubsim-double-touch-2015"


@pytest.fixture(scope="session")
def real_recording() -> Path:
    """The shared iCub_SIM double-touch recording (dumper layout); skips when absent."""
    if not (REAL_RECORDING / "skin_events" / "data.log").is_file():
        pytest.skip(f"shared iCub_SIM recording not found at {REAL_RECORDING}")
    return REAL_RECORDING
