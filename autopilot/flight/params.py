"""The vehicle's parameters, declared once: name, default, min, max, unit, description.

Exposed as MAVLink parameters (integers as INT32, the rest REAL32, names <= 16 characters; PX4
names and meanings where PX4 has them, e.g. MIS_TAKEOFF_ALT, COM_DISARM_LAND), validated on load
and on PARAM_SET, and persisted per vehicle atomically (temp file, fsync, rename). A set that fails
validation is refused and the kept value is reported back (``autopilot.mavlink.params_protocol``).

The PX4 setup parameters (SYS_AUTOSTART, CAL_*_ID, COM_RC_IN_MODE) are here because
QGroundControl's PX4 pages read them to decide whether the vehicle is set up; they describe the
simulated vehicle and change nothing in it.
"""

from __future__ import annotations

import json
import math
import os
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.control.tracking import THM4_2_GAINS


@dataclass(frozen=True)
class ParamDef:
    name: str
    default: float
    min: float
    max: float
    unit: str
    description: str
    integer: bool = False
    choices: tuple[tuple[int, str], ...] = ()  # an enumeration: (value, meaning); nothing else accepted

    def check(self, value: float) -> str | None:
        """None if ``value`` is acceptable, else the reason."""
        if not isinstance(value, int | float) or isinstance(value, bool):
            return f"{self.name}: not a number"
        if not math.isfinite(value):
            return f"{self.name}: {value} is not finite"
        if value < self.min or value > self.max:
            return f"{self.name}: {value:g} outside [{self.min:g}, {self.max:g}] {self.unit}"
        if (self.integer or self.choices) and value != int(value):
            return f"{self.name}: must be an integer"
        if self.choices and int(value) not in (c for c, _ in self.choices):
            return f"{self.name}: {value:g} is not one of " + ", ".join(f"{c} ({t})" for c, t in self.choices)
        return None


def E(name: str, default: int, choices: tuple[tuple[int, str], ...], description: str) -> ParamDef:
    """An enumerated parameter (INT32)."""
    values = [c for c, _ in choices]
    return ParamDef(name, default, min(values), max(values), "", description, True, choices)


P = ParamDef


def gain_param(gain: str) -> str:
    """The parameter of a tracking-law gain: k_p -> CTL_KP, k_omega -> CTL_KOMEGA, l_v -> CTL_LV."""
    return "CTL_" + gain.replace("_", "").upper()


TABLE: tuple[ParamDef, ...] = (
    # flight behaviour
    P("MIS_TAKEOFF_ALT", 2.5, 0.5, 100, "m", "takeoff altitude above home"),
    P("MPC_XY_VEL_MAX", 5.0, 0.5, 20, "m/s", "horizontal speed limit of the reference generator"),
    P("MPC_Z_VEL_MAX_UP", 2.0, 0.2, 8, "m/s", "climb speed limit"),
    P("MPC_Z_VEL_MAX_DN", 1.5, 0.2, 5, "m/s", "descent speed limit"),
    P("MPC_ACC_MAX", 2.5, 0.2, 6, "m/s^2", "acceleration limit (per axis) of the reference, |a_d| in Assumption 4.1"),
    P("MPC_JERK_MAX", 6.0, 0.5, 50, "m/s^3", "jerk limit of the reference"),
    P("MPC_LAND_SPEED", 0.7, 0.2, 3, "m/s", "final descent speed in LAND"),
    P("RTL_RETURN_ALT", 10.0, 1, 150, "m", "return altitude above home in RTL"),
    E("RTL_TYPE", 0, ((0, "Return to closest safe point (home or rally point)"),
                      (1, "Return to closest rally point (home if none)")),
      "where RTL goes (PX4's 0 and 1; the mission-landing types are not modelled)"),
    P("NAV_ACC_RAD", 0.5, 0.05, 10, "m", "waypoint acceptance radius"),
    P("COM_DISARM_LAND", 2.0, 0, 20, "s", "disarm this long after touchdown (0: never)"),
    # the tracking law (Theorem 4.1 / 4.2)
    P("CTL_LAW", 1, 1, 2, "", "1: Theorem 4.1 (full state), 2: Theorem 4.2 (no linear velocity)", True),
    P("CTL_RATE_HZ", 500, 50, 2000, "Hz", "control (law) rate; checked against the gains"),
    P("CTL_DAMP_MATCH", 1, 0, 1, "", "1: matched discretisation of k_Omega, 0: plain zero-order hold", True),
    # the tracking laws' declared gains (Theorem 4.2's are Theorem 4.1's and its own): CTL_KP ... CTL_LV
    *(P(gain_param(g.name), g.default, g.min, g.max, g.unit, g.description) for g in THM4_2_GAINS),
    # vehicle model (the document's aircraft, Section 4.6)
    P("VEH_MASS", 3.0, 0.1, 50, "kg", "mass m (takes effect at restart)"),
    P("VEH_JXX", 0.13, 0.001, 10, "kg m^2", "inertia J_f[0,0] (restart)"),
    P("VEH_JYY", 0.13, 0.001, 10, "kg m^2", "inertia J_f[1,1] (restart)"),
    P("VEH_JZZ", 0.04, 0.001, 10, "kg m^2", "inertia J_f[2,2] (restart)"),
    # simulation realism (on by default in flights)
    P("SIM_ROTORS", 1, 0, 1, "", "quad-X rotor model with thrust limits and motor lag", True),
    P("SIM_ROTOR_FMAX", 15.0, 1, 200, "N", "maximum thrust per rotor"),
    P("SIM_MOTOR_TAU", 0.02, 0, 0.5, "s", "motor time constant"),
    P("SIM_WIND_N", 0.0, -30, 30, "m/s", "mean wind, north component"),
    P("SIM_WIND_E", 0.0, -30, 30, "m/s", "mean wind, east component"),
    P("SIM_GUST", 0.0, 0, 10, "m/s", "gust intensity (1 sigma per axis); none by default, as in PX4 SITL"),
    P("SIM_DRAG", 0.3, 0, 10, "N s/m", "linear drag coefficient"),
    P("SIM_NOISE", 1.0, 0, 10, "", "estimate error scale: 1 = 1 cm, 5 mm/s, 0.5 mrad (0.2 s corr.), gyro 2 mrad/s"),
    P("SIM_SEED", 0, 0, 1e6, "", "seed of wind and sensor noise (restart)", True),
    # battery
    P("BAT_CAPACITY", 5000, 100, 100000, "mAh", "battery capacity"),
    P("BAT_N_CELLS", 4, 1, 14, "", "cells in series", True),
    P("BAT_LOW_THR", 0.15, 0.12, 0.5, "norm", "low battery level: below this charge (fraction) a warning"),
    P("BAT_CRIT_THR", 0.07, 0.05, 0.5, "norm", "critical battery level (COM_LOW_BAT_ACT acts)"),
    P("BAT_EMERGEN_THR", 0.05, 0.03, 0.5, "norm", "emergency battery level (COM_LOW_BAT_ACT 2, 3: land)"),
    # PX4's multicopter cascade (autopilot/control/multicopter.py): offboard setpoints and the manual
    # modes; PX4's names, meanings and defaults (the rate loop's bandwidths MC_RATE_BW_* are ours)
    P("MPC_XY_P", 0.95, 0, 2, "1/s", "position error to velocity, horizontal"),
    P("MPC_Z_P", 1.0, 0.1, 1.5, "1/s", "position error to velocity, vertical"),
    P("MPC_XY_VEL_P_ACC", 1.8, 1.2, 5, "1/s", "velocity error to acceleration, horizontal"),
    P("MPC_Z_VEL_P_ACC", 4.0, 2, 15, "1/s", "velocity error to acceleration, vertical"),
    P("MPC_XY_VEL_I_ACC", 0.4, 0, 60, "1/s^2", "integral of the velocity error, horizontal"),
    P("MPC_Z_VEL_I_ACC", 2.0, 0.2, 3, "1/s^2", "integral of the velocity error, vertical"),
    P("MPC_TILTMAX_AIR", 45, 20, 89, "deg", "tilt limit of the position controller"),
    P("MPC_THR_HOVER", 0.5, 0.1, 0.8, "norm", "normalised thrust that hovers: offboard and stick thrust t "
      "gives t m g / MPC_THR_HOVER"),
    P("MPC_THR_MIN", 0.12, 0.05, 0.5, "norm", "least collective thrust of the position controller"),
    P("MPC_THR_MAX", 1.0, 0, 1, "norm", "largest collective thrust of the position controller"),
    P("MC_ROLL_P", 6.5, 0, 12, "1/s", "roll angle error to roll rate"),
    P("MC_PITCH_P", 6.5, 0, 12, "1/s", "pitch angle error to pitch rate"),
    P("MC_YAW_P", 2.8, 0, 5, "1/s", "heading error to yaw rate"),
    P("MC_YAW_WEIGHT", 0.4, 0, 1, "", "weight of the heading against roll and pitch in the attitude loop"),
    P("MC_ROLLRATE_MAX", 220, 0, 1800, "deg/s", "roll rate limit of the attitude loop"),
    P("MC_PITCHRATE_MAX", 220, 0, 1800, "deg/s", "pitch rate limit of the attitude loop"),
    P("MC_YAWRATE_MAX", 200, 0, 1800, "deg/s", "yaw rate limit of the attitude loop"),
    P("MC_RATE_BW_RP", 25, 1, 100, "1/s", "rate loop bandwidth, roll and pitch: G = J W (w_sp - w) + w x J w "
      "(stands in for PX4's normalised MC_ROLLRATE_*/MC_PITCHRATE_* PID)"),
    P("MC_RATE_BW_Y", 15, 1, 100, "1/s", "rate loop bandwidth, yaw"),
    # the manual modes (autopilot/flight/manual.py), PX4's sticks
    P("MAN_DEADZONE", 0.1, 0, 1, "", "stick deadzone (Position, Altitude, the yaw stick)"),
    P("MPC_MAN_TILT_MAX", 35, 1, 85, "deg", "largest tilt from the sticks (Stabilized, Altitude)"),
    P("MPC_MAN_Y_MAX", 150, 0, 400, "deg/s", "largest heading rate from the yaw stick"),
    P("MPC_MANTHR_MIN", 0.08, 0, 1, "norm", "thrust at the bottom of the throttle stick (Stabilized)"),
    P("MPC_MAN_Y_TAU", 0.08, 0, 5, "s", "time constant of the yaw stick's heading rate"),
    P("MPC_VEL_MANUAL", 5.0, 1, 20, "m/s", "horizontal speed at full stick (Position)"),
    P("MPC_ACC_HOR", 3.0, 2, 15, "m/s^2", "horizontal acceleration to the stick's speed and back (Position)"),
    P("MPC_HOLD_MAX_XY", 0.8, 0, 3, "m/s", "sticks released: the position is held once slower than this"),
    P("MC_ACRO_R_MAX", 100, 0, 1800, "deg/s", "roll rate at full stick (Acro)"),
    P("MC_ACRO_P_MAX", 100, 0, 1800, "deg/s", "pitch rate at full stick (Acro)"),
    P("MC_ACRO_Y_MAX", 100, 0, 1800, "deg/s", "yaw rate at full stick (Acro)"),
    P("MC_ACRO_EXPO", 0, 0, 1, "", "Acro roll and pitch expo"),
    P("MC_ACRO_EXPO_Y", 0, 0, 1, "", "Acro yaw expo"),
    P("MC_ACRO_SUPEXPO", 0, 0, 0.95, "", "Acro roll and pitch super-expo"),
    P("MC_ACRO_SUPEXPOY", 0, 0, 0.95, "", "Acro yaw super-expo"),
    P("COM_RC_LOSS_T", 0.5, 0, 35, "s", "manual-control loss: no MANUAL_CONTROL for this long"),
    # failsafes (PX4's names, values and defaults)
    P("COM_OF_LOSS_T", 1.0, 0, 60, "s", "offboard loss: no accepted setpoint for this long"),
    E("COM_OBL_RC_ACT", 5, ((0, "Position mode"), (1, "Altitude mode"), (2, "Stabilized mode"), (3, "Return mode"),
                            (4, "Land mode"), (5, "Hold mode"), (6, "Terminate"), (7, "Disarm")),
      "action on offboard loss (PX4's default is 0, which without a joystick falls to NAV_RCL_ACT; here Hold)"),
    E("NAV_RCL_ACT", 2, ((1, "Hold mode"), (2, "Return mode"), (3, "Land mode"), (5, "Terminate"), (6, "Disarm")),
      "action on manual-control loss"),
    P("COM_DL_LOSS_T", 10, 5, 300, "s", "ground-station link loss: no GCS heartbeat for this long", True),
    E("NAV_DLL_ACT", 0, ((0, "Disabled"), (1, "Hold mode"), (2, "Return mode"), (3, "Land mode"), (5, "Terminate"),
                         (6, "Disarm")), "action on ground-station link loss (terminate, disarm: the motors stop)"),
    P("COM_DLL_EXCEPT", 0, 0, 31, "", "link loss ignored in: bit 0 mission, bit 1 auto modes, bit 2 offboard", True),
    E("COM_LOW_BAT_ACT", 0, ((0, "Warning"), (2, "Land mode"),
                             (3, "Return at critical level, land at emergency level")), "action on low battery"),
    E("GF_ACTION", 2, ((0, "None"), (1, "Warning"), (2, "Hold mode"), (3, "Return mode"), (4, "Terminate"),
                       (5, "Land mode")), "action on a geofence breach"),
    P("GF_MAX_HOR_DIST", 0, 0, 10000, "m", "geofence: maximum horizontal distance from home (0: none)"),
    P("GF_MAX_VER_DIST", 0, 0, 10000, "m", "geofence: maximum height above home (0: none)"),
    # formation member
    P("FORM_NB_STALE_T", 0.5, 0.05, 10, "s", "a neighbour's data this much older than its link's delay bound: "
      "stale, dropped from the law"),
    P("FORM_NB_LOST_T", 2.0, 0.2, 60, "s", "no packet from a neighbour for this long: lost"),
    E("FORM_LOSS_ACT", 1, ((1, "Hold mode"), (2, "Return mode"), (3, "Land mode")),
      "leave FORMATION for this mode when no neighbour is fresh; rejoin when one is back"),
    # PX4 setup state, as QGroundControl reads it (the simulated vehicle is set up and calibrated)
    P("SYS_AUTOSTART", 4001, 0, 9999999, "", "airframe (PX4 4001: generic quadcopter X); informational", True),
    P("SYS_AUTOCONFIG", 0, 0, 2, "", "PX4 airframe auto-configuration request; informational", True),
    P("CAL_ACC0_ID", 1310988, 0, 16777215, "", "accelerometer 0 device id (non-zero: calibrated)", True),
    P("CAL_GYRO0_ID", 1310988, 0, 16777215, "", "gyroscope 0 device id (non-zero: calibrated)", True),
    P("CAL_MAG0_ID", 197388, 0, 16777215, "", "magnetometer 0 device id (non-zero: calibrated)", True),
    P("COM_RC_IN_MODE", 1, 0, 4, "", "manual control input (PX4: 1 = MAVLink joystick only; no RC in SITL)", True),
    # telemetry
    P("TEL_RATE_HZ", 50, 1, 200, "Hz", "fast telemetry rate on the API link (GCS link: PX4 normal-mode rates)"),
)

BY_NAME: dict[str, ParamDef] = {p.name: p for p in TABLE}
assert all(len(p.name) <= 16 for p in TABLE)


class ParamStore:
    """Current values, with validation and atomic persistence to ``path`` (JSON)."""

    def __init__(self, path: Path | None = None, overrides: dict[str, float] | None = None) -> None:
        self.path = path
        self.values: dict[str, float] = {p.name: float(p.default) for p in TABLE}
        self.load_errors: list[str] = []
        if path is not None and path.is_file():
            try:
                stored = json.loads(path.read_text())
                if not isinstance(stored, dict):
                    raise ValueError(f"holds a {type(stored).__name__}, not a mapping of names to values")
            except (OSError, ValueError) as e:
                # kept aside for the user, never overwritten by the next save
                aside = path.with_name(f"{path.name}.corrupt-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}")
                try:
                    os.replace(path, aside)
                    kept = f"kept as {aside.name}"
                except OSError as e2:
                    kept = f"could not be moved aside ({e2})"
                self.load_errors.append(f"{path.name} unreadable: {e}; {kept}; using defaults")
                stored = {}
            for name, value in stored.items():
                err = self._reason(name, value)
                if err:
                    self.load_errors.append(f"{path}: {err}; kept {self.values.get(name)}")
                else:
                    self.values[name] = float(value)
        for name, value in (overrides or {}).items():
            err = self._reason(name, value)
            if err:
                raise ValueError(err)
            self.values[name] = float(value)

    @staticmethod
    def _reason(name: str, value: object) -> str | None:
        d = BY_NAME.get(name)
        if d is None:
            return f"unknown parameter {name!r}"
        return d.check(value)  # type: ignore[arg-type]

    def __getitem__(self, name: str) -> float:
        return self.values[name]

    def index(self, name: str) -> int:
        return list(BY_NAME).index(name)

    def set(self, name: str, value: float, validate_extra=None) -> tuple[bool, float, str]:
        """Try to set; returns (accepted, value now kept, reason if refused). ``validate_extra`` may
        veto a value that is in range but inconsistent with the others (returns a reason or None)."""
        err = self._reason(name, value)
        if err is None and validate_extra is not None:
            err = validate_extra(name, float(value))
        if err is not None:
            return False, self.values.get(name, float("nan")), err
        self.values[name] = float(value)
        self.save()
        return True, self.values[name], ""

    def save(self) -> None:
        """Atomic write: a crash leaves either the old file or the new one, never a torn file."""
        if self.path is None:
            return
        write_durably(self.path, json.dumps(self.values, indent=1, sort_keys=True))

def fsync_dir(path: Path) -> None:
    """Flush a directory's entries (a rename into it) to disk; a no-op where directories cannot be opened."""
    try:
        fd = os.open(path, os.O_RDONLY)
    except OSError:
        return
    try:
        os.fsync(fd)
    except OSError:
        pass
    finally:
        os.close(fd)


def write_durably(path: Path, text: str) -> None:
    """Write ``text`` to ``path`` so that a crash leaves the old file or the new one: a temporary
    file flushed to disk, renamed over ``path``, and the folder flushed."""
    path.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp = tempfile.mkstemp(prefix=path.name + ".", dir=path.parent)
    try:
        with os.fdopen(fd, "w") as f:
            f.write(text)
            f.flush()
            os.fsync(f.fileno())
        os.replace(tmp, path)
        fsync_dir(path.parent)
    except BaseException:
        if os.path.exists(tmp):
            os.unlink(tmp)
        raise
