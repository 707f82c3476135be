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


@pytest.fixture(scope="session")
def taxel_run(tmp_path_factory) -> Path:
    """A small simulated recording on the taxel skin (8 trajectories, seed 4; the URDF hands)."""
    from bodyschema.sim import record

    out = tmp_path_factory.mktemp("taxel") / "rec"
    record.simulate(out, trajectories=8, seed=4, progress=False)
    return out


_MEASUREMENTS: list[tuple[str, str]] = []


@pytest.fixture(scope="session")
def measure():
    """Record a measured number so that it is printed in the test run's summary.

    Usage: ``measure("sim/real-recording balanced accuracy", 0.83)``. The values appear under
    "bodyschema measurements" at the end of ``pytest`` output, whatever the verbosity.
    """

    def _record(name: str, value: object) -> None:
        _MEASUREMENTS.append((name, f"{value:.4g}" if isinstance(value, float) else str(value)))

    return _record


def pytest_terminal_summary(terminalreporter) -> None:
    if _MEASUREMENTS:
        terminalreporter.section("bodyschema measurements")
        for name, value in _MEASUREMENTS:
            terminalreporter.write_line(f"{name}: {value}")
