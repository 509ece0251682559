"""PX4's simulator protocol, both ends, as two kinds of processes: ``sitl plant --listen`` serving a
vehicle's physics over TCP and ``autopilot --simulator`` flying on it, with pymavlink as the ground
station; then a formation of four, each vehicle on its own served plant, on the swarm's lockstep
clock, against the single-process runner."""

from __future__ import annotations

import csv
import socket
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from autopilot.mavlink.geodesy import Home
from tests.sitl.harness import NAN, AutopilotProcess, Client, M, bus_port
from tests.sitl.logs import scenario_formation_error


def free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


class PlantProcess:
    """One ``sitl plant`` subprocess, stopped by pid (SIGTERM, then SIGKILL) with a timeout."""

    def __init__(self, port: int, extra: list[str], truth: Path) -> None:
        self.url = f"tcp://127.0.0.1:{port}"
        self.truth = truth
        self.proc = subprocess.Popen([sys.executable, "-m", "sim.cli", "plant", "--listen", self.url, "--once",
                                      "--truth-log", str(truth), *extra],
                                     stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
        self.banner = self.proc.stdout.readline().strip()
        if not self.banner.startswith("sitl plant: serving"):
            self.stop()
            raise RuntimeError(f"sitl plant did not start: {self.banner}")

    def stop(self, timeout_s: float = 10.0) -> str:
        if self.proc.poll() is None:
            self.proc.terminate()
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        out = self.proc.stdout.read()
        self.proc.stdout.close()
        return out


def _truth(path: Path) -> tuple[np.ndarray, np.ndarray]:
    rows = list(csv.DictReader(path.open()))
    t = np.array([float(r["t"]) for r in rows])
    x = np.array([[float(r[k]) for k in ("pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d")] for r in rows])
    return t, x


@pytest.mark.parametrize("clock", ["lockstep", "realtime"])
def test_autopilot_flies_on_a_served_plant(tmp_path, clock):
    served = ["--realtime"] if clock == "realtime" else ["--speed", "0"]  # lockstep: as fast as it answers
    plant = PlantProcess(free_tcp_port(), served, tmp_path / "truth.csv")
    ap = c = None
    try:
        ap = AutopilotProcess(tmp_path / "ap", extra=["--simulator", plant.url])
        c = Client(ap.gcs_port)
        c.wait_heartbeat(30)
        assert c.latest("EXTENDED_SYS_STATE", 10).landed_state == M.MAV_LANDED_STATE_ON_GROUND
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, Home().alt_m + 5.0) == M.MAV_RESULT_ACCEPTED
        c.wait_for(lambda p: abs(p.z + 5.0) < 0.15 and abs(p.vz) < 0.2, 60)
        hold = c.latest("LOCAL_POSITION_NED")
        t_hold = hold.time_boot_ms
        c.wait_for(lambda p: p.time_boot_ms > t_hold + 5000, 30)  # 5 s of sim time holding
        held = c.latest("LOCAL_POSITION_NED")
        assert abs(held.z + 5.0) < 0.15 and abs(held.x - hold.x) < 0.2 and abs(held.y - hold.y) < 0.2
        assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        c.wait_for(lambda p: p.z > -0.1, 60)
        c.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 30, "HEARTBEAT")
        assert c.latest("EXTENDED_SYS_STATE").landed_state == M.MAV_LANDED_STATE_ON_GROUND
    finally:
        if c is not None:
            c.close()
        if ap is not None:
            ap.stop()
        out = plant.stop()
    assert "autopilot disconnected" in out, out
    assert ("lockstep," in out) == (clock == "lockstep"), out
    # the simulator's truth: up to 5 m, held there, back on the ground
    t, x = _truth(plant.truth)
    assert x[:, 2].min() == pytest.approx(-5.0, abs=0.3)
    assert x[-1, 2] > -0.05
    held_rows = np.abs(x[:, 2] + 5.0) < 0.3
    assert held_rows.sum() > 100 * 4  # more than 4 s of the 100 Hz log near 5 m


def test_four_vehicles_each_on_its_served_plant_fly_the_formation(tmp_path):
    from autopilot.scenario import load_scenario
    from sim.runners import Runner
    from sim.swarm.launcher import run_clock, stop_pids

    name, sim_s = "thesis-5.1", 22.0  # as the Chapter 5 bus test flies it (tests/sitl/test_bus.py)
    scn = load_scenario(name)
    port = bus_port(scn.n)
    swarm = f"hil{port}"
    plants, aps = [], []
    try:
        for v in scn.vehicles:
            served = ["--scenario", name, "--vehicle-id", str(v.vid), "--speed", "0", "--param", "SIM_MOTOR_TAU=0"]
            plants.append(PlantProcess(free_tcp_port(), served, tmp_path / f"truth-{v.vid}.csv"))
        endpoints = [f"tcp/127.0.0.1:{port + k}" for k in range(scn.n)]
        for k, v in enumerate(scn.vehicles):
            aps.append(AutopilotProcess(tmp_path / f"ap{v.vid}", instance=k, extra=[
                "--simulator", plants[k].url, "--scenario", name, "--vehicle-id", str(v.vid), "--lockstep",
                "--swarm", swarm, "--bus-listen", endpoints[k], "--bus-connect", ",".join(endpoints[:k])]))
        sim_done, wall = run_clock([k + 1 for k in range(scn.n)], swarm, endpoints, 0.02, sim_s)
    finally:
        stop_pids([a.pid for a in aps])
        for a in aps:
            a.stop()
        outs = [p.stop() for p in plants]
    assert sim_done == pytest.approx(sim_s), outs
    truth = {v.vid: _truth(tmp_path / f"truth-{v.vid}.csv") for v in scn.vehicles}
    logs = {vid: (t - t[0], x[:, 0:3]) for vid, (t, x) in truth.items()}
    ref = Runner(scn).run(sim_s)
    # the bus test's tolerance: the runner's error within 10 % + 5 mm at the checkpoints, below 1 cm at the end
    for tc in (10.0, 15.0, 20.0):
        k = int(np.argmin(np.abs(ref.t - tc)))
        err = scenario_formation_error(logs, scn, tc)
        assert abs(err - ref.formation_error_m[k]) <= 0.1 * ref.formation_error_m[k] + 0.005, (tc, err,
                                                                                               ref.formation_error_m[k])
    assert scenario_formation_error(logs, scn, sim_s - 0.1) < 0.01
    assert all("lockstep," in out for out in outs), outs
