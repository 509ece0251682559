"""A peer, side by side: RotorPy 3.0 flying one quadrotor with its own controller, and this project
flying one vehicle, for the same simulated time at the same physics rate.

RotorPy (pip install rotorpy==3.0.0, or ``pip install .[bench]``; an optional benchmark
dependency) flies its Hummingbird with its SE(3) geometric controller along its circular
trajectory, through ``rotorpy.simulate.simulate`` (its own loop: scipy RK45 per step, its IMU
and motion-capture models, no plots), at ``--rate`` Hz. This project flies thesis-4.1 (Theorem
4.1, one vehicle tracking the Chapter 4 reference), physics and law at the same rate, in the
scenario runner (the compiled pass) and in its per-period loop. Printed: both real-time factors
and their ratio per vehicle (ours / RotorPy's).

    python bench/peer_rotorpy.py [--seconds 10] [--rate 1000] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))


def rotorpy_rtf(seconds: float, rate: float) -> dict:
    try:
        import rotorpy
        from rotorpy.controllers.quadrotor_control import SE3Control
        from rotorpy.environments import Environment
        from rotorpy.trajectories.circular_traj import ThreeDCircularTraj
        from rotorpy.vehicles.hummingbird_params import quad_params
        from rotorpy.vehicles.multirotor import Multirotor
    except ImportError as e:
        return {"available": False, "why": f"rotorpy not installed ({e}): pip install rotorpy==3.0.0"}
    from rotorpy.simulate import simulate

    env = Environment(vehicle=Multirotor(quad_params), controller=SE3Control(quad_params),
                      trajectory=ThreeDCircularTraj(), sim_rate=rate)
    t0 = time.perf_counter()
    out = simulate(env.world, env.vehicle.initial_state, env.vehicle, env.controller, env.trajectory,
                   env.wind_profile, env.imu, env.mocap, env.estimator, seconds, 1.0 / rate, env.safety_margin,
                   False)
    wall = time.perf_counter() - t0
    flown = float(out[0][-1])
    return {"available": True, "version": getattr(rotorpy, "__version__", "3.0.0"), "simulated_s": flown,
            "wall_s": wall, "real_time_factor": flown / wall, "exit": str(out[8])}


def ours(seconds: float, rate: float) -> dict:
    import dataclasses

    from autopilot.scenario import load_scenario
    from sim.runners import Runner

    scn = load_scenario("thesis-4.1")
    scn = dataclasses.replace(scn, control_rate_hz=rate, physics_rate_hz=rate)
    Runner(scn).run(0.01)
    Runner(scn, compiled=False).run(0.01)
    fast = Runner(scn).run(seconds)
    loop = Runner(scn, compiled=False).run(seconds)
    return {"scenario": "thesis-4.1", "simulated_s": seconds, "wall_s": fast.wall_s,
            "real_time_factor": seconds / fast.wall_s, "real_time_factor_per_period_loop": seconds / loop.wall_s,
            "final_tracking_error_m": fast.summary["final_tracking_error_m"]}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--seconds", type=float, default=10.0)
    ap.add_argument("--rate", type=float, default=1000.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    peer = rotorpy_rtf(args.seconds, args.rate)
    me = ours(args.seconds, args.rate)
    r = {"bench": "peer_rotorpy", "physics_rate_hz": args.rate, "rotorpy": peer, "ours": me,
         "ratio_per_vehicle": me["real_time_factor"] / peer["real_time_factor"] if peer.get("available") else None,
         "ratio_per_vehicle_per_period_loop": (me["real_time_factor_per_period_loop"] / peer["real_time_factor"]
                                               if peer.get("available") else None)}
    print(json.dumps(r), flush=True)
    if args.json:
        Path(args.json).write_text(json.dumps([r], indent=2))


if __name__ == "__main__":
    main()
