"""Benchmark of the single-process runner (issue: at least 10x real time for thesis-5.1 on one core).

Prints the real-time factor of the full thesis-5.1 run (4 vehicles, law and RK4 physics at 1 kHz)
and the cost per vehicle-step of the law and of the physics, each measured inside one compiled
loop, plus the runner's own per-step overhead (exchange, neighbour tables, logging, Python).

    python bench/scenario.py [--repeat 3] [--json results.json]
"""

from __future__ import annotations

import argparse
import json
import statistics
import time

import numpy as np

from autopilot.control.jit import JIT_ENABLED, njit
from autopilot.control.laws import LAWS, evaluate
from autopilot.control.types import AuxState, Estimate, Neighbours
from autopilot.spec import load_scenario
from sim.runner import Runner
from sim.vehicle import rk4_step


@njit
def _law_loop(n, law_id, aux, est, ref, nb, gains):
    s = 0.0
    for _ in range(n):
        s += evaluate(law_id, aux, est, ref, nb, gains).thrust_n
    return s


@njit
def _physics_loop(n, x, thrust, torque, f, m, j, j_inv, g):
    for _ in range(n):
        x = rk4_step(x, 0.001, thrust, torque, f, m, j, j_inv, g)
    return x


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--json")
    args = ap.parse_args()
    scn = load_scenario("thesis-5.1")
    Runner(scn).run(0.01)  # compile / load the cache outside the timing
    walls = []
    for _ in range(args.repeat):
        res = Runner(load_scenario("thesis-5.1")).run()
        walls.append(res.wall_s)
    wall = statistics.median(walls)
    steps = int(round(scn.duration_s * scn.control_rate_hz))
    per_vehicle_step_us = wall / (steps * scn.n) * 1e6

    v = scn.vehicles[1]
    x = v.x0.copy()
    est = Estimate(x[0:3], x[3:6], x[6:10], x[10:13])
    aux = AuxState(*v.aux0)
    nb = Neighbours(np.array([2.0, 2.0, 2.0]), np.ones((3, 3)), np.ones((3, 6)))
    ref = scn.reference.at(3.0)
    law_id = LAWS["thm5.1"].law_id
    n = 200_000
    _law_loop(10, law_id, aux, est, ref, nb, v.gains)
    t0 = time.perf_counter()
    _law_loop(n, law_id, aux, est, ref, nb, v.gains)
    law_us = (time.perf_counter() - t0) / n * 1e6
    b = v.body
    _physics_loop(10, x, 29.4, np.zeros(3), np.zeros(3), b.mass_kg, b.inertia_kg_m2, b.inertia_inv, b.gravity_m_s2)
    t0 = time.perf_counter()
    _physics_loop(n, x, 29.4, np.zeros(3), np.zeros(3), b.mass_kg, b.inertia_kg_m2, b.inertia_inv, b.gravity_m_s2)
    phys_us = (time.perf_counter() - t0) / n * 1e6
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
