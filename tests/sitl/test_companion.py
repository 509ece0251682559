"""The document's law as a companion: ``sitl up --formation thesis-6.1 --companions`` starts four
plain PX4-style vehicles and four ``autopilot-companion`` processes that arm them, take off and fly
Theorem 6.1 through OFFBOARD attitude setpoints, neighbours over real Zenoh sessions on 127.0.0.1.
Watched from a ground station over real UDP MAVLink: every vehicle in OFFBOARD, the square formed;
one companion killed (SIGKILL) leaves its vehicle holding within the offboard-loss time while the
other three fly on; ``gcs formation stop`` hands them back to HOLD and their companions yield."""

from __future__ import annotations

import json
import os
import signal
import time

import numpy as np

from autopilot.scenario import load_scenario
from gcs.link import GroundLink
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import bus_port, free_udp_port, run_gcs

SQUARE = "thesis-6.1"


def _formation_error(link: GroundLink, scn, ids: list[int]) -> float:
    """The largest |p_i - p_j - delta_ij| over the formation's links between ``ids`` (m)."""
    slots = {v.vid: np.asarray(v.slot_ned_m, float) for v in scn.vehicles}
    vid = [v.vid for v in scn.vehicles]
    errs = []
    for lk in scn.links:
        i, j = vid[lk.i], vid[lk.j]
        if i in ids and j in ids:
            d = np.subtract(link.vehicles[i].pos_ned_m, link.vehicles[j].pos_ned_m)
            errs.append(float(np.linalg.norm(d - (slots[i] - slots[j]))))
    return max(errs)


def _watch(link: GroundLink, seconds: float, check=None) -> None:
    end = time.monotonic() + seconds
    while time.monotonic() < end:
        link.poll(0.05)
        if check is not None and check():
            return


def test_companions_fly_the_square_and_hand_back(tmp_path, capsys):
    scn = load_scenario(SQUARE)
    state = tmp_path / "swarm"
    gcs_port = free_udp_port()
    members, procs, _epoch = start_swarm(None, state, SQUARE, gcs_port=gcs_port, api_base=free_udp_port(),
                                         bus_port=bus_port(4), companions=True, log=False,
                                         companion_start_s=14.0)
    ids = [mem.sysid for mem in members]
    link = GroundLink(gcs_port)
    try:
        assert all(mem.companion_pid for mem in members)
        # every companion arms, takes off (the highest to 14 m) and enters OFFBOARD at 14 s on the swarm clock
        # (one that is late starts when it is ready)
        _watch(link, 60.0, lambda: len(link.vehicles) == 4 and all(
            link.vehicles[s].mode == "OFFBOARD" for s in ids))
        modes = {s: link.vehicles[s].mode for s in link.vehicles}
        assert modes == dict.fromkeys(ids, "OFFBOARD"), (modes, (state / "companion-1.out").read_text())
        e0 = _formation_error(link, scn, ids)
        _watch(link, 20.0, lambda: any(link.vehicles[s].mode != "OFFBOARD" for s in ids))
        assert all(link.vehicles[s].mode == "OFFBOARD" for s in ids)
        e20 = _formation_error(link, scn, ids)
        # (the runner: 0.16 m 20 s after the start, 0.03 m after 30 s; the issue asks < 0.3 m after 50 s)
        assert e20 < 0.3 and e20 < 0.1 * e0, (e0, e20)
        assert all(-link.vehicles[s].pos_ned_m[2] > 3.0 for s in ids)

        # a companion dies: its vehicle holds after COM_OF_LOSS_T (1 s); the other three fly on
        victim = members[3]
        os.kill(victim.companion_pid, signal.SIGKILL)
        t_kill = time.monotonic()
        _watch(link, 5.0, lambda: link.vehicles[victim.sysid].mode != "OFFBOARD")
        held_after = time.monotonic() - t_kill
        assert link.vehicles[victim.sysid].mode == "HOLD"
        assert held_after < 1.0 + 1.0, held_after  # COM_OF_LOSS_T plus telemetry at 10 Hz and the loop
        rest = [s for s in ids if s != victim.sysid]
        _watch(link, 4.0)
        print(f"link error {e0:.2f} m entering OFFBOARD, {e20:.3f} m 20 s later; HOLD {held_after:.2f} s after "
              f"the companion's death; the other three {_formation_error(link, scn, rest):.3f} m")
        assert all(link.vehicles[s].mode == "OFFBOARD" for s in rest)
        assert _formation_error(link, scn, rest) < 0.3

        # gcs formation stop: the vehicles go to HOLD and their companions yield (exit 0)
        link.close()
        code, out = run_gcs(capsys, "--port", str(gcs_port), "formation", "stop", "--sysid", *map(str, rest))
        assert code == 0, out
        link = GroundLink(gcs_port)
        _watch(link, 6.0, lambda: all(s in link.vehicles and link.vehicles[s].mode == "HOLD" for s in rest))
        assert all(link.vehicles[s].mode == "HOLD" for s in rest)
        by_pid = {p.pid: p for p in procs}
        for mem in members[:3]:
            assert by_pid[mem.companion_pid].wait(10) == 0
            report = json.loads((state / f"vehicle-{mem.sysid}" / "companion.json").read_text())
            assert report["phase"] == "released" and "left OFFBOARD for HOLD" in report["reason"], report
            assert report["periods"] > 20_000 and report["bus"]["rx_invalid"] == 0
        assert by_pid[victim.companion_pid].wait(1) == -signal.SIGKILL
    finally:
        link.close()
        stop_pids([p.pid for p in procs])  # (the vehicles are the zygote's children: by pid, not by wait)
