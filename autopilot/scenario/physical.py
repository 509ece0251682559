"""Plant parameters as plain data, and the 13-state layout the physics and the estimate share.

Everything a scenario file or a vehicle's parameters say about the simulated body: the rigid body
(mass, inertia J_f in FRD, gravity; (2.9)-(2.12)), the quad-X rotors, the wind and the sensor-noise
model. Validated on construction (a ValueError names the field). The physics that uses them lives
in ``sim/physics/`` (rigid_body, motors, world; the mixer in ``autopilot.control.mixer``); these
classes carry no behaviour beyond checks and derived constants, so the spec, the ground station
and the vehicle can hold them without the physics.

State vector ``x`` (13,) float64: ``pos_ned_m[0:3], vel_ned_m_s[3:6], quat_xyzw[6:10] (body-to-NED,
document order), rate_frd_rad_s[10:13]``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

POS = slice(0, 3)
VEL = slice(3, 6)
QUAT = slice(6, 10)
RATE = slice(10, 13)
STATE_DIM = 13


@dataclass
class RigidBodyParams:
    """Mass (kg), inertia J_f (kg m^2, FRD) and gravity (m/s^2); defaults of Sections 4.6 and 5.6."""

    mass_kg: float = 3.0
    inertia_kg_m2: np.ndarray = field(default_factory=lambda: np.diag([0.13, 0.13, 0.04]))
    gravity_m_s2: float = 9.8

    def __post_init__(self) -> None:
        self.inertia_kg_m2 = np.ascontiguousarray(self.inertia_kg_m2, dtype=float)
        if not (self.mass_kg > 0 and math.isfinite(self.mass_kg)):
            raise ValueError(f"mass_kg must be finite and > 0, got {self.mass_kg}")
        if self.inertia_kg_m2.shape != (3, 3) or not np.all(np.isfinite(self.inertia_kg_m2)):
            raise ValueError("inertia_kg_m2 must be a finite 3x3 matrix")
        if not np.allclose(self.inertia_kg_m2, self.inertia_kg_m2.T) or np.any(
            np.linalg.eigvalsh(self.inertia_kg_m2) <= 0
        ):
            raise ValueError("inertia_kg_m2 must be symmetric positive definite")
        self.inertia_inv = np.linalg.inv(self.inertia_kg_m2)


@dataclass
class QuadXParams:
    """Arm length (m), yaw moment per newton of thrust (m), max thrust per rotor (N), lag (s)."""

    arm_m: float = 0.25
    yaw_moment_per_thrust_m: float = 0.016
    max_thrust_per_rotor_n: float = 15.0
    motor_time_constant_s: float = 0.02

    def __post_init__(self) -> None:
        for name in ("arm_m", "yaw_moment_per_thrust_m", "max_thrust_per_rotor_n"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"rotors.{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.motor_time_constant_s) and self.motor_time_constant_s >= 0):
            raise ValueError("rotors.motor_time_constant_s must be finite and >= 0")

    def allocation(self) -> np.ndarray:
        """A (4, 4) mapping rotor thrusts to [T, Gx, Gy, Gz]."""
        d = self.arm_m / math.sqrt(2.0)
        km = self.yaw_moment_per_thrust_m
        return np.array(
            [[1.0, 1.0, 1.0, 1.0], [-d, d, d, -d], [d, -d, d, -d], [km, km, -km, -km]]
        )

    def max_total_thrust_n(self) -> float:
        return 4.0 * self.max_thrust_per_rotor_n


@dataclass
class WindParams:
    """Mean wind (NED, m/s), gust intensity (m/s, 1-sigma per axis), gust correlation time (s),
    and the linear drag coefficient (N per m/s of airspeed)."""

    mean_ned_m_s: np.ndarray = field(default_factory=lambda: np.zeros(3))
    gust_sigma_m_s: float = 0.0
    gust_time_s: float = 2.0
    drag_n_per_m_s: float = 0.0

    def __post_init__(self) -> None:
        self.mean_ned_m_s = np.asarray(self.mean_ned_m_s, dtype=float).reshape(3)
        if not np.all(np.isfinite(self.mean_ned_m_s)):
            raise ValueError("wind.mean_ned_m_s must be finite")
        for name in ("gust_sigma_m_s", "drag_n_per_m_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"wind.{name} must be finite and >= 0, got {v}")
        if not (math.isfinite(self.gust_time_s) and self.gust_time_s > 0):
            raise ValueError("wind.gust_time_s must be finite and > 0")


@dataclass
class SensorNoiseParams:
    """1-sigma error on each estimate channel (position m, velocity m/s, attitude rad as a small
    rotation, body rate rad/s) and a constant gyro bias (rad/s, per axis, drawn once).

    Position, velocity and attitude come from an estimator, whose error is smooth: with
    ``corr_time_s`` > 0 they are first-order Gauss-Markov processes with that correlation time
    (0: white, a new draw every period). Body rates are gyro readings: always white. White attitude
    noise at 1 kHz is not what an estimator gives, and the document's stiff attitude gains turn it
    into torque noise large enough to clip the rotors (which lifts the vehicle: see errata)."""

    pos_m: float = 0.0
    vel_m_s: float = 0.0
    att_rad: float = 0.0
    rate_rad_s: float = 0.0
    gyro_bias_rad_s: float = 0.0
    corr_time_s: float = 0.0

    def __post_init__(self) -> None:
        for name in ("pos_m", "vel_m_s", "att_rad", "rate_rad_s", "gyro_bias_rad_s", "corr_time_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v >= 0):
                raise ValueError(f"sensor_noise.{name} must be finite and >= 0, got {v}")

    @property
    def enabled(self) -> bool:
        return any(getattr(self, n) > 0 for n in ("pos_m", "vel_m_s", "att_rad", "rate_rad_s", "gyro_bias_rad_s"))


def initial_state(
    pos_ned_m: np.ndarray, vel_ned_m_s: np.ndarray | None = None, quat_xyzw: np.ndarray | None = None,
    rate_frd_rad_s: np.ndarray | None = None,
) -> np.ndarray:
    """Pack a 13-state vector (defaults: at rest, level, zero rates)."""
    x = np.zeros(STATE_DIM)
    x[POS] = pos_ned_m
    x[VEL] = 0.0 if vel_ned_m_s is None else vel_ned_m_s
    x[QUAT] = np.array([0.0, 0.0, 0.0, 1.0]) if quat_xyzw is None else quat_xyzw
    x[RATE] = 0.0 if rate_frd_rad_s is None else rate_frd_rad_s
    x[QUAT] /= np.linalg.norm(x[QUAT])
    return x
