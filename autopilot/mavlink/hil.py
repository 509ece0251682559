"""PX4's simulator messages (SimulatorMavlink's protocol), both ways, with every unit and frame
converted here and nowhere else: the first building block of issue 22's boundary
(docs/research/simulator-boundary.md has the protocol as PX4, Gazebo and jMAVSim speak it).

Simulator to autopilot:
- HIL_SENSOR (107): specific force (m/s^2) and rates (rad/s) in body FRD, magnetic field (gauss,
  FRD), absolute pressure (hPa), pressure altitude (m), temperature (deg C), ``fields_updated``
  bits; ``id`` 0 is the sample that drives PX4's clock.
- HIL_GPS (113): degE7, mm above mean sea level, cm/s NED, accuracies read by PX4 as cm.
- HIL_STATE_QUATERNION (115): ground truth; quaternion w, x, y, z (FRD to NED); the acceleration
  is sent in mm/s^2 NED, as PX4 and Gazebo read it (the message's definition says mG).

Autopilot to simulator:
- HIL_ACTUATOR_CONTROLS (93): ``controls[0..3]`` the rotors' normalised commands 0..1 in PX4's
  iris order (front-right, rear-left, front-left, rear-right), ``mode`` 129 armed / 1 disarmed,
  ``flags`` bit 1 lockstep.

This project stores quaternions x, y, z, w (``*_xyzw``); MAVLink's HIL messages carry w, x, y, z.
"""

from __future__ import annotations

import math
from typing import NamedTuple

from autopilot.dialect import vtol_formation as m

from .geodesy import Home

# fields_updated groups (PX4 SimulatorMavlink's SensorSource): a group is taken only when all its bits are set
ACCEL = m.HIL_SENSOR_UPDATED_XACC | m.HIL_SENSOR_UPDATED_YACC | m.HIL_SENSOR_UPDATED_ZACC  # 7
GYRO = m.HIL_SENSOR_UPDATED_XGYRO | m.HIL_SENSOR_UPDATED_YGYRO | m.HIL_SENSOR_UPDATED_ZGYRO  # 56
MAG = m.HIL_SENSOR_UPDATED_XMAG | m.HIL_SENSOR_UPDATED_YMAG | m.HIL_SENSOR_UPDATED_ZMAG  # 448
BARO = m.HIL_SENSOR_UPDATED_ABS_PRESSURE | m.HIL_SENSOR_UPDATED_PRESSURE_ALT | m.HIL_SENSOR_UPDATED_TEMPERATURE  # 6656
ALL_SENSORS = ACCEL | GYRO | MAG | BARO  # 7167
LOCKSTEP = m.HIL_ACTUATOR_CONTROLS_FLAGS_LOCKSTEP  # 1
MODE_ARMED = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED | m.MAV_MODE_FLAG_SAFETY_ARMED  # 129
MODE_DISARMED = m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED  # 1
INT16_MAX = 32767
# the Earth's field at the default home (Zurich, as jMAVSim sends it), gauss NED: the simulator
# senses it, the autopilot's estimator takes its heading from it (no WMM table here: a simulator
# elsewhere must send the same field, or the heading is off by the difference in declination)
EARTH_FIELD_NED_GAUSS = (0.21506, 0.01021, 0.42974)
HIL_STATE_QUATERNION_ID = m.MAVLINK_MSG_ID_HIL_STATE_QUATERNION

# ISA troposphere (ICAO): sea-level pressure and temperature, lapse rate, g M / (R L)
P0_HPA = 1013.25
T0_K = 288.15
LAPSE_K_M = 0.0065
ISA_EXPONENT = 5.25588


def isa_pressure_hpa(alt_amsl_m: float) -> float:
    """Static pressure (hPa) at an altitude above mean sea level (m), ISA troposphere."""
    return P0_HPA * (1.0 - LAPSE_K_M * alt_amsl_m / T0_K) ** ISA_EXPONENT


def isa_altitude_m(pressure_hpa: float) -> float:
    """The inverse of :func:`isa_pressure_hpa` (m above mean sea level)."""
    return T0_K / LAPSE_K_M * (1.0 - (pressure_hpa / P0_HPA) ** (1.0 / ISA_EXPONENT))


def isa_temperature_c(alt_amsl_m: float) -> float:
    return T0_K - LAPSE_K_M * alt_amsl_m - 273.15


def _cm_s(v_m_s: float) -> int:
    """m/s to an int16 cm/s field, saturated."""
    return max(-INT16_MAX, min(INT16_MAX, int(round(100.0 * v_m_s))))


def _wxyz(quat_xyzw) -> list[float]:
    """x, y, z, w -> MAVLink's w, x, y, z, scalar made non-negative (the same rotation)."""
    x, y, z, w = (float(c) for c in quat_xyzw)
    s = -1.0 if w < 0.0 else 1.0
    return [s * w, s * x, s * y, s * z]


def hil_sensor(time_usec: int, accel_frd_m_s2, gyro_frd_rad_s, mag_frd_gauss, alt_amsl_m: float,
               fields_updated: int = ALL_SENSORS, sensor_id: int = 0) -> m.MAVLink_hil_sensor_message:
    """One IMU/mag/baro sample: specific force and rates in body FRD (the accelerometer reads
    about -9.81 m/s^2 on z at rest), the field in gauss FRD, the barometer from the altitude
    (ISA pressure and temperature)."""
    return m.MAVLink_hil_sensor_message(
        int(time_usec), *(float(v) for v in accel_frd_m_s2), *(float(v) for v in gyro_frd_rad_s),
        *(float(v) for v in mag_frd_gauss), isa_pressure_hpa(alt_amsl_m), 0.0, float(alt_amsl_m),
        isa_temperature_c(alt_amsl_m), int(fields_updated), int(sensor_id))


def hil_gps(time_usec: int, home: Home, pos_ned_m, vel_ned_m_s, eph_m: float = 0.3, epv_m: float = 0.4,
            satellites: int = 10, fix_type: int = 3) -> m.MAVLink_hil_gps_message:
    """A GNSS fix at local NED position ``pos_ned_m`` about ``home``: degE7, mm AMSL, velocity in cm/s
    NED with its ground speed and course (cdeg; unknown at rest); accuracies in cm (as PX4 reads
    them: the message's definition says HDOP x 100)."""
    lat, lon, alt = home.to_geodetic(*(float(v) for v in pos_ned_m))
    vn, ve, vd = (float(v) for v in vel_ned_m_s)
    ground = math.hypot(vn, ve)
    cog = 65535 if ground < 0.05 else int(round(math.degrees(math.atan2(ve, vn)) % 360.0 * 100.0)) % 36000
    return m.MAVLink_hil_gps_message(
        int(time_usec), int(fix_type), int(round(lat * 1e7)), int(round(lon * 1e7)), int(round(alt * 1000.0)),
        min(65535, int(round(eph_m * 100.0))), min(65535, int(round(epv_m * 100.0))),
        min(65535, int(round(ground * 100.0))), _cm_s(vn), _cm_s(ve), _cm_s(vd), cog, int(satellites))


def hil_state_quaternion(time_usec: int, home: Home, pos_ned_m, vel_ned_m_s, quat_xyzw, rate_frd_rad_s,
                         acc_ned_m_s2) -> m.MAVLink_hil_state_quaternion_message:
    """Ground truth: attitude FRD to NED (sent w, x, y, z), body rates, position, velocity (cm/s)
    and acceleration (NED, sent in mm/s^2 as PX4 reads it)."""
    lat, lon, alt = home.to_geodetic(*(float(v) for v in pos_ned_m))
    acc = [max(-INT16_MAX, min(INT16_MAX, int(round(1000.0 * float(a))))) for a in acc_ned_m_s2]
    speed = min(65535, int(round(100.0 * math.sqrt(sum(float(v) ** 2 for v in vel_ned_m_s)))))
    return m.MAVLink_hil_state_quaternion_message(
        int(time_usec), _wxyz(quat_xyzw), *(float(v) for v in rate_frd_rad_s), int(round(lat * 1e7)),
        int(round(lon * 1e7)), int(round(alt * 1000.0)), *(_cm_s(float(v)) for v in vel_ned_m_s), speed, speed, *acc)


class SensorSample(NamedTuple):
    """What the autopilot takes from one HIL_SENSOR: None for a group whose bits are not all set."""

    time_usec: int
    sensor_id: int
    accel_frd_m_s2: tuple[float, float, float] | None
    gyro_frd_rad_s: tuple[float, float, float] | None
    mag_frd_gauss: tuple[float, float, float] | None
    baro_alt_amsl_m: float | None  # from abs_pressure (ISA), as PX4 does (it ignores pressure_alt)


def sensor_sample(msg) -> SensorSample:
    """A received HIL_SENSOR in this project's units (PX4's reading of the bits: a whole group or nothing)."""
    f = int(msg.fields_updated)

    def group(bits: int, values) -> tuple[float, float, float] | None:
        return tuple(float(v) for v in values) if f & bits == bits else None

    return SensorSample(int(msg.time_usec), int(getattr(msg, "id", 0)),
                        group(ACCEL, (msg.xacc, msg.yacc, msg.zacc)), group(GYRO, (msg.xgyro, msg.ygyro, msg.zgyro)),
                        group(MAG, (msg.xmag, msg.ymag, msg.zmag)),
                        isa_altitude_m(msg.abs_pressure) if f & BARO == BARO and msg.abs_pressure > 0 else None)


def hil_actuator_controls(time_usec: int, motors, armed: bool, lockstep: bool = True
                          ) -> m.MAVLink_hil_actuator_controls_message:
    """The rotors' normalised commands (0..1, PX4's iris order), zeros when disarmed, as PX4 sends them."""
    controls = [float(max(0.0, min(1.0, u))) if armed else 0.0 for u in motors]
    controls += [0.0] * (16 - len(controls))
    return m.MAVLink_hil_actuator_controls_message(int(time_usec), controls, MODE_ARMED if armed else MODE_DISARMED,
                                                   LOCKSTEP if lockstep else 0)


class ActuatorCommand(NamedTuple):
    time_usec: int
    motors: tuple[float, ...]  # the first ``n`` controls, clipped to 0..1
    armed: bool
    lockstep: bool


def actuator_command(msg, n: int = 4) -> ActuatorCommand:
    """A received HIL_ACTUATOR_CONTROLS: the first ``n`` rotor commands (NaN counts as 0)."""
    motors = tuple(0.0 if not math.isfinite(u) else max(0.0, min(1.0, float(u))) for u in list(msg.controls)[:n])
    return ActuatorCommand(int(msg.time_usec), motors, bool(msg.mode & m.MAV_MODE_FLAG_SAFETY_ARMED),
                           bool(int(msg.flags) & LOCKSTEP))
