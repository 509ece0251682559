"""Benchmark of the batch runner (targets: a 1000-vehicle Theorem 5.1 formation, law and physics at
1 kHz, at 1x real time or faster on one core and 3x on two; 10 000 at 0.3x on two).

For each size N it generates a ring on a circle from thesis-5.1 (the document's law, gains,
reference and pattern of initial errors; N = 4 is thesis-5.1 itself), compiles the pass outside
the timing, and flies it for a simulated time that keeps the run a few seconds long. It prints the
real-time factor, the wall cost per vehicle-step, and how that splits into the law (one call, in
a compiled loop), the physics (one RK4 step, in a compiled loop) and the rest (exchange, links,
statistics), and the final formation error. Each size runs on each of ``--threads`` (default: one
thread, then every core; the components are one thread's).

    python bench/batch.py [--sizes 4,100,1000,10000] [--threads 1,2] [--json out.json]
"""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

import numpy as np

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from proc import emit, save  # noqa: E402

from autopilot.control.jit import max_threads, njit  # noqa: E402
from autopilot.control.laws import LAWS, evaluate  # noqa: E402
from autopilot.control.packed import unpack_aux, unpack_est, unpack_gains, unpack_ref  # noqa: E402
from autopilot.control.types import Neighbours  # noqa: E402
from autopilot.control.vec import mat3  # noqa: E402
from autopilot.scenario import load_scenario  # noqa: E402
from sim.physics.rigid_body import rk4_tuple  # noqa: E402
from sim.runners.batch import BatchRunner  # noqa: E402
from sim.runners.generate import generate  # noqa: E402

SECONDS = {4: 40.0, 100: 10.0, 1000: 3.0, 10000: 0.5}


@njit
def _law_loop(n, law_id, aux, x, ref, w, off, msg, gain_row, inertia, k_axis):
    """n evaluations of the law on packed inputs, as the batch pass makes them."""
    s = 0.0
    g = unpack_gains(gain_row, inertia, k_axis)
    nb = Neighbours(w, off, msg)
    for _ in range(n):
        s += evaluate(law_id, unpack_aux(aux), unpack_est(x), unpack_ref(ref), nb, g).thrust_n
        x[0] += 1e-12  # keeps the compiler from hoisting the call out of the loop
    return s


@njit
def _physics_loop(n, x, m, j, j_inv, g):
    jt = mat3(j)
    jit = mat3(j_inv)
    xt = (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for _ in range(n):
        xt = rk4_tuple(xt, 0.001, 29.4, (0.0, 0.0, 0.0), (0.0, 0.0, 0.0), m, jt, jit, g)
    return xt[0]


def component_costs() -> dict:
    """Law (thm5.1, two neighbours) and one RK4 step, each in a compiled loop (us)."""
    scn = load_scenario("thesis-5.1")
    v = scn.vehicles[1]
    from autopilot.control.packed import pack_gains

    x = v.x0.copy()
    aux = v.aux0.copy()
    ref = scn.reference.array(3.0)
    w = np.array([2.0, 2.0])
    off = np.ones((2, 3))
    msg = np.ones((2, 6))
    gr = pack_gains(v.gains)
    kax = np.asarray(v.gains.k_omega_axis, float)
    args = (LAWS["thm5.1"].law_id, aux, x, ref, w, off, msg, gr, v.body.inertia_kg_m2, kax)
    _law_loop(10, *args)
    n = 1_000_000
    t0 = time.perf_counter()
    _law_loop(n, *args)
    law_us = (time.perf_counter() - t0) / n * 1e6
    b = v.body
    _physics_loop(10, x, b.mass_kg, b.inertia_kg_m2, b.inertia_inv, b.gravity_m_s2)
    t0 = time.perf_counter()
    _physics_loop(n, x, b.mass_kg, b.inertia_kg_m2, b.inertia_inv, b.gravity_m_s2)
    phys_us = (time.perf_counter() - t0) / n * 1e6
    return {"law_us_per_call": law_us, "physics_rk4_us_per_step": phys_us}


def run(n: int, parts: dict, threads: int | None = None) -> dict:
    base = load_scenario("thesis-5.1")
    scn = base if n == base.n else generate(base, n, "ring", "circle", 3.0)
    seconds = SECONDS.get(n, max(0.5, 3000.0 / n))
    runner = BatchRunner(scn, trajectory_every_s=0.0, threads=threads)
    res = runner.run(seconds)
    s = res.summary
    per = s["cost_per_vehicle_step_us"]
    return {
        "bench": "batch", "vehicles": n, "links": s["links"], "simulated_s": seconds, "threads": s["threads"],
        "control_rate_hz": scn.control_rate_hz, "physics_rate_hz": scn.physics_rate_hz,
        "wall_s": s["wall_time_s"], "real_time_factor": s["real_time_factor"],
        "cost_per_vehicle_step_us": per, "law_us": parts["law_us_per_call"],
        "physics_us": parts["physics_rk4_us_per_step"] * int(round(scn.physics_rate_hz / scn.control_rate_hz)),
        # thread time per vehicle-step, less the law and the physics
        "overhead_us": per * s["threads"] - parts["law_us_per_call"] - parts["physics_rk4_us_per_step"],
        "final_formation_error_m": s["final_formation_error_m"],
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="4,100,1000,10000")
    ap.add_argument("--threads", help="threads of the pass, a list (default: 1 and every core)")
    ap.add_argument("--json")
    args = ap.parse_args()
    parts = component_costs()
    out: list[dict] = []
    emit(out, {"bench": "batch_components", **parts})
    threads = [int(v) for v in args.threads.split(",")] if args.threads else sorted({1, max_threads()})
    for n in [int(v) for v in args.sizes.split(",") if v]:
        for k in threads:
            emit(out, run(n, parts, k))
    save(args.json, out)


if __name__ == "__main__":
    main()
