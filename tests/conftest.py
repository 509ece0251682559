"""Shared fixtures: seeded RNG and small helpers for random attitudes; the kernel cache warmed in
the background while the first tests run."""

from __future__ import annotations

import os
import subprocess
import sys

import numpy as np
import pytest

WARM_TIMEOUT_S = 240.0
# the order the suite runs its layers in: each room's fast tests first (and meanwhile the kernel
# cache is warmed on the other core), then the scenario runner, then the real processes
LAYER_ORDER = ("unit", "closed_loop", "sitl")


def pytest_configure(config) -> None:
    """The interpreters the tests start (ground station, launcher, MAVProxy) keep their bytecode
    where the vehicles keep theirs, as a default Python does: an environment that says
    PYTHONDONTWRITEBYTECODE (many containers do) would have each recompile what it imports (the
    MAVLink dialect alone is 1.8 MB of source, 0.5 s)."""
    from sim.swarm.launcher import bytecode_cache_dir

    os.environ.pop("PYTHONDONTWRITEBYTECODE", None)
    os.environ.setdefault("PYTHONPYCACHEPREFIX", str(bytecode_cache_dir()))


def pytest_collection_modifyitems(config, items) -> None:
    """Run the layers in LAYER_ORDER (the files of each in their usual order), the rest last."""
    def rank(item) -> int:
        parts = item.path.parts
        return next((k for k, name in enumerate(LAYER_ORDER) if name in parts), len(LAYER_ORDER))

    items.sort(key=rank)


@pytest.fixture(scope="session", autouse=True)
def kernel_cache_warm(tmp_path_factory):
    """``python -m sim.warm`` in the background from the session's start (a fresh checkout compiles
    its kernels there, on the core the single-threaded first tests leave idle); the process-level
    tests wait for it (tests/sitl/conftest.py), so that it never competes with real-time vehicles.
    Stopped by pid at the end, with a timeout."""
    proc = subprocess.Popen([sys.executable, "-m", "sim.warm", str(tmp_path_factory.mktemp("warm"))],
                            stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    yield proc
    if proc.poll() is None:
        proc.terminate()
    try:
        proc.wait(timeout=10)
    except subprocess.TimeoutExpired:
        proc.kill()
        proc.wait(timeout=10)


@pytest.fixture
def rng() -> np.random.Generator:
    return np.random.default_rng(20261213)


def random_quat(rng: np.random.Generator) -> np.ndarray:
    q = rng.standard_normal(4)
    return q / np.linalg.norm(q)


@pytest.fixture
def law_registry_restored():
    """The laws a test registers (from files) are taken out again after it, and the dispatch is the
    document's again: later tests then run against the same compiled dispatch whatever ran before."""
    from autopilot.control import laws
    from autopilot.control.registry import REGISTRY

    before = set(REGISTRY.by_name)
    yield
    for name in set(REGISTRY.by_name) - before:
        REGISTRY.unregister(name)
    laws.refresh()
