"""Every built-in scenario flown in its runner, saved or compared with a saved set: the check that a
refactoring of the laws left every trajectory where it was.

    python bench/trajectories.py save runs/traj-before.npz [--duration 20]
    python bench/trajectories.py compare runs/traj-before.npz [--duration 20]

``compare`` prints, per scenario, the largest absolute difference of the logged states (positions m,
velocities m/s, quaternion, rates rad/s) and exits 1 if any differs by more than ``--tol``.
"""

from __future__ import annotations

import argparse
import sys
import time

import numpy as np


def fly_all(duration_s: float) -> dict[str, np.ndarray]:
    from autopilot.scenario import builtin_names, load_scenario
    from sim.runners import Runner
    from sim.runners.sync_runner import AttitudeRunner

    out = {}
    for name in builtin_names():
        scn = load_scenario(name)
        t0 = time.perf_counter()
        res = (AttitudeRunner(scn, lyapunov_samples=0) if scn.rigid_body else Runner(scn)).run(duration_s)
        out[name] = np.asarray(res.x, float)
        print(f"{name:12s} {out[name].shape} {time.perf_counter() - t0:6.2f} s", file=sys.stderr)
    return out


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(description=__doc__.splitlines()[0])
    ap.add_argument("action", choices=("save", "compare"))
    ap.add_argument("path")
    ap.add_argument("--duration", type=float, default=20.0)
    ap.add_argument("--tol", type=float, default=0.0)
    args = ap.parse_args(argv)
    now = fly_all(args.duration)
    if args.action == "save":
        np.savez_compressed(args.path, **now)
        print(f"saved {len(now)} scenarios, {args.duration:g} s each, to {args.path}")
        return 0
    before = np.load(args.path)
    worst = 0.0
    for name, x in now.items():
        if name not in before:
            print(f"{name:12s} not in {args.path}")
            continue
        b = before[name]
        d = float(np.abs(x - b).max()) if b.shape == x.shape else float("inf")
        worst = max(worst, d)
        print(f"{name:12s} largest state difference {d:.3e}" + ("" if b.shape == x.shape else " (shapes differ)"))
    return 0 if worst <= args.tol else 1


if __name__ == "__main__":
    sys.exit(main())
