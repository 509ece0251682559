"""Reference trajectories with exact derivatives and the bounds the condition checks need.

A :class:`HarmonicReference` has, per NED component k,
``p_k(t) = p0_k + c_k t + A_k sin(w_k t + phi_k)``. It covers the document's references: (4.46)
``p_d = (10 cos(0.1t + 2), 10 sin(0.1t + 2.4), t)``, Section 5.6's
``v_d = (sin 0.1t, 0.5 cos 0.1t, 1)``, Chapter 6's rest (all zero), constant velocities and
horizontal circles. Every derivative of v_d is bounded, as Assumption 4.1 requires.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .jit import njit
from .types import Reference


def _vec(x: object, name: str) -> np.ndarray:
    a = np.asarray(x, dtype=float).reshape(-1)
    if a.shape != (3,):
        raise ValueError(f"{name} must have 3 components, got {a.size}")
    if not np.all(np.isfinite(a)):
        raise ValueError(f"{name} must be finite, got {a.tolist()}")
    return a


@dataclass
class HarmonicReference:
    """p(t) = p0 + c t + A sin(w t + phi), componentwise (NED metres, rad/s, rad)."""

    p0: np.ndarray = field(default_factory=lambda: np.zeros(3))
    c: np.ndarray = field(default_factory=lambda: np.zeros(3))
    amp: np.ndarray = field(default_factory=lambda: np.zeros(3))
    omega: np.ndarray = field(default_factory=lambda: np.zeros(3))
    phase: np.ndarray = field(default_factory=lambda: np.zeros(3))

    def __post_init__(self) -> None:
        for name in ("p0", "c", "amp", "omega", "phase"):
            setattr(self, name, _vec(getattr(self, name), f"reference.{name}"))

    # --- constructors for the document's references -------------------------------------------
    @classmethod
    def rest(cls) -> HarmonicReference:
        return cls()

    @classmethod
    def constant_velocity(cls, vel_ned_m_s: object) -> HarmonicReference:
        return cls(c=_vec(vel_ned_m_s, "reference.velocity"))

    @classmethod
    def thesis_ch5(cls) -> HarmonicReference:
        """Section 5.6: v_d = (sin 0.1t, 0.5 cos 0.1t, 1) m/s, i.e. p_d = (-10 cos 0.1t, 5 sin 0.1t, t)."""
        return cls(
            p0=np.zeros(3), c=np.array([0.0, 0.0, 1.0]), amp=np.array([10.0, 5.0, 0.0]),
            omega=np.array([0.1, 0.1, 0.0]), phase=np.array([-math.pi / 2, 0.0, 0.0]),
        )

    @classmethod
    def thesis_ch4(cls) -> HarmonicReference:
        """(4.46): p_d = (10 cos(0.1t + 2), 10 sin(0.1t + 2.4), t) m."""
        return cls(
            c=np.array([0.0, 0.0, 1.0]), amp=np.array([10.0, 10.0, 0.0]),
            omega=np.array([0.1, 0.1, 0.0]), phase=np.array([2.0 + math.pi / 2, 2.4, 0.0]),
        )

    @classmethod
    def circle(
        cls, center_ned_m: object, radius_m: float, speed_m_s: float, climb_m_s: float = 0.0
    ) -> HarmonicReference:
        """Horizontal circle of radius R about a centre: p = centre + R (cos wt, sin wt, 0) + climb t,
        clockwise seen from above (north, then east), w = speed / R."""
        if not (radius_m > 0 and math.isfinite(radius_m)):
            raise ValueError(f"reference.radius_m must be > 0, got {radius_m}")
        w = speed_m_s / radius_m
        return cls(
            p0=_vec(center_ned_m, "reference.center_ned_m"), c=np.array([0.0, 0.0, climb_m_s]),
            amp=np.array([radius_m, radius_m, 0.0]), omega=np.array([w, w, 0.0]),
            phase=np.array([math.pi / 2, 0.0, 0.0]),
        )

    # --- evaluation -----------------------------------------------------------------------------
    def array(self, t: float) -> np.ndarray:
        """(5, 3): p_d, v_d, dv_d/dt, d2v_d/dt2, d3v_d/dt3 at time t (s)."""
        arg = self.omega * t + self.phase
        s = np.sin(arg)
        c = np.cos(arg)
        a = self.amp
        w = self.omega
        out = np.empty((5, 3))
        out[0] = self.p0 + self.c * t + a * s
        out[1] = self.c + a * w * c
        out[2] = -a * w**2 * s
        out[3] = -a * w**3 * c
        out[4] = a * w**4 * s
        return out

    def arrays(self, ts: np.ndarray) -> np.ndarray:
        """(n, 5, 3): :meth:`array` at each of the times ts (s), compiled (it runs every batch)."""
        return _harmonic_arrays(np.asarray(ts, float).reshape(-1), self.p0, self.c, self.amp, self.omega,
                                self.phase)

    def at(self, t: float) -> Reference:
        r = self.array(t)
        return Reference(r[0], r[1], r[2], r[3], r[4])

    # --- bounds ---------------------------------------------------------------------------------
    def acc_sup_norm(self) -> float:
        """delta_d = sup_t |dv_d/dt| (Euclidean), exact when the oscillating components share one
        frequency (an ellipse: the largest singular value), otherwise the sum-of-squares bound."""
        k = self.amp * self.omega**2
        active = np.abs(k) > 0
        if not np.any(active):
            return 0.0
        freqs = np.unique(self.omega[active])
        if freqs.size == 1:
            m = np.stack([k * np.cos(self.phase), k * np.sin(self.phase)], axis=1)
            return float(np.linalg.svd(m, compute_uv=False)[0])
        return float(np.linalg.norm(k))

    def acc_sup_abs(self) -> np.ndarray:
        """sup_t |dv_d,k/dt| per component."""
        return np.abs(self.amp * self.omega**2)

    def acc_inf_abs(self) -> np.ndarray:
        """inf_t |dv_d,k/dt| per component (0 for any oscillating component)."""
        return np.zeros(3)

    def acc_sup_inf_norm(self) -> float:
        """sup_t ||dv_d/dt||_inf, the delta-bar of Assumption 4.1 (d)."""
        return float(np.max(self.acc_sup_abs()))


# ---------------------------------------------------------------------------- reference generator
# Loop gains (1/s) of the cascade position -> velocity -> acceleration -> jerk -> snap; each loop
# is about 2.5x faster than the one around it, so the chain is well damped.
K_POS, K_VEL, K_ACC, K_JERK = 0.9, 2.4, 6.0, 15.0
# The limits act on the commands of each loop; the state can pass a limit by the lag of the loop
# inside it (about 1 % here). Bounds claimed for the law's conditions use this margin.
REF_OVERSHOOT = 1.05


@njit
def _clip(v: float, lo: float, hi: float) -> float:
    return lo if v < lo else (hi if v > hi else v)


@njit
def generator_step(
    ref: np.ndarray,
    dt: float,
    vel_xy: float,
    vel_up: float,
    vel_down: float,
    acc_max: float,
    jerk_max: float,
    target_pos: np.ndarray,
    target_vel: np.ndarray,
) -> np.ndarray:
    """Advance a reference (5, 3) = (p, v, dv/dt, d2v/dt2, d3v/dt3) by dt toward a target.

    ``target_pos`` components that are NaN leave that axis to ``target_vel`` alone (a velocity
    feed-forward, zero for a pure position target). The commanded velocity is limited to
    ``vel_xy`` horizontally and to ``vel_up``/``vel_down`` vertically (NED: up is negative), the
    commanded acceleration per component to ``acc_max``, the commanded jerk to ``jerk_max``, the
    snap to ``4 K_JERK jerk_max``; the states stay within ``REF_OVERSHOOT`` times those limits, so
    every derivative the tracking law needs is continuous and bounded.
    """
    p = ref[0]
    v = ref[1]
    a = ref[2]
    j = ref[3]
    vc = np.empty(3)
    for k in range(3):
        e = target_pos[k] - p[k]
        vc[k] = (K_POS * e if e == e else 0.0) + target_vel[k]
    h = math.sqrt(vc[0] * vc[0] + vc[1] * vc[1])
    if h > vel_xy:
        vc[0] *= vel_xy / h
        vc[1] *= vel_xy / h
    vc[2] = _clip(vc[2], -vel_up, vel_down)
    out = np.empty((5, 3))
    s_max = 4.0 * jerk_max * K_JERK
    for k in range(3):
        ac = _clip(K_VEL * (vc[k] - v[k]), -acc_max, acc_max)
        jc = _clip(K_ACC * (ac - a[k]), -jerk_max, jerk_max)
        s = _clip(K_JERK * (jc - j[k]), -s_max, s_max)
        # semi-implicit Euler from the highest derivative down keeps the chain consistent
        jn = j[k] + dt * s
        an = a[k] + dt * jn
        vn = v[k] + dt * an
        out[0, k] = p[k] + dt * vn
        out[1, k] = vn
        out[2, k] = an
        out[3, k] = jn
        out[4, k] = s
    return out


@njit
def _harmonic_arrays(ts: np.ndarray, p0: np.ndarray, c: np.ndarray, amp: np.ndarray, omega: np.ndarray,
                     phase: np.ndarray) -> np.ndarray:
    out = np.empty((ts.shape[0], 5, 3))
    for k in range(ts.shape[0]):
        t = ts[k]
        for j in range(3):
            arg = omega[j] * t + phase[j]
            sn = math.sin(arg)
            cs = math.cos(arg)
            a = amp[j]
            w = omega[j]
            out[k, 0, j] = p0[j] + c[j] * t + a * sn
            out[k, 1, j] = c[j] + a * w * cs
            out[k, 2, j] = -a * w * w * sn
            out[k, 3, j] = -a * w * w * w * cs
            out[k, 4, j] = a * w * w * w * w * sn
    return out


@dataclass
class SpinReference:
    """Chapter 3's reference attitude: a rotation about one fixed axis n of the desired frame,
    ``omega_d(t) = n (c + a sin(w t + phi))`` rad/s, ``dQ_d/dt = T(Q_d) omega_d`` from
    ``quat0_xyzw``. Exact: ``Q_d(t) = Q_d(0) (.) (n sin(theta/2), cos(theta/2))`` with theta the
    integral of the rate (rotations about one axis commute). (3.61) is :meth:`thesis_ch3`.
    ``array(t)`` packs (10,) = Q_d (4), omega_d (3), d omega_d/dt (3)."""

    axis: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 1.0]))
    rate_rad_s: float = 0.0  # c
    amp_rad_s: float = 0.0  # a
    omega_rad_s: float = 0.0  # w
    phase_rad: float = 0.0  # phi
    quat0_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def __post_init__(self) -> None:
        ax = _vec(self.axis, "reference.axis")
        nrm = float(np.linalg.norm(ax))
        if nrm == 0.0:
            raise ValueError("reference.axis must not be zero")
        self.axis = ax / nrm
        q0 = np.asarray(self.quat0_xyzw, float).reshape(-1)
        if q0.shape != (4,) or not np.all(np.isfinite(q0)) or abs(np.linalg.norm(q0) - 1) > 1e-6:
            raise ValueError(f"reference.quat0_xyzw must be a unit quaternion (x, y, z, w), got {q0.tolist()}")
        self.quat0_xyzw = q0 / np.linalg.norm(q0)
        for name in ("rate_rad_s", "amp_rad_s", "omega_rad_s", "phase_rad"):
            v = float(getattr(self, name))
            if not math.isfinite(v):
                raise ValueError(f"reference.{name} must be finite")
            setattr(self, name, v)
        if self.omega_rad_s < 0:
            raise ValueError("reference.omega_rad_s must be >= 0")

    @classmethod
    def rest(cls) -> SpinReference:
        """No reference: Q_d = identity, omega_d = 0 (Theorems 3.2, 3.4, 3.5 use none)."""
        return cls()

    @classmethod
    def thesis_ch3(cls) -> SpinReference:
        """(3.61): omega_d = 0.5 sin(0.1 pi t) (1, 1, 1) rad/s, Q_d(0) = (0, 0, 0, 1)."""
        return cls(axis=np.ones(3), amp_rad_s=0.5 * math.sqrt(3.0), omega_rad_s=0.1 * math.pi)

    def packed(self) -> np.ndarray:
        """The parameters as (11,): axis (3), c, a, w, phi, quat0_xyzw (4) (:func:`spin_reference_at`)."""
        return np.concatenate([self.axis, [self.rate_rad_s, self.amp_rad_s, self.omega_rad_s, self.phase_rad],
                               self.quat0_xyzw])

    def array(self, t: float) -> np.ndarray:
        return np.asarray(spin_reference_at(self.packed(), float(t)))

    def arrays(self, ts: np.ndarray) -> np.ndarray:
        """(K, 10) at the times ``ts``."""
        return np.stack([self.array(float(t)) for t in np.asarray(ts, float).reshape(-1)])

    def rate_sup_rad_s(self) -> float:
        """rho: sup |omega_d| (the bound (3.27) uses rho^2)."""
        return abs(self.rate_rad_s) + abs(self.amp_rad_s)

    def rate_dot_sup_rad_s2(self) -> float:
        """varrho: sup |d omega_d / dt|."""
        return abs(self.amp_rad_s) * self.omega_rad_s

    @property
    def is_rest(self) -> bool:
        return self.rate_sup_rad_s() == 0.0 and bool(np.allclose(self.quat0_xyzw, [0, 0, 0, 1]))


@njit
def spin_reference_at(p: np.ndarray, t: float) -> tuple:
    """:class:`SpinReference` at t from its packed parameters ``p`` (11,): (Q_d (4), omega_d (3),
    d omega_d/dt (3)) as 10 floats. theta(t), the integral of c + a sin(w s + phi) over [0, t],
    turns Q_d(0) about the axis: Q_d = Q_d(0) (.) (n sin(theta/2), cos(theta/2))."""
    c, a, w, ph = p[3], p[4], p[5], p[6]
    if w == 0.0:
        th = (c + a * math.sin(ph)) * t
    else:
        th = c * t + a * (math.cos(ph) - math.cos(w * t + ph)) / w
    sh = math.sin(0.5 * th)
    x1, y1, z1, w1 = p[0] * sh, p[1] * sh, p[2] * sh, math.cos(0.5 * th)
    x0, y0, z0, w0 = p[7], p[8], p[9], p[10]
    s = c + a * math.sin(w * t + ph)
    sd = a * w * math.cos(w * t + ph)
    # (2.7): Q_d(0) (.) d
    return (w0 * x1 + w1 * x0 + (y0 * z1 - z0 * y1), w0 * y1 + w1 * y0 + (z0 * x1 - x0 * z1),
            w0 * z1 + w1 * z0 + (x0 * y1 - y0 * x1), w0 * w1 - (x0 * x1 + y0 * y1 + z0 * z1),
            p[0] * s, p[1] * s, p[2] * s, p[0] * sd, p[1] * sd, p[2] * sd)
