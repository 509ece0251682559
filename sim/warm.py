"""Load every compiled kernel into numba's disk cache, compiling what is not there yet.

    python -m sim.warm [STATE_DIR]

The kernels are cached under ``$XDG_CACHE_HOME/vtol-sitl/kernels`` by the hash of the sources they
reach (:mod:`autopilot.control.jit`), so the first process to need one compiles it (seconds each)
and every later one loads it. The test suite runs this
in the background when it starts: the compiling then happens on the core its first, single-threaded
tests leave idle, and the vehicle processes of the later tests start from a full cache. What it
loads, in the order the suite needs them after its unit tests: the scenario runner's kernels (the
batch pass and the per-period loop), everything a vehicle process flies (the zygote's
:func:`sim.swarm.vehicle_process.preload`: tracking, the formation laws of both bodies), the rigid-body
runner's (Chapter 3).
"""

from __future__ import annotations

import sys
import tempfile
from pathlib import Path


def warm(state_dir: Path) -> None:
    from autopilot.scenario import load_scenario

    from .runners import Runner
    from .runners.sync_runner import AttitudeRunner
    from .swarm.vehicle_process import preload

    scn = load_scenario("thesis-6.1")
    Runner(scn).run(0.002)
    Runner(scn, compiled=False).run(0.002)
    preload(state_dir)
    AttitudeRunner(load_scenario("thesis-3.2"), lyapunov_samples=0).run(0.002)


def main(argv: list[str] | None = None) -> int:
    args = sys.argv[1:] if argv is None else argv
    if args:
        warm(Path(args[0]))
        return 0
    with tempfile.TemporaryDirectory() as d:
        warm(Path(d))
    return 0


if __name__ == "__main__":
    sys.exit(main())
