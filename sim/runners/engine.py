"""Compiled inner loop of the single-process runner: all vehicles' laws and physics for one period.

One control period of length ``dt_ctrl`` = ``n_sub`` physics steps: every vehicle's controller
step (its law once on its estimate, the Euler step of the law's auxiliary states at the control
rate, the mixer: as the vehicle process does) gives its actuators, then the plant step
(:func:`sim.physics.vtol.vtol_period`) advances ``n_sub`` RK4 steps with them held, through the
optional motors and ground plane. (The vehicle process's loops are :mod:`sim.plants.sitl`'s.)

Neighbour data arrive as a CSR table grouped by receiver: rows ``nb_ptr[i]:nb_ptr[i+1]`` of
``nb_weight``, ``nb_offset`` and ``nb_msg`` are what vehicle i received (already delayed).
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control import laws as _laws  # _laws.evaluate: the dispatch of every registered law
from autopilot.control import mixer
from autopilot.control.jit import njit
from autopilot.control.mixer import Mixer, mix
from autopilot.control.packed import (
    integrate_aux,
    unpack_aux,
    unpack_est,
    unpack_gains,
    unpack_ref,
)
from autopilot.control.types import Neighbours
from autopilot.control.vec import mat3

from ..physics.vtol import store13, vtol_period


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


def rotor_arrays(scn, dt_ctrl: float, n_sub: int) -> tuple[Mixer, np.ndarray, float, np.ndarray, float]:
    """A scenario's airframe for its N vehicles: (the flight software's mixer, the simulator's
    allocation (4, 4), the motors' lag factor exp(-dt_phys / tau), the rotors' thrusts (N, 4) at
    hover, a rotor's full thrust N). Without rotors the ideal airframe: the ideal mixer, identity,
    0, zeros and 1 (the motors are then bypassed)."""
    rz = scn.realism
    n = scn.n
    if not rz.rotors:
        return mixer.ideal(), np.eye(4), 0.0, np.zeros((n, 4)), 1.0
    r = rz.rotors
    tau = r.motor_time_constant_s
    lag = math.exp(-dt_ctrl / n_sub / tau) if tau > 0 else 0.0
    hover = np.array([v.body.mass_kg * v.body.gravity_m_s2 / 4 for v in scn.vehicles])
    return (mixer.quad_x(r.arm_m, r.yaw_moment_per_thrust_m, r.max_thrust_per_rotor_n), r.allocation(), lag,
            np.repeat(hover[:, None], 4, axis=1), r.max_thrust_per_rotor_n)


@njit(inline=True)
def vehicle_period_into(
    i: int,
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
    mix_inverse: np.ndarray,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
    x_out: np.ndarray,
    cmd: np.ndarray,
    applied: np.ndarray,
    margin: np.ndarray,
    flags: np.ndarray,
    consts: tuple[float, int, int, float, bool, float, float, bool, float],
) -> None:
    """Vehicle ``i``'s row of :func:`control_period_into` (it reads and writes only row i of each
    array, and row i's neighbour rows: the batch pass runs the vehicles on several threads).
    ``consts`` = (dt_ctrl, n_sub, mix_airframe, mix_max_n, rotors_on, rotor_max_n, rotor_lag,
    ground_on, ground_down_m): a tuple keeps the call under 31 arguments, past which Python 3.11
    passes them as *args, which numba cannot inline (a tuple of arrays would do, but a parallel
    loop then writes to copies of them: numba 0.68)."""
    dt_ctrl, n_sub, mix_airframe, mix_max_n, rotors_on, rotor_max_n, rotor_lag, ground_on, ground_down_m = consts
    r = unpack_ref(ref)
    dt_phys = dt_ctrl / n_sub
    g = unpack_gains(gain_rows[i], inertia[i], k_omega_axis[i])
    a0 = nb_ptr[i]
    a1 = nb_ptr[i + 1]
    nb = Neighbours(nb_weight[a0:a1], nb_offset[a0:a1], nb_msg[a0:a1])
    # the controller step of autopilot.control.step.formation_step, written out: called as a
    # function it costs the batch pass 5-8 % (the law's dispatch is no longer hoisted)
    out = _laws.evaluate(law_id, unpack_aux(aux[i]), unpack_est(est[i]), r, nb, g)
    integrate_aux(aux[i], out.aux_rate, dt_ctrl)
    thrust_cmd = out.thrust_n
    torque_cmd = out.torque_frd_nm
    u, sat = mix(thrust_cmd, torque_cmd, mix_airframe, mix_inverse, mix_max_n)
    margin[i] = out.extraction_margin
    cmd[i, 0] = thrust_cmd
    cmd[i, 1] = torque_cmd[0]
    cmd[i, 2] = torque_cmd[1]
    cmd[i, 3] = torque_cmd[2]
    xi, thrust, torque, landed = vtol_period(
        x[i], u, force_ext[i], g.mass_kg, mat3(inertia[i]), mat3(inertia_inv[i]), g.gravity_m_s2, dt_phys,
        n_sub, rotors_on, rotor_thrust[i], alloc, rotor_max_n, rotor_lag, ground_on, ground_down_m,
    )
    flags[i, 0] = sat
    flags[i, 1] = landed
    store13(x_out[i], xi)
    applied[i, 0] = thrust
    applied[i, 1] = torque[0]
    applied[i, 2] = torque[1]
    applied[i, 3] = torque[2]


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
    mix_airframe: int,
    mix_inverse: np.ndarray,
    mix_max_n: float,
    rotors_on: bool,
    rotor_thrust: np.ndarray,
    alloc: np.ndarray,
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
    """Advance every vehicle one control period: the controller step (law, aux, mixer) on its
    estimate, then the plant step with the actuators held. Shapes: aux (N, 8, 3), x/est (N, 13),
    ref (5, 3).

    ``aux`` is integrated in place; the new states go to ``x_out`` (may be ``x`` itself: each
    vehicle's row is read before it is written), cmd (N, 4) = commanded [T, Gx, Gy, Gz], applied
    (N, 4) = what the motors delivered at the end of the period, margin (N,) = extraction gamma2,
    flags (N, 2) = [mixer saturation, landed]."""
    consts = (dt_ctrl, n_sub, mix_airframe, mix_max_n, rotors_on, rotor_max_n, rotor_lag, ground_on, ground_down_m)
    for i in range(x.shape[0]):
        vehicle_period_into(i, law_id, aux, x, est, ref, gain_rows, inertia, inertia_inv, k_omega_axis, nb_ptr,
                            nb_weight, nb_offset, nb_msg, force_ext, mix_inverse, rotor_thrust, alloc, x_out, cmd,
                            applied, margin, flags, consts)
