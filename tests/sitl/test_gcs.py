"""The ground station against real vehicle processes: discovery, commands to one or all with
acknowledgements, parameters (a refused set keeps the old value), goto, and a recorded .tlog read
back with pymavlink."""

from __future__ import annotations

import json
import subprocess
import sys

import pytest
from pymavlink import mavutil

from tests.sitl.harness import AutopilotProcess, free_udp_port, run_gcs


@pytest.fixture(scope="module")
def swarm(tmp_path_factory):
    state = tmp_path_factory.mktemp("gcs")
    port = free_udp_port()
    procs = [AutopilotProcess(state, instance=i, gcs_port=port, extra=["--speed", "2", "--no-log"]) for i in range(2)]
    try:
        yield port, procs
    finally:
        for p in procs:
            p.stop()


def _vehicles(capsys, port: int) -> dict[int, dict]:
    code, out = run_gcs(capsys, "--port", str(port), "vehicles", "--wait", "2", "--json")
    assert code == 0, out
    return {v["sysid"]: v for v in json.loads(out)}


def test_vehicles_commands_and_params(swarm, capsys, tmp_path):
    port, _ = swarm
    p = str(port)
    vs = _vehicles(capsys, port)
    assert sorted(vs) == [1, 2]
    for v in vs.values():
        # on the ground PX4 reports AUTO.LOITER (Hold); "landed" tells the ground apart
        assert v["mode"] == "HOLD" and not v["armed"] and v["landed"] == "on ground"
        assert v["link_quality"] > 0.99 and v["battery_pct"] == 100 and abs(v["pos_ned_m"][2]) < 0.1
    # a vehicle that is not there: named, nothing sent
    code, out = run_gcs(capsys, "--port", p, "arm", "--sysid", "7", "--wait", "1")
    assert code != 0 and "vehicle(s) [7] not heard" in out
    # the whole swarm: every vehicle answers for itself
    code, out = run_gcs(capsys, "--port", p, "arm", "--all")
    assert code == 0 and "vehicle 1: arm ACCEPTED" in out and "vehicle 2: arm ACCEPTED" in out, out
    code, out = run_gcs(capsys, "--port", p, "takeoff", "3", "--all")
    assert code == 0 and out.count("takeoff ACCEPTED") == 2, out
    # parameters: a good set, a refused one (Assumption 4.1) keeping the old value, a read
    code, out = run_gcs(capsys, "--port", p, "param", "set", "MPC_XY_VEL_MAX", "4", "--all")
    assert code == 0 and out.count("MPC_XY_VEL_MAX = 4 (set)") == 2, out
    code, out = run_gcs(capsys, "--port", p, "param", "set", "CTL_KP", "9", "--sysid", "1")
    assert code == 1 and "CTL_KP refused, kept" in out, out
    code, out = run_gcs(capsys, "--port", p, "param", "get", "CTL_KP", "--sysid", "1", "2")
    assert code == 0 and "vehicle 1: CTL_KP = " in out and "vehicle 2: CTL_KP = " in out, out
    code, out = run_gcs(capsys, "--port", p, "param", "list", "--sysid", "2", "--json")
    params = json.loads(out)["2"]
    from autopilot.flight.params import TABLE

    assert code == 0 and set(params) == {q.name for q in TABLE} and params["MPC_XY_VEL_MAX"] == 4.0
    # unknown mode: refused before anything is sent
    code, out = run_gcs(capsys, "--port", p, "mode", "WARP", "--all")
    assert code != 0 and "unknown mode 'WARP'" in out


def test_goto_hold_land_and_a_recorded_tlog(swarm, capsys, tmp_path):
    port, _ = swarm
    p = str(port)
    vs = _vehicles(capsys, port)
    if not all(v["armed"] for v in vs.values()):
        run_gcs(capsys, "--port", p, "arm", "--all")
        run_gcs(capsys, "--port", p, "takeoff", "3", "--all")
    tlog = tmp_path / "flight.tlog"
    # a separate ground-station process (the port is its own while it records)
    rec = subprocess.run([sys.executable, "-m", "gcs.cli", "--port", p, "record", str(tlog), "--seconds", "4"],
                         capture_output=True, text=True, timeout=30)
    assert rec.returncode == 0 and "from 2 vehicle(s)" in rec.stdout, rec.stdout + rec.stderr
    assert tlog.stat().st_size > 1000
    log = mavutil.mavlink_connection(str(tlog))
    kinds: dict[str, set[int]] = {}
    while (msg := log.recv_match()) is not None:
        kinds.setdefault(msg.get_type(), set()).add(msg.get_srcSystem())
    assert kinds["HEARTBEAT"] == {1, 2} and kinds["LOCAL_POSITION_NED"] == {1, 2} and "ATTITUDE" in kinds
    assert kinds["ACTUATOR_OUTPUT_STATUS"] == {1, 2}
    code, out = run_gcs(capsys, "plot", str(tlog), "--out", str(tmp_path / "plots"))
    assert code == 0 and (tmp_path / "plots" / "trajectories_3d.png").stat().st_size > 10000, out
    assert (tmp_path / "plots" / "thrust.png").is_file()
    code, out = run_gcs(capsys, "--port", p, "goto", "--ned", "5", "2", "-4", "--sysid", "1")
    assert code == 0 and "vehicle 1: goto ACCEPTED" in out, out
    import time

    end = time.monotonic() + 20
    pos = None
    while time.monotonic() < end:
        pos = _vehicles(capsys, port)[1]["pos_ned_m"]
        if abs(pos[0] - 5) < 0.3 and abs(pos[1] - 2) < 0.3 and abs(pos[2] + 4) < 0.3:
            break
    assert abs(pos[0] - 5) < 0.3 and abs(pos[1] - 2) < 0.3 and abs(pos[2] + 4) < 0.3, pos
    code, out = run_gcs(capsys, "--port", p, "mode", "HOLD", "--sysid", "2")
    assert code == 0 and "vehicle 2: mode HOLD ACCEPTED" in out, out
    code, out = run_gcs(capsys, "--port", p, "land", "--all")
    assert code == 0 and out.count("land ACCEPTED") == 2, out
