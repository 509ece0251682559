"""PX4's simulator messages through real MAVLink 2 bytes (pack, parse): the units and frames of
autopilot.mavlink.hil, the fields_updated groups as PX4 reads them, the quaternion order."""

from __future__ import annotations

import math

import numpy as np
import pytest

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink import hil
from autopilot.mavlink.geodesy import Home


def _wire(msg):
    """``msg`` packed by one MAVLink 2 endpoint and parsed by another."""
    tx, rx = m.MAVLink(None, srcSystem=1, srcComponent=1), m.MAVLink(None)
    buf = msg.pack(tx)
    out = rx.parse_buffer(buf)
    assert out and len(out) == 1, out
    return out[0]


def test_the_groups_are_pxs():
    assert (hil.ACCEL, hil.GYRO, hil.MAG, hil.BARO, hil.ALL_SENSORS) == (7, 56, 448, 6656, 7167)
    assert (hil.LOCKSTEP, hil.MODE_ARMED, hil.MODE_DISARMED) == (1, 129, 1)


def test_isa_round_trip_and_sea_level():
    assert hil.isa_pressure_hpa(0.0) == pytest.approx(1013.25)
    assert hil.isa_pressure_hpa(500.0) == pytest.approx(954.61, abs=0.01)  # the ICAO table at 500 m
    assert hil.isa_pressure_hpa(1000.0) == pytest.approx(898.75, abs=0.01)  # and at 1000 m (89 875 Pa)
    for alt in (-100.0, 0.0, 488.0, 3000.0):
        assert hil.isa_altitude_m(hil.isa_pressure_hpa(alt)) == pytest.approx(alt, abs=1e-6)


def test_hil_sensor_round_trip_and_partial_groups():
    msg = _wire(hil.hil_sensor(4000, (0.1, -0.2, -9.81), (0.01, 0.02, -0.03), (0.21, 0.01, 0.43), 490.0))
    s = hil.sensor_sample(msg)
    assert s.time_usec == 4000 and s.sensor_id == 0
    np.testing.assert_allclose(s.accel_frd_m_s2, (0.1, -0.2, -9.81), rtol=1e-6)
    np.testing.assert_allclose(s.gyro_frd_rad_s, (0.01, 0.02, -0.03), rtol=1e-6)
    np.testing.assert_allclose(s.mag_frd_gauss, (0.21, 0.01, 0.43), rtol=1e-6)
    assert s.baro_alt_amsl_m == pytest.approx(490.0, abs=0.05)  # float32 hPa on the wire
    # only some baro bits: PX4 takes no baro sample; a second IMU (id 1) does not drive the clock
    part = hil.sensor_sample(_wire(hil.hil_sensor(8000, (0, 0, -9.8), (0, 0, 0), (0, 0, 0), 0.0,
                                                  fields_updated=hil.ACCEL | hil.GYRO | 512, sensor_id=1)))
    assert part.mag_frd_gauss is None and part.baro_alt_amsl_m is None and part.sensor_id == 1
    assert part.accel_frd_m_s2 is not None


def test_hil_gps_units_course_and_saturation():
    home = Home()
    msg = _wire(hil.hil_gps(1_000_000, home, (10.0, -5.0, -20.0), (3.0, 4.0, -0.5)))
    lat, lon, alt = home.to_geodetic(10.0, -5.0, -20.0)
    assert (msg.lat, msg.lon, msg.alt) == (round(lat * 1e7), round(lon * 1e7), round(alt * 1000))
    assert msg.alt == round((home.alt_m + 20.0) * 1000)  # mm above sea level, up positive
    assert (msg.vn, msg.ve, msg.vd, msg.vel) == (300, 400, -50, 500)
    assert msg.cog == round(math.degrees(math.atan2(4.0, 3.0)) * 100)
    assert (msg.fix_type, msg.satellites_visible, msg.eph, msg.epv) == (3, 10, 30, 40)
    still = _wire(hil.hil_gps(0, home, (0, 0, 0), (0.0, 0.0, 0.0)))
    assert still.cog == 65535 and (still.lat, still.lon) == (round(home.lat_deg * 1e7), round(home.lon_deg * 1e7))
    fast = _wire(hil.hil_gps(0, home, (0, 0, 0), (400.0, -400.0, 0.0)))
    assert (fast.vn, fast.ve) == (32767, -32767)


def test_hil_state_quaternion_order_and_units():
    home = Home()
    q_xyzw = np.array([0.1, -0.2, 0.3, -0.9])
    q_xyzw /= np.linalg.norm(q_xyzw)
    msg = _wire(hil.hil_state_quaternion(5, home, (1.0, 2.0, -3.0), (0.5, -0.25, 0.1), q_xyzw, (0.1, 0.2, 0.3),
                                         (0.0, 0.0, 1.5)))
    # w, x, y, z on the wire, the same rotation with w >= 0
    np.testing.assert_allclose(msg.attitude_quaternion, -np.array([q_xyzw[3], *q_xyzw[:3]]), rtol=1e-6)
    assert (msg.vx, msg.vy, msg.vz) == (50, -25, 10)
    assert (msg.xacc, msg.yacc, msg.zacc) == (0, 0, 1500)  # mm/s^2, as PX4 reads it
    np.testing.assert_allclose((msg.rollspeed, msg.pitchspeed, msg.yawspeed), (0.1, 0.2, 0.3), rtol=1e-6)


def test_actuator_controls_both_ways():
    msg = _wire(hil.hil_actuator_controls(12_000, (0.5, 0.55, 1.2, -0.1), armed=True))
    cmd = hil.actuator_command(msg)
    assert cmd == hil.ActuatorCommand(12_000, (0.5, pytest.approx(0.55), 1.0, 0.0), True, True)
    assert msg.mode == 129 and msg.flags == 1 and len(msg.controls) == 16
    off = hil.actuator_command(_wire(hil.hil_actuator_controls(0, (0.7, 0.7, 0.7, 0.7), armed=False,
                                                               lockstep=False)))
    assert off.motors == (0.0, 0.0, 0.0, 0.0) and not off.armed and not off.lockstep
    nan = m.MAVLink_hil_actuator_controls_message(0, [math.nan] * 16, 129, 1)
    assert hil.actuator_command(nan).motors == (0.0, 0.0, 0.0, 0.0)
