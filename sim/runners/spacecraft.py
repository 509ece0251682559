"""The compiled loops of a rigid-body fleet's runner (Chapter 3): laws and bodies for one period.

The body is :mod:`sim.physics.torque_body` (attitude only, the torque's norm limited). The fused
kernels advance a fleet: :func:`exchange_rows` builds every directed link's message (the sender's
data for that receiver), :func:`sync_period_into` evaluates every law, advances the auxiliary
systems (the vehicle's and one Q-bar_ij per received link) and the bodies for one control period
under a zero-order hold; :func:`sync_periods` runs many periods with ideal links in one call. (A
vehicle process's loop is :func:`sim.plants.sitl_loops.sync_vehicle_periods`.)
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.attitude_sync import (
    SYNC_MSG_DIM,
    SyncNeighbours,
    evaluate_sync,
    exchange_link,
    integrate_sync_aux,
    link_aux,
    link_rate,
    quat_step,
    unpack_attitude_ref,
    unpack_sync_aux,
    unpack_sync_gains,
)
from autopilot.control.jit import njit
from autopilot.control.packed import unpack_est
from autopilot.control.reference import spin_reference_at
from autopilot.control.vec import mat3

from ..physics.torque_body import spacecraft_period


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
