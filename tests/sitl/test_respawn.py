"""A vehicle killed with SIGKILL in formation: its neighbours report it stale, then lost, and keep
formation among those still connected; respawned by the supervisor it rejoins on the swarm's clock.
`sitl up --detach --respawn` and `sitl down`: every vehicle stopped, respawned ones included."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time

import numpy as np

from autopilot.scenario import load_scenario
from sim.swarm.launcher import start_swarm, stop_pids, swarm_vehicle_pids
from sim.swarm.supervisor import Supervisor
from sim.testing import VehicleProcess
from tests.sitl.harness import bus_port, free_udp_port
from tests.sitl.logs import events, formation_error, track


def test_a_killed_vehicle_is_reported_lost_and_rejoins_when_respawned(tmp_path):
    name, speed = "thesis-6.1", 5.0
    scn = load_scenario(name)
    state = tmp_path / "swarm"
    members, procs, epoch = start_swarm(None, state, name, speed, swarm=f"r{bus_port(0)}", bus_port=bus_port(scn.n),
                                        gcs_port=free_udp_port(), api_base=free_udp_port())
    supervisor = Supervisor(state, respawn=True, procs=procs)
    notes: list[str] = []

    def run_until(sim_s: float) -> None:
        while time.time() < epoch + sim_s / speed:
            notes.extend(supervisor.poll())
            time.sleep(0.1)

    try:
        run_until(36.0)  # converged (the runner: below 1 cm by 30 s)
        killed = supervisor.members[3]
        assert killed.sysid == 4
        t_kill = (time.time() - epoch) * speed
        os.kill(killed.pid, signal.SIGKILL)
        time.sleep(3.0)  # the supervisor looks away for 3 s (it respawns within 1.5 s: 4 would not be lost)
        end = time.monotonic() + 5.0
        while time.monotonic() < end and not any("respawned" in n for n in notes):
            notes.extend(supervisor.poll())
            time.sleep(0.1)
        assert any("vehicle 4" in n and "respawned" in n for n in notes), notes
        run_until(100.0)
    finally:
        supervisor.stop()
    slots = {v.vid: v.slot_ned_m for v in scn.vehicles}
    tracks = {v.vid: track(state, v.vid) for v in scn.vehicles}
    # the respawned 4 said when it joined the swarm's clock
    assert any(t > t_kill and "joined the swarm" in x for t, x in events(state, 4)), events(state, 4)
    # vehicle 2 (4's only neighbour) said it: stale first, then lost, then fresh again
    ev2 = events(state, 2)
    stale = next(t for t, x in ev2 if t > t_kill and "neighbour 4 silent" in x)
    lost = next(t for t, x in ev2 if t > t_kill and "neighbour 4 lost" in x)
    fresh = next(t for t, x in ev2 if t > lost and "neighbour 4 fresh" in x)
    delay_4 = max(lk.emu_ij.bound_s() for lk in scn.links if 3 in (lk.i, lk.j))
    assert stale - t_kill < 0.5 + delay_4 + 0.3, (stale, t_kill)  # FORM_NB_STALE_T past the delay
    assert (lost - t_kill) / speed < 2.0 + 0.5, (lost, t_kill)  # FORM_NB_LOST_T (wall) + the check period
    # while 4 was gone the other three kept their formation; with 4 back all four converge again
    for tc in np.arange(t_kill + 1.0, fresh - 1.0, 1.0):
        assert formation_error(tracks, slots, [(1, 2), (1, 3), (2, 3)], tc) < 0.01, tc
    pairs = [(a, b) for a in slots for b in slots if a < b]
    t_end = min(t[-1] for t, _ in tracks.values()) - 0.1
    assert formation_error(tracks, slots, pairs, t_end) < 0.05
    for _t, p in tracks.values():  # nobody diverged
        assert np.all(np.isfinite(p)) and np.max(np.abs(p)) < 100


def _sitl(*args: str, timeout: float = 120) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "sim.cli", *args], capture_output=True, text=True, timeout=timeout)


def test_sitl_down_stops_a_respawned_vehicle_and_the_supervisor(tmp_path):
    state = tmp_path / "s"
    r = _sitl("up", "-n", "2", "--detach", "--respawn", "--state-dir", str(state), "--no-log")
    try:
        assert r.returncode == 0 and "supervisor pid" in r.stdout, r.stdout + r.stderr
        first = {m["sysid"]: m["pid"] for m in json.loads((state / "swarm.json").read_text())["members"]}
        os.kill(first[2], signal.SIGKILL)
        end = time.monotonic() + 20
        pid2 = first[2]
        while time.monotonic() < end and pid2 == first[2]:
            time.sleep(0.2)
            pid2 = {m["sysid"]: m["pid"] for m in json.loads((state / "swarm.json").read_text())["members"]}[2]
        assert pid2 != first[2] and pid2 in swarm_vehicle_pids(state)
        # a vehicle started by hand into the same state folder is one of the swarm's too
        by_hand = VehicleProcess(state, instance=5, log=False)
        assert by_hand.pid in swarm_vehicle_pids(state)
        r = _sitl("down", "--state-dir", str(state))
        assert r.returncode == 0 and "stopped 3 vehicle" in r.stdout, r.stdout
        assert by_hand.proc.wait(5) is not None
        assert swarm_vehicle_pids(state) == [] and swarm_vehicle_pids(state, b"supervise") == []
    finally:
        stop_pids(swarm_vehicle_pids(state, b"supervise") + swarm_vehicle_pids(state))
