"""From an intermediary force to a VTOL command: what every translational law of Chapters 4-6 does
once it has its force F (m/s^2, NED) and F's first two time derivatives.

- :func:`acceleration_under`: the thrust Lemma 4.1 extracts from F (4.6)-(4.8) and the vehicle's
  acceleration under it, (2.12): dv/dt = g e3 - (T/m) R(Q)^T e3 (NED, m/s^2), with the attitude
  the vehicle has now;
- :func:`jerk_under`: that acceleration's rate, with T's rate from F's (4.6) and the body rate;
- :func:`vtol_output`: Lemma 4.1's desired attitude and rate (4.7)-(4.9), (5.10), the attitude
  loop's torque (4.19) with the compensating beta of (5.24) on a velocity error y and its rate, and
  the :class:`~.types.LawOutput` a law returns.

A law written with these is the document's structure: the law chooses F (and y), these do the rest.
Pure: no I/O, no clock; compiled with :func:`.jit.njit`.
"""

from __future__ import annotations

from .attitude import attitude_error, beta_and_rate, tracking_torque
from .extraction import extract, extraction_margin, thrust_rate_over_mass, xi_matrix, xi_matrix_dot
from .jit import njit
from .quaternion import rot_ned_to_body
from .types import AuxState, Estimate, Gains, LawOutput
from .vec import E3, add, axpy, cross, mat3, matTvec, matvec, scale, sub


@njit
def acceleration_under(est: Estimate, force, gains: Gains) -> tuple:
    """(acceleration (3,) NED m/s^2, thrust N) of vehicle ``est`` under the thrust extracted from
    ``force`` (4.6), at its present attitude (2.12)."""
    g = gains.gravity_m_s2
    thrust, _ = extract(force, gains.mass_kg, g)
    b3 = matTvec(rot_ned_to_body(est.quat_xyzw), E3)
    return axpy(-thrust / gains.mass_kg, b3, scale(g, E3)), thrust


@njit
def jerk_under(est: Estimate, force, force_dot, gains: Gains) -> tuple:
    """d/dt of :func:`acceleration_under` (3,) NED m/s^3: the thrust's rate from F's (4.6) and the
    body axis turning at the measured rate ``est.rate_frd_rad_s``."""
    g = gains.gravity_m_s2
    thrust, _ = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    r_body = rot_ned_to_body(est.quat_xyzw)
    return sub(scale(-tom_dot, matTvec(r_body, E3)), scale(tom, matTvec(r_body, cross(est.rate_frd_rad_s, E3))))


@njit
def vtol_output(est: Estimate, gains: Gains, force, force_dot, force_ddot, y, y_dot, aux_rate: AuxState) -> LawOutput:
    """The command for intermediary force ``force`` (NED m/s^2) with its first two time derivatives:
    thrust and desired attitude by Lemma 4.1, desired rate (4.9) and its rate (5.10), the torque of
    (4.19) with beta of (5.24) compensating the velocity error ``y`` (NED m/s, rate ``y_dot``; zeros
    give the plain beta of (4.18)). ``aux_rate``: d/dt of the law's auxiliary states."""
    g = gains.gravity_m_s2
    thrust, quat_d = extract(force, gains.mass_kg, g)
    tom = thrust / gains.mass_kg
    tom_dot = thrust_rate_over_mass(force, force_dot, g)
    r_body = rot_ned_to_body(est.quat_xyzw)
    xi_m = xi_matrix(force, g)
    rate_d = matvec(xi_m, force_dot)
    rate_d_dot = add(matvec(xi_matrix_dot(force, force_dot, g), force_dot), matvec(xi_m, force_ddot))
    err, r_err, rate_err = attitude_error(est.quat_xyzw, est.rate_frd_rad_s, quat_d, rate_d)
    beta, beta_dot = beta_and_rate(gains.k_beta, gains.k_q, tom, tom_dot, err, rate_err, r_body,
                                   est.rate_frd_rad_s, y, y_dot)
    torque = tracking_torque(mat3(gains.inertia_kg_m2), gains.k_q, gains.k_omega_axis, est.rate_frd_rad_s,
                             err, r_err, rate_err, rate_d, rate_d_dot, beta, beta_dot)
    return LawOutput(thrust, torque, force, quat_d, rate_d, sub(rate_err, beta), aux_rate,
                     extraction_margin(force, g))
