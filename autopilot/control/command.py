"""From an intermediary force to a VTOL command: what every translational law of Chapters 4-6 does
once it has its force F (m/s^2, NED) and F's first two time derivatives.

- :func:`under_force`: the thrust and desired attitude Lemma 4.1 extracts from F (4.6)-(4.8), and
  the vehicle's acceleration under that thrust, (2.12): dv/dt = g e3 - (T/m) R(Q)^T e3 (NED,
  m/s^2), at the attitude it has now (a :class:`ForceCommand`, computed once per step);
- :func:`jerk_under`: that acceleration's rate, with T's rate from F's (4.6) and the body rate;
- :func:`vtol_output`: the desired rate (4.9) and its rate (5.10), the attitude loop's torque (4.19)
  with the compensating beta of (5.24) on a velocity error y and its rate, and the
  :class:`~.types.LawOutput` a law returns.

A law written with these is the document's structure: the law chooses F (and y), these do the rest.
Pure: no I/O, no clock; compiled with :func:`.jit.njit`.
"""

from __future__ import annotations

from typing import NamedTuple

from .attitude import attitude_error, beta_and_rate, tracking_torque
from .extraction import extract, extraction_margin, thrust_rate_over_mass, xi_matrix, xi_matrix_dot
from .jit import njit
from .quaternion import rot_ned_to_body
from .types import AuxState, Estimate, Gains, LawOutput
from .vec import E3, add, axpy, cross, mat3, matTvec, matvec, scale, sub


class ForceCommand(NamedTuple):
    """What force F asks of the vehicle, at its present attitude (see :func:`under_force`)."""

    force_ned_m_s2: tuple  # F (3,)
    thrust_n: float  # T of (4.6)
    quat_d_xyzw: tuple  # Q_d of (4.7) (4,)
    r_body: tuple  # R(Q), NED to body, 3x3
    b3_ned: tuple  # R(Q)^T e3: the thrust axis (down) in NED (3,)
    acc_ned_m_s2: tuple  # dv/dt under T (2.12) (3,)


@njit
def under_force(est: Estimate, force, gains: Gains) -> ForceCommand:
    """Lemma 4.1's thrust and desired attitude for ``force`` (NED m/s^2), and vehicle ``est``'s
    acceleration under that thrust at its present attitude (2.12)."""
    g = gains.gravity_m_s2
    thrust, quat_d = extract(force, gains.mass_kg, g)
    r_body = rot_ned_to_body(est.quat_xyzw)
    b3 = matTvec(r_body, E3)
    acc = axpy(-thrust / gains.mass_kg, b3, scale(g, E3))
    return ForceCommand(force, thrust, quat_d, r_body, b3, acc)


@njit
def jerk_under(cmd: ForceCommand, est: Estimate, force_dot, gains: Gains) -> tuple:
    """d/dt of ``cmd.acc_ned_m_s2`` (3,) NED m/s^3: the thrust's rate from F's rate ``force_dot``
    (4.6) and the thrust axis turning at the measured rate ``est.rate_frd_rad_s``."""
    tom = cmd.thrust_n / gains.mass_kg
    tom_dot = thrust_rate_over_mass(cmd.force_ned_m_s2, force_dot, gains.gravity_m_s2)
    return sub(scale(-tom_dot, cmd.b3_ned), scale(tom, matTvec(cmd.r_body, cross(est.rate_frd_rad_s, E3))))


@njit
def vtol_output(cmd: ForceCommand, est: Estimate, gains: Gains, force_dot, force_ddot, y, y_dot,
                aux_rate: AuxState) -> LawOutput:
    """The command for ``cmd``'s force with its first two time derivatives (NED m/s^3, m/s^4):
    thrust and desired attitude by Lemma 4.1, desired rate (4.9) and its rate (5.10), the torque of
    (4.19) with beta of (5.24) compensating the velocity error ``y`` (NED m/s, rate ``y_dot``; zeros
    give the plain beta of (4.18)). ``aux_rate``: d/dt of the law's auxiliary states."""
    g = gains.gravity_m_s2
    force = cmd.force_ned_m_s2
    tom = cmd.thrust_n / gains.mass_kg
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, cmd.quat_d_xyzw, rate_d)
    beta, beta_dot = beta_and_rate(gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, cmd.r_body,
                                   est.rate_frd_rad_s, y, y_dot)
    torque = tracking_torque(mat3(gains.inertia_kg_m2), gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
                             err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot)
    return LawOutput(cmd.thrust_n, torque, force, cmd.quat_d_xyzw, rate_d, sub(rate_err, beta), aux_rate,
                     extraction_margin(force, g))
