"""The in-process plant's compiled loops: a controller step and the plant step in one loop.

Each loop flies one vehicle for a batch of periods with the semantics of
:func:`autopilot.plant.run_periods`: each period the direct estimate of the sensor sample, the
controller step of :mod:`autopilot.control.step`, the plant step with the actuators held, the
sensors at the period's end. The law's model (gains, inertia) is the flight software's; the body's
(``body_*``) the simulator's.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control import laws as _laws  # _laws.exchange_row: the dispatch of every registered law
from autopilot.control.attitude_sync import (
    SYNC_MSG_DIM,
    bus_row_into,
    initial_sync_aux,
    unpack_attitude_ref,
    unpack_sync_aux,
    unpack_sync_gains,
)
from autopilot.control.estimator import direct
from autopilot.control.jit import njit
from autopilot.control.packed import unpack_aux, unpack_gains, unpack_ref
from autopilot.control.reference import SpinReference, spin_reference_at
from autopilot.control.step import formation_step, sync_step, tracking_step
from autopilot.control.types import Estimate, Neighbours
from autopilot.control.vec import mat3

from ..physics import torque_body
from ..physics.torque_body import spacecraft_period
from ..physics.vtol import as13, drag_force, sense, store13, vtol_period


@njit(inline=True)
def _wrench_into(out: np.ndarray, thrust: float, torque) -> None:
    out[0] = thrust
    out[1] = torque[0]
    out[2] = torque[1]
    out[3] = torque[2]


@njit(inline=True)
def _plant_period(xt, u, force, body_mass_kg: float, j, j_inv, body_gravity: float, dt_phys: float, n_sub: int,
                  rotors_on: bool, rotor_thrust: np.ndarray, alloc: np.ndarray, rotor_max_n: float, rotor_lag: float,
                  ground_on: bool, noise_k: np.ndarray, noise_scales: np.ndarray, gyro_bias: np.ndarray,
                  wind_ned_m_s: np.ndarray, drag_n_per_m_s: float, applied: np.ndarray, u_out: np.ndarray):
    """The plant's part of a period: the physics with the actuators ``u`` held (``applied`` and
    ``u_out`` (4,) written), then the sensors at the period's end (noise row ``noise_k``), what the
    next period flies on. Returns (state, landed, sensor sample)."""
    xt, thrust, torque, landed = vtol_period(
        xt, u, force, body_mass_kg, j, j_inv, body_gravity, dt_phys, n_sub, rotors_on, rotor_thrust, alloc,
        rotor_max_n, rotor_lag, ground_on, 0.0,
    )
    _wrench_into(applied, thrust, torque)
    for c in range(4):
        u_out[c] = u[c]
    s = sense(xt, noise_k, noise_scales, gyro_bias, thrust, drag_force(xt, wind_ned_m_s, drag_n_per_m_s),
              body_mass_kg, body_gravity, landed)
    return xt, landed, s


@njit(inline=True)
def _sample_array(s):
    """A sensor sample (16 floats) as an array (16,)."""
    sample = np.empty(16)
    for c in range(16):
        sample[c] = s[c]
    return sample


@njit(inline=True)
def _outputs(xt, est_last, s):
    """The loop's state (13,), last estimate (13,) and sensor sample (16,) as arrays."""
    x_out = np.empty(13)
    store13(x_out, xt)
    est_out = np.empty(13)
    store13(est_out, est_last)
    return x_out, est_out, _sample_array(s)


@njit
def vehicle_periods(
    n: int,
    law_id: int,
    flying: bool,
    idle_thrust_n: float,
    aux: np.ndarray,
    x: np.ndarray,
    ref: np.ndarray,
    target_pos: np.ndarray,
    target_vel: np.ndarray,
    level: int,
    sp: np.ndarray,
    mc_gains: np.ndarray,
    mc_int: np.ndarray,
    limits: np.ndarray,
    gain_row: np.ndarray,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    k_omega_axis: np.ndarray,
    mix_airframe: int,
    mix_inverse: np.ndarray,
    mix_max_n: float,
    body_mass_kg: float,
    body_inertia: np.ndarray,
    body_inertia_inv: np.ndarray,
    body_gravity: float,
    wind_ned_m_s: np.ndarray,
    drag_n_per_m_s: float,
    dt_ctrl: float,
    n_sub: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    sample_in: np.ndarray,
    noise: np.ndarray,
    noise_scales: np.ndarray,
    gyro_bias: np.ndarray,
    applied: np.ndarray,
    landed: int,
    u_out: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, int, int, np.ndarray, np.ndarray, np.ndarray]:
    """``n`` control periods of one vehicle in one call (the vehicle process's inner loop): the
    plant's sensors, the tracking controller step (:func:`autopilot.control.step.tracking_step`)
    on their estimate, the plant step with its actuators held.

    Each period: the direct estimate of the sensor sample (``sample_in`` (16,) for the first
    period), the controller step, the physics under a zero-order hold with the motors and the
    ground, then the sensors at the period's end (noise row ``noise[k]``, 12 standard normals; the
    accelerometer under the wrench acting), as :func:`actuate_period` does one period at a time.
    ``limits`` = (vel_xy, vel_up, vel_down, acc, jerk); ``level``, ``sp``, ``mc_gains`` the control
    level, the setpoint row and PX4's cascade's gains (:mod:`autopilot.control.multicopter`). The law's model
    (``gain_row``, ``inertia``) is the flight software's; the body's (``body_*``) the simulator's.
    ``rotor_thrust`` (4,), ``applied`` and ``u_out`` (4,, the last actuators) are updated in
    place. Returns (x, aux, ref, cmd (4,), min margin, mixer saturation seen, landed, the last
    period's estimate (13,), the sensor sample at the end (16,), the cascade's integral (3,)).
    """
    g = unpack_gains(gain_row, inertia, k_omega_axis)
    j = mat3(body_inertia)
    j_inv = mat3(body_inertia_inv)
    nb = Neighbours(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 0)))
    cmd = np.zeros(4)
    margin = np.inf
    sat_seen = 0
    dt_phys = dt_ctrl / n_sub
    aux = aux.copy()
    mc_int = mc_int.copy()
    xt = as13(x)
    s = (sample_in[0], sample_in[1], sample_in[2], sample_in[3], sample_in[4], sample_in[5], sample_in[6],
         sample_in[7], sample_in[8], sample_in[9], sample_in[10], sample_in[11], sample_in[12], sample_in[13],
         sample_in[14], sample_in[15])
    est_last = s
    for k in range(n):
        est_last = s
        force = drag_force(xt, wind_ned_m_s, drag_n_per_m_s)  # the airspeed's at the period's start, held
        ref, thrust_cmd, torque_cmd, u, m, sat = tracking_step(
            law_id, flying, idle_thrust_n, aux, ref, target_pos, target_vel, limits, g, nb, dt_ctrl, direct(s),
            mix_airframe, mix_inverse, mix_max_n, level, sp, mc_gains, mc_int)
        _wrench_into(cmd, thrust_cmd, torque_cmd)
        if m < margin:
            margin = m
        if sat:
            sat_seen = 1
        xt, landed, s = _plant_period(xt, u, force, body_mass_kg, j, j_inv, body_gravity, dt_phys, n_sub, rotors_on,
                                      rotor_thrust, alloc, rotor_max_n, rotor_lag, True, noise[k], noise_scales,
                                      gyro_bias, wind_ned_m_s, drag_n_per_m_s, applied, u_out)
    x_out, est_out, sample = _outputs(xt, est_last, s)
    return x_out, aux, ref, cmd, margin, sat_seen, landed, est_out, sample, mc_int


@njit
def formation_periods(
    n: int,
    law_id: int,
    aux: np.ndarray,
    x: np.ndarray,
    refs: np.ndarray,
    nb_weight: np.ndarray,
    nb_offset: np.ndarray,
    nb_msgs: np.ndarray,
    gain_row: np.ndarray,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    k_omega_axis: np.ndarray,
    mix_airframe: int,
    mix_inverse: np.ndarray,
    mix_max_n: float,
    body_mass_kg: float,
    body_inertia: np.ndarray,
    body_inertia_inv: np.ndarray,
    body_gravity: float,
    wind_ned_m_s: np.ndarray,
    drag_n_per_m_s: float,
    dt_ctrl: float,
    n_sub: int,
    msg_dim: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    ground_on: bool,
    sample_in: np.ndarray,
    noise: np.ndarray,
    noise_scales: np.ndarray,
    gyro_bias: np.ndarray,
    applied: np.ndarray,
    landed: int,
    u_out: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, float, np.ndarray, int, int, np.ndarray, np.ndarray]:
    """``n`` control periods of one vehicle flying formation law ``law_id``: sensors, the direct
    estimate, the exchange and the controller step (:func:`autopilot.control.step.formation_step`),
    the plant step.

    ``refs`` (n, 5, 3) is the formation reference at each period's start, ``nb_msgs`` (n, L, d)
    what the vehicle holds of its L neighbours for each period (already delayed), ``nb_weight``
    (L,) and ``nb_offset`` (L, 3) the links. Period k publishes the exchange computed from the
    estimate at its start, as the single-process runner does. ``applied`` (4,) and ``u_out`` (4,,
    the last actuators) are updated in place. Returns (x, aux, cmd (4,), min extraction margin,
    exchanged (n, d), mixer saturation seen, landed, the last period's estimate (13,), the sensor
    sample at the end (16,)); the sensors as :func:`vehicle_periods`'.
    """
    g = unpack_gains(gain_row, inertia, k_omega_axis)
    j = mat3(body_inertia)
    j_inv = mat3(body_inertia_inv)
    cmd = np.zeros(4)
    margin = np.inf
    sat_seen = 0
    out_msgs = np.zeros((n, msg_dim))
    dt_phys = dt_ctrl / n_sub
    aux = aux.copy()
    xt = as13(x)
    s = (sample_in[0], sample_in[1], sample_in[2], sample_in[3], sample_in[4], sample_in[5], sample_in[6],
         sample_in[7], sample_in[8], sample_in[9], sample_in[10], sample_in[11], sample_in[12], sample_in[13],
         sample_in[14], sample_in[15])
    est_last = s
    for k in range(n):
        est_last = s
        force = drag_force(xt, wind_ned_m_s, drag_n_per_m_s)  # the airspeed's at the period's start, held
        e = direct(s)
        r = unpack_ref(refs[k])
        row = _laws.exchange_row(law_id, unpack_aux(aux), e, r, g)
        for c in range(msg_dim):
            out_msgs[k, c] = row[c]
        nb = Neighbours(nb_weight, nb_offset, nb_msgs[k])
        thrust_cmd, torque_cmd, u, m, sat, _ = formation_step(law_id, aux, e, r, nb, g, dt_ctrl, mix_airframe,
                                                              mix_inverse, mix_max_n)
        _wrench_into(cmd, thrust_cmd, torque_cmd)
        if m < margin:
            margin = m
        if sat:
            sat_seen = 1
        xt, landed, s = _plant_period(xt, u, force, body_mass_kg, j, j_inv, body_gravity, dt_phys, n_sub, rotors_on,
                                      rotor_thrust, alloc, rotor_max_n, rotor_lag, ground_on, noise[k], noise_scales,
                                      gyro_bias, wind_ned_m_s, drag_n_per_m_s, applied, u_out)
    x_out, est_out, sample = _outputs(xt, est_last, s)
    return x_out, aux, cmd, margin, out_msgs, sat_seen, landed, est_out, sample


@njit
def actuate_period(x: np.ndarray, u: np.ndarray, inertia: np.ndarray, inertia_inv: np.ndarray, mass_kg: float,
                   gravity: float, wind_ned_m_s: np.ndarray, drag_n_per_m_s: float, dt_ctrl: float, n_sub: int,
                   rotors_on: bool, rotor_thrust: np.ndarray, alloc: np.ndarray, rotor_max_n: float, rotor_lag: float,
                   ground_on: bool, noise: np.ndarray, noise_scales: np.ndarray, gyro_bias: np.ndarray,
                   applied: np.ndarray):
    """One control period of the plant alone with the actuators ``u`` (4,) held, then the sensors
    at its end (noise row ``noise`` (12,)): (x (13,), landed, sample (16,)); ``rotor_thrust`` and
    ``applied`` (4,) updated in place (a foreign loop's :meth:`SimPlant.actuate`)."""
    force = drag_force(x, wind_ned_m_s, drag_n_per_m_s)
    xt, thrust, torque, landed = vtol_period(
        x, (u[0], u[1], u[2], u[3]), force, mass_kg, mat3(inertia), mat3(inertia_inv), gravity, dt_ctrl / n_sub,
        n_sub, rotors_on, rotor_thrust, alloc, rotor_max_n, rotor_lag, ground_on, 0.0)
    _wrench_into(applied, thrust, torque)
    s = sense(xt, noise, noise_scales, gyro_bias, thrust, drag_force(xt, wind_ned_m_s, drag_n_per_m_s), mass_kg,
              gravity, landed)
    x_out = np.empty(13)
    store13(x_out, xt)
    return x_out, landed, _sample_array(s)


@njit
def sync_vehicle_periods(
    n: int,
    law_id: int,
    aux: np.ndarray,
    link_qbar: np.ndarray,
    x: np.ndarray,
    ref_params: np.ndarray,
    ref_t0: float,
    gain_row: np.ndarray,
    inertia: np.ndarray,
    nb_weight_p: np.ndarray,
    nb_weight_d: np.ndarray,
    nb_rows: np.ndarray,
    dt_ctrl: float,
    bus_dim: int,
    first_entry: int,
    body_inertia: np.ndarray,
    body_inertia_inv: np.ndarray,
    max_torque_nm: float,
    n_sub: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``n`` control periods of one body flying Chapter 3 law ``law_id`` (the vehicle process's
    inner loop): the controller step :func:`autopilot.control.step.sync_step` on the body's
    attitude and rate (its sensors), then :func:`spacecraft_period` with the torque held.
    ``nb_rows`` (n, L, SYNC_MSG_DIM): what it holds of its L neighbours (sorted by id) for each
    period, already delayed; period k publishes the bus row (bus_dim,) built from the state at its
    start and its latest copies of the neighbours' attitudes, as the runner does. The reference is
    :func:`spin_reference_at` at ``ref_t0 + k dt``. The law's model (``gain_row``, ``inertia``) is
    the flight software's, the body's (``body_*``, the torque limit) the simulator's. Returns (x
    (13,), aux (11,), link_qbar (L, 4), cmd (3,), applied (3,), bus rows (n, bus_dim), largest
    relative angle rad)."""
    g = unpack_sync_gains(gain_row, mat3(inertia))
    j = mat3(body_inertia)
    j_inv = mat3(body_inertia_inv)
    aux = aux.copy()
    link_qbar = link_qbar.copy()
    msgs = np.zeros((n, bus_dim))
    cmd = np.zeros(3)
    applied = np.zeros(3)
    worst = 0.0
    dt_phys = dt_ctrl / n_sub
    xt = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for k in range(n):
        e = Estimate((xt[0], xt[1], xt[2]), (xt[3], xt[4], xt[5]), (xt[6], xt[7], xt[8], xt[9]),
                     (xt[10], xt[11], xt[12]))
        r = unpack_attitude_ref(np.array(spin_reference_at(ref_params, ref_t0 + k * dt_ctrl)))
        torque, err = sync_step(law_id, aux, link_qbar, e, r, nb_weight_p, nb_weight_d, nb_rows[k], g, dt_ctrl,
                                first_entry, msgs[k])
        if err > worst:
            worst = err
        for c in range(3):
            cmd[c] = torque[c]
        xt, tq = spacecraft_period(xt, torque, j, j_inv, dt_phys, n_sub, max_torque_nm)
        for c in range(3):
            applied[c] = tq[c]
    x_out = np.empty(13)
    for c in range(13):
        x_out[c] = xt[c]
    return x_out, aux, link_qbar, cmd, applied, msgs, worst


def warm_rigid_body_kernels() -> None:
    """Load (or compile) a rigid-body vehicle's kernels from the disk cache on dummy data: one
    specialisation serves every Chapter 3 law (the law id is a run-time integer)."""
    j = np.diag([20.0, 20.0, 30.0])
    x = np.zeros(13)
    x[9] = 1.0
    aux = initial_sync_aux()
    link = np.array([[0.0, 0.0, 0.0, 1.0]])
    rows = np.zeros((1, 1, SYNC_MSG_DIM))
    rows[:, :, 3] = 1.0
    sync_vehicle_periods(1, 0, aux, link, x, SpinReference.rest().packed(), 0.0, np.zeros(6), j, np.zeros(1),
                         np.zeros(1), rows, 0.001, 7, -1, j, np.linalg.inv(j), math.inf, 1)
    torque_body.coast_periods(1, x, j, np.linalg.inv(j), 0.001, 1)
    bus_row_into(0, unpack_sync_aux(aux), Estimate(x[0:3], x[3:6], x[6:10], x[10:13]), link, rows[0], -1,
                 np.zeros(7))
