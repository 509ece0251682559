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
