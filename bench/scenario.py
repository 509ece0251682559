"""Benchmark of the single-process runner (issue targets: thesis-5.1 at 100x real time or faster on
one core).

Prints the real-time factor of the full thesis-5.1 run (4 vehicles, law and RK4 physics at 1 kHz)
through the compiled pass (``Runner.run``, the default) and through the per-period loop
(``Runner(compiled=False)``), the cost per vehicle-step of the law and of the physics, each
measured inside one compiled loop (bench/batch.py), and the runner's own overhead per
vehicle-step (exchange, links, logging, and in the per-period loop Python).

    python bench/scenario.py [--repeat 3] [--json results.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import sys
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from batch import component_costs  # noqa: E402

from autopilot.control.jit import JIT_ENABLED  # noqa: E402
from autopilot.scenario import load_scenario  # noqa: E402
from sim.runners import Runner  # noqa: E402


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    scn = load_scenario("thesis-5.1")
    Runner(scn).run(0.01)  # compile / load the cache outside the timing
    Runner(scn, compiled=False).run(0.01)
    walls = []
    for _ in range(args.repeat):
        res = Runner(load_scenario("thesis-5.1")).run()
        walls.append(res.wall_s)
    wall = statistics.median(walls)
    loop_wall = Runner(load_scenario("thesis-5.1"), compiled=False).run().wall_s
    steps = int(round(scn.duration_s * scn.control_rate_hz))
    per_vehicle_step_us = wall / (steps * scn.n) * 1e6
    parts = component_costs()
    law_us, phys_us = parts["law_us_per_call"], parts["physics_rk4_us_per_step"]

    out = {
        "scenario": "thesis-5.1",
        "jit": JIT_ENABLED,
        "vehicles": scn.n,
        "simulated_s": scn.duration_s,
        "control_rate_hz": scn.control_rate_hz,
        "physics_rate_hz": scn.physics_rate_hz,
        "wall_s_median": wall,
        "wall_s_runs": walls,
        "real_time_factor": scn.duration_s / wall,
        "real_time_factor_per_period_loop": scn.duration_s / loop_wall,
        "cost_per_vehicle_step_us": per_vehicle_step_us,
        "law_us_per_call": law_us,
        "physics_rk4_us_per_step": phys_us,
        "runner_overhead_us_per_vehicle_step": per_vehicle_step_us - law_us - phys_us,
        "final_formation_error_m": res.summary["final_formation_error_m"],
    }
    for k, val in out.items():
        print(f"{k:40s} {val if not isinstance(val, float) else f'{val:.4g}'}")
    if args.json:
        with open(args.json, "w") as f:
            json.dump(out, f, indent=2)


if __name__ == "__main__":
    main()
