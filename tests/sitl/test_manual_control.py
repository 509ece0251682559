"""The manual modes flown by pymavlink's MANUAL_CONTROL over real UDP, a joystick streaming at 20 Hz:
Position (centred sticks hold, full pitch gives MPC_VEL_MANUAL), Altitude (full throttle climbs at
MPC_Z_VEL_MAX_UP), Stabilized (full roll is MPC_MAN_TILT_MAX), Acro (the roll stick is a roll
rate), and the sticks' loss (NAV_RCL_ACT: Return)."""

from __future__ import annotations

import math
import threading
import time

from autopilot.mavlink.geodesy import Home
from tests.sitl.harness import NAN, Client, M

POSCTL, ALTCTL, ACRO, STABILIZED, AUTO, RTL = 3, 2, 5, 7, 4, 5


class Joystick:
    """MANUAL_CONTROL from its own thread at 20 Hz (x pitch, y roll, z throttle 0..1000, r yaw)."""

    def __init__(self, client: Client) -> None:
        self.client = client
        self.axes = (0, 0, 500, 0)
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def set(self, x: int = 0, y: int = 0, z: int = 500, r: int = 0) -> None:
        self.axes = (x, y, z, r)

    def _run(self) -> None:
        while not self._stop.is_set():
            x, y, z, r = self.axes
            # the socket is the test's client's: a datagram per send, so the two threads' sends never mix
            self.client.conn.mav.manual_control_send(self.client.target, x, y, z, r, 0)
            self._stop.wait(0.05)

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2)


def _main_mode(hb) -> int:
    return (hb.custom_mode >> 16) & 0xFF


def test_manual_modes_from_manual_control(vehicle):
    ap, c = vehicle
    assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
    assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, Home().alt_m + 4.0) == M.MAV_RESULT_ACCEPTED
    c.wait_for(lambda p: abs(p.z + 4.0) < 0.15 and abs(p.vz) < 0.2, 30)
    # no sticks yet: a manual mode is refused
    assert c.set_mode_px4(POSCTL) == M.MAV_RESULT_TEMPORARILY_REJECTED
    js = Joystick(c)
    try:
        time.sleep(0.3)
        assert c.set_mode_px4(POSCTL) == M.MAV_RESULT_ACCEPTED
        c.wait_for(lambda h: _main_mode(h) == POSCTL, 3, "HEARTBEAT")
        p0 = c.latest("LOCAL_POSITION_NED")
        time.sleep(3.0)  # centred: holds
        p1 = c.latest("LOCAL_POSITION_NED")
        assert math.dist((p0.x, p0.y, p0.z), (p1.x, p1.y, p1.z)) < 0.2
        js.set(x=1000)  # full forward (the heading is north)
        fast = c.wait_for(lambda p: p.vx > 4.7, 15)
        assert abs(fast.vy) < 0.3 and fast.vx < 5.3
        js.set()
        c.wait_for(lambda p: math.hypot(p.vx, p.vy) < 0.1, 15)

        assert c.set_mode_px4(ALTCTL) == M.MAV_RESULT_ACCEPTED
        js.set(z=1000)  # full throttle: MPC_Z_VEL_MAX_UP
        climb = c.wait_for(lambda p: p.vz < -1.9, 5)
        assert climb.vz > -2.1
        js.set()
        c.wait_for(lambda p: abs(p.vz) < 0.1, 10)

        assert c.set_mode_px4(STABILIZED) == M.MAV_RESULT_ACCEPTED
        js.set(y=1000)  # full right: MPC_MAN_TILT_MAX
        tilt = c.wait_for(lambda a: a.roll > math.radians(34), 3, "ATTITUDE")
        assert tilt.roll < math.radians(38)
        js.set()
        c.wait_for(lambda a: abs(a.roll) < math.radians(2), 3, "ATTITUDE")

        assert c.set_mode_px4(ACRO) == M.MAV_RESULT_ACCEPTED
        js.set(y=300)  # 30 % of MC_ACRO_R_MAX (100 deg/s)
        spin = c.wait_for(lambda a: a.rollspeed > math.radians(28), 2, "ATTITUDE")
        assert spin.rollspeed < math.radians(33)
        js.set(y=-300)  # and back the same way
        time.sleep(0.6)
        js.set()
        time.sleep(0.3)  # the centred stick's next MANUAL_CONTROL, and the rate loop's settling
        att = c.latest("ATTITUDE")
        assert abs(att.rollspeed) < math.radians(5)
        assert c.set_mode_px4(POSCTL) == M.MAV_RESULT_ACCEPTED
        c.wait_for(lambda a: abs(a.roll) < math.radians(3), 5, "ATTITUDE")
    finally:
        js.stop()
    # the sticks lost in a manual mode: NAV_RCL_ACT (2: Return) after COM_RC_LOSS_T
    t0 = time.monotonic()
    assert c.recv("STATUSTEXT", 5, cond=lambda s: "manual control lost" in s.text) is not None
    assert time.monotonic() - t0 < 2.0
    c.wait_for(lambda h: _main_mode(h) == AUTO and h.custom_mode >> 24 == RTL, 3, "HEARTBEAT")
