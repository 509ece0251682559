"""Fly thesis-5.1 in the scenario runner, the batch pass and as four lockstep vehicle processes, with
whatever copy of the package is on PYTHONPATH; print one JSON line of what came out.

    python -P tests/sitl/edited_law_driver.py STATE_DIR BUS_PORT GCS_PORT API_BASE

Run by tests/sitl/test_edited_law.py against a temporary, edited copy of the package. Every vehicle
process is stopped by pid before it returns.
"""

from __future__ import annotations

import json
import sys
import time
from pathlib import Path

import numpy as np


def main(state: Path, bus_port: int, gcs_port: int, api_base: int) -> dict:
    import autopilot
    from autopilot.control.jit import cache_counts
    from autopilot.control.laws import LAWS, law_version
    from autopilot.scenario import load_scenario
    from sim.runners import Runner
    from sim.runners.batch import BatchRunner
    from sim.runners.generate import generate
    from sim.swarm.launcher import precompile, run_clock, start_swarm, stop_pids

    out: dict = {"package": str(Path(autopilot.__file__).parent), "law_version": law_version(LAWS["thm5.1"])}
    t0 = time.perf_counter()
    out["runner_error_m"] = float(Runner(load_scenario("thesis-5.1")).run(5.0).summary["final_formation_error_m"])
    out["runner_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    # on one thread: the serial pass the runner compiled above (its parallel twin has the same
    # stamp, so it goes stale with it: tests/closed_loop/test_batch.py)
    res = BatchRunner(generate(load_scenario("thesis-5.1"), 100, "ring", "circle"), threads=1).run(5.0)
    out["batch_error_m"] = float(res.summary["final_formation_error_m"])
    out["batch_s"] = time.perf_counter() - t0

    t0 = time.perf_counter()
    precompile("thesis-5.1", state)
    out["precompile_s"] = time.perf_counter() - t0
    out["counts"] = cache_counts()

    scn = load_scenario("thesis-5.1")
    swarm = f"edit{bus_port}"
    members, procs, _ = start_swarm(None, state, "thesis-5.1", 1.0, swarm=swarm, bus_port=bus_port,
                                    gcs_port=gcs_port, api_base=api_base, lockstep=True)
    try:
        run_clock([m.sysid for m in members], swarm, [m.bus_endpoint for m in members], 0.02, 5.0)
    finally:
        stop_pids([p.pid for p in procs])
    pos = {}
    for v in scn.vehicles:
        log = sorted((state / f"vehicle-{v.vid}").glob("flight-*.csv"))[-1].read_text().splitlines()
        cols = log[0].split(",")
        last = dict(zip(cols, log[-1].split(","), strict=True))
        pos[v.vid] = np.array([float(last[c]) for c in ("pos_n", "pos_e", "pos_d")])
    slot = {v.vid: v.slot_ned_m for v in scn.vehicles}
    out["bus_error_m"] = float(max(np.linalg.norm(pos[a] - pos[b] - (slot[a] - slot[b])) for a in pos for b in pos))
    out["vehicle_counts"] = [json.loads((state / f"vehicle-{v.vid}" / "loop_stats.json").read_text())
                             ["kernels_compiled"] for v in scn.vehicles]
    return out


if __name__ == "__main__":
    a = sys.argv[1:]
    print(json.dumps(main(Path(a[0]), int(a[1]), int(a[2]), int(a[3]))))
