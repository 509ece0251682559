"""Fixtures that start real autopilot processes (stopped by pid at teardown)."""

from __future__ import annotations

import subprocess

import pytest

from tests.conftest import WARM_TIMEOUT_S
from tests.sitl.harness import AutopilotProcess, Client


@pytest.fixture(autouse=True)
def kernels_ready(kernel_cache_warm):
    """Real-time processes start once the background warm-up has finished (it would take their
    CPU); it is killed if it overruns its timeout, and the kernels are then compiled where needed."""
    if kernel_cache_warm.poll() is None:
        try:
            kernel_cache_warm.wait(timeout=WARM_TIMEOUT_S)
        except subprocess.TimeoutExpired:
            kernel_cache_warm.kill()
            kernel_cache_warm.wait(timeout=10)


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
