"""Chapter 3 in the runner: convergence of every built-in under each reading of (3.60), and speed.

(3.60) writes the auxiliary systems' initial values as ``Q-bar_i = Q-bar_ij = Phi_i(0) = (1, 0, 0,
0)`` and ``beta-dot_i = (0.1, 0.1, 0.1)``. The section's other quaternions are in the order (q, eta)
(Q_d(0) = (0, 0, 0, 1) is the identity), so read literally (1, 0, 0, 0) is half a turn about x; in
a scalar-first order it is the identity. beta-dot_i is not a state of (3.38); it is read as
beta_i(0), or literally as d beta_i/dt at t = 0 (beta_i(0) = (beta-bar_i(0) - 0.1) / lambda_i).
For each scenario and reading this prints the largest relative (and tracking) attitude error at
10, 20, 30, 50 s, the time to 1 degree and the peak torque, one JSON line each; then the runner's
real-time factor, and the batch pass with 1000 bodies (Theorem 3.1 on a ring).

    python bench/chapter3.py [--quick] [--json out.json]
"""

from __future__ import annotations

import argparse
import copy
import sys
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from proc import emit, save  # noqa: E402

from autopilot.control import attitude_sync as sync  # noqa: E402
from autopilot.control.types import Estimate  # noqa: E402
from autopilot.scenario import builtin_path, parse_scenario  # noqa: E402
from sim.runners.generate import generate  # noqa: E402
from sim.runners.sync_runner import AttitudeRunner  # noqa: E402

NAMES = ("thesis-3.1", "thesis-3.2", "thesis-3.3", "thesis-3.4", "thesis-3.5")
HALF_TURN = [1, 0, 0, 0]
IDENTITY = [0, 0, 0, 1]


def beta_from_rate(run: AttitudeRunner, beta_dot: np.ndarray) -> list[list[float]]:
    """beta_i(0) with d beta_i/dt(0) = beta_dot under (3.38): (beta-bar_i(0) - beta_dot) / lambda_i,
    beta-bar_i(0) = -R(Q^e_i)^T K_i(0) (beta-bar does not depend on beta)."""
    out = []
    ref = run.ref.array(0.0)
    r = sync.AttitudeReference(tuple(ref[0:4]), tuple(ref[4:7]), tuple(ref[7:10]))
    rows = np.zeros((run.nb_dst.size, sync.SYNC_MSG_DIM))
    rows[:, 0:4] = run.x[run.nb_src, 6:10]
    for i in range(run.scn.n):
        a0, a1 = run.nb_ptr[i], run.nb_ptr[i + 1]
        g = sync.SyncGains(run.inertia[i], *run.gain_rows[i])
        nb = sync.SyncNeighbours(run.nb_wp[a0:a1], run.nb_wd[a0:a1], run.link_qbar[a0:a1], rows[a0:a1])
        aux = run.aux[i].copy()
        aux[4:7] = 0.0
        est = Estimate(np.zeros(3), np.zeros(3), run.x[i, 6:10], run.x[i, 10:13])
        o = sync.evaluate_sync(run.law_id, sync.unpack_sync_aux(aux), est, r, nb, g)
        beta_bar = np.asarray(o.beta_dot_frd_rad_s2)  # with beta = 0, d beta/dt = beta-bar
        out.append(((beta_bar - beta_dot) / g.lam).tolist())
    return out


def readings(name: str) -> list[tuple[str, dict]]:
    base = yaml.safe_load(builtin_path(name).read_text())
    second = base["formation"]["law"] in ("thm3.3", "thm3.4", "thm3.5")
    out = []
    for qname, q in (("half-turn (file)", HALF_TURN), ("identity", IDENTITY)):
        for bname in (("beta(0)=0.1 (file)", "beta(0)=0", "dbeta/dt(0)=0.1") if second else ("-",)):
            d = copy.deepcopy(base)
            aux = d["initial"]["defaults"]["aux"]
            aux["qbar_xyzw"] = aux["link_qbar_xyzw"] = aux["phi_xyzw"] = q
            if bname == "beta(0)=0":
                aux["beta_frd_rad_s"] = [0, 0, 0]
            if bname == "dbeta/dt(0)=0.1":
                run = AttitudeRunner(parse_scenario(d))
                for v, b in zip(d["initial"]["vehicles"], beta_from_rate(run, np.full(3, 0.1)), strict=True):
                    v.setdefault("aux", {})["beta_frd_rad_s"] = b
            out.append((f"Q-bar(0) {qname}, {bname}", d))
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--json")
    ap.add_argument("--quick", action="store_true", help="the files as shipped only, and 200 bodies in the batch")
    args = ap.parse_args()
    results: list[dict] = []
    for name in NAMES:
        for k, (label, d) in enumerate(readings(name)[: 1 if args.quick else None]):
            s = AttitudeRunner(parse_scenario(d)).run().summary
            cp = s["checkpoints"]
            emit(results, {
                "scenario": name, "reading": label, "as_shipped": k == 0,
                "relative_deg_10_20_30_50": [round(cp[k]["relative_attitude_deg"], 4) for k in ("10s", "20s", "30s",
                                                                                               "50s")],
                "tracking_deg_10_20_30_50": None if s["final_tracking_attitude_deg"] is None else
                [round(cp[k]["tracking_attitude_deg"], 4) for k in ("10s", "20s", "30s", "50s")],
                "time_to_1deg_s": s["time_to_relative_1deg_s"], "tracking_time_to_1deg_s": s["time_to_tracking_1deg_s"],
                "final_rate_norms_rad_s": [round(v, 6) for v in s["final_rate_norms_rad_s"]],
                "max_torque_nm": round(s["max_torque_nm"], 1), "torque_bound_nm": s["torque_bound_nm"],
            })
    for name in NAMES:
        d = yaml.safe_load(builtin_path(name).read_text())
        walls = [AttitudeRunner(parse_scenario(d)).run().summary for _ in range(3)]
        best = min(walls, key=lambda s: s["wall_time_s"])
        emit(results, {"figure": "chapter3_runner_real_time_factor", "scenario": name,
                       "value": round(best["real_time_factor"], 1), "unit": "x", "duration_s": best["duration_s"]})
    n = 200 if args.quick else 1000
    scn = generate(parse_scenario(yaml.safe_load(builtin_path("thesis-3.1").read_text())), n, "ring", duration_s=5.0)
    AttitudeRunner(scn, log_rate_hz=1.0, lyapunov_samples=0).run(0.01)  # the kernel loaded before the clock
    s = AttitudeRunner(scn, log_rate_hz=1.0, lyapunov_samples=0).run().summary
    emit(results, {"figure": "chapter3_batch", "vehicles": n, "law": "thm3.1", "real_time_factor": round(
        s["real_time_factor"], 2), "cost_per_vehicle_step_us": round(1e6 * s["wall_time_s"] / (n * 5.0 * 1000), 3)})
    save(args.json, results)


if __name__ == "__main__":
    main()
