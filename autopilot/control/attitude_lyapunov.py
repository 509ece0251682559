"""The Lyapunov functions of Chapter 3 and the derivatives the document states for them.

For a whole fleet at one instant (plain numpy, not compiled: analysis and tests, never the loop).
Sums over j run over the directed rows (i receives j) of the fleet's link table, so each undirected
link counts twice, as the document's double sums do. ``lyapunov(name, f)`` is V,
``lyapunov_rate(name, f)`` the closed form of dV/dt the proof gives; the tests compare the second
with a numerical derivative of the first along the closed-loop vector field, which is how errata
17 and 18 of docs/errata.md were found ((3.6) and (3.9) double the relative-attitude term).

=========  ================  ===================================
law        V                 dV/dt
=========  ================  ===================================
full3.3    (3.6), corrected  (3.7)
full3.8    (3.9), corrected  (3.10)
thm3.1     (3.23)            (3.24) (cor3.1: the same, k_p = 0)
thm3.2     (3.34)            (3.35)
thm3.3     (3.46)            (3.47)
thm3.4     (3.51)            (3.52)
thm3.5     (3.58)            (3.59)
=========  ================  ===================================
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from .attitude_sync import qerr as sync_qerr
from .attitude_sync import rot as sync_rot


@dataclass
class FleetState:
    """One instant of a fleet of rigid bodies and its laws' states (see :mod:`.attitude_sync`).

    quat (N, 4) xyzw, rate (N, 3) FRD rad/s, aux (N, 11) packed SyncAux, link_qbar (L, 4) by
    directed row, dst/src (L,) receiver and sender of each row, weight_p/weight_d (L,), gains
    (N, 6) = k_p, k_d, k_v, lam, lam_link, lam_bar, inertia (N, 3, 3), ref (10,) packed
    SpinReference.array(t)."""

    quat: np.ndarray
    rate: np.ndarray
    aux: np.ndarray
    link_qbar: np.ndarray
    dst: np.ndarray
    src: np.ndarray
    weight_p: np.ndarray
    weight_d: np.ndarray
    gains: np.ndarray
    inertia: np.ndarray
    ref: np.ndarray

    @property
    def n(self) -> int:
        return self.quat.shape[0]


def _q(a) -> np.ndarray:
    return np.asarray(a, float)


def _t(a) -> tuple:
    """A vector as a tuple of floats: the compiled helpers then run the overloads the kernels use
    (an array argument would compile another one)."""
    return tuple(float(v) for v in a)


def qerr(a, b) -> tuple:
    return sync_qerr(_t(a), _t(b))


def rot(q, v) -> tuple:
    return sync_rot(_t(q), _t(v))


def _rel(f: FleetState, r: int) -> np.ndarray:
    """Q_ij of row r."""
    return _q(qerr(f.quat[f.src[r]], f.quat[f.dst[r]]))


def _tracking(f: FleetState, i: int) -> tuple[np.ndarray, np.ndarray]:
    """(Q~_i, omega~_i = omega_i - R(Q~_i) omega_d)."""
    qt = _q(qerr(f.ref[0:4], f.quat[i]))
    return qt, f.rate[i] - _q(rot(qt, f.ref[4:7]))


def _link_e(f: FleetState, r: int) -> np.ndarray:
    """Q^e_ij = Q-bar_ij^-1 (.) Q_ij of row r (3.16)."""
    return _q(qerr(f.link_qbar[r], _rel(f, r)))


def _vehicle_e(f: FleetState, i: int) -> np.ndarray:
    """Q^e_i = Q-bar_i^-1 (.) Q_i (3.13)."""
    return _q(qerr(f.aux[i, 0:4], f.quat[i]))


def _kinetic(j: np.ndarray, w: np.ndarray) -> float:
    return 0.5 * float(w @ j @ w)


def _relative_energy(f: FleetState) -> float:
    """sum over rows of k^p_ij (1 - eta_ij)."""
    return sum(f.weight_p[r] * (1.0 - _rel(f, r)[3]) for r in range(f.dst.size))


def _rel_rate(f: FleetState, r: int) -> np.ndarray:
    """omega_ij = omega_i - R(Q_ij) omega_j (2.22)."""
    return f.rate[f.dst[r]] - _q(rot(_rel(f, r), f.rate[f.src[r]]))


def _agreement(f: FleetState, i: int) -> np.ndarray:
    """sum_j k^d_ij q~^e_ij with Q~^e_ij = Q^e_j^-1 (.) Q^e_i (3.28)."""
    qe_i = _vehicle_e(f, i)
    s = np.zeros(3)
    for r in np.flatnonzero(f.dst == i):
        s += f.weight_d[r] * _q(qerr(_vehicle_e(f, f.src[r]), qe_i))[0:3]
    return s


def _second_body_rate(f: FleetState, i: int, tracking: bool) -> np.ndarray:
    """Omega~_i = omega~_i - R(Q~^e_i) beta_i (3.41) or Omega_i = omega_i - R(Q^e_i) beta_i (3.45)."""
    beta = f.aux[i, 4:7]
    if tracking:
        qt, wt = _tracking(f, i)
        return wt - _q(rot(qerr(f.aux[i, 0:4], qt), beta))
    return f.rate[i] - _q(rot(_vehicle_e(f, i), beta))


def lyapunov(law: str, f: FleetState) -> float:
    """V of the law's proof at this instant (see the module table)."""
    n = f.n
    kp, kd, kv = f.gains[:, 0], f.gains[:, 1], f.gains[:, 2]
    rows = range(f.dst.size)
    if law == "full3.3":
        v = 0.0
        for i in range(n):
            qt, wt = _tracking(f, i)
            v += _kinetic(f.inertia[i], wt) + 2 * kp[i] * (1 - qt[3])
        return v + _relative_energy(f)
    if law == "full3.8":
        return sum(_kinetic(f.inertia[i], f.rate[i]) for i in range(n)) + _relative_energy(f)
    if law in ("thm3.1", "cor3.1"):
        v = 0.0
        for i in range(n):
            qt, wt = _tracking(f, i)
            v += _kinetic(f.inertia[i], wt) + 2 * kp[i] * (1 - qt[3]) + 2 * kd[i] * (1 - _vehicle_e(f, i)[3])
        return v + _relative_energy(f) + sum(2 * f.weight_d[r] * (1 - _link_e(f, r)[3]) for r in rows)
    if law == "thm3.2":
        v = sum(_kinetic(f.inertia[i], f.rate[i]) for i in range(n)) + _relative_energy(f)
        for r in rows:
            qt_e = _q(qerr(_vehicle_e(f, f.src[r]), _vehicle_e(f, f.dst[r])))
            v += f.weight_d[r] * (2 * (1 - _link_e(f, r)[3]) + (1 - qt_e[3]))
        return v
    if law in ("thm3.3", "thm3.4", "thm3.5"):
        track = law == "thm3.3"
        v = _relative_energy(f)
        for i in range(n):
            v += _kinetic(f.inertia[i], _second_body_rate(f, i, track)) + 0.5 * float(f.aux[i, 4:7] @ f.aux[i, 4:7])
            if track:
                v += 2 * kp[i] * (1 - _tracking(f, i)[0][3])
            if law == "thm3.5":
                v += 2 * kv[i] * (1 - _q(qerr(f.aux[i, 7:11], f.quat[i]))[3])
        return v
    raise ValueError(f"no Lyapunov function for {law!r}")


def lyapunov_rate(law: str, f: FleetState) -> float:
    """dV/dt as the proof states it (see the module table); <= 0 everywhere."""
    n = f.n
    kd, kv, lam, lam_link, lam_bar = f.gains[:, 1], f.gains[:, 2], f.gains[:, 3], f.gains[:, 4], f.gains[:, 5]
    rows = range(f.dst.size)
    if law == "full3.3":
        return (-sum(kd[i] * float(_tracking(f, i)[1] @ _tracking(f, i)[1]) for i in range(n))
                - 0.5 * sum(f.weight_d[r] * float(_rel_rate(f, r) @ _rel_rate(f, r)) for r in rows))
    if law == "full3.8":
        return -0.5 * sum(f.weight_d[r] * float(_rel_rate(f, r) @ _rel_rate(f, r)) for r in rows)
    link_term = -sum(f.weight_d[r] * lam_link[f.dst[r]] * float(_link_e(f, r)[0:3] @ _link_e(f, r)[0:3])
                     for r in rows)
    if law in ("thm3.1", "cor3.1"):
        return link_term - sum(kd[i] * lam[i] * float(_vehicle_e(f, i)[0:3] @ _vehicle_e(f, i)[0:3])
                               for i in range(n))
    if law == "thm3.2":
        return link_term - sum(lam[i] * float(_agreement(f, i) @ _agreement(f, i)) for i in range(n))
    if law in ("thm3.3", "thm3.4", "thm3.5"):
        v = -sum(lam[i] * float(f.aux[i, 4:7] @ f.aux[i, 4:7]) for i in range(n))
        if law == "thm3.5":
            for i in range(n):
                phi = _q(qerr(f.aux[i, 7:11], f.quat[i]))[0:3]
                v -= lam_bar[i] * kv[i] * float(phi @ phi)
        return v
    raise ValueError(f"no Lyapunov function for {law!r}")


def relative_angles_deg(quat_xyzw: np.ndarray) -> np.ndarray:
    """Largest relative attitude angle over all pairs, degrees: (K, N, 4) -> (K,)."""
    q = np.asarray(quat_xyzw, float)
    # |eta_ij| = |<Q_i, Q_j>| for unit quaternions; the angle is 2 acos |eta_ij| (one instant at a
    # time: N^2 dots, not K N^2, for a thousand bodies)
    worst = np.array([np.abs(qk @ qk.T).min() for qk in q])
    return np.degrees(2.0 * np.arccos(np.clip(worst, 0.0, 1.0)))


def tracking_angles_deg(quat_xyzw: np.ndarray, quat_d_xyzw: np.ndarray) -> np.ndarray:
    """Largest angle between a body and the reference, degrees: (K, N, 4), (K, 4) -> (K,)."""
    dots = np.abs(np.einsum("kia,ka->ki", np.asarray(quat_xyzw, float), np.asarray(quat_d_xyzw, float)))
    return np.degrees(2.0 * np.arccos(np.clip(dots.min(axis=1), 0.0, 1.0)))


__all__ = ["FleetState", "lyapunov", "lyapunov_rate", "relative_angles_deg", "tracking_angles_deg"]
