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
