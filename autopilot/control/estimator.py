"""What the flight software makes of its sensors: the estimate the laws fly on.

:func:`direct` takes a sensor sample of :mod:`autopilot.plant`'s layout as the estimate: the
navigation fix's position and velocity, the attitude sensor's quaternion, the gyro's rate (its bias
included: the document's laws are analysed with the rate measured). It is what an autopilot does
behind an external navigation source (PX4's EKF2 fed by motion capture and RTK, at their accuracy);
the errors are the plant's sensor models', so the estimate is never the true state when they are on.

:class:`InertialEstimator` is what an autopilot makes of raw sensors (IMU, magnetometer, barometer,
GNSS fixes at a few Hz, as PX4's simulator protocol gives them): a complementary filter.
"""

from __future__ import annotations

import math

import numpy as np

from . import vec
from .jit import njit
from .quaternion import quat_mul, quat_normalize, rot_ned_to_body
from .types import Estimate


@njit
def direct(s) -> Estimate:
    """The estimate of a sensor sample ``s`` (16 floats or more, :mod:`autopilot.plant` layout)."""
    return Estimate((s[0], s[1], s[2]), (s[3], s[4], s[5]), (s[6], s[7], s[8], s[9]), (s[10], s[11], s[12]))


# ----------------------------------------------------------------------------------- inertial
# What an autopilot makes of raw sensors (PX4's simulator protocol gives it no attitude and no
# high-rate position): a complementary filter.
#
# - Attitude (Mahony, Hamel and Pflimlin 2008, the explicit complementary filter): the gyro
#   integrated, its heading corrected towards the magnetometer's, with a gyro-bias integrator. Tilt
#   is corrected at each GNSS fix by the velocity it predicted: over the interval between two fixes
#   the integrated specific force F = int R f dt (NED) with the attitude off by a small rotation d
#   (NED) gives the velocity change dv_fix - dv_predicted = d x F, so d = F x (dv_fix - dv_pred) / |F|^2
#   (the part of d along F, the heading about the thrust, is the magnetometer's). Unlike the
#   accelerometer taken as gravity, this holds while the vehicle accelerates (a formation law's
#   manoeuvres tilted that estimate by a/g). With no fix for FIX_LOST_S, the accelerometer's
#   gravity direction takes over, weighted to zero as the specific force departs from g.
# - Position and velocity (NED): the specific force rotated to NED plus gravity, integrated at the
#   IMU rate, pulled towards each GNSS fix (position and velocity) with fixed gains; the barometer
#   holds the height when fixes stop.
#
# State ``st`` (ST_DIM,): quaternion body-to-NED x, y, z, w; gyro bias FRD rad/s; position NED m;
# velocity NED m/s; the time since the last fix s; since that fix, the predicted velocity change
# and the integrated specific force (NED, m/s); the last fix's velocity NED m/s and whether there is one.
ST_Q = 0
ST_BIAS = 4
ST_POS = 7
ST_VEL = 10
ST_FIX_AGE = 13
ST_DV = 14
ST_F = 17
ST_VFIX = 20
ST_HAS_VFIX = 23
ST_DIM = 24
# gains ``k`` (K_DIM,): accelerometer and magnetometer (rad/s per unit error), bias integrator
# (rad/s^2), fix position and velocity (fraction of the error taken per fix), the velocity
# correction per metre of position error (m/s per m, per fix), barometer (fraction per sample), the
# fraction of g at which the accelerometer's weight reaches zero, gravity m/s^2, the fraction of a
# fix's tilt error taken, the bias taken from it (fraction of the rate it implies)
K_ACC = 0
K_MAG = 1
K_BIAS = 2
K_FIX_POS = 3
K_FIX_VEL = 4
K_FIX_POS_VEL = 5
K_BARO = 6
K_ACC_BAND = 7
K_G = 8
K_FIX_ATT = 9
K_FIX_BIAS = 10
K_DIM = 11
DEFAULT_GAINS = (1.0, 0.5, 0.3, 0.3, 0.5, 0.1, 0.01, 0.2, 9.81, 0.5, 0.05)
BARO_AFTER_S = 1.0  # the barometer takes over the height when no fix came for this long
FIX_LOST_S = 1.0  # the accelerometer takes over the tilt when no fix came for this long


@njit
def _quat_from_ned_to_body(r):
    """The body-to-NED quaternion (x, y, z, w, w >= 0) of a NED-to-body matrix ``r`` (3x3 tuples)."""
    # the body-to-NED matrix is r^T: m[i][j] = r[j][i] (Shepperd's method on its largest pivot)
    m00, m01, m02 = r[0][0], r[1][0], r[2][0]
    m10, m11, m12 = r[0][1], r[1][1], r[2][1]
    m20, m21, m22 = r[0][2], r[1][2], r[2][2]
    tr = m00 + m11 + m22
    if tr > 0.0:
        s = 2.0 * math.sqrt(tr + 1.0)
        q = (((m21 - m12) / s), ((m02 - m20) / s), ((m10 - m01) / s), 0.25 * s)
    elif m00 > m11 and m00 > m22:
        s = 2.0 * math.sqrt(1.0 + m00 - m11 - m22)
        q = (0.25 * s, (m01 + m10) / s, (m02 + m20) / s, (m21 - m12) / s)
    elif m11 > m22:
        s = 2.0 * math.sqrt(1.0 + m11 - m00 - m22)
        q = ((m01 + m10) / s, 0.25 * s, (m12 + m21) / s, (m02 - m20) / s)
    else:
        s = 2.0 * math.sqrt(1.0 + m22 - m00 - m11)
        q = ((m02 + m20) / s, (m12 + m21) / s, 0.25 * s, (m10 - m01) / s)
    q = quat_normalize(q)
    if q[3] < 0.0:
        return (-q[0], -q[1], -q[2], -q[3])
    return q


@njit
def inertial_init(st, accel_frd_m_s2, mag_frd, field_ned, pos_ned_m, vel_ned_m_s) -> None:
    """Start the filter: the attitude from gravity and the field (TRIAD), the position and velocity
    from a fix, no bias. ``field_ned``: the Earth's field where the vehicle is (any unit)."""
    down_b = vec.scale(-1.0 / max(vec.norm(accel_frd_m_s2), 1e-9), accel_frd_m_s2)
    s2 = vec.cross(down_b, mag_frd)
    s2 = vec.scale(1.0 / max(vec.norm(s2), 1e-12), s2)
    s3 = vec.cross(down_b, s2)
    r1 = (0.0, 0.0, 1.0)
    r2 = vec.cross(r1, field_ned)
    r2 = vec.scale(1.0 / max(vec.norm(r2), 1e-12), r2)
    r3 = vec.cross(r1, r2)
    # NED-to-body: [s1 s2 s3] [r1 r2 r3]^T
    rm = ((down_b[0] * r1[0] + s2[0] * r2[0] + s3[0] * r3[0], down_b[0] * r1[1] + s2[0] * r2[1] + s3[0] * r3[1],
           down_b[0] * r1[2] + s2[0] * r2[2] + s3[0] * r3[2]),
          (down_b[1] * r1[0] + s2[1] * r2[0] + s3[1] * r3[0], down_b[1] * r1[1] + s2[1] * r2[1] + s3[1] * r3[1],
           down_b[1] * r1[2] + s2[1] * r2[2] + s3[1] * r3[2]),
          (down_b[2] * r1[0] + s2[2] * r2[0] + s3[2] * r3[0], down_b[2] * r1[1] + s2[2] * r2[1] + s3[2] * r3[1],
           down_b[2] * r1[2] + s2[2] * r2[2] + s3[2] * r3[2]))
    q = _quat_from_ned_to_body(rm)
    for i in range(4):
        st[ST_Q + i] = q[i]
    for i in range(3):
        st[ST_BIAS + i] = 0.0
        st[ST_POS + i] = pos_ned_m[i]
        st[ST_VEL + i] = vel_ned_m_s[i]
        st[ST_VFIX + i] = vel_ned_m_s[i]
        st[ST_DV + i] = 0.0
        st[ST_F + i] = 0.0
    st[ST_HAS_VFIX] = 1.0  # the fix it starts from
    st[ST_FIX_AGE] = 0.0


@njit
def inertial_predict(st, k, gyro_frd_rad_s, accel_frd_m_s2, mag_frd, has_mag, field_ned, dt_s) -> None:
    """One IMU sample of ``dt_s`` s: the attitude corrected and integrated, the position and
    velocity propagated (in place)."""
    q = (st[0], st[1], st[2], st[3])
    r_nb = rot_ned_to_body(q)
    g = k[K_G]
    # accelerometer: the measured "up" against the estimated one, weighted by how close |f| is to g
    fn = vec.norm(accel_frd_m_s2)
    w_acc = max(0.0, 1.0 - abs(fn - g) / (k[K_ACC_BAND] * g)) if fn > 1e-6 else 0.0
    if st[ST_FIX_AGE] <= FIX_LOST_S and st[ST_HAS_VFIX] > 0.0:
        w_acc = 0.0  # the fixes correct the tilt (inertial_fix)
    e = (0.0, 0.0, 0.0)
    if w_acc > 0.0:
        up_meas = vec.scale(1.0 / fn, accel_frd_m_s2)
        up_est = vec.matvec(r_nb, (0.0, 0.0, -1.0))
        e = vec.scale(k[K_ACC] * w_acc, vec.cross(up_meas, up_est))
    if has_mag:
        # the heading only: the measured field's horizontal direction in NED against the Earth's
        m_ned = vec.matTvec(r_nb, mag_frd)
        mh = math.hypot(m_ned[0], m_ned[1])
        bh = math.hypot(field_ned[0], field_ned[1])
        if mh > 1e-9 and bh > 1e-9:
            ez = (m_ned[0] * field_ned[1] - m_ned[1] * field_ned[0]) / (mh * bh)
            e = vec.add(e, vec.matvec(r_nb, (0.0, 0.0, k[K_MAG] * ez)))
    bias = (st[4] - k[K_BIAS] * e[0] * dt_s, st[5] - k[K_BIAS] * e[1] * dt_s, st[6] - k[K_BIAS] * e[2] * dt_s)
    w = (gyro_frd_rad_s[0] - bias[0] + e[0], gyro_frd_rad_s[1] - bias[1] + e[1],
         gyro_frd_rad_s[2] - bias[2] + e[2])
    # q <- q (.) exp(w dt / 2), the body rate's rotation over the sample
    ang = vec.norm(w) * dt_s
    if ang > 0.0:
        s = math.sin(0.5 * ang) / (vec.norm(w))
        dq = (w[0] * s, w[1] * s, w[2] * s, math.cos(0.5 * ang))
        q = quat_normalize(quat_mul(q, dq))
    # position: specific force to NED, plus gravity (at the sample's mid attitude's start: first order)
    fr = vec.matTvec(r_nb, accel_frd_m_s2)
    a = (fr[0], fr[1], fr[2] + g)
    for i in range(3):
        st[ST_DV + i] += a[i] * dt_s
        st[ST_F + i] += fr[i] * dt_s
        p = st[ST_POS + i] + st[ST_VEL + i] * dt_s + 0.5 * a[i] * dt_s * dt_s
        st[ST_VEL + i] += a[i] * dt_s
        st[ST_POS + i] = p
    for i in range(4):
        st[ST_Q + i] = q[i]
    for i in range(3):
        st[ST_BIAS + i] = bias[i]
    st[ST_FIX_AGE] += dt_s


@njit
def inertial_fix(st, k, pos_ned_m, vel_ned_m_s) -> None:
    """A GNSS fix (position NED m, velocity NED m/s): the tilt corrected by the velocity change
    since the last fix, the position and velocity pulled towards the fix (in place)."""
    interval = st[ST_FIX_AGE]
    if st[ST_HAS_VFIX] > 0.0 and interval > 0.0:
        f = (st[ST_F], st[ST_F + 1], st[ST_F + 2])
        ff = vec.dot(f, f)
        if ff > 1e-6:
            err = (vel_ned_m_s[0] - st[ST_VFIX] - st[ST_DV], vel_ned_m_s[1] - st[ST_VFIX + 1] - st[ST_DV + 1],
                   vel_ned_m_s[2] - st[ST_VFIX + 2] - st[ST_DV + 2])
            d = vec.scale(k[K_FIX_ATT] / ff, vec.cross(f, err))  # NED: the truth is the estimate turned by d
            ang = vec.norm(d)
            if ang > 0.0:
                s = math.sin(0.5 * ang) / ang
                q = quat_normalize(quat_mul((d[0] * s, d[1] * s, d[2] * s, math.cos(0.5 * ang)),
                                            (st[0], st[1], st[2], st[3])))
                # a gyro reading high by b turns the estimate ahead: d = -R^T b interval
                db = vec.matvec(rot_ned_to_body(q), d)
                for i in range(3):
                    st[ST_BIAS + i] -= k[K_FIX_BIAS] * db[i] / (k[K_FIX_ATT] * interval)
                for i in range(4):
                    st[ST_Q + i] = q[i]
    for i in range(3):
        ep = pos_ned_m[i] - st[ST_POS + i]
        st[ST_POS + i] += k[K_FIX_POS] * ep
        st[ST_VEL + i] += k[K_FIX_VEL] * (vel_ned_m_s[i] - st[ST_VEL + i]) + k[K_FIX_POS_VEL] * ep
        st[ST_VFIX + i] = vel_ned_m_s[i]
        st[ST_DV + i] = 0.0
        st[ST_F + i] = 0.0
    st[ST_HAS_VFIX] = 1.0
    st[ST_FIX_AGE] = 0.0


@njit
def inertial_baro(st, k, down_m) -> None:
    """A barometric height (down, m about home): taken only when fixes have stopped."""
    if st[ST_FIX_AGE] > BARO_AFTER_S:
        st[ST_POS + 2] += k[K_BARO] * (down_m - st[ST_POS + 2])


@njit
def inertial_sample(st, gyro_frd_rad_s, accel_frd_m_s2, out) -> None:
    """The filter's estimate in :mod:`autopilot.plant`'s sample layout (16,): position, velocity,
    attitude, the bias-corrected gyro, the accelerometer."""
    for i in range(3):
        out[i] = st[ST_POS + i]
        out[3 + i] = st[ST_VEL + i]
        out[10 + i] = gyro_frd_rad_s[i] - st[ST_BIAS + i]
        out[13 + i] = accel_frd_m_s2[i]
    for i in range(4):
        out[6 + i] = st[ST_Q + i]


class InertialEstimator:
    """The complementary filter of IMU, magnetometer, barometer and GNSS (see above), as an object:
    :meth:`start` on the first IMU sample and fix, then :meth:`imu`, :meth:`fix`, :meth:`baro` as
    they arrive; :attr:`sample` the estimate (16,) in :mod:`autopilot.plant`'s layout. No I/O, no
    clock: the times are the samples'."""

    def __init__(self, field_ned: tuple[float, float, float], gains: tuple[float, ...] = DEFAULT_GAINS) -> None:
        self.field_ned = np.asarray(field_ned, float)
        self.k = np.asarray(gains, float)
        self.st = np.zeros(ST_DIM)
        self.st[ST_Q + 3] = 1.0
        self.sample = np.zeros(16)
        self.started = False
        self._zero3 = np.zeros(3)

    def start(self, accel_frd_m_s2, mag_frd, pos_ned_m, vel_ned_m_s) -> None:
        a = np.asarray(accel_frd_m_s2, float)
        inertial_init(self.st, a, np.asarray(mag_frd, float), self.field_ned, np.asarray(pos_ned_m, float),
                      np.asarray(vel_ned_m_s, float))
        inertial_sample(self.st, self._zero3, a, self.sample)
        self.started = True

    def imu(self, gyro_frd_rad_s, accel_frd_m_s2, mag_frd, dt_s: float) -> None:
        g = np.asarray(gyro_frd_rad_s, float)
        a = np.asarray(accel_frd_m_s2, float)
        has_mag = mag_frd is not None
        inertial_predict(self.st, self.k, g, a, np.asarray(mag_frd, float) if has_mag else self._zero3, has_mag,
                         self.field_ned, float(dt_s))
        inertial_sample(self.st, g, a, self.sample)

    def fix(self, pos_ned_m, vel_ned_m_s) -> None:
        inertial_fix(self.st, self.k, np.asarray(pos_ned_m, float), np.asarray(vel_ned_m_s, float))
        self.sample[0:6] = self.st[ST_POS:ST_VEL + 3]
        self.sample[6:10] = self.st[ST_Q:ST_Q + 4]

    def baro(self, down_m: float) -> None:
        inertial_baro(self.st, self.k, float(down_m))
        self.sample[2] = self.st[ST_POS + 2]
