"""The flight software's controllers: a law's states and a batch's inputs, and the step of one period.

A controller is everything the flight software runs between a sensor sample and the actuators:
the direct estimate (:mod:`autopilot.control.estimator`), the reference, the law and its states, the
mixer. The vehicle fills a controller's inputs for a batch of ``n`` periods (the target, or the
formation reference and the neighbours' delayed data for each period), hands it to its plant's
``run`` (see :mod:`autopilot.plant`) and reads the outputs back. The in-process plant runs the
batch in one compiled loop on these arrays (:mod:`sim.plants.sitl`); any other plant calls
:meth:`step` once per period (:func:`autopilot.plant.run_periods`).

No I/O, no clock: a controller is state and pure functions.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .mixer import Mixer
from .multicopter import LEVEL_LAW, MC_LEN, SP_LEN
from .packed import AUX_ROWS
from .step import formation_once, sync_once, tracking_once


def _zeros(*shape: int):
    return field(default_factory=lambda: np.zeros(shape))


@dataclass
class TrackingController:
    """Theorem 4.1/4.2 behind the reference generator (the vehicle's own flight: hold, missions).

    States: ``aux`` (AUX_ROWS, 3), ``ref`` (5, 3) = p, v and its three derivatives (NED, SI).
    Inputs of a batch: ``flying`` (else the idle thrust ``idle_thrust_n`` with no torque),
    ``target_pos``/``target_vel`` (3,) NED (NaN position components: velocity only), ``limits`` (5,)
    = vel_xy, vel_up, vel_down, acc, jerk; ``level`` the control level (LEVEL_LAW: the law; the
    others: PX4's cascade of :mod:`.multicopter` on the setpoint row ``sp`` (SP_LEN,) with the gains
    ``mc_gains`` (MC_LEN,); its state ``mc_int`` (3,)). Outputs: ``cmd`` (4,) = [T N, G FRD N m], ``u`` (4,) the
    actuators, ``margin`` the smallest extraction margin of the batch, ``saturated`` the mixer
    clipped, ``est`` (13,) the last estimate."""

    law_id: int
    gain_row: np.ndarray
    inertia_kg_m2: np.ndarray
    inertia_inv: np.ndarray
    k_axis: np.ndarray
    limits: np.ndarray
    mixer: Mixer
    dt_ctrl: float
    aux: np.ndarray = _zeros(AUX_ROWS, 3)
    ref: np.ndarray = _zeros(5, 3)
    flying: bool = False
    idle_thrust_n: float = 0.0
    target_pos: np.ndarray = _zeros(3)
    target_vel: np.ndarray = _zeros(3)
    level: int = LEVEL_LAW
    sp: np.ndarray = field(default_factory=lambda: np.full(SP_LEN, np.nan))
    mc_gains: np.ndarray = _zeros(MC_LEN)
    mc_int: np.ndarray = _zeros(3)
    cmd: np.ndarray = _zeros(4)
    u: np.ndarray = _zeros(4)
    margin: float = math.inf
    saturated: bool = False
    est: np.ndarray = _zeros(13)

    def begin(self) -> None:
        """Before a batch: the batch's outputs start afresh."""
        self.margin = math.inf
        self.saturated = False

    def step(self, k: int, sample: np.ndarray) -> np.ndarray:
        """Period ``k`` of the batch on a sensor sample (16,): the actuators (4,)."""
        mx = self.mixer
        self.ref, self.cmd, self.u, margin, sat = tracking_once(
            self.law_id, self.flying, self.idle_thrust_n, self.aux, self.ref, self.target_pos, self.target_vel,
            self.limits, self.gain_row, self.inertia_kg_m2, self.k_axis, self.dt_ctrl, sample, mx.airframe,
            mx.inverse, mx.rotor_max_n, self.level, self.sp, self.mc_gains, self.mc_int)
        self.margin = min(self.margin, margin)
        self.saturated = self.saturated or bool(sat)
        self.est = sample[0:13].copy()
        return self.u


@dataclass
class FormationController:
    """A Chapter 5/6 formation law with its neighbours' data.

    Inputs of a batch of n periods: ``refs`` (n, 5, 3) the formation reference at each period's
    start, ``weight`` (L,) and ``nb_offset`` (L, 3) NED m the links (a weight of 0 leaves a link out),
    ``nb_msgs`` (n, L, msg_dim) what the vehicle holds of each neighbour for each period (already
    delayed). Outputs: ``msgs`` (n, msg_dim) the values to publish, period k's computed from the
    estimate at its start; ``cmd``, ``u``, ``margin``, ``saturated``, ``est`` as
    :class:`TrackingController`'s; ``quat_d_xyzw`` (4,) the last period's extracted attitude q_d
    (Lemma 4.1; with ``cmd[0]``, the attitude and thrust setpoint a companion sends)."""

    law_id: int
    gain_row: np.ndarray
    inertia_kg_m2: np.ndarray
    inertia_inv: np.ndarray
    k_axis: np.ndarray
    mixer: Mixer
    dt_ctrl: float
    msg_dim: int
    aux: np.ndarray = _zeros(AUX_ROWS, 3)
    refs: np.ndarray = _zeros(0, 5, 3)
    weight: np.ndarray = _zeros(0)
    nb_offset: np.ndarray = _zeros(0, 3)
    nb_msgs: np.ndarray = _zeros(0, 0, 0)
    msgs: np.ndarray = _zeros(0, 0)
    cmd: np.ndarray = _zeros(4)
    u: np.ndarray = _zeros(4)
    margin: float = math.inf
    saturated: bool = False
    est: np.ndarray = _zeros(13)
    quat_d_xyzw: np.ndarray = field(default_factory=lambda: np.array([0.0, 0.0, 0.0, 1.0]))

    def begin(self) -> None:
        self.margin = math.inf
        self.saturated = False
        self.msgs = np.zeros((len(self.refs), self.msg_dim))

    def step(self, k: int, sample: np.ndarray) -> np.ndarray:
        mx = self.mixer
        self.cmd, self.u, margin, sat, self.quat_d_xyzw = formation_once(
            self.law_id, self.aux, sample, self.refs[k], self.weight, self.nb_offset, self.nb_msgs[k],
            self.gain_row, self.inertia_kg_m2, self.k_axis, self.dt_ctrl, self.msgs[k], mx.airframe,
            mx.inverse, mx.rotor_max_n)
        self.margin = min(self.margin, margin)
        self.saturated = self.saturated or bool(sat)
        self.est = sample[0:13].copy()
        return self.u


@dataclass
class SyncController:
    """A rigid body's Chapter 3 law (the torque-actuated spacecraft; no thrust, no mixer).

    States: ``aux`` (11,) packed SyncAux, ``link_qbar`` (L, 4) the link states. Inputs of a batch
    of n periods: ``ref_t0`` the reference's time at the first period (the reference
    :func:`autopilot.control.reference.spin_reference_at` of ``ref_params``), ``weight_p``/``weight_d``
    (L,), ``nb_rows`` (n, L, SYNC_MSG_DIM) the neighbours' rows for each period (already delayed).
    Outputs: ``msgs`` (n, bus_dim) the bus rows to publish, ``cmd`` (4,) = [0, torque FRD N m],
    ``sync_error_rad`` the largest relative angle to a neighbour seen, ``est`` (13,)."""

    law_id: int
    gain_row: np.ndarray
    inertia_kg_m2: np.ndarray
    dt_ctrl: float
    bus_dim: int
    first_entry: int
    ref_params: np.ndarray
    aux: np.ndarray
    link_qbar: np.ndarray
    ref_t0: float = 0.0
    weight_p: np.ndarray = _zeros(0)
    weight_d: np.ndarray = _zeros(0)
    nb_rows: np.ndarray = _zeros(0, 0, 0)
    msgs: np.ndarray = _zeros(0, 0)
    cmd: np.ndarray = _zeros(4)
    sync_error_rad: float = 0.0
    est: np.ndarray = _zeros(13)

    def begin(self) -> None:
        self.sync_error_rad = 0.0
        self.msgs = np.zeros((len(self.nb_rows), self.bus_dim))

    def step(self, k: int, sample: np.ndarray) -> np.ndarray:
        self.cmd, err = sync_once(self.law_id, self.aux, self.link_qbar, sample, self.ref_params,
                                  self.ref_t0 + k * self.dt_ctrl, self.gain_row, self.inertia_kg_m2, self.weight_p,
                                  self.weight_d, self.nb_rows[k], self.dt_ctrl, self.first_entry, self.msgs[k])
        self.sync_error_rad = max(self.sync_error_rad, err)
        self.est = sample[0:13].copy()
        return self.cmd
