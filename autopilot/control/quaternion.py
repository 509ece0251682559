"""Unit-quaternion algebra of Section 2.2 (equations (2.1)-(2.25)).

Order: the document's ``Q = (q, eta)`` with the vector part first, ``quat_xyzw = (q1, q2, q3,
eta)``: four floats, a tuple in the laws (see :mod:`.vec`; the functions here take arrays too and
return tuples, matrices as tuples of rows). With (2.4) and (2.7) this is exactly the Hamilton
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

from . import vec
from .jit import njit


@njit
def skew(x):
    """S(x) of (2.5) as a 3x3 tuple matrix: ``matvec(skew(x), y) == cross(x, y)``. x: 3 floats."""
    return vec.skew(x)


cross = vec.cross


@njit
def rot_ned_to_body(quat_xyzw):
    """R(Q) of (2.4), a 3x3 tuple matrix: ``v_body = matvec(R, v_ned)``."""
    x = quat_xyzw[0]
    y = quat_xyzw[1]
    z = quat_xyzw[2]
    w = quat_xyzw[3]
    d = w * w - (x * x + y * y + z * z)
    # (eta^2 - q^T q) I + 2 q q^T - 2 eta S(q)
    return ((d + 2.0 * x * x, 2.0 * x * y + 2.0 * w * z, 2.0 * x * z - 2.0 * w * y),
            (2.0 * y * x - 2.0 * w * z, d + 2.0 * y * y, 2.0 * y * z + 2.0 * w * x),
            (2.0 * z * x + 2.0 * w * y, 2.0 * z * y - 2.0 * w * x, d + 2.0 * z * z))


@njit
def t_matrix(quat_xyzw):
    """T(Q) of (2.10), four rows of three: ``d/dt quat_xyzw = T(Q) omega`` (row k . omega)."""
    x = quat_xyzw[0]
    y = quat_xyzw[1]
    z = quat_xyzw[2]
    w = quat_xyzw[3]
    return ((0.5 * w, -0.5 * z, 0.5 * y), (0.5 * z, 0.5 * w, -0.5 * x), (-0.5 * y, 0.5 * x, 0.5 * w),
            (-0.5 * x, -0.5 * y, -0.5 * z))


@njit
def quat_mul(a_xyzw, b_xyzw):
    """Q1 (.) Q2 of (2.7) (the Hamilton product in vector-first order), 4 floats."""
    ea = a_xyzw[3]
    eb = b_xyzw[3]
    c = vec.cross(a_xyzw, b_xyzw)  # reads the vector parts only
    return (ea * b_xyzw[0] + eb * a_xyzw[0] + c[0], ea * b_xyzw[1] + eb * a_xyzw[1] + c[1],
            ea * b_xyzw[2] + eb * a_xyzw[2] + c[2],
            ea * eb - (a_xyzw[0] * b_xyzw[0] + a_xyzw[1] * b_xyzw[1] + a_xyzw[2] * b_xyzw[2]))


@njit
def quat_inv(quat_xyzw):
    """Q^-1 of (2.6) for a unit quaternion."""
    return (-quat_xyzw[0], -quat_xyzw[1], -quat_xyzw[2], float(quat_xyzw[3]))


@njit
def quat_normalize(quat_xyzw):
    """Unit quaternion in the same direction (identity if the input is zero)."""
    n = math.sqrt(quat_xyzw[0] ** 2 + quat_xyzw[1] ** 2 + quat_xyzw[2] ** 2 + quat_xyzw[3] ** 2)
    if n == 0.0:
        return (0.0, 0.0, 0.0, 1.0)
    return (quat_xyzw[0] / n, quat_xyzw[1] / n, quat_xyzw[2] / n, quat_xyzw[3] / n)


@njit
def q_bar(err_xyzw):
    """The vector q-bar of Property 2.1 for an attitude error (q~, eta~): (q~2, -q~1, -eta~)."""
    return (float(err_xyzw[1]), -err_xyzw[0], -err_xyzw[3])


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
