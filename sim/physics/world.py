"""Environment layers: ground plane, wind (constant plus gusts), sensor noise. All seeded.

The document's scenarios fly in free space with perfect measurements; each layer here is off there
and is switched on for flights by configuration.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.jit import njit
from autopilot.scenario.physical import SensorNoiseParams, WindParams


@njit
def ground_contact13(x, ground_down_m: float, thrust_n: float, weight_n: float):
    """Enforce the ground plane ``pos_d <= ground_down_m`` (NED: down positive) on the 13-state
    (array or tuple); returns (the state as a 13-tuple, landed flag). No allocation.

    A vehicle at or below the plane is put on it; downward velocity is removed; while the thrust
    cannot lift the weight it is landed: velocity and body rate are zeroed and roll/pitch are
    levelled (a landed multirotor sits on its legs), yaw is kept.
    """
    if x[2] < ground_down_m:
        return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12]), 0
    if thrust_n < weight_n:
        qx, qy, qz, qw = x[6], x[7], x[8], x[9]
        yaw = math.atan2(2.0 * (qw * qz + qx * qy), 1.0 - 2.0 * (qy * qy + qz * qz))
        return (x[0], x[1], ground_down_m, 0.0, 0.0, 0.0, 0.0, 0.0, math.sin(0.5 * yaw), math.cos(0.5 * yaw),
                0.0, 0.0, 0.0), 1
    vd = x[5] if x[5] <= 0.0 else 0.0
    return (x[0], x[1], ground_down_m, x[3], x[4], vd, x[6], x[7], x[8], x[9], x[10], x[11], x[12]), 0


@njit
def ground_contact(x: np.ndarray, ground_down_m: float, thrust_n: float, weight_n: float) -> tuple[np.ndarray, int]:
    """:func:`ground_contact13` on an array: returns (x (13,), landed flag)."""
    t, landed = ground_contact13(x, ground_down_m, thrust_n, weight_n)
    out = np.empty(13)
    for k in range(13):
        out[k] = t[k]
    return out, landed


class Wind:
    """Mean wind plus first-order Gauss-Markov gusts per axis (a discrete Dryden-like process)."""

    def __init__(self, params: WindParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self.gust_ned_m_s = np.zeros(3)

    def step(self, dt_s: float) -> np.ndarray:
        """Advance the gust state by dt and return the wind velocity (NED, m/s)."""
        p = self.params
        if p.gust_sigma_m_s > 0.0:
            a = math.exp(-dt_s / p.gust_time_s)
            self.gust_ned_m_s = a * self.gust_ned_m_s + p.gust_sigma_m_s * math.sqrt(1 - a * a) * (
                self.rng.standard_normal(3)
            )
        return p.mean_ned_m_s + self.gust_ned_m_s

    def drag_force_ned_n(self, vel_ned_m_s: np.ndarray, wind_ned_m_s: np.ndarray) -> np.ndarray:
        """Linear aerodynamic drag on the airspeed, NED newtons."""
        return -self.params.drag_n_per_m_s * (vel_ned_m_s - wind_ned_m_s)


class Sensors:
    """Turns the true 13-state into the estimate a vehicle's laws see."""

    def __init__(self, params: SensorNoiseParams, rng: np.random.Generator) -> None:
        self.params = params
        self.rng = rng
        self.gyro_bias = params.gyro_bias_rad_s * rng.standard_normal(3)
        self._state = rng.standard_normal(9)  # the estimator errors (unit variance), pos/vel/att

    def draw(self, n: int, dt: float) -> np.ndarray:
        """(n, 12) unit-variance draws for n periods of dt s: estimator channels correlated over
        ``corr_time_s``, gyro channels white. Zeros when the noise is off."""
        if not self.params.enabled:
            return np.zeros((n, 12))
        w = self.rng.standard_normal((n, 12))
        tc = self.params.corr_time_s
        if tc <= 0:
            return w
        a = math.exp(-dt / tc)
        b = math.sqrt(1.0 - a * a)
        s = self._state
        for k in range(n):
            s = a * s + b * w[k, :9]
            w[k, :9] = s
        self._state = s
        return w

    def scales(self) -> np.ndarray:
        """(pos, vel, att, rate) 1-sigma values as the kernel takes them."""
        p = self.params
        return np.array([p.pos_m, p.vel_m_s, p.att_rad, p.rate_rad_s])

    def measure(self, x: np.ndarray, dt: float = 0.0) -> np.ndarray:
        """Noisy copy of x (13,), quaternion kept unit; ``dt`` (s) since the last call."""
        if not self.params.enabled:
            return x
        return apply_noise(x, self.draw(1, dt)[0], self.scales(), self.gyro_bias)


@njit
def noisy13(x, r: np.ndarray, scales: np.ndarray, gyro_bias: np.ndarray):
    """x (13,) plus white noise from the standard normals r (12,) as a 13-tuple: position, velocity,
    a small body rotation of the attitude, body rate plus bias. ``scales`` = (pos m, vel m/s, att
    rad, rate rad/s). No allocation."""
    qx, qy, qz, qw = x[6], x[7], x[8], x[9]
    if scales[2] > 0.0:
        dx = 0.5 * scales[2] * r[6]
        dy = 0.5 * scales[2] * r[7]
        dz = 0.5 * scales[2] * r[8]
        # Q (.) (d, 1): right-multiplication by a small body rotation
        nx = qw * dx + qx + (qy * dz - qz * dy)
        ny = qw * dy + qy + (qz * dx - qx * dz)
        nz = qw * dz + qz + (qx * dy - qy * dx)
        nw = qw - (qx * dx + qy * dy + qz * dz)
        n = math.sqrt(nx * nx + ny * ny + nz * nz + nw * nw)
        qx, qy, qz, qw = nx / n, ny / n, nz / n, nw / n
    return (x[0] + scales[0] * r[0], x[1] + scales[0] * r[1], x[2] + scales[0] * r[2],
            x[3] + scales[1] * r[3], x[4] + scales[1] * r[4], x[5] + scales[1] * r[5],
            qx, qy, qz, qw,
            x[10] + scales[3] * r[9] + gyro_bias[0], x[11] + scales[3] * r[10] + gyro_bias[1],
            x[12] + scales[3] * r[11] + gyro_bias[2])


@njit
def apply_noise(x: np.ndarray, r: np.ndarray, scales: np.ndarray, gyro_bias: np.ndarray) -> np.ndarray:
    """:func:`noisy13` as an array (13,)."""
    t = noisy13(x, r, scales, gyro_bias)
    out = np.empty(13)
    for k in range(13):
        out[k] = t[k]
    return out
