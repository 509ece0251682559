"""Unit-quaternion algebra of Section 2.2 (equations (2.1)-(2.25)).

Order: the document's ``Q = (q, eta)`` with the vector part first, stored as a length-4 float64
array ``quat_xyzw = (q1, q2, q3, eta)``. With (2.4) and (2.7) this is exactly the Hamilton
quaternion that rotates FRD body coordinates into NED, i.e. MAVLink's ATTITUDE_QUATERNION
``(w, x, y, z) = (eta, q1, q2, q3)``; :func:`xyzw_to_wxyz` is the only conversion, used at the
MAVLink and CSV boundaries.

``R(Q)`` of (2.4) maps NED coordinates into body coordinates (it is the transpose of the Hamilton
body-to-NED matrix). ``T(Q)`` of (2.10) already contains the factor 1/2 and satisfies
``T(Q)^T T(Q) = I/4`` (erratum 1 of the GUIDE; the text says ``I``).
"""

from __future__ import annotations

import math

import numpy as np

from .jit import njit


@njit
def skew(x: np.ndarray) -> np.ndarray:
    """S(x) of (2.5): ``skew(x) @ y == cross(x, y)``. x: (3,)."""
    s = np.zeros((3, 3))
    s[0, 1] = -x[2]
    s[0, 2] = x[1]
    s[1, 0] = x[2]
    s[1, 2] = -x[0]
    s[2, 0] = -x[1]
    s[2, 1] = x[0]
    return s


@njit
def cross(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """a x b for (3,) arrays."""
    out = np.empty(3)
    out[0] = a[1] * b[2] - a[2] * b[1]
    out[1] = a[2] * b[0] - a[0] * b[2]
    out[2] = a[0] * b[1] - a[1] * b[0]
    return out


@njit
def rot_ned_to_body(quat_xyzw: np.ndarray) -> np.ndarray:
    """R(Q) of (2.4), (3, 3): ``v_body = R @ v_ned``."""
    q = quat_xyzw[:3]
    eta = quat_xyzw[3]
    r = (eta * eta - (q[0] * q[0] + q[1] * q[1] + q[2] * q[2])) * np.eye(3)
    r += 2.0 * np.outer(q, q)
    r -= 2.0 * eta * skew(q)
    return r


@njit
def t_matrix(quat_xyzw: np.ndarray) -> np.ndarray:
    """T(Q) of (2.10), (4, 3): ``d/dt quat_xyzw = T(Q) @ rate_frd_rad_s``."""
    q = quat_xyzw[:3]
    eta = quat_xyzw[3]
    t = np.zeros((4, 3))
    t[:3, :] = 0.5 * (eta * np.eye(3) + skew(q))
    t[3, :] = -0.5 * q
    return t


@njit
def quat_mul(a_xyzw: np.ndarray, b_xyzw: np.ndarray) -> np.ndarray:
    """Q1 (.) Q2 of (2.7) (the Hamilton product in vector-first order)."""
    qa = a_xyzw[:3]
    qb = b_xyzw[:3]
    ea = a_xyzw[3]
    eb = b_xyzw[3]
    out = np.empty(4)
    c = cross(qa, qb)
    out[0] = ea * qb[0] + eb * qa[0] + c[0]
    out[1] = ea * qb[1] + eb * qa[1] + c[1]
    out[2] = ea * qb[2] + eb * qa[2] + c[2]
    out[3] = ea * eb - (qa[0] * qb[0] + qa[1] * qb[1] + qa[2] * qb[2])
    return out


@njit
def quat_inv(quat_xyzw: np.ndarray) -> np.ndarray:
    """Q^-1 of (2.6) for a unit quaternion."""
    out = np.empty(4)
    out[0] = -quat_xyzw[0]
    out[1] = -quat_xyzw[1]
    out[2] = -quat_xyzw[2]
    out[3] = quat_xyzw[3]
    return out


@njit
def quat_normalize(quat_xyzw: np.ndarray) -> np.ndarray:
    """Unit quaternion in the same direction (identity if the input is zero)."""
    n = math.sqrt(quat_xyzw[0] ** 2 + quat_xyzw[1] ** 2 + quat_xyzw[2] ** 2 + quat_xyzw[3] ** 2)
    out = np.zeros(4)
    if n == 0.0:
        out[3] = 1.0
        return out
    return quat_xyzw / n


@njit
def q_bar(err_xyzw: np.ndarray) -> np.ndarray:
    """The vector q-bar of Property 2.1 for an attitude error (q~, eta~): (q~2, -q~1, -eta~)."""
    out = np.empty(3)
    out[0] = err_xyzw[1]
    out[1] = -err_xyzw[0]
    out[2] = -err_xyzw[3]
    return out


def xyzw_to_wxyz(quat_xyzw: np.ndarray) -> np.ndarray:
    """Document order (q, eta) -> MAVLink/Hamilton scalar-first (w, x, y, z). Works on (..., 4)."""
    q = np.asarray(quat_xyzw, dtype=float)
    return np.concatenate([q[..., 3:4], q[..., 0:3]], axis=-1)


def wxyz_to_xyzw(quat_wxyz: np.ndarray) -> np.ndarray:
    """MAVLink/Hamilton scalar-first (w, x, y, z) -> document order (q, eta). Works on (..., 4)."""
    q = np.asarray(quat_wxyz, dtype=float)
    return np.concatenate([q[..., 1:4], q[..., 0:1]], axis=-1)


def euler_from_quat(quat_xyzw: np.ndarray) -> tuple[float, float, float]:
    """Aerospace (ZYX) roll, pitch, yaw in rad of the body-to-NED attitude, as MAVLink ATTITUDE reports."""
    x, y, z, w = (float(v) for v in quat_xyzw)
    roll = math.atan2(2.0 * (w * x + y * z), 1.0 - 2.0 * (x * x + y * y))
    sinp = max(-1.0, min(1.0, 2.0 * (w * y - z * x)))
    pitch = math.asin(sinp)
    yaw = math.atan2(2.0 * (w * z + x * y), 1.0 - 2.0 * (y * y + z * z))
    return roll, pitch, yaw


def quat_from_euler(roll: float, pitch: float, yaw: float) -> np.ndarray:
    """Inverse of :func:`euler_from_quat`, returned in ``xyzw`` order."""
    cr, sr = math.cos(roll / 2), math.sin(roll / 2)
    cp, sp = math.cos(pitch / 2), math.sin(pitch / 2)
    cy, sy = math.cos(yaw / 2), math.sin(yaw / 2)
    w = cr * cp * cy + sr * sp * sy
    x = sr * cp * cy - cr * sp * sy
    y = cr * sp * cy + sr * cp * sy
    z = cr * cp * sy - sr * sp * cy
    return np.array([x, y, z, w])
