"""Swarms as a library: the public API (:mod:`.swarm`: ``Swarm``, ``VehicleProcess``) and the pytest
plugin (:mod:`.pytest_plugin`). Importing this package loads nothing of the flight stack; its names
load :mod:`.swarm` when first used.

    from sim.testing import Swarm
"""

from __future__ import annotations

__all__ = ["SitlVehicle", "Swarm", "VehicleProcess", "free_udp_port"]


def __getattr__(name: str):
    if name in __all__:
        from . import swarm

        return getattr(swarm, name)
    raise AttributeError(f"module 'sim.testing' has no attribute {name!r}")
