"""The vehicle process's loop, run in-process faster than real time (no sockets read): takeoff,
hold, reposition, land with rotors, ground, wind and sensor noise on; Theorem 4.1 and 4.2."""

from __future__ import annotations

import numpy as np

from autopilot.control.laws import LAWS
from autopilot.flight.modes import Mode
from autopilot.vehicle import Vehicle
from sim.swarm.vehicle_process import build_vehicle


def _vehicle(tmp_path, **params):
    return build_vehicle(0, state_dir=tmp_path, log=False, param_overrides=params or None,
                         gcs_url="udp://127.0.0.1:9", api_url="udp://127.0.0.1:9")


def _fly(v: Vehicle, seconds: float) -> None:
    for _ in range(int(seconds / (5 * v.dt_ctrl))):
        v.control_batch(5)


def _mission(v: Vehicle, tol_xy: float) -> None:
    assert v.pre_arm_ok()[0]
    assert v.modes.arm(True)[0]
    assert v.modes.takeoff(v.x[0:3], 3.0)[0]
    v.begin_flight()
    _fly(v, 12)
    assert v.modes.mode == Mode.HOLD and abs(v.x[2] + 3.0) < 0.25
    assert v.modes.goto(np.array([10.0, -5.0, -4.0]))[0]
    _fly(v, 25)
    assert np.linalg.norm(v.x[0:3] - [10, -5, -4]) < tol_xy and np.linalg.norm(v.x[3:6]) < 0.3
    assert v.margin > 0 and np.all(np.isfinite(v.x))
    assert v.modes.land(v.est[0:3])[0]
    _fly(v, 15)
    assert v.modes.landed and not v.modes.armed and v.plant.x[2] == 0.0


def test_theorem_4_1_flight_with_realism(tmp_path):
    v = _vehicle(tmp_path)
    _mission(v, 0.4)


def test_theorem_4_2_flight_without_velocity(tmp_path):
    # (4.42) needs k_q k_beta > (T_b/m)^2 (1/(L_p-L_v) + L_p^2/L_v^3): smaller reference limits and
    # stiffer attitude gains make it hold (600 > 563)
    v = _vehicle(tmp_path, CTL_LAW=2, MPC_ACC_MAX=1.0, CTL_KP=0.8, CTL_KD=1.2, CTL_KQ=20, CTL_KBETA=30, CTL_KOMEGA=3,
                 CTL_KR=1.0, CTL_KV=1.5)
    assert v.law_id == LAWS["thm4.2"].law_id
    _mission(v, 0.5)
    v2 = _vehicle(tmp_path / "b", CTL_LAW=2)  # the default attitude gains break (4.42): arming refused
    ok, why = v2.pre_arm_ok()
    assert not ok and "(4.42)" in why
