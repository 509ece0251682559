"""Batch runner for large formations: N vehicles, the same law code, one compiled pass per period.

Where :class:`sim.runners.runner.Runner` calls one compiled kernel per control period and keeps the delay
lines and the link emulation in Python (one object per link), this runner moves a whole chunk of
periods into one compiled call: every vehicle's exchange, every link's emulation (loss, jitter,
in-order delivery) and delay (constant, tau~|sin wt|, periodic) with linear interpolation between
received samples, the laws and the physics, and the statistics that a thousand vehicles can be
judged by (formation error over the links, velocity error, thrust) -- with no per-vehicle Python.

Semantics are the runner's: at period k (t = k dt) each vehicle publishes its exchanged variables
computed from its state at t; link j -> i admits the sample (loss; the first always arrives) and
stamps it t + jitter shift (in order); vehicle i reads x_j(t - tau_ij(t)) interpolated between
the samples it holds, the oldest before them, the newest after them (no extrapolation); then the
law and the physics advance one period under a zero-order hold. The random draws of loss and
jitter come from a counter-based generator (seed, link, period), so a run is repeatable and
independent of chunking (they are not the per-vehicle runner's numpy streams: with loss or jitter
the two runners agree in statistics, without them sample for sample).

The formations it flies at scale come from :mod:`.generate`; its plots from :mod:`.plots`.
"""

from __future__ import annotations

import contextlib
import math
import time
from dataclasses import dataclass

import numpy as np

from autopilot.control.delay_line import DELAY_KINDS, delay_at
from autopilot.control.jit import max_threads, njit, parallel_twin, prange, set_threads
from autopilot.control.packed import exchange_row_into
from autopilot.scenario import Scenario
from autopilot.scenario.checks import failed, thrust_bound_n

from . import engine
from .common import progress_bar
from .engine import vehicle_period_into

MAX_HARMONICS = 4


# ------------------------------------------------------------------------------------ compiled pass
@njit
def _uniform(seed: int, link: int, k: int, stream: int) -> float:
    """A counter-based uniform draw in [0, 1) (splitmix64 of seed, link, period, stream)."""
    z = np.uint64(seed) * np.uint64(0x9E3779B97F4A7C15)
    z ^= np.uint64(link) * np.uint64(0xBF58476D1CE4E5B9)
    z ^= np.uint64(k) * np.uint64(0x94D049BB133111EB)
    z ^= np.uint64(stream) * np.uint64(0xD6E8FEB86659FD93)
    z += np.uint64(0x9E3779B97F4A7C15)
    z = (z ^ (z >> np.uint64(30))) * np.uint64(0xBF58476D1CE4E5B9)
    z = (z ^ (z >> np.uint64(27))) * np.uint64(0x94D049BB133111EB)
    z = z ^ (z >> np.uint64(31))
    return float(z >> np.uint64(11)) * (1.0 / 9007199254740992.0)


@njit
def _sample(stamps: np.ndarray, hist: np.ndarray, last_val: np.ndarray, lnk: int, src: int, k: int, tq: float,
            cursor: np.ndarray, out: np.ndarray, d: int) -> int:
    """x_src(tq) for link ``lnk`` from the samples it holds (stamps[m % H, lnk], NaN if lost, of
    the periods m still in the ring), as DelayLine.sample: hold the first held sample before it,
    interpolate between the two around tq, hold the newest past it (returns 1: starved); with
    nothing held in the ring (a long loss burst), the last sample ever received (``last_val``).
    ``cursor[lnk]`` remembers the period of the last sample found at or before tq, so that the
    search is O(1) per period while tq = t - tau(t) moves forward."""
    h = stamps.shape[0]
    oldest = k - h + 2  # the ring's spare slot, (k + 1) % H, is the next period's, being written
    if oldest < 0:
        oldest = 0
    m = cursor[lnk]
    if m < oldest:
        m = oldest
    if m > k:
        m = k
    while m > oldest and (math.isnan(stamps[m % h, lnk]) or stamps[m % h, lnk] > tq):
        m -= 1
    s0 = stamps[m % h, lnk]
    if math.isnan(s0) or s0 > tq:  # nothing held at or before tq: the first held sample after it
        while m <= k and math.isnan(stamps[m % h, lnk]):
            m += 1
        if m > k:
            for c in range(d):
                out[c] = last_val[lnk, c]
            return 1
        cursor[lnk] = m
        for c in range(d):
            out[c] = hist[m % h, src, c]
        return 0
    nxt = -1
    j = m + 1
    while j <= k:
        s = stamps[j % h, lnk]
        if not math.isnan(s):
            if s <= tq:
                m = j
            else:
                nxt = j
                break
        j += 1
    cursor[lnk] = m
    s0 = stamps[m % h, lnk]
    if nxt < 0:  # at or past the newest held sample
        for c in range(d):
            out[c] = hist[m % h, src, c]
        return 1 if tq > s0 else 0
    w = (tq - s0) / (stamps[nxt % h, lnk] - s0)
    for c in range(d):
        out[c] = (1.0 - w) * hist[m % h, src, c] + w * hist[nxt % h, src, c]
    return 0


@njit(inline=True)
def _deliver(lnk: int, k: int, t: float, slot: int, seed: int, nb_src: np.ndarray, d_kind: np.ndarray,
             d_tau: np.ndarray, d_omega: np.ndarray, d_offset: np.ndarray, d_harm: np.ndarray, d_nharm: np.ndarray,
             jitter: np.ndarray, loss: np.ndarray, burst: np.ndarray, hist: np.ndarray, stamps: np.ndarray,
             cursor: np.ndarray, bad: np.ndarray, t_prev: np.ndarray, arrival_prev: np.ndarray,
             link_counts: np.ndarray, last_val: np.ndarray, nb_msg: np.ndarray, msg_dim: int) -> None:
    """Link ``lnk`` at period k: admit this period's sample (loss, jitter, in order), then read the
    sender at t - tau(t) into ``nb_msg[lnk]`` (it touches only row lnk of the link arrays)."""
    j = nb_src[lnk]
    lost = False
    if k > 0 and loss[lnk] > 0.0:  # the first sample always arrives (the bus's hello)
        u = _uniform(seed, lnk, k, 0)
        if burst[lnk] <= 0.0:
            lost = u < loss[lnk]
        else:  # the Gilbert-Elliott chain of autopilot.swarm.emulation
            dtp = t - t_prev[lnk] if t_prev[lnk] > -1e300 else 1e300
            good_s = burst[lnk] * (1.0 - loss[lnk]) / loss[lnk]
            decay = math.exp(-dtp * (1.0 / burst[lnk] + 1.0 / good_s))
            p_bad = loss[lnk] + (1.0 - loss[lnk]) * decay if bad[lnk] else loss[lnk] * (1.0 - decay)
            bad[lnk] = u < p_bad
            lost = bad[lnk]
    t_prev[lnk] = t
    if lost:
        stamps[slot, lnk] = np.nan
        link_counts[lnk, 1] += 1
    else:
        shift = 0.0
        if k > 0 and jitter[lnk] > 0.0:
            shift = _uniform(seed, lnk, k, 1) * jitter[lnk]
            if shift < arrival_prev[lnk] + 1e-9 - t:  # in order
                shift = arrival_prev[lnk] + 1e-9 - t
            arrival_prev[lnk] = t + shift
        stamps[slot, lnk] = t + shift
        link_counts[lnk, 0] += 1
        for c in range(msg_dim):
            last_val[lnk, c] = hist[slot, j, c]
    tq = t - delay_at(d_kind[lnk], d_tau[lnk], d_omega[lnk], d_offset[lnk], d_harm[lnk, :d_nharm[lnk]], t)
    link_counts[lnk, 2] += _sample(stamps, hist, last_val, lnk, j, k, tq, cursor, nb_msg[lnk], msg_dim)


@njit
def batch_periods(
    n_periods: int, k0: int, law_id: int, msg_dim: int, delayed: bool, seed: int,
    x: np.ndarray, aux: np.ndarray, refs: np.ndarray, gain_rows: np.ndarray, inertia: np.ndarray,
    inertia_inv: np.ndarray, k_omega_axis: np.ndarray,
    nb_ptr: np.ndarray, nb_src: np.ndarray, nb_dst: np.ndarray, nb_weight: np.ndarray, nb_offset: np.ndarray,
    d_kind: np.ndarray, d_tau: np.ndarray, d_omega: np.ndarray, d_offset: np.ndarray, d_harm: np.ndarray,
    d_nharm: np.ndarray, jitter: np.ndarray, loss: np.ndarray, burst: np.ndarray,
    hist: np.ndarray, stamps: np.ndarray, cursor: np.ndarray, bad: np.ndarray, t_prev: np.ndarray,
    arrival_prev: np.ndarray, link_counts: np.ndarray, last_val: np.ndarray, nb_msg: np.ndarray,
    force_ext: np.ndarray, dt_ctrl: float, n_sub: int, mix_airframe: int, mix_inverse: np.ndarray,
    mix_max_n: float, rotors_on: bool, rotor_thrust: np.ndarray,
    alloc: np.ndarray, rotor_max_n: float, rotor_lag: float, ground_on: bool,
    ground_down_m: float, log_every: int, sel: np.ndarray,
    log_t: np.ndarray, log_fe: np.ndarray, log_ve: np.ndarray, log_thrust: np.ndarray, log_x: np.ndarray,
    log_applied: np.ndarray, sat_seen: np.ndarray, traj_every: int, traj: np.ndarray, cmd: np.ndarray,
    applied: np.ndarray, margin: np.ndarray,
    flags: np.ndarray, peaks: np.ndarray,
) -> int:
    """Advance the whole formation ``n_periods`` control periods from period ``k0`` in place.

    x (N, 13), aux (N, 8, 3): the states; refs (n_periods, 5, 3) the reference at each period.
    Links (L, receiver-grouped CSR ``nb_ptr``): src, dst, weight, offset (L, 3), their delay
    (kind, tau, omega, offset, harmonics (L, MAX_HARMONICS, 3)), jitter, loss, burst; their
    state: stamps (H, L) (NaN: lost; one period's row is contiguous), cursor, the loss chain
    (bad, t_prev), arrival_prev, counts (L, 3) = passed, lost, starved. hist (H, N, msg_dim)
    holds what every vehicle published in the last H - 1 periods (and in the next, once published).
    Every ``log_every`` periods (before the step) it writes one row of log_t, log_fe (max over
    links of |p_i - p_j - delta_ij|), log_ve (max |v_i - v_d|), log_thrust (the largest commanded
    thrust since the last row), log_x (the selected vehicles' states) and log_applied (their
    applied thrust and torque, from the step before); every ``traj_every`` periods (0: never)
    every vehicle's state into traj. ``peaks`` = [max thrust,
    min extraction margin, rotor saturation seen, max thrust since the last row] over the run,
    ``sat_seen`` (N,) the vehicles whose rotors saturated. Returns the number of log rows
    written (their index is (k0 + k) // log_every)."""
    n = x.shape[0]
    n_links = nb_src.shape[0]
    h = hist.shape[0]
    rows = 0
    for kk in range(n_periods):
        k = k0 + kk
        t = k * dt_ctrl
        ref = refs[kk]
        if k % log_every == 0:
            row = k // log_every
            if row < log_t.shape[0]:
                fe = 0.0
                for lnk in range(n_links):
                    i = nb_dst[lnk]
                    j = nb_src[lnk]
                    e0 = x[i, 0] - x[j, 0] - nb_offset[lnk, 0]
                    e1 = x[i, 1] - x[j, 1] - nb_offset[lnk, 1]
                    e2 = x[i, 2] - x[j, 2] - nb_offset[lnk, 2]
                    e = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                    if e > fe:
                        fe = e
                ve = 0.0
                for i in range(n):
                    e0 = x[i, 3] - ref[1, 0]
                    e1 = x[i, 4] - ref[1, 1]
                    e2 = x[i, 5] - ref[1, 2]
                    e = math.sqrt(e0 * e0 + e1 * e1 + e2 * e2)
                    if e > ve:
                        ve = e
                log_t[row] = t
                log_fe[row] = fe
                log_ve[row] = ve
                log_thrust[row] = peaks[3]
                peaks[3] = 0.0
                for s in range(sel.shape[0]):
                    for c in range(13):
                        log_x[row, s, c] = x[sel[s], c]
                    for c in range(4):
                        log_applied[row, s, c] = applied[sel[s], c]
                rows += 1
        if traj_every > 0 and k % traj_every == 0 and k // traj_every < traj.shape[0]:
            traj[k // traj_every, :, :] = x
        # every vehicle publishes (from its state at t): here at the chunk's first period, after
        # its step below for the others (one pass over the vehicles instead of two)
        slot = k % h
        if kk == 0:
            for j in prange(n):
                exchange_row_into(j, law_id, aux, x, ref, gain_rows, inertia, k_omega_axis, hist[slot, j], msg_dim)
        # every vehicle, in place: its links deliver (the rows nb_ptr[i]:nb_ptr[i+1] are the links it
        # hears), then its law and physics (engine.control_period_into's row), then it publishes for
        # the next period into the ring's spare slot, which no link reads in this one: one parallel
        # loop a period
        consts = (dt_ctrl, n_sub, mix_airframe, mix_max_n, rotors_on, rotor_max_n, rotor_lag, ground_on, ground_down_m)
        nxt = kk + 1 < n_periods
        ref_next = refs[kk + 1] if nxt else ref
        slot_next = (k + 1) % h
        for i in prange(n):
            for lnk in range(nb_ptr[i], nb_ptr[i + 1]):
                if delayed:
                    _deliver(lnk, k, t, slot, seed, nb_src, d_kind, d_tau, d_omega, d_offset, d_harm, d_nharm, jitter,
                             loss, burst, hist, stamps, cursor, bad, t_prev, arrival_prev, link_counts, last_val,
                             nb_msg, msg_dim)
                else:
                    for c in range(msg_dim):
                        nb_msg[lnk, c] = hist[slot, nb_src[lnk], c]
            vehicle_period_into(i, law_id, aux, x, x, ref, gain_rows, inertia, inertia_inv, k_omega_axis, nb_ptr,
                                nb_weight, nb_offset, nb_msg, force_ext, mix_inverse, rotor_thrust, alloc, x, cmd,
                                applied, margin, flags, consts)
            if nxt:
                exchange_row_into(i, law_id, aux, x, ref_next, gain_rows, inertia, k_omega_axis, hist[slot_next, i],
                                  msg_dim)
        for i in range(n):
            if cmd[i, 0] > peaks[0]:
                peaks[0] = cmd[i, 0]
            if cmd[i, 0] > peaks[3]:
                peaks[3] = cmd[i, 0]
            if margin[i] < peaks[1]:
                peaks[1] = margin[i]
            if flags[i, 0] > 0:
                peaks[2] = 1.0
                sat_seen[i] = True
    return rows


# the same pass with its vehicles and links on several threads (PARALLEL_MIN vehicles and more)
batch_periods_parallel = parallel_twin(batch_periods)
PARALLEL_MIN = 16


# ------------------------------------------------------------------------------------ the runner
@dataclass
class BatchResult:
    """What a batch run keeps: statistics for all, states of the selected vehicles."""

    t: np.ndarray  # (K,) s
    formation_error_m: np.ndarray  # (K,) max over links |p_i - p_j - delta_ij|
    velocity_error_m_s: np.ndarray  # (K,) max over vehicles |v_i - v_d|
    thrust_max_n: np.ndarray  # (K,) largest commanded thrust in the interval before each row
    selected: np.ndarray  # (S,) vehicle indices logged in full
    x_selected: np.ndarray  # (K, S, 13)
    applied_selected: np.ndarray  # (K, S, 4) thrust and torque acting at each row (the step before)
    traj_t: np.ndarray  # (K2,) times of the full snapshots
    traj: np.ndarray  # (K2, N, 13) every vehicle (empty if not asked for)
    summary: dict


class BatchRunner:
    """Holds the state of a large formation; :meth:`run` advances it.

    ``log_vehicles``: indices logged at the log rate in full (default: the first four);
    ``trajectory_every_s``: also keep every vehicle's state this often (0: only the statistics);
    ``threads``: threads of the pass (None: every core from PARALLEL_MIN vehicles, one below;
    the results are the same, bit for bit, on any number).
    Wind and sensor noise are refused here (they are per-vehicle processes of the runner)."""

    def __init__(self, scn: Scenario, check: bool = True, log_vehicles: list[int] | None = None,
                 trajectory_every_s: float = 0.0, chunk_s: float = 0.1, threads: int | None = None) -> None:
        bad = failed(scn.verdicts)
        if check and bad:
            raise ValueError(f"scenario {scn.name!r} breaks its theorem's conditions: "
                             + "; ".join(f"{v.equation}: {v.detail}" for v in bad[:3]))
        rz = scn.realism
        if rz.wind is not None or rz.sensor_noise is not None:
            raise ValueError("the batch runner has no wind or sensor noise (use sitl scenario for those)")
        self.scn = scn
        n = scn.n
        self.n_sub = int(round(scn.physics_rate_hz / scn.control_rate_hz))
        self.dt = 1.0 / scn.control_rate_hz
        self.x, self.aux, self.gain_rows, self.inertia, self.inertia_inv, self.k_axis, slots = engine.fleet_arrays(scn)
        self.nb_dst, self.nb_src, self.nb_weight, self.nb_offset, self.nb_ptr, emus = engine.directed_links(scn, slots)
        n_links = len(emus)
        self.d_kind = np.array([DELAY_KINDS[e.delay.kind] for e in emus], dtype=np.int64)
        self.d_tau = np.array([e.delay.tau_s for e in emus], float)
        self.d_omega = np.array([e.delay.omega_rad_s for e in emus], float)
        self.d_offset = np.array([e.delay.offset_s for e in emus], float)
        self.d_harm = np.zeros((n_links, MAX_HARMONICS, 3))
        self.d_nharm = np.zeros(n_links, dtype=np.int64)
        for r, e in enumerate(emus):
            hs = e.delay.harmonics
            if len(hs) > MAX_HARMONICS:
                raise ValueError(f"the batch runner takes at most {MAX_HARMONICS} delay harmonics per link")
            self.d_nharm[r] = len(hs)
            for q, hh in enumerate(hs):
                self.d_harm[r, q] = hh
        self.jitter = np.array([e.jitter_s for e in emus], float)
        self.loss = np.array([e.loss for e in emus], float)
        self.burst = np.array([e.burst_s for e in emus], float)
        self.delayed = scn.has_delays
        self.msg_dim = scn.law.msg_dim
        horizon = scn.delay_bound_s + float(self.jitter.max(initial=0.0)) + 4 * self.dt + 0.1
        # + 1: the spare slot the next period is published into (_sample never reads it)
        h = int(math.ceil(horizon / self.dt)) + 3 if self.delayed else 2
        self.hist = np.zeros((h, n, self.msg_dim))
        self.stamps = np.full((h, n_links), np.nan)
        self.cursor = np.zeros(n_links, dtype=np.int64)
        self.bad = np.zeros(n_links, dtype=np.bool_)
        self.t_prev = np.full(n_links, -np.inf)
        self.arrival_prev = np.full(n_links, -np.inf)
        self.link_counts = np.zeros((n_links, 3), dtype=np.int64)
        self.nb_msg = np.zeros((n_links, self.msg_dim))
        self.last_val = np.zeros((n_links, self.msg_dim))
        self.mixer, self.alloc, self.rotor_lag, self.rotor_thrust, self.rotor_max = (
            engine.rotor_arrays(scn, self.dt, self.n_sub))
        self.force_ext = np.zeros((n, 3))
        self.cmd = np.zeros((n, 4))
        self.applied = np.zeros((n, 4))
        self.margin = np.zeros(n)
        self.flags = np.zeros((n, 2))
        self.peaks = np.array([0.0, np.inf, 0.0, 0.0])
        self.sat_seen = np.zeros(n, dtype=np.bool_)
        self.k = 0
        self.log_every = max(1, int(round(scn.control_rate_hz / scn.log_rate_hz)))
        self.selected = np.array(log_vehicles if log_vehicles is not None else list(range(min(4, n))), dtype=np.int64)
        if self.selected.size and (self.selected.min() < 0 or self.selected.max() >= n):
            raise ValueError(f"log_vehicles: indices 0..{n - 1}")
        self.traj_every = int(round(trajectory_every_s / self.dt)) if trajectory_every_s > 0 else 0
        self.chunk = max(1, int(round(chunk_s / self.dt)))
        if threads is not None and threads < 1:
            raise ValueError("threads: 1 or more")
        self.threads = min(threads, max_threads()) if threads else (max_threads() if n >= PARALLEL_MIN else 1)

    def _call(self, n_periods: int, refs, log_t, log_fe, log_ve, log_thr, log_x, log_a, traj) -> int:
        rz = self.scn.realism
        kernel = batch_periods
        if self.threads > 1:
            set_threads(self.threads)
            kernel = batch_periods_parallel
        return kernel(
            n_periods, self.k, self.scn.law.law_id, self.msg_dim, self.delayed, int(rz.seed),
            self.x, self.aux, refs, self.gain_rows, self.inertia, self.inertia_inv, self.k_axis,
            self.nb_ptr, self.nb_src, self.nb_dst, self.nb_weight, self.nb_offset,
            self.d_kind, self.d_tau, self.d_omega, self.d_offset, self.d_harm, self.d_nharm,
            self.jitter, self.loss, self.burst, self.hist, self.stamps, self.cursor, self.bad, self.t_prev,
            self.arrival_prev, self.link_counts, self.last_val, self.nb_msg, self.force_ext, self.dt, self.n_sub,
            self.mixer.airframe, self.mixer.inverse, self.mixer.rotor_max_n,
            rz.rotors is not None, self.rotor_thrust, self.alloc, self.rotor_max, self.rotor_lag,
            rz.ground_down_m is not None, 0.0 if rz.ground_down_m is None else rz.ground_down_m,
            self.log_every, self.selected, log_t, log_fe, log_ve, log_thr, log_x, log_a, self.sat_seen,
            self.traj_every, traj,
            self.cmd, self.applied, self.margin, self.flags, self.peaks,
        )

    # everything one pass writes (the throw-away passes below restore it)
    _STATE = ("x", "aux", "hist", "stamps", "cursor", "bad", "t_prev", "arrival_prev", "link_counts", "last_val",
              "nb_msg", "rotor_thrust", "peaks", "cmd", "applied", "margin", "flags", "sat_seen")

    @contextlib.contextmanager
    def _unchanged(self):
        """A pass inside leaves the runner's state (and its period count) as it was."""
        saved = {name: getattr(self, name).copy() for name in self._STATE}
        k = self.k
        try:
            yield
        finally:
            for name, val in saved.items():
                getattr(self, name)[...] = val
            self.k = k

    def warm_up(self) -> None:
        """Compile (or load from the disk cache) the pass: one period of the whole fleet, undone."""
        with self._unchanged():
            refs = self.scn.reference.arrays(np.zeros(1))
            z1 = np.zeros(1)
            self._call(1, refs, z1, z1.copy(), z1.copy(), z1.copy(), np.zeros((1, self.selected.size, 13)),
                       np.zeros((1, self.selected.size, 4)), np.zeros((1, self.scn.n, 13)))

    def run(self, duration_s: float | None = None, progress: bool = False) -> BatchResult:
        scn = self.scn
        duration = scn.duration_s if duration_s is None else duration_s
        n_steps = int(round(duration / self.dt))
        n_log = (self.k + n_steps) // self.log_every + 1
        log_t = np.full(n_log, np.nan)
        log_fe = np.full(n_log, np.nan)
        log_ve = np.full(n_log, np.nan)
        log_thr = np.full(n_log, np.nan)
        log_x = np.full((n_log, self.selected.size, 13), np.nan)
        log_a = np.full((n_log, self.selected.size, 4), np.nan)
        n_traj = (self.k + n_steps) // self.traj_every + 1 if self.traj_every else 0
        traj = np.full((max(n_traj, 1), scn.n if n_traj else 0, 13), np.nan)
        self.warm_up()
        bar, task = progress_bar(scn.name, n_steps) if progress else (None, None)
        wall0 = time.perf_counter()
        done = 0
        try:
            while done <= n_steps:
                # one more period than steps: the row at the end is logged before a step not taken
                m = min(self.chunk, n_steps + 1 - done)
                refs = scn.reference.arrays((self.k + np.arange(m)) * self.dt)
                last = done + m > n_steps
                steps = m - 1 if last else m
                if steps > 0:
                    self._call(steps, refs[:steps], log_t, log_fe, log_ve, log_thr, log_x, log_a, traj)
                    self.k += steps
                    done += steps
                if last:
                    self._log_final(log_t, log_fe, log_ve, log_thr, log_x, log_a, traj)
                    done += 1
                if not np.all(np.isfinite(self.x)):
                    raise FloatingPointError(f"state became non-finite by t = {self.k * self.dt:.3f} s")
                if bar is not None:
                    bar.update(task, completed=min(done, n_steps), simt=f"t={self.k * self.dt:.1f} s")
        finally:
            if bar is not None:
                bar.stop()
        wall = time.perf_counter() - wall0
        keep = ~np.isnan(log_t)
        res_t = log_t[keep]
        traj_t = np.arange(n_traj) * self.traj_every * self.dt if n_traj else np.zeros(0)
        summary = self._summary(res_t, log_fe[keep], log_ve[keep], wall, duration)
        return BatchResult(res_t, log_fe[keep], log_ve[keep], log_thr[keep], self.selected, log_x[keep], log_a[keep],
                           traj_t, traj[:n_traj] if n_traj else np.zeros((0, scn.n, 13)), summary)

    def _log_final(self, log_t, log_fe, log_ve, log_thr, log_x, log_a, traj) -> None:
        """The rows due at the end (period k, before its step): statistics only, no step taken."""
        k = self.k
        if k % self.log_every == 0 or (self.traj_every and k % self.traj_every == 0):
            with self._unchanged():  # the pass logs before its step; the step is undone
                self._call(1, self.scn.reference.arrays(np.array([k * self.dt])), log_t, log_fe, log_ve, log_thr,
                           log_x, log_a, traj)

    def _summary(self, t: np.ndarray, fe: np.ndarray, ve: np.ndarray, wall: float, duration: float) -> dict:
        scn = self.scn
        bound = thrust_bound_n(scn)
        steps = int(round(duration / self.dt))
        counts = self.link_counts.sum(axis=0)
        sent = int(counts[0] + counts[1])
        return {
            "scenario": scn.name,
            "law": scn.law.name,
            "vehicles": scn.n,
            "links": int(len(scn.links)),
            "duration_s": float(duration),
            "control_rate_hz": scn.control_rate_hz,
            "physics_rate_hz": scn.physics_rate_hz,
            "initial_formation_error_m": float(fe[0]) if fe.size else None,
            "final_formation_error_m": float(fe[-1]) if fe.size else None,
            "final_velocity_error_m_s": float(ve[-1]) if ve.size else None,
            "max_thrust_n": float(self.peaks[0]),
            "thrust_bound_n": float(bound),
            "thrust_within_bound": bool(self.peaks[0] <= bound + 1e-9) if np.isfinite(bound) else None,
            "min_extraction_margin_m_s2": float(self.peaks[1]),
            "rotor_saturation": bool(self.peaks[2] > 0),
            "link_samples_lost": int(counts[1]),
            "link_loss_fraction": float(counts[1] / sent) if sent else 0.0,
            "link_queries_starved": int(counts[2]),
            "wall_time_s": wall,
            "real_time_factor": float(duration / wall) if wall > 0 else None,
            "cost_per_vehicle_step_us": float(wall / max(1, steps * scn.n) * 1e6),
            "threads": self.threads,
            "conditions_passed": not failed(scn.verdicts),
        }
