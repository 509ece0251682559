"""Fixtures of the unit tests: a vehicle over the real simulated plant with in-memory links."""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np
import pytest

from autopilot.flight.params import ParamStore
from autopilot.mavlink.link import MemoryLink
from autopilot.scenario.physical import RigidBodyParams
from autopilot.vehicle import Vehicle
from sim.plants.sitl import SimPlant


@pytest.fixture
def make_vehicle(tmp_path) -> Iterator[Callable[..., Vehicle]]:
    """``make_vehicle(sysid=1, **params)``: a vehicle (instance sysid - 1) with parameter overrides,
    MemoryLinks for its ground-station and API links, its state in the test's folder, no flight log;
    every vehicle made is closed at the end of the test."""
    made: list[Vehicle] = []

    def make(sysid: int = 1, **params: float) -> Vehicle:
        store = ParamStore(None, params or None)
        p = store.values
        body = RigidBodyParams(p["VEH_MASS"], np.diag([p["VEH_JXX"], p["VEH_JYY"], p["VEH_JZZ"]]))
        plant = SimPlant(body, sysid - 1)
        plant.apply_params(p)
        v = Vehicle(sysid - 1, plant, [MemoryLink("gcs", sysid), MemoryLink("api", sysid)], store,
                    state_dir=tmp_path / f"v{sysid}", log=False)
        made.append(v)
        return v

    yield make
    for v in made:
        v.close()
