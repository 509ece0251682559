"""Single-process runner of a rigid-body (Chapter 3) scenario: every body, the same law code as the
vehicle process.

Each control period: every directed link's message (what its sender publishes for that receiver:
Q_j, and per the law q^e_ji and Q^e_j, see :mod:`autopilot.control.attitude_sync`) goes through the
link's emulation and delay line (:class:`sim.runners.runner.LinkDelivery`, as on the bus), then
:func:`sim.runners.spacecraft.sync_period_into` evaluates the laws, advances the auxiliary systems and the
physics under a zero-order hold. A sender's q^e_ji uses its latest copy of the receiver's attitude
(the receiver's true attitude when the links are ideal).
"""

from __future__ import annotations

import math
import time
from dataclasses import dataclass

import numpy as np

from autopilot.control.attitude_lyapunov import FleetState, lyapunov, relative_angles_deg, tracking_angles_deg
from autopilot.control.attitude_sync import SYNC_GAIN_COLUMNS, SYNC_MSG_DIM, rot_t
from autopilot.control.reference import SpinReference
from autopilot.scenario import Scenario
from autopilot.scenario.checks import torque_bounds_nm

from . import engine, spacecraft
from .common import LinkDelivery, progress_bar, refuse_uncovered

CHECKPOINTS_S = (10, 20, 30, 50, 80, 120)
LYAPUNOV_SAMPLES = 400  # V is evaluated (in Python) on at most this many logged instants


@dataclass
class AttitudeRunResult:
    """Logged trajectories and the summary of one rigid-body run. ``applied`` (K, N, 4) is
    [0, torque] as for a VTOL (no thrust); ``attitude_ref`` (K, 10) the packed reference."""

    t: np.ndarray  # (K,)
    x: np.ndarray  # (K, N, 13)
    applied: np.ndarray  # (K, N, 4)
    attitude_ref: np.ndarray  # (K, 10)
    relative_attitude_deg: np.ndarray  # (K,) largest over all pairs
    tracking_attitude_deg: np.ndarray | None  # (K,) largest over bodies, None without a reference
    link_angles_deg: np.ndarray  # (K, E) relative angle of each undirected link
    lyapunov_t: np.ndarray  # (M,) instants where V was evaluated
    lyapunov: np.ndarray  # (M,)
    summary: dict
    wall_s: float


class AttitudeRunner:
    """Holds the state of one rigid-body scenario run; :meth:`run` advances it to the end."""

    def __init__(self, scn: Scenario, check: bool = True, log_rate_hz: float | None = None,
                 lyapunov_samples: int = LYAPUNOV_SAMPLES) -> None:
        """``log_rate_hz``: the logged rate (default: the scenario's); ``lyapunov_samples``: how many
        logged instants V is evaluated on (0: none; it costs Python time per link)."""
        if not scn.rigid_body:
            raise ValueError(f"scenario {scn.name!r} flies {scn.vehicle_type} vehicles; use sim.runners.runner.Runner")
        if check:
            refuse_uncovered(scn)
        self.scn = scn
        self.log_rate_hz = scn.log_rate_hz if log_rate_hz is None else min(float(log_rate_hz), scn.control_rate_hz)
        self.lyapunov_samples = lyapunov_samples
        self.law_id = scn.law.law_id
        self.ref = scn.attitude_reference or SpinReference.rest()
        self.n_sub = int(round(scn.physics_rate_hz / scn.control_rate_hz))
        self.dt_ctrl = 1.0 / scn.control_rate_hz
        vs = scn.vehicles
        self.x = np.stack([v.x0 for v in vs]).astype(float)
        self.aux = np.stack([v.sync_aux0 for v in vs]).astype(float)
        self.gain_rows = np.array([[getattr(v.sync_gains, c) for c in SYNC_GAIN_COLUMNS] for v in vs])
        self.inertia = np.stack([v.body.inertia_kg_m2 for v in vs])
        self.inertia_inv = np.stack([v.body.inertia_inv for v in vs])
        self.max_torque = np.array([math.inf if v.max_torque_nm is None else v.max_torque_nm for v in vs])
        self.nb_dst, self.nb_src, self.nb_wp, _, self.nb_ptr, emus = engine.directed_links(scn, np.zeros((scn.n, 3)))
        wd = {(lk.i, lk.j): lk.weight_d for lk in scn.links}
        self.nb_wd = np.array([wd.get((i, j), wd.get((j, i), 0.0)) for i, j in zip(self.nb_dst, self.nb_src,
                                                                                      strict=True)])
        row_of = {(int(i), int(j)): r for r, (i, j) in enumerate(zip(self.nb_dst, self.nb_src, strict=True))}
        self.nb_rev = np.array([row_of[(int(j), int(i))] for i, j in zip(self.nb_dst, self.nb_src, strict=True)],
                               dtype=np.int64)
        self.link_qbar = (np.stack([vs[i].link_qbar0 for i in self.nb_dst]).astype(float) if self.nb_dst.size
                          else np.zeros((0, 4)))
        self.delivery = LinkDelivery(scn, self.nb_dst, self.nb_src, emus, SYNC_MSG_DIM, self.dt_ctrl)
        # what each row's receiver last received: a sender's copy of its receiver's attitude is its own row
        self.nb_msg = np.zeros((self.nb_dst.size, SYNC_MSG_DIM))
        self.nb_msg[:, 3] = 1.0
        self.step_index = 0
        self.t = 0.0
        self.cmd = np.zeros((scn.n, 3))
        self.applied = np.zeros((scn.n, 3))
        self.peak_torque = 0.0
        self.peak_applied = 0.0
        self.torque_limited = np.zeros(scn.n, dtype=bool)
        # the undirected links (i < j) for the per-link error log
        self.edges = sorted({(min(lk.i, lk.j), max(lk.i, lk.j)) for lk in scn.links})

    def fleet_state(self) -> FleetState:
        """The fleet now, for :func:`autopilot.control.attitude_lyapunov.lyapunov`."""
        return self._fleet(self.x.copy(), self.aux.copy(), self.link_qbar.copy(), self.ref.array(self.t))

    def _peer_view(self) -> np.ndarray:
        """Row r: the sender's copy of the receiver's attitude (row nb_rev[r] of what it received);
        with ideal links the receiver's attitude itself."""
        if not self.delivery.delayed:
            return self.x[self.nb_dst, 6:10]
        return self.nb_msg[self.nb_rev, 0:4]

    def step(self) -> None:
        t = self.step_index * self.dt_ctrl
        ref = self.ref.array(t)
        rows = np.empty((self.nb_dst.size, SYNC_MSG_DIM))
        spacecraft.exchange_rows(self.law_id, self.aux, self.link_qbar, self.x, self.nb_src, self.nb_rev,
                                 self._peer_view(), rows)
        self.nb_msg = self.delivery.deliver(self.step_index, t, rows)
        spacecraft.sync_period_into(
            self.law_id, self.aux, self.link_qbar, self.x, self.x, ref, self.gain_rows, self.inertia,
            self.inertia_inv, self.max_torque, self.nb_ptr, self.nb_wp, self.nb_wd, self.nb_msg, self.dt_ctrl,
            self.n_sub, self.x, self.cmd, self.applied,
        )
        norms = np.linalg.norm(self.cmd, axis=1)
        self.peak_torque = max(self.peak_torque, float(norms.max()))
        self.peak_applied = max(self.peak_applied, float(np.linalg.norm(self.applied, axis=1).max()))
        self.torque_limited |= norms > self.max_torque
        self.step_index += 1
        self.t = self.step_index * self.dt_ctrl

    def run(self, duration_s: float | None = None, progress: bool = False) -> AttitudeRunResult:
        """Fly to ``duration_s`` (default: the scenario's), logging at the scenario's log rate: whole
        chunks of periods in one compiled call (:func:`sim.runners.spacecraft.sync_periods`) when the links
        are ideal, else :meth:`step` per period through the links' delay lines."""
        scn = self.scn
        duration = scn.duration_s if duration_s is None else duration_s
        n_steps = int(round(duration / self.dt_ctrl))
        log_every = max(1, int(round(scn.control_rate_hz / self.log_rate_hz)))
        n_log = n_steps // log_every + 1
        n, n_rows = scn.n, self.nb_dst.size
        x_log = np.empty((n_log, n, 13))
        a_log = np.zeros((n_log, n, 3))
        aux_log = np.empty((n_log, n, self.aux.shape[1]))
        lq_log = np.empty((n_log, n_rows, 4))
        bar, task = progress_bar(scn.name, n_steps) if progress else (None, None)
        k_log = 0
        wall0 = time.perf_counter()
        try:
            if not self.delivery.delayed:
                chunk = max(log_every, int(round(0.5 / self.dt_ctrl)) // log_every * log_every)
                peaks = np.array([self.peak_torque, self.peak_applied])
                self._kernel(0, 1, x_log[:0], a_log[:0], aux_log[:0], lq_log[:0], peaks, warm=True)
                wall0 = time.perf_counter()
                k = 0
                while k < n_steps:
                    m = min(chunk, n_steps - k)
                    k_log += self._kernel(m, log_every, x_log[k_log:], a_log[k_log:], aux_log[k_log:],
                                          lq_log[k_log:], peaks)
                    k += m
                    if not np.all(np.isfinite(self.x)):
                        raise FloatingPointError(f"state became non-finite before t = {self.t:.4f} s")
                    if bar is not None:
                        bar.update(task, completed=k, simt=f"t={self.t:.1f} s")
                self.peak_torque, self.peak_applied = float(peaks[0]), float(peaks[1])
            for k in range(self.step_index, n_steps):
                if k % log_every == 0 and k_log < n_log:
                    self._log(k_log, x_log, a_log, aux_log, lq_log)
                    k_log += 1
                self.step()
                if not np.all(np.isfinite(self.x)):
                    raise FloatingPointError(f"state became non-finite at t = {self.t:.4f} s")
                if bar is not None and k % 500 == 0:
                    bar.update(task, completed=k, simt=f"t={self.t:.1f} s")
            if n_steps % log_every == 0 and k_log < n_log:
                self._log(k_log, x_log, a_log, aux_log, lq_log)
                k_log += 1
        finally:
            if bar is not None:
                bar.update(task, completed=n_steps, simt=f"t={self.t:.1f} s")
                bar.stop()
        wall = time.perf_counter() - wall0
        x_log, a_log, aux_log, lq_log = x_log[:k_log], a_log[:k_log], aux_log[:k_log], lq_log[:k_log]
        t_log = np.arange(k_log) * log_every * self.dt_ctrl
        r_log = self.ref.arrays(t_log)
        q_log = x_log[:, :, 6:10]
        rel = relative_angles_deg(q_log)
        trk = tracking_angles_deg(q_log, r_log[:, 0:4]) if scn.law.attitude_reference else None
        ea = np.array([i for i, _ in self.edges], dtype=np.int64)
        eb = np.array([j for _, j in self.edges], dtype=np.int64)
        dots = np.abs(np.einsum("kla,kla->kl", q_log[:, ea], q_log[:, eb]))
        edges = np.degrees(2.0 * np.arccos(np.clip(dots, 0.0, 1.0)))
        v_idx = np.unique(np.linspace(0, k_log - 1, min(k_log, self.lyapunov_samples)).astype(int))
        v_val = np.array([lyapunov(scn.law.name, self._fleet(x_log[k], aux_log[k], lq_log[k], r_log[k]))
                          for k in v_idx])
        full_a = np.zeros((k_log, n, 4))
        full_a[:, :, 1:4] = a_log
        summary = self._summary(t_log, x_log, r_log, rel, trk, v_val, wall, duration)
        return AttitudeRunResult(t_log, x_log, full_a, r_log, rel, trk, edges, t_log[v_idx], v_val, summary, wall)

    def _kernel(self, m: int, log_every: int, x_log, a_log, aux_log, lq_log, peaks, warm: bool = False) -> int:
        """m periods through the compiled pass from the current state (``warm``: on copies, to
        compile or load the kernel before the clock starts)."""
        if warm:
            aux, lq, x, app = self.aux.copy(), self.link_qbar.copy(), self.x.copy(), self.applied.copy()
            lim = self.torque_limited.copy()
            peaks = peaks.copy()
        else:
            aux, lq, x, app, lim = self.aux, self.link_qbar, self.x, self.applied, self.torque_limited
        rows = spacecraft.sync_periods(
            m, self.step_index, log_every, self.law_id, aux, lq, x, self.ref.packed(), self.gain_rows, self.inertia,
            self.inertia_inv, self.max_torque, self.nb_ptr, self.nb_dst, self.nb_src, self.nb_rev, self.nb_wp,
            self.nb_wd, self.dt_ctrl, self.n_sub, app, x_log, a_log, aux_log, lq_log, peaks, lim)
        if not warm:
            self.step_index += m
            self.t = self.step_index * self.dt_ctrl
        return rows

    def _log(self, k: int, x_log, a_log, aux_log, lq_log) -> None:
        x_log[k] = self.x
        a_log[k] = self.applied
        aux_log[k] = self.aux
        lq_log[k] = self.link_qbar

    def _fleet(self, x: np.ndarray, aux: np.ndarray, link_qbar: np.ndarray, ref: np.ndarray) -> FleetState:
        return FleetState(x[:, 6:10], x[:, 10:13], aux, link_qbar, self.nb_dst, self.nb_src, self.nb_wp, self.nb_wd,
                          self.gain_rows, self.inertia, ref)

    def _summary(self, t: np.ndarray, x: np.ndarray, r: np.ndarray, rel: np.ndarray, trk: np.ndarray | None,
                 v: np.ndarray, wall: float, duration: float) -> dict:
        scn = self.scn
        rates = x[:, :, 10:13]

        def time_below(err: np.ndarray, tol: float) -> float | None:
            above = np.flatnonzero(err >= tol)
            if above.size == 0:
                return 0.0
            return None if above[-1] == err.size - 1 else float(t[above[-1] + 1])

        # body rates compared in a common frame: each body's rate mapped to NED, R(Q_i)^T omega_i
        def rates_ned(k: int) -> np.ndarray:
            return np.array([rot_t(x[k, i, 6:10], rates[k, i]) for i in range(scn.n)])

        def spread(k: int) -> float:
            w = rates_ned(k)
            return float(np.max(np.linalg.norm(w[:, None, :] - w[None, :, :], axis=2)))

        checkpoints = {}
        for tc in CHECKPOINTS_S:
            if tc <= t[-1] + 1e-9:
                k = int(np.argmin(np.abs(t - tc)))
                checkpoints[f"{tc}s"] = {
                    "relative_attitude_deg": float(rel[k]),
                    "tracking_attitude_deg": None if trk is None else float(trk[k]),
                    "max_rate_rad_s": float(np.linalg.norm(rates[k], axis=1).max()),
                    "rate_spread_rad_s": spread(k),
                }
        bounds = torque_bounds_nm(scn)
        known = [b for b in bounds if b is not None]
        rises = v - np.minimum.accumulate(v) if v.size else np.zeros(0)
        increase = float(np.max(np.diff(v))) if v.size > 1 else 0.0
        return {
            "scenario": scn.name,
            "law": scn.law.name,
            "equations": scn.law.equations,
            "vehicle_type": scn.vehicle_type,
            "vehicles": scn.n,
            "vehicle_ids": [vs.vid for vs in scn.vehicles],
            "links": [[scn.vehicles[i].vid, scn.vehicles[j].vid] for i, j in self.edges],
            "duration_s": float(duration),
            "control_rate_hz": scn.control_rate_hz,
            "physics_rate_hz": scn.physics_rate_hz,
            "initial_relative_attitude_deg": float(rel[0]),
            "final_relative_attitude_deg": float(rel[-1]),
            "max_relative_attitude_deg": float(rel.max()),
            "final_tracking_attitude_deg": None if trk is None else float(trk[-1]),
            "time_to_relative_1deg_s": time_below(rel, 1.0),
            "time_to_tracking_1deg_s": None if trk is None else time_below(trk, 1.0),
            "final_rates_frd_rad_s": rates[-1].tolist(),
            "final_rate_norms_rad_s": np.linalg.norm(rates[-1], axis=1).tolist(),
            "final_rate_spread_rad_s": spread(len(t) - 1),
            "final_reference_rate_rad_s": r[-1, 4:7].tolist() if trk is not None else None,
            "max_torque_nm": float(self.peak_torque),
            "max_applied_torque_nm": float(self.peak_applied),
            "torque_bound_nm": max(known) if known else None,
            "torque_within_bound": bool(self.peak_torque <= max(known) + 1e-9) if known else None,
            "torque_limited": [bool(b) for b in self.torque_limited],
            "lyapunov_initial": float(v[0]) if v.size else None,
            "lyapunov_final": float(v[-1]) if v.size else None,
            "lyapunov_largest_step_increase": increase,
            "lyapunov_largest_rise": float(rises.max()) if rises.size else 0.0,
            "checkpoints": checkpoints,
            "non_finite": bool(not np.all(np.isfinite(self.x))),
            "conditions": [vd.as_dict() for vd in scn.verdicts],
            "conditions_passed": all(vd.passed for vd in scn.verdicts),
            "wall_time_s": wall,
            "real_time_factor": float(duration / wall) if wall > 0 else None,
        }
