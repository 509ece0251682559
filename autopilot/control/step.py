"""The controller steps: one control period of the flight software, from an estimate to actuators.

Each step is what a plant-independent loop calls once per period: the reference generator (when the
vehicle tracks a target), the law on the estimate, the explicit Euler step of the law's auxiliary
states at the control rate, and the mixer (:mod:`autopilot.control.mixer`). Pure and compiled: the
in-process plant composes them with its plant step in one compiled loop, and a foreign plant's loop
calls them one period at a time.
"""

from __future__ import annotations

import math

import numpy as np

from . import attitude_sync as sync
from . import laws as _laws  # _laws.evaluate: the dispatch of every registered law
from . import vec
from .estimator import direct
from .jit import njit
from .mixer import mix
from .multicopter import LEVEL_LAW, cascade
from .packed import integrate_aux, unpack_aux, unpack_gains, unpack_ref
from .reference import generator_step, spin_reference_at
from .types import Neighbours


@njit(inline=True)
def tracking_step(law_id: int, flying: bool, idle_thrust_n: float, aux: np.ndarray, ref: np.ndarray,
                  target_pos: np.ndarray, target_vel: np.ndarray, limits: np.ndarray, gains, nb, dt_ctrl: float,
                  est, mix_airframe: int, mix_inverse: np.ndarray, rotor_max_n: float, level: int, sp: np.ndarray,
                  mc_gains: np.ndarray, mc_int: np.ndarray):
    """One period of the vehicle's own flight at control level ``level``.

    Flying at LEVEL_LAW: the reference (5, 3) advances toward the held target (``limits`` =
    vel_xy, vel_up, vel_down, acc, jerk), the tracking law ``law_id`` (Theorem 4.1/4.2) runs on
    ``est`` (an Estimate) and ``aux`` (AUX_ROWS, 3) is integrated in place. Flying at another level:
    PX4's cascade (:func:`.multicopter.cascade`) on the setpoint row ``sp`` with the gains
    ``mc_gains`` and its velocity integral ``mc_int`` (3,), in place; the reference follows the
    estimate and the law's states are zeroed, so that the law takes over smoothly. Not flying:
    the idle thrust with no torque, the reference kept at the estimate and the law's states zeroed.
    Returns (ref, thrust N, torque FRD N m (3 floats), actuators (4 floats), extraction margin (inf
    unless the law flies), mixer saturation)."""
    if flying and level != LEVEL_LAW:
        thrust, torque, _ = cascade(level, sp, est, gains.mass_kg, gains.gravity_m_s2, vec.mat3(gains.inertia_kg_m2),
                                    mc_gains, mc_int, dt_ctrl)
        margin = math.inf
        ref = np.zeros((5, 3))
        for c in range(3):
            ref[0, c] = est.pos_ned_m[c]
            ref[1, c] = est.vel_ned_m_s[c]
        aux[:] = 0.0
    elif flying:
        ref = generator_step(ref, dt_ctrl, limits[0], limits[1], limits[2], limits[3], limits[4], target_pos,
                             target_vel)
        out = _laws.evaluate(law_id, unpack_aux(aux), est, unpack_ref(ref), nb, gains)
        integrate_aux(aux, out.aux_rate, dt_ctrl)
        thrust = out.thrust_n
        torque = out.torque_frd_nm
        margin = out.extraction_margin
    else:
        thrust = idle_thrust_n
        torque = (0.0, 0.0, 0.0)
        margin = math.inf
        ref = np.zeros((5, 3))
        ref[0, 0] = est.pos_ned_m[0]
        ref[0, 1] = est.pos_ned_m[1]
        ref[0, 2] = est.pos_ned_m[2]
        aux[:] = 0.0
        mc_int[:] = 0.0
    u, sat = mix(thrust, torque, mix_airframe, mix_inverse, rotor_max_n)
    return ref, thrust, torque, u, margin, sat


@njit(inline=True)
def formation_step(law_id: int, aux: np.ndarray, est, ref, nb, gains, dt_ctrl: float, mix_airframe: int,
                   mix_inverse: np.ndarray, rotor_max_n: float):
    """One period of formation law ``law_id`` on ``est`` with the neighbours' (already delayed) data
    ``nb`` and the reference ``ref`` (a Reference); ``aux`` integrated in place. Returns (thrust N,
    torque (3 floats), actuators (4 floats), extraction margin, mixer saturation, the extracted
    attitude q_d (4 floats, x, y, z, w; what a companion flies as an attitude setpoint))."""
    out = _laws.evaluate(law_id, unpack_aux(aux), est, ref, nb, gains)
    integrate_aux(aux, out.aux_rate, dt_ctrl)
    u, sat = mix(out.thrust_n, out.torque_frd_nm, mix_airframe, mix_inverse, rotor_max_n)
    return out.thrust_n, out.torque_frd_nm, u, out.extraction_margin, sat, out.quat_d_xyzw


@njit
def _wrench_row(thrust_n: float, torque) -> np.ndarray:
    out = np.empty(4)
    out[0] = thrust_n
    out[1] = torque[0]
    out[2] = torque[1]
    out[3] = torque[2]
    return out


@njit
def tracking_once(law_id: int, flying: bool, idle_thrust_n: float, aux: np.ndarray, ref: np.ndarray,
                  target_pos: np.ndarray, target_vel: np.ndarray, limits: np.ndarray, gain_row: np.ndarray,
                  inertia: np.ndarray, k_omega_axis: np.ndarray, dt_ctrl: float, sample: np.ndarray,
                  mix_airframe: int, mix_inverse: np.ndarray, rotor_max_n: float, level: int, sp: np.ndarray,
                  mc_gains: np.ndarray, mc_int: np.ndarray):
    """:func:`tracking_step` for one period on a sensor sample (16,) with the direct estimate, on
    arrays (a foreign plant's loop): (ref (5, 3), cmd (4,), actuators (4,), margin, saturation);
    ``aux`` and ``mc_int`` stepped in place."""
    g = unpack_gains(gain_row, inertia, k_omega_axis)
    nb = Neighbours(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 0)))
    ref, thrust, torque, u, margin, sat = tracking_step(
        law_id, flying, idle_thrust_n, aux, ref, target_pos, target_vel, limits, g, nb, dt_ctrl, direct(sample),
        mix_airframe, mix_inverse, rotor_max_n, level, sp, mc_gains, mc_int)
    return ref, _wrench_row(thrust, torque), _wrench_row(u[0], (u[1], u[2], u[3])), margin, sat


@njit
def formation_once(law_id: int, aux: np.ndarray, sample: np.ndarray, ref: np.ndarray, nb_weight: np.ndarray,
                   nb_offset: np.ndarray, nb_msg: np.ndarray, gain_row: np.ndarray, inertia: np.ndarray,
                   k_omega_axis: np.ndarray, dt_ctrl: float, msg_out: np.ndarray, mix_airframe: int,
                   mix_inverse: np.ndarray, rotor_max_n: float):
    """One period of a formation law on a sensor sample (16,) with the direct estimate, on arrays:
    the exchanged values into ``msg_out`` (d,) from the estimate, then :func:`formation_step`.
    Returns (cmd (4,), actuators (4,), margin, saturation, q_d (4,) x, y, z, w); ``aux`` integrated
    in place."""
    g = unpack_gains(gain_row, inertia, k_omega_axis)
    e = direct(sample)
    r = unpack_ref(ref)
    row = _laws.exchange_row(law_id, unpack_aux(aux), e, r, g)
    for c in range(msg_out.shape[0]):
        msg_out[c] = row[c]
    nb = Neighbours(nb_weight, nb_offset, nb_msg)
    thrust, torque, u, margin, sat, q_d = formation_step(law_id, aux, e, r, nb, g, dt_ctrl, mix_airframe,
                                                         mix_inverse, rotor_max_n)
    return (_wrench_row(thrust, torque), _wrench_row(u[0], (u[1], u[2], u[3])), margin, sat,
            _wrench_row(q_d[0], (q_d[1], q_d[2], q_d[3])))


@njit(inline=True)
def sync_step(law_id: int, aux: np.ndarray, link_qbar: np.ndarray, est, ref, weight_p: np.ndarray,
              weight_d: np.ndarray, nb_row: np.ndarray, gains, dt_ctrl: float, first_entry: int, msg_out: np.ndarray):
    """One period of a rigid body's Chapter 3 law (:mod:`autopilot.control.attitude_sync`) on ``est``
    with its neighbours' rows ``nb_row`` (L, SYNC_MSG_DIM, already delayed): the bus row published
    (into ``msg_out``) from the estimate at the period's start and its latest copies of the
    neighbours' attitudes, the law, the Euler step of ``aux`` (11,) and of the link states
    ``link_qbar`` (L, 4) in place. Returns (torque FRD N m (3 floats), largest relative angle rad)."""
    a = sync.unpack_sync_aux(aux)
    sync.bus_row_into(law_id, a, est, link_qbar, nb_row, first_entry, msg_out)
    nb = sync.SyncNeighbours(weight_p, weight_d, link_qbar, nb_row)
    out = sync.evaluate_sync(law_id, a, est, ref, nb, gains)
    sync.integrate_sync_aux(aux, out, dt_ctrl, law_id)
    if sync.link_aux(law_id):
        for s in range(link_qbar.shape[0]):
            qb = (link_qbar[s, 0], link_qbar[s, 1], link_qbar[s, 2], link_qbar[s, 3])
            q_j = (nb_row[s, 0], nb_row[s, 1], nb_row[s, 2], nb_row[s, 3])
            qn = sync.quat_step(qb, sync.link_rate(qb, est.quat_xyzw, q_j, gains.lam_link), dt_ctrl)
            for c in range(4):
                link_qbar[s, c] = qn[c]
    return out.torque_frd_nm, out.sync_error_rad


@njit
def sync_once(law_id: int, aux: np.ndarray, link_qbar: np.ndarray, sample: np.ndarray, ref_params: np.ndarray,
              t_ref: float, gain_row: np.ndarray, inertia: np.ndarray, weight_p: np.ndarray, weight_d: np.ndarray,
              nb_row: np.ndarray, dt_ctrl: float, first_entry: int, msg_out: np.ndarray):
    """:func:`sync_step` for one period on a sensor sample (16,) with the direct estimate, the
    reference :func:`autopilot.control.reference.spin_reference_at` of ``ref_params`` at ``t_ref``:
    (cmd (4,) = [0, torque], largest relative angle rad)."""
    g = sync.unpack_sync_gains(gain_row, vec.mat3(inertia))
    r = sync.unpack_attitude_ref(np.array(spin_reference_at(ref_params, t_ref)))
    torque, err = sync_step(law_id, aux, link_qbar, direct(sample), r, weight_p, weight_d, nb_row, g, dt_ctrl,
                            first_entry, msg_out)
    return _wrench_row(0.0, torque), err
