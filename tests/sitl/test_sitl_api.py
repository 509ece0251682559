"""The public SITL API and its pytest plugin, as a user's own test suite uses them: the README's
example test, run by pytest in a folder outside the checkout with only the installed package."""

from __future__ import annotations

import os
import re
import subprocess
import sys
import time
from pathlib import Path

import pytest
from pymavlink import mavutil

from sim.swarm.launcher import VEHICLE_MODULES, spawn_positions
from sim.testing import Swarm

ROOT = Path(__file__).resolve().parents[2]


def _alive(pid: int) -> bool:
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        return any(mod in args for mod in VEHICLE_MODULES)  # (a forked vehicle has its zygote's)
    except OSError:
        return False


def test_sitl_vehicle_fixture_flies(sitl_vehicle):
    conn = mavutil.mavlink_connection(sitl_vehicle.gcs_url, source_system=255)
    try:
        assert conn.wait_heartbeat(timeout=10) is not None
        conn.mav.command_long_send(sitl_vehicle.sysid, 1, mavutil.mavlink.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0,
                                   0, 0, 0, 0)
        ack = conn.recv_match(type="COMMAND_ACK", blocking=True, timeout=5)
        assert ack is not None and ack.result == mavutil.mavlink.MAV_RESULT_ACCEPTED
    finally:
        conn.close()


def test_swarm_spawns_on_a_line_heartbeats_and_stops_every_pid(tmp_path):
    with Swarm(3, state_dir=tmp_path, log=False, spacing_m=4.0) as swarm:
        waited = swarm.wait_heartbeats()
        pids = swarm.pids
        assert sorted(v.sysid for v in swarm.vehicles) == [1, 2, 3] and waited < 60
        assert all(_alive(p) for p in pids)
        assert len({v.api_port for v in swarm.vehicles}) == 3
        # each vehicle on the ground at its own spawn point, which is its home (PX4's 3 m line, here 4 m)
        conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{swarm.gcs_port}", source_system=255)
        try:
            pos, home = {}, {}
            end = time.monotonic() + 20
            while (len(pos) < 3 or len(home) < 3) and time.monotonic() < end:
                msg = conn.recv_match(type=["LOCAL_POSITION_NED", "HOME_POSITION"], blocking=True, timeout=1)
                if msg is not None:
                    (pos if msg.get_type() == "LOCAL_POSITION_NED" else home)[msg.get_srcSystem()] = msg
        finally:
            conn.close()
        for k, sysid in enumerate((1, 2, 3)):
            assert abs(pos[sysid].x) < 0.05 and abs(pos[sysid].y - 4.0 * k) < 0.05 and abs(pos[sysid].z) < 0.05
            assert abs(home[sysid].x) < 1e-3 and abs(home[sysid].y - 4.0 * k) < 1e-3
    assert not any(_alive(p) for p in pids)


def test_spawn_layouts():
    assert spawn_positions(3, "line", 3.0) == [(0.0, 0.0), (0.0, 3.0), (0.0, 6.0)]
    assert spawn_positions(5, "grid", 2.0) == [(0.0, 0.0), (0.0, 2.0), (0.0, 4.0), (2.0, 0.0), (2.0, 2.0)]
    assert spawn_positions(2, "point") == [(0.0, 0.0)] * 2
    with pytest.raises(ValueError):
        spawn_positions(2, "circle")


def _readme_example() -> str:
    text = (ROOT / "README.md").read_text()
    block = re.search(r"<!-- sitl-test-example -->\s*```python\n(.*?)```", text, re.S)
    assert block, "README: the user's SITL test example (marked <!-- sitl-test-example -->) is missing"
    return block.group(1)


def test_the_readme_example_passes_outside_the_checkout(tmp_path):
    (tmp_path / "test_my_swarm.py").write_text(_readme_example())
    env = {k: v for k, v in os.environ.items() if k != "PYTHONPATH"}
    r = subprocess.run([sys.executable, "-m", "pytest", "-q", "-p", "no:cacheprovider", str(tmp_path)],
                       cwd=tmp_path, capture_output=True, text=True, timeout=600, env=env)
    assert r.returncode == 0, r.stdout[-3000:] + r.stderr[-2000:]
    assert re.search(r"\b2 passed\b", r.stdout), r.stdout[-2000:]
