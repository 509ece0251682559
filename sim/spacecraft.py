"""The torque-actuated rigid body of Chapter 3 (spacecraft): attitude only, no thrust, no gravity.

    Q_dot = T(Q) omega                 (3.1)
    J omega_dot = Gamma - omega x J omega  (3.2)

It keeps the 13-state layout of :mod:`autopilot.spec.plant` (position and velocity stay where they
start, at rest), so logs, telemetry and the vehicle process read it as they read a VTOL: the
attitude equations are those of :mod:`sim.vehicle` (the same RK4, with thrust, gravity and external
force zero). The applied torque is the commanded one with its norm limited to ``max_torque_nm``
(infinite: no limit), the actuator bound the a-priori bounds (3.27)/(3.37) are checked against.

The fused kernels advance a fleet: :func:`exchange_rows` builds every directed link's message (the
sender's data for that receiver), :func:`sync_period_into` evaluates every law, advances the
auxiliary systems (the vehicle's and one Q-bar_ij per received link) and the physics for one
control period under a zero-order hold.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.attitude_sync import (
    SYNC_MSG_DIM,
    AttitudeReference,
    SyncGains,
    SyncNeighbours,
    bus_row_into,
    evaluate_sync,
    exchange_link,
    initial_sync_aux,
    integrate_sync_aux,
    link_aux,
    link_rate,
    quat_step,
    unpack_sync_aux,
)
from autopilot.control.jit import njit
from autopilot.control.packed import unpack_est
from autopilot.control.reference import SpinReference, spin_reference_at
from autopilot.control.types import Estimate
from autopilot.control.vec import ZERO3, mat3, scale

from .vehicle import rk4_tuple


@njit
def limit_torque(torque_frd_nm, max_torque_nm: float):
    """The torque with its Euclidean norm limited to ``max_torque_nm`` (direction kept)."""
    n = math.sqrt(torque_frd_nm[0] ** 2 + torque_frd_nm[1] ** 2 + torque_frd_nm[2] ** 2)
    if n <= max_torque_nm:
        return (float(torque_frd_nm[0]), float(torque_frd_nm[1]), float(torque_frd_nm[2]))
    return scale(max_torque_nm / n, torque_frd_nm)


@njit
def spacecraft_period(x, torque_cmd_frd_nm, inertia, inertia_inv, dt_phys: float, n_sub: int, max_torque_nm: float):
    """``n_sub`` RK4 steps of (3.1)-(3.2) with the torque held: (x as a 13-tuple, applied torque).
    ``inertia``/``inertia_inv``: 3x3 tuple matrices."""
    tq = limit_torque(torque_cmd_frd_nm, max_torque_nm)
    xi = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for _ in range(n_sub):
        xi = rk4_tuple(xi, dt_phys, 0.0, tq, ZERO3, 1.0, inertia, inertia_inv, 0.0)
    return xi, tq


@njit
def unpack_sync_gains(row: np.ndarray, inertia) -> SyncGains:
    return SyncGains(inertia, row[0], row[1], row[2], row[3], row[4], row[5])


@njit
def unpack_attitude_ref(r: np.ndarray) -> AttitudeReference:
    """A packed (10,) reference (SpinReference.array) as an AttitudeReference of tuples."""
    return AttitudeReference((r[0], r[1], r[2], r[3]), (r[4], r[5], r[6]), (r[7], r[8], r[9]))


@njit
def exchange_rows(law_id: int, aux: np.ndarray, link_qbar: np.ndarray, est: np.ndarray, nb_src: np.ndarray,
                  nb_rev: np.ndarray, peer_view: np.ndarray, out: np.ndarray) -> None:
    """Row r of ``out`` (L, SYNC_MSG_DIM) = what sender ``nb_src[r]`` publishes for the receiver of
    row r: its link state toward that receiver is row ``nb_rev[r]`` of ``link_qbar`` (L, 4), its
    copy of the receiver's attitude ``peer_view[r]`` (4,)."""
    for r in range(nb_src.shape[0]):
        j = nb_src[r]
        row = exchange_link(law_id, unpack_sync_aux(aux[j]), unpack_est(est[j]), link_qbar[nb_rev[r]], peer_view[r])
        for c in range(SYNC_MSG_DIM):
            out[r, c] = row[c]


@njit
def sync_period_into(
    law_id: int,
    aux: np.ndarray,
    link_qbar: np.ndarray,
    x: np.ndarray,
    est: np.ndarray,
    ref: np.ndarray,
    gain_rows: np.ndarray,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    max_torque_nm: np.ndarray,
    nb_ptr: np.ndarray,
    nb_weight_p: np.ndarray,
    nb_weight_d: np.ndarray,
    nb_msg: np.ndarray,
    dt_ctrl: float,
    n_sub: int,
    x_out: np.ndarray,
    cmd: np.ndarray,
    applied: np.ndarray,
) -> None:
    """Advance every body one control period. Shapes: aux (N, 11), link_qbar (L, 4) by receiver
    row, x/est (N, 13), ref (10,), gain_rows (N, 6) (:data:`SYNC_GAIN_COLUMNS`), max_torque (N,).
    ``aux`` and ``link_qbar`` are integrated in place; cmd/applied (N, 3) torques. ``x_out`` may
    be ``x``."""
    n = x.shape[0]
    r = unpack_attitude_ref(ref)
    dt_phys = dt_ctrl / n_sub
    links = link_aux(law_id)
    for i in range(n):
        g = unpack_sync_gains(gain_rows[i], mat3(inertia[i]))
        a0 = nb_ptr[i]
        a1 = nb_ptr[i + 1]
        nb = SyncNeighbours(nb_weight_p[a0:a1], nb_weight_d[a0:a1], link_qbar[a0:a1], nb_msg[a0:a1])
        e = unpack_est(est[i])
        out = evaluate_sync(law_id, unpack_sync_aux(aux[i]), e, r, nb, g)
        integrate_sync_aux(aux[i], out, dt_ctrl, law_id)
        if links:
            for k in range(a0, a1):
                qb = (link_qbar[k, 0], link_qbar[k, 1], link_qbar[k, 2], link_qbar[k, 3])
                q_j = (nb_msg[k, 0], nb_msg[k, 1], nb_msg[k, 2], nb_msg[k, 3])
                qn = quat_step(qb, link_rate(qb, e.quat_xyzw, q_j, g.lam_link), dt_ctrl)
                for c in range(4):
                    link_qbar[k, c] = qn[c]
        for c in range(3):
            cmd[i, c] = out.torque_frd_nm[c]
        xi, tq = spacecraft_period(x[i], out.torque_frd_nm, mat3(inertia[i]), mat3(inertia_inv[i]), dt_phys, n_sub,
                                   max_torque_nm[i])
        for c in range(13):
            x_out[i, c] = xi[c]
        for c in range(3):
            applied[i, c] = tq[c]


@njit
def sync_periods(
    n_periods: int,
    k0: int,
    log_every: int,
    law_id: int,
    aux: np.ndarray,
    link_qbar: np.ndarray,
    x: np.ndarray,
    ref_params: np.ndarray,
    gain_rows: np.ndarray,
    inertia: np.ndarray,
    inertia_inv: np.ndarray,
    max_torque_nm: np.ndarray,
    nb_ptr: np.ndarray,
    nb_dst: np.ndarray,
    nb_src: np.ndarray,
    nb_rev: np.ndarray,
    nb_weight_p: np.ndarray,
    nb_weight_d: np.ndarray,
    dt_ctrl: float,
    n_sub: int,
    applied: np.ndarray,
    x_log: np.ndarray,
    a_log: np.ndarray,
    aux_log: np.ndarray,
    link_log: np.ndarray,
    peaks: np.ndarray,
    limited: np.ndarray,
) -> int:
    """``n_periods`` control periods with ideal links in one call (the batch pass of a rigid-body
    fleet): periods k0 ... k0 + n_periods - 1, the reference :func:`spin_reference_at` of
    ``ref_params`` at k dt, each period's messages built from the state at its start (a sender's
    copy of its receiver's attitude is the receiver's attitude). Before every period with
    ``k % log_every == 0`` the state goes to the next row of x_log (M, N, 13), a_log (M, N, 3)
    (the torque applied over the previous period, ``applied`` (N, 3) carries it between calls),
    aux_log (M, N, 11) and link_log (M, L, 4). ``peaks`` (2,) = largest commanded / applied |Gamma|
    and ``limited`` (N,) a torque limit met are updated. Returns the number of rows logged."""
    n = x.shape[0]
    n_rows = nb_src.shape[0]
    msg = np.zeros((n_rows, SYNC_MSG_DIM))
    view = np.zeros((n_rows, 4))
    cmd = np.zeros((n, 3))
    m = 0
    for p in range(n_periods):
        k = k0 + p
        if k % log_every == 0 and m < x_log.shape[0]:
            x_log[m] = x
            a_log[m] = applied
            aux_log[m] = aux
            link_log[m] = link_qbar
            m += 1
        ref = np.array(spin_reference_at(ref_params, k * dt_ctrl))
        for r in range(n_rows):
            for c in range(4):
                view[r, c] = x[nb_dst[r], 6 + c]
        exchange_rows(law_id, aux, link_qbar, x, nb_src, nb_rev, view, msg)
        sync_period_into(law_id, aux, link_qbar, x, x, ref, gain_rows, inertia, inertia_inv, max_torque_nm, nb_ptr,
                         nb_weight_p, nb_weight_d, msg, dt_ctrl, n_sub, x, cmd, applied)
        for i in range(n):
            c2 = cmd[i, 0] ** 2 + cmd[i, 1] ** 2 + cmd[i, 2] ** 2
            a2 = applied[i, 0] ** 2 + applied[i, 1] ** 2 + applied[i, 2] ** 2
            if c2 > peaks[0] ** 2:
                peaks[0] = math.sqrt(c2)
            if a2 > peaks[1] ** 2:
                peaks[1] = math.sqrt(a2)
            if c2 > max_torque_nm[i] ** 2:
                limited[i] = True
    return m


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
    inertia_inv: np.ndarray,
    max_torque_nm: float,
    nb_weight_p: np.ndarray,
    nb_weight_d: np.ndarray,
    nb_rows: np.ndarray,
    dt_ctrl: float,
    n_sub: int,
    bus_dim: int,
    first_entry: int,
) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, np.ndarray, float]:
    """``n`` control periods of one body flying Chapter 3 law ``law_id`` (the vehicle process's
    inner loop). ``nb_rows`` (n, L, SYNC_MSG_DIM): what it holds of its L neighbours (sorted by id)
    for each period, already delayed; period k publishes the bus row (bus_dim,) built from the state
    at its start and its latest copies of the neighbours' attitudes, as the runner does. The
    reference is :func:`spin_reference_at` at ``ref_t0 + k dt``. Returns (x (13,), aux (11,),
    link_qbar (L, 4), cmd (3,), applied (3,), bus rows (n, bus_dim), largest relative angle rad)."""
    g = unpack_sync_gains(gain_row, mat3(inertia))
    j = mat3(inertia)
    j_inv = mat3(inertia_inv)
    aux = aux.copy()
    link_qbar = link_qbar.copy()
    msgs = np.zeros((n, bus_dim))
    cmd = np.zeros(3)
    applied = np.zeros(3)
    worst = 0.0
    links = link_aux(law_id)
    dt_phys = dt_ctrl / n_sub
    xt = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for k in range(n):
        e = unpack_est(np.array(xt))
        a = unpack_sync_aux(aux)
        bus_row_into(law_id, a, e, link_qbar, nb_rows[k], first_entry, msgs[k])
        r = unpack_attitude_ref(np.array(spin_reference_at(ref_params, ref_t0 + k * dt_ctrl)))
        nb = SyncNeighbours(nb_weight_p, nb_weight_d, link_qbar, nb_rows[k])
        out = evaluate_sync(law_id, a, e, r, nb, g)
        integrate_sync_aux(aux, out, dt_ctrl, law_id)
        if links:
            for s in range(link_qbar.shape[0]):
                qb = (link_qbar[s, 0], link_qbar[s, 1], link_qbar[s, 2], link_qbar[s, 3])
                q_j = (nb_rows[k, s, 0], nb_rows[k, s, 1], nb_rows[k, s, 2], nb_rows[k, s, 3])
                qn = quat_step(qb, link_rate(qb, e.quat_xyzw, q_j, g.lam_link), dt_ctrl)
                for c in range(4):
                    link_qbar[s, c] = qn[c]
        if out.sync_error_rad > worst:
            worst = out.sync_error_rad
        for c in range(3):
            cmd[c] = out.torque_frd_nm[c]
        xt, tq = spacecraft_period(xt, out.torque_frd_nm, j, j_inv, dt_phys, n_sub, max_torque_nm)
        for c in range(3):
            applied[c] = tq[c]
    x_out = np.empty(13)
    for c in range(13):
        x_out[c] = xt[c]
    return x_out, aux, link_qbar, cmd, applied, msgs, worst


@njit
def coast_periods(n: int, x: np.ndarray, inertia: np.ndarray, inertia_inv: np.ndarray, dt_ctrl: float,
                  n_sub: int) -> np.ndarray:
    """``n`` control periods without torque (a body outside its formation law drifts): x (13,)."""
    j = mat3(inertia)
    j_inv = mat3(inertia_inv)
    xt = (x[0], x[1], x[2], 0.0, 0.0, 0.0, x[6], x[7], x[8], x[9], x[10], x[11], x[12])
    for _ in range(n):
        xt, _tq = spacecraft_period(xt, ZERO3, j, j_inv, dt_ctrl / n_sub, n_sub, math.inf)
    out = np.empty(13)
    for c in range(13):
        out[c] = xt[c]
    return out


def warm_kernels() -> None:
    """Load (or compile) a rigid-body vehicle's kernels from the disk cache on dummy data: one
    specialisation serves every Chapter 3 law (the law id is a run-time integer)."""
    j = np.diag([20.0, 20.0, 30.0])
    x = np.zeros(13)
    x[9] = 1.0
    aux = initial_sync_aux()
    link = np.array([[0.0, 0.0, 0.0, 1.0]])
    rows = np.zeros((1, 1, SYNC_MSG_DIM))
    rows[:, :, 3] = 1.0
    sync_vehicle_periods(1, 0, aux, link, x, SpinReference.rest().packed(), 0.0, np.zeros(6), j, np.linalg.inv(j),
                         math.inf, np.zeros(1), np.zeros(1), rows, 0.001, 1, 7, -1)
    coast_periods(1, x, j, np.linalg.inv(j), 0.001, 1)
    bus_row_into(0, unpack_sync_aux(aux), Estimate(x[0:3], x[3:6], x[6:10], x[10:13]), link, rows[0], -1,
                 np.zeros(7))
