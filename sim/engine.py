"""Compiled inner loop of the single-process runner: all vehicles' laws and physics for one period.

One control period of length ``dt_ctrl`` = ``n_sub`` physics steps: every vehicle evaluates its law
once on its estimate (zero-order hold), integrates the law's auxiliary states (explicit Euler at
the control rate, as the vehicle process does), then the physics advances ``n_sub`` RK4 steps with
the held command, through the optional rotor model and ground plane.

Neighbour data arrive as a CSR table grouped by receiver: rows ``nb_ptr[i]:nb_ptr[i+1]`` of
``nb_weight``, ``nb_offset`` and ``nb_msg`` are what vehicle i received (already delayed).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control import laws as _laws  # _laws.evaluate: the dispatch of every registered law
from autopilot.control.jit import njit
from autopilot.control.packed import (
    integrate_aux,
    unpack_aux,
    unpack_est,
    unpack_gains,
    unpack_ref,
)
from autopilot.control.reference import generator_step
from autopilot.control.types import Estimate, Neighbours
from autopilot.control.vec import mat3, v3

from .rotors import rotor_update
from .vehicle import rk4_tuple
from .world import ground_contact13, noisy13


def fleet_arrays(scn) -> tuple[np.ndarray, ...]:
    """A scenario's vehicles packed for the kernels: (x (N, 13), aux (N, 8, 3), gain rows (N, G),
    inertia (N, 3, 3), its inverse, k_omega per axis (N, 3), slots (N, 3) NED m)."""
    from autopilot.control.packed import pack_gains

    vs = scn.vehicles
    return (np.stack([v.x0 for v in vs]).astype(float), np.stack([v.aux0 for v in vs]).astype(float),
            np.stack([pack_gains(v.gains) for v in vs]), np.stack([v.body.inertia_kg_m2 for v in vs]),
            np.stack([v.body.inertia_inv for v in vs]),
            np.stack([np.asarray(v.gains.k_omega_axis, float) for v in vs]), np.stack([v.slot_ned_m for v in vs]))


def directed_links(scn, slots: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, list]:
    """The receiver-grouped CSR of directed links, row r = receiver i hearing sender j: (dst (L,),
    src (L,), weight (L,), offset delta_ij (L, 3), ptr (N + 1,), the emulation of each row)."""
    rows = []
    for lk in scn.links:
        rows.append((lk.i, lk.j, lk.weight, lk.emu_ij))
        rows.append((lk.j, lk.i, lk.weight, lk.emu_ji))
    rows.sort(key=lambda r: r[0])
    dst = np.array([r[0] for r in rows], dtype=np.int64)
    src = np.array([r[1] for r in rows], dtype=np.int64)
    weight = np.array([r[2] for r in rows], dtype=float)
    offset = (slots[dst] - slots[src]) if rows else np.zeros((0, 3))
    ptr = np.concatenate([[0], np.cumsum(np.bincount(dst, minlength=scn.n))]).astype(np.int64)
    return dst, src, weight, offset, ptr, [r[3] for r in rows]


def rotor_arrays(scn, dt_ctrl: float, n_sub: int) -> tuple[np.ndarray, np.ndarray, float, np.ndarray, float]:
    """The rotor model's arrays for a scenario's N vehicles: (alloc (4, 4), its inverse, the lag
    factor exp(-dt_phys / tau), the rotors' thrusts (N, 4) at hover, the thrust limit per rotor N);
    identity, 0, zeros and infinity without rotors (the model is then bypassed)."""
    rz = scn.realism
    n = scn.n
    if not rz.rotors:
        return np.eye(4), np.eye(4), 0.0, np.zeros((n, 4)), math.inf
    alloc = rz.rotors.allocation()
    tau = rz.rotors.motor_time_constant_s
    lag = math.exp(-dt_ctrl / n_sub / tau) if tau > 0 else 0.0
    hover = np.array([v.body.mass_kg * v.body.gravity_m_s2 / 4 for v in scn.vehicles])
    return alloc, np.linalg.inv(alloc), lag, np.repeat(hover[:, None], 4, axis=1), rz.rotors.max_thrust_per_rotor_n


@njit
def as13(x):
    """The 13-state (array row or tuple) as a 13-tuple."""
    return (x[0], x[1], x[2], x[3], x[4], x[5], x[6], x[7], x[8], x[9], x[10], x[11], x[12])


@njit
def store13(out: np.ndarray, t) -> None:
    for k in range(13):
        out[k] = t[k]


@njit
def physics_period(
    x,
    thrust_cmd_n: float,
    torque_cmd_frd_nm,
    force_ext_ned_n: np.ndarray,
    mass_kg: float,
    inertia,
    inertia_inv,
    gravity: float,
    dt_phys: float,
    n_sub: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    ground_on: bool,
    ground_down_m: float,
):
    """``n_sub`` RK4 steps of one vehicle with a held command, through the rotor model (which
    updates ``rotor_thrust`` (4,) in place) and the ground plane. ``inertia``/``inertia_inv``:
    3x3 tuple matrices (vec.mat3). Returns (x as a 13-tuple, applied thrust, applied torque (3
    floats), rotor saturation seen, landed). No allocation."""
    xi = as13(x)
    thrust = thrust_cmd_n
    torque = v3(torque_cmd_frd_nm)
    weight = mass_kg * gravity
    sat_seen = 0
    landed = 0
    for _ in range(n_sub):
        if rotors_on:
            thrust, torque, sat = rotor_update(
                rotor_thrust, thrust_cmd_n, torque_cmd_frd_nm, alloc, alloc_inv, rotor_max_n, rotor_lag
            )
            if sat:
                sat_seen = 1
        xi = rk4_tuple(xi, dt_phys, thrust, torque, force_ext_ned_n, mass_kg, inertia, inertia_inv, gravity)
        if ground_on:
            xi, landed = ground_contact13(xi, ground_down_m, thrust, weight)
    return xi, thrust, torque, sat_seen, landed


@njit
def control_period_into(
    law_id: int,
    aux: np.ndarray,
    x: np.ndarray,
    est: np.ndarray,
    ref: np.ndarray,
    gain_rows: np.ndarray,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    k_omega_axis: np.ndarray,
    nb_ptr: np.ndarray,
    nb_weight: np.ndarray,
    nb_offset: np.ndarray,
    nb_msg: np.ndarray,
    force_ext: np.ndarray,
    dt_ctrl: float,
    n_sub: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    ground_on: bool,
    ground_down_m: float,
    x_out: np.ndarray,
    cmd: np.ndarray,
    applied: np.ndarray,
    margin: np.ndarray,
    flags: np.ndarray,
) -> None:
    """Advance every vehicle one control period. Shapes: aux (N, 8, 3), x/est (N, 13), ref (5, 3).

    ``aux`` is integrated in place; the new states go to ``x_out`` (may be ``x`` itself: each
    vehicle's row is read before it is written), cmd (N, 4) = commanded [T, Gx, Gy, Gz], applied
    (N, 4) = what the rotors delivered at the end of the period, margin (N,) = extraction gamma2,
    flags (N, 2) = [rotor saturation seen, landed]."""
    n = x.shape[0]
    r = unpack_ref(ref)
    dt_phys = dt_ctrl / n_sub
    for i in range(n):
        g = unpack_gains(gain_rows[i], inertia[i], k_omega_axis[i])
        a0 = nb_ptr[i]
        a1 = nb_ptr[i + 1]
        nb = Neighbours(nb_weight[a0:a1], nb_offset[a0:a1], nb_msg[a0:a1])
        out = _laws.evaluate(law_id, unpack_aux(aux[i]), unpack_est(est[i]), r, nb, g)
        integrate_aux(aux[i], out.aux_rate, dt_ctrl)
        margin[i] = out.extraction_margin
        cmd[i, 0] = out.thrust_n
        cmd[i, 1] = out.torque_frd_nm[0]
        cmd[i, 2] = out.torque_frd_nm[1]
        cmd[i, 3] = out.torque_frd_nm[2]
        xi, thrust, torque, sat, landed = physics_period(
            x[i], out.thrust_n, out.torque_frd_nm, force_ext[i], g.mass_kg, mat3(inertia[i]), mat3(inertia_inv[i]),
            g.gravity_m_s2, dt_phys, n_sub, rotors_on, rotor_thrust[i], alloc, alloc_inv, rotor_max_n,
            rotor_lag, ground_on, ground_down_m,
        )
        flags[i, 0] = sat
        flags[i, 1] = landed
        store13(x_out[i], xi)
        applied[i, 0] = thrust
        applied[i, 1] = torque[0]
        applied[i, 2] = torque[1]
        applied[i, 3] = torque[2]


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
    limits: np.ndarray,
    gain_row: np.ndarray,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    k_omega_axis: np.ndarray,
    force_ext: np.ndarray,
    dt_ctrl: float,
    n_sub: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    noise: np.ndarray,
    noise_scales: np.ndarray,
    gyro_bias: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, int, int, np.ndarray]:
    """``n`` control periods of one vehicle in one call (the vehicle process's inner loop).

    Each period: sensors (noise rows ``noise[k]``, 12 standard normals), then, when flying, the
    reference generator toward the held target, the law ``law_id`` (tracking) on the estimate, Euler
    on its auxiliary states; otherwise the idle thrust with the reference kept at the estimate;
    then the physics under a zero-order hold with rotors and the ground. ``limits`` =
    (vel_xy, vel_up, vel_down, acc, jerk). ``rotor_thrust`` (4,) is updated in place.
    Returns (x, aux, ref, cmd (4,), applied (4,), min margin, rotor saturation seen, landed,
    the last estimate (13,)).
    """
    g = unpack_gains(gain_row, inertia, k_omega_axis)
    j = mat3(inertia)
    j_inv = mat3(inertia_inv)
    nb = Neighbours(np.zeros(0), np.zeros((0, 3)), np.zeros((0, 0)))
    cmd = np.zeros(4)
    applied = np.zeros(4)
    margin = np.inf
    sat_seen = 0
    landed = 0
    dt_phys = dt_ctrl / n_sub
    aux = aux.copy()
    xt = as13(x)
    est = xt
    for k in range(n):
        est = noisy13(xt, noise[k], noise_scales, gyro_bias)
        if flying:
            ref = generator_step(ref, dt_ctrl, limits[0], limits[1], limits[2], limits[3], limits[4],
                                 target_pos, target_vel)
            out = _laws.evaluate(law_id, unpack_aux(aux), Estimate((est[0], est[1], est[2]), (est[3], est[4], est[5]),
                                                             (est[6], est[7], est[8], est[9]),
                                                             (est[10], est[11], est[12])),
                           unpack_ref(ref), nb, g)
            integrate_aux(aux, out.aux_rate, dt_ctrl)
            cmd[0] = out.thrust_n
            cmd[1] = out.torque_frd_nm[0]
            cmd[2] = out.torque_frd_nm[1]
            cmd[3] = out.torque_frd_nm[2]
            if out.extraction_margin < margin:
                margin = out.extraction_margin
        else:
            cmd[:] = 0.0
            cmd[0] = idle_thrust_n
            ref = np.zeros((5, 3))
            ref[0, 0] = est[0]
            ref[0, 1] = est[1]
            ref[0, 2] = est[2]
            aux[:] = 0.0
        xt, thrust, torque, sat, landed = physics_period(
            xt, cmd[0], (cmd[1], cmd[2], cmd[3]), force_ext, g.mass_kg, j, j_inv, g.gravity_m_s2, dt_phys, n_sub,
            rotors_on, rotor_thrust, alloc, alloc_inv, rotor_max_n, rotor_lag, True, 0.0,
        )
        if sat:
            sat_seen = 1
        applied[0] = thrust
        applied[1] = torque[0]
        applied[2] = torque[1]
        applied[3] = torque[2]
    x_out = np.empty(13)
    store13(x_out, xt)
    est_out = np.empty(13)
    store13(est_out, est)
    return x_out, aux, ref, cmd, applied, margin, sat_seen, landed, est_out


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
    force_ext: np.ndarray,
    dt_ctrl: float,
    n_sub: int,
    msg_dim: int,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    alloc_inv: np.ndarray,
    rotor_max_n: float,
    rotor_lag: float,
    ground_on: bool,
    noise: np.ndarray,
    noise_scales: np.ndarray,
    gyro_bias: np.ndarray,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, float, np.ndarray]:
    """``n`` control periods of one vehicle flying formation law ``law_id``.

    ``refs`` (n, 5, 3) is the formation reference at each period's start, ``nb_msgs`` (n, L, d)
    what the vehicle holds of its L neighbours for each period (already delayed), ``nb_weight``
    (L,) and ``nb_offset`` (L, 3) the links. Period k publishes the exchange computed from the
    estimate at its start, as the single-process runner does. Returns (x, aux, cmd (4,),
    applied (4,), min extraction margin, exchanged (n, d)).
    """
    g = unpack_gains(gain_row, inertia, k_omega_axis)
    j = mat3(inertia)
    j_inv = mat3(inertia_inv)
    cmd = np.zeros(4)
    applied = np.zeros(4)
    margin = np.inf
    out_msgs = np.zeros((n, msg_dim))
    dt_phys = dt_ctrl / n_sub
    aux = aux.copy()
    xt = as13(x)
    for k in range(n):
        est = noisy13(xt, noise[k], noise_scales, gyro_bias)
        r = unpack_ref(refs[k])
        a = unpack_aux(aux)
        e = Estimate((est[0], est[1], est[2]), (est[3], est[4], est[5]), (est[6], est[7], est[8], est[9]),
                     (est[10], est[11], est[12]))
        row = _laws.exchange_row(law_id, a, e, r, g)
        for c in range(msg_dim):
            out_msgs[k, c] = row[c]
        nb = Neighbours(nb_weight, nb_offset, nb_msgs[k])
        out = _laws.evaluate(law_id, a, e, r, nb, g)
        integrate_aux(aux, out.aux_rate, dt_ctrl)
        cmd[0] = out.thrust_n
        cmd[1] = out.torque_frd_nm[0]
        cmd[2] = out.torque_frd_nm[1]
        cmd[3] = out.torque_frd_nm[2]
        if out.extraction_margin < margin:
            margin = out.extraction_margin
        xt, thrust, torque, sat, landed = physics_period(
            xt, out.thrust_n, out.torque_frd_nm, force_ext, g.mass_kg, j, j_inv, g.gravity_m_s2, dt_phys, n_sub,
            rotors_on, rotor_thrust, alloc, alloc_inv, rotor_max_n, rotor_lag, ground_on, 0.0,
        )
        applied[0] = thrust
        applied[1] = torque[0]
        applied[2] = torque[1]
        applied[3] = torque[2]
    x_out = np.empty(13)
    store13(x_out, xt)
    return x_out, aux, cmd, applied, margin, out_msgs
