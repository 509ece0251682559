"""``autopilot --plant rotorpy``: a vehicle process flying RotorPy 3.0's Hummingbird, flown by
pymavlink as a ground station (arm, take off, hold, land)."""

from __future__ import annotations

import csv

import numpy as np

from autopilot.mavlink.geodesy import Home
from tests.sitl.harness import NAN, AutopilotProcess, Client, M


def test_a_vehicle_process_flies_rotorpys_hummingbird(tmp_path):
    ap = AutopilotProcess(tmp_path, extra=["--plant", "rotorpy"])
    c = Client(ap.gcs_port)
    try:
        c.wait_heartbeat(30)
        assert c.latest("EXTENDED_SYS_STATE", 10).landed_state == M.MAV_LANDED_STATE_ON_GROUND
        params = {}
        for name in ("VEH_MASS", "CTL_RATE_HZ"):
            c.conn.mav.param_request_read_send(c.target, 1, name.encode(), -1)
            msg = c.recv("PARAM_VALUE", 5, cond=lambda p, n=name: p.param_id == n)
            params[name] = msg.param_value
        assert params == {"VEH_MASS": 0.5, "CTL_RATE_HZ": 250.0}  # the Hummingbird's, at RotorPy's rate
        assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
        assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, Home().alt_m + 3.0) == M.MAV_RESULT_ACCEPTED
        top = c.wait_for(lambda p: abs(p.z + 3.0) < 0.15 and abs(p.vz) < 0.2, 60)
        later = c.wait_for(lambda p: p.time_boot_ms > top.time_boot_ms + 2000, 20)
        assert abs(later.z + 3.0) < 0.15 and np.hypot(later.x - top.x, later.y - top.y) < 0.1
        assert c.command(M.MAV_CMD_NAV_LAND) == M.MAV_RESULT_ACCEPTED
        c.wait_for(lambda p: p.z > -0.1, 60)
        c.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 30, "HEARTBEAT")
    finally:
        c.close()
        ap.stop()
    # the flight log (the estimate, here RotorPy's state converted to NED): up to 3 m and back
    log = sorted((tmp_path / "vehicle-1").glob("flight-*.csv"))[-1]
    z = np.array([float(r["pos_d"]) for r in csv.DictReader(log.open())])
    assert abs(z.min() + 3.0) < 0.2 and z[-1] > -0.05
