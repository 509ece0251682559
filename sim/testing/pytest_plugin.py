"""pytest fixtures for SITL tests of your own (registered as the ``vtol_sitl`` plugin on install).

    def test_arms(sitl_vehicle):                 # one vehicle, heartbeating, stopped afterwards
        conn = mavutil.mavlink_connection(sitl_vehicle.gcs_url)
        ...

    def test_formation(sitl_swarm):              # a factory: as many swarms as the test wants
        swarm = sitl_swarm(formation="thesis-5.1", speed=2.0)
        ...

Every process is started by the fixture and stopped by pid with a timeout when the test ends,
whatever the test did. ``--sitl-speed`` sets the default speed factor.

pytest loads this plugin in every project of an environment where the package is installed: it
imports the flight stack only when a test asks for one of its fixtures (``tests/test_lint.py``
checks that loading it imports nothing of the stack).
"""

from __future__ import annotations

from typing import TYPE_CHECKING

import pytest

if TYPE_CHECKING:
    from .swarm import Swarm


def pytest_addoption(parser) -> None:
    group = parser.getgroup("vtol-sitl")
    group.addoption("--sitl-speed", type=float, default=1.0, help="default sim speed of the SITL fixtures")


@pytest.fixture
def sitl_swarm(request, tmp_path_factory):
    """``sitl_swarm(n=None, formation=None, **Swarm options)`` -> a started Swarm whose vehicles all
    heartbeat; every swarm made is stopped at teardown."""
    from .swarm import Swarm  # the stack, loaded by the first test that asks for it

    made: list[Swarm] = []

    def make(n: int | None = None, formation: str | None = None, wait: bool = True, **kw) -> Swarm:
        kw.setdefault("speed", request.config.getoption("--sitl-speed"))
        kw.setdefault("state_dir", tmp_path_factory.mktemp("sitl"))
        swarm = Swarm(n, formation, **kw)
        made.append(swarm)
        swarm.start()
        if wait:
            swarm.wait_heartbeats()
        return swarm

    yield make
    for s in made:
        s.stop()


@pytest.fixture
def sitl_vehicle(request, tmp_path_factory):
    """One vehicle (sysid 1) on the ground, heartbeating, on its own ports (``.gcs_url`` for
    pymavlink, ``.api_url`` for MAVSDK); stopped at teardown."""
    from .swarm import VehicleProcess

    proc = VehicleProcess(tmp_path_factory.mktemp("sitl"), speed=request.config.getoption("--sitl-speed"))
    try:
        proc.wait_heartbeat()
        yield proc.vehicle
    finally:
        proc.stop()
