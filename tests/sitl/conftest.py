"""Fixtures that start real autopilot processes (stopped by pid at teardown)."""

from __future__ import annotations

import pytest

from tests.sitl.harness import AutopilotProcess, Client


@pytest.fixture
def vehicle(tmp_path):
    with AutopilotProcess(tmp_path / "state") as ap:
        client = Client(ap.gcs_port)
        client.wait_heartbeat()
        yield ap, client
        client.close()


@pytest.fixture
def fast_vehicle(tmp_path):
    """The same at twice real time, for the tests that fly long legs (missions, RTL)."""
    with AutopilotProcess(tmp_path / "state", extra=["--speed", "2"]) as ap:
        client = Client(ap.gcs_port)
        client.wait_heartbeat()
        yield ap, client
        client.close()
