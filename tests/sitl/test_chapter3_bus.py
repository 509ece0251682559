"""Chapter 3's rigid bodies as separate autopilot processes that meet only over real Zenoh sessions
on 127.0.0.1: Theorems 3.2 (q^e_ji and Q^e_j exchanged per link) and 3.4 (absolute attitudes only)
against the single-process runner, and what MAVLink clients see (HEARTBEAT type, ATTITUDE,
ATTITUDE_QUATERNION, the parameters, ``gcs watch``'s relative attitude per link)."""

from __future__ import annotations

import csv
import json
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from pymavlink import mavutil

from autopilot.control.attitude_lyapunov import relative_angles_deg
from autopilot.scenario import load_scenario
from sim.runners.sync_runner import AttitudeRunner
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import Client, bus_port, fly_lockstep, free_udp_port

M = mavutil.mavlink


def _attitudes(state: Path, scn) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    """Each vehicle's flight log: t (K,), Q (K, 4) in the document's order."""
    out = {}
    for v in scn.vehicles:
        f = sorted((state / f"vehicle-{v.vid}").glob("flight-*.csv"))[-1]
        rows = list(csv.DictReader(f.open()))
        t = np.array([float(r["t"]) for r in rows])
        q = np.array([[float(r["qx"]), float(r["qy"]), float(r["qz"]), float(r["qw"])] for r in rows])
        out[v.vid] = (t, q)
    return out


def _relative_deg(logs, tc: float) -> float:
    """The largest relative attitude over all pairs at sim time tc (each log's nearest row)."""
    q = [q[int(np.argmin(np.abs(t - tc)))] for t, q in logs.values()]
    return float(relative_angles_deg(np.array(q)[None])[0])


# (scenario, simulated seconds, speed, checkpoints): the bus run must match the runner at the
# checkpoints within 10 % + 0.05 deg, as the Chapter 5 bus tests within 10 % + 5 mm. A rigid body's
# periods are light (a Chapter 5 VTOL needs 1x): both fly at 4x. A sample in flight is about 1 ms
# wall x speed behind; Theorem 3.2's auxiliary states are held past the newest sample (at 4x a
# 4 ms delay: the runner with 5 ms is 2 % off), Theorem 3.4's attitudes predicted. At 8x a loaded
# CI machine left Theorem 3.4 20 % off at 30 s (1.08 vs 1.35 deg; 2 % on a quiet one).
CASES = [("thesis-3.4", 30.0, 4.0, (10, 20, 30))]


def test_theorem_3_2_in_lockstep_matches_the_runner(tmp_path):
    """Theorem 3.2 (q^e_ji and Q^e_j exchanged per link) on the swarm's shared clock: deterministic
    whatever the machine's load (in real time a loaded CI machine left it 14 % off at 20 s: its
    fast auxiliary consensus feels every late sample)."""
    sim_s = 30.0
    state = tmp_path / "ls"
    scn, sim_done, _wall = fly_lockstep(state, "thesis-3.2", sim_s, 0.02)
    assert sim_done == pytest.approx(sim_s)
    logs = _attitudes(state, scn)
    ref = AttitudeRunner(scn).run(sim_s)
    for tc in (10, 20, 29.9):
        k = int(np.argmin(np.abs(ref.t - tc)))
        bus = _relative_deg(logs, tc)
        assert abs(bus - ref.relative_attitude_deg[k]) <= 0.1 * ref.relative_attitude_deg[k] + 0.05, (
            tc, bus, ref.relative_attitude_deg[k])


@pytest.mark.parametrize("name,sim_s,speed,checks", CASES)
def test_rigid_bodies_over_zenoh_match_the_runner(tmp_path, name, sim_s, speed, checks):
    scn = load_scenario(name)
    state = tmp_path / "swarm"
    gcs_port, api_base = free_udp_port(), free_udp_port()
    members, procs, epoch = start_swarm(None, state, name, speed, swarm=f"t{bus_port(0)}", bus_port=bus_port(scn.n),
                                        gcs_port=gcs_port, api_base=api_base)
    seen: dict = {}
    try:
        if name == "thesis-3.4":
            seen.update(_clients_see(api_base, scn))
        end = epoch + sim_s / speed + 1.0
        watched = False
        while time.time() < end:
            assert all(p.poll() is None for p in procs), "a vehicle process died"
            if name == "thesis-3.4" and not watched and time.time() > end - 3.5:
                out = subprocess.run([sys.executable, "-m", "gcs.cli", "--port", str(gcs_port), "watch", "--json",
                                      "--wait", "2.0", "--formation", name], capture_output=True, text=True,
                                     timeout=30)
                seen["watch"] = json.loads(out.stdout)
                watched = True
            time.sleep(0.2)
    finally:
        stop_pids([p.pid for p in procs])
    logs = _attitudes(state, scn)
    # the runner as far as the swarm flew (1 s wall past sim_s, and on while a late watch finishes)
    ref = AttitudeRunner(scn).run(max(t[-1] for t, _ in logs.values()) + 1.0)
    for tc in checks:
        k = int(np.argmin(np.abs(ref.t - tc)))
        bus = _relative_deg(logs, tc)
        assert abs(bus - ref.relative_attitude_deg[k]) <= 0.1 * ref.relative_attitude_deg[k] + 0.05, (
            tc, bus, ref.relative_attitude_deg[k])
    t_end = min(t[-1] for t, _ in logs.values())
    assert t_end > sim_s - 1.0, "a vehicle fell far behind the swarm's clock"
    for v in scn.vehicles:
        t, q = logs[v.vid]
        np.testing.assert_allclose(q[0], v.x0[6:10], atol=0.02)  # from the scenario's initial attitude
        stats = json.loads((state / f"vehicle-{v.vid}" / "loop_stats.json").read_text())
        assert stats["bus"]["rx_bad"] == 0 and stats["bus"]["rx_invalid"] == 0
        assert all(nb["received"] > 0 for nb in stats["bus"]["neighbours"].values())
    if name == "thesis-3.4":
        w = seen["watch"]
        assert sorted(v["sysid"] for v in w["vehicles"]) == [1, 2, 3, 4]
        assert all(v["mode"] == "FORMATION" and v["armed"] and v["mav_type"] == M.MAV_TYPE_SPACECRAFT_ORBITER
                   for v in w["vehicles"])
        f = w["formation"]
        assert [lk["link"] for lk in f["links"]] == [[1, 2], [1, 4], [2, 3]] and not f["missing"]
        # the links' relative attitudes at the watch's common time, as the runner has them then
        k = int(np.argmin(np.abs(ref.t - f["at_time_s"])))
        assert 10.0 < f["at_time_s"] < ref.t[-1]
        for e, lk in enumerate(f["links"]):
            runner_deg = ref.link_angles_deg[k, e]
            assert abs(lk["relative_attitude_deg"] - runner_deg) <= 0.1 * runner_deg + 0.5, (lk, runner_deg)
        assert all(0.1 < r < 0.4 for r in f["rate_rad_s"].values()), f  # the common rate of Remark 3.5
        hb, att, attq, params = seen["heartbeat"], seen["attitude"], seen["quaternion"], seen["params"]
        assert hb.type == M.MAV_TYPE_SPACECRAFT_ORBITER and hb.autopilot == M.MAV_AUTOPILOT_PX4
        assert abs(np.linalg.norm([attq.q1, attq.q2, attq.q3, attq.q4]) - 1) < 1e-5
        assert abs(att.rollspeed - attq.rollspeed) < 0.2
        assert len(params) > 50 and params["FORM_NB_STALE_T"] == pytest.approx(0.5)


def _clients_see(api_base: int, scn) -> dict:
    """A pymavlink client on vehicle 1's API link before and at the swarm's start: its heartbeat,
    attitude messages and parameter list."""
    c = Client(api_base)
    try:
        hb = c.wait_heartbeat(30.0)
        att = c.recv("ATTITUDE", 10.0)
        attq = c.recv("ATTITUDE_QUATERNION", 10.0)
        c.conn.mav.param_request_list_send(c.target, 1)
        names: dict[str, float] = {}
        end = time.monotonic() + 10.0
        total = None
        while time.monotonic() < end and (total is None or len(names) < total):
            p = c.recv("PARAM_VALUE", 2.0)
            if p is None:
                continue
            total = p.param_count
            names[p.param_id] = p.param_value
        return {"heartbeat": hb, "attitude": att, "quaternion": attq, "params": names}
    finally:
        c.close()
