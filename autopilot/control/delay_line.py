"""Delayed signal per link: x_j(t - tau_ij(t)) from the samples vehicle i has received from j.

The document's delays (Chapter 6) act on a continuous signal; what a vehicle has is a sequence of
time-stamped samples. :class:`DelayLine` keeps the received samples of one link in stamp order and
returns the value at ``t - tau(t)`` by linear interpolation between the two samples around it.
Before the first sample it holds the first sample (the document's constant initial function);
past the newest sample it holds the newest (or, if ``extrapolate_s`` > 0, predicts linearly from
the last two samples for that long) and counts the query as *starved* (the data needed has not
arrived yet; a transport slower than the target delay shows up here).

:class:`DelaySpec` describes tau_ij(t): constant, the document's ``tau~ |sin(w t)|`` (Theorem 6.2,
w = 0.5), or a general periodic ``offset + sum_k a_k sin(w_k t + phi_k)`` clipped at zero. It is
pure: time comes in as an argument.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from .jit import njit


@dataclass(frozen=True)
class DelaySpec:
    """tau(t) in seconds. kind: "constant" | "abs_sine" | "periodic"."""

    kind: str = "constant"
    tau_s: float = 0.0  # constant value, or the amplitude tau~ of abs_sine
    omega_rad_s: float = 0.5  # abs_sine frequency
    offset_s: float = 0.0  # periodic: offset + sum a_k sin(w_k t + phi_k)
    harmonics: tuple[tuple[float, float, float], ...] = field(default=())  # (a_k, w_k, phi_k)

    def __post_init__(self) -> None:
        if self.kind not in ("constant", "abs_sine", "periodic"):
            raise ValueError(f"delay kind must be constant, abs_sine or periodic, got {self.kind!r}")
        vals = [self.tau_s, self.omega_rad_s, self.offset_s] + [v for h in self.harmonics for v in h]
        if not all(math.isfinite(v) for v in vals):
            raise ValueError("delay parameters must be finite")
        if self.kind != "periodic" and self.tau_s < 0:
            raise ValueError(f"delay tau_s must be >= 0, got {self.tau_s}")

    def __call__(self, t: float) -> float:
        if self.kind == "constant":
            return self.tau_s
        if self.kind == "abs_sine":
            return self.tau_s * abs(math.sin(self.omega_rad_s * t))
        v = self.offset_s + sum(a * math.sin(w * t + p) for a, w, p in self.harmonics)
        return max(0.0, v)

    def bound_s(self) -> float:
        """sup_t tau(t): the tau (tau-bar) of (6.14)/(6.29)."""
        if self.kind in ("constant", "abs_sine"):
            return self.tau_s
        return max(0.0, self.offset_s + sum(abs(a) for a, _, _ in self.harmonics))

    def floor_s(self) -> float:
        """inf_t tau(t): the least delay a sample sees (0 for abs_sine)."""
        if self.kind == "constant":
            return self.tau_s
        if self.kind == "abs_sine":
            return 0.0
        return max(0.0, self.offset_s - sum(abs(a) for a, _, _ in self.harmonics))

    def rate_bound(self) -> float:
        """sup_t |d tau/dt| (Theorem 6.2 needs it finite; it always is here)."""
        if self.kind == "constant":
            return 0.0
        if self.kind == "abs_sine":
            return self.tau_s * self.omega_rad_s
        return sum(abs(a * w) for a, w, _ in self.harmonics)

    @property
    def is_constant(self) -> bool:
        return self.kind == "constant"

    def packed(self) -> tuple[int, float, float, float, np.ndarray]:
        """(kind code, tau_s, omega_rad_s, offset_s, harmonics (H, 3)): tau(t) for the compiled
        queries (:func:`delay_at`), computed once."""
        p = self.__dict__.get("_packed")
        if p is None:
            h = np.array(self.harmonics, dtype=float).reshape(-1, 3)
            p = (DELAY_KINDS[self.kind], float(self.tau_s), float(self.omega_rad_s), float(self.offset_s), h)
            object.__setattr__(self, "_packed", p)
        return p


DELAY_KINDS = {"constant": 0, "abs_sine": 1, "periodic": 2}  # DelaySpec.kind -> the kernels' code


@njit(inline=True)
def delay_at(kind: int, tau_s: float, omega_rad_s: float, offset_s: float, harmonics: np.ndarray, t: float) -> float:
    """DelaySpec.__call__ on its packed form (the same arithmetic, in the same order): kind a
    DELAY_KINDS code, harmonics (H, 3) rows (a_k, w_k, phi_k)."""
    if kind == 0:
        return tau_s
    if kind == 1:
        return tau_s * abs(math.sin(omega_rad_s * t))
    s = 0.0
    for h in range(harmonics.shape[0]):
        s += harmonics[h, 0] * math.sin(harmonics[h, 1] * t + harmonics[h, 2])
    v = offset_s + s
    return v if v > 0.0 else 0.0


# a line's counters and bounds, in one int64 array the kernels update: the live samples are rows
# [LO, HI) of its arrays
LO, HI, PUSHED, DROPPED, STARVED = range(5)


@njit(inline=True)
def _bisect_left(t: np.ndarray, lo: int, hi: int, x: float) -> int:
    while lo < hi:
        mid = (lo + hi) // 2
        if t[mid] < x:
            lo = mid + 1
        else:
            hi = mid
    return lo


@njit(inline=True)
def _bisect_right(t: np.ndarray, lo: int, hi: int, x: float) -> int:
    while lo < hi:
        mid = (lo + hi) // 2
        if x < t[mid]:
            hi = mid
        else:
            lo = mid + 1
    return lo


@njit(inline=True)
def _push1(t: np.ndarray, x: np.ndarray, st: np.ndarray, horizon_s: float, ts: float, row: np.ndarray) -> bool:
    """One sample stamped ts (row (d,)) into the line (t (cap,), x (cap, d), st: LO, HI, counters),
    as :meth:`DelayLine.push`; the caller leaves room for it (:meth:`DelayLine._room`)."""
    lo, hi = st[LO], st[HI]
    if not math.isfinite(ts):
        st[DROPPED] += 1
        return False
    d = x.shape[1]
    if hi == t.shape[0]:  # no room at the end: the live rows move to the front
        n = hi - lo
        for r in range(n):
            t[r] = t[lo + r]
            for c in range(d):
                x[r, c] = x[lo + r, c]
        lo, hi = 0, n
        st[LO], st[HI] = lo, hi
    if hi > lo and ts <= t[hi - 1]:
        if ts < t[hi - 1] - horizon_s:
            st[DROPPED] += 1
            return False
        k = _bisect_left(t, lo, hi, ts)
        if k < hi and t[k] == ts:
            st[DROPPED] += 1
            return False
        for r in range(hi, k, -1):  # out of order: placed by stamp
            t[r] = t[r - 1]
            for c in range(d):
                x[r, c] = x[r - 1, c]
    else:
        k = hi
    t[k] = ts
    for c in range(d):
        x[k, c] = row[c]
    hi += 1
    st[HI] = hi
    st[PUSHED] += 1
    # history older than the horizon goes, keeping one sample before it for interpolation
    j = _bisect_left(t, lo, hi, t[hi - 1] - horizon_s) - 1
    if j > lo:
        st[LO] = j
    return True


@njit
def line_push(t: np.ndarray, x: np.ndarray, st: np.ndarray, horizon_s: float, samples: np.ndarray,
              shift_s: float) -> int:
    """Samples (k, 1 + d): each a stamp (s, moved by shift_s) and d values, pushed in order;
    returns how many were kept."""
    kept = 0
    for s in range(samples.shape[0]):
        if _push1(t, x, st, horizon_s, samples[s, 0] + shift_s, samples[s, 1:]):
            kept += 1
    return kept


@njit
def line_push_one(t: np.ndarray, x: np.ndarray, st: np.ndarray, horizon_s: float, ts: float, row: np.ndarray) -> bool:
    """One sample (ts s, row (d,)) pushed."""
    return _push1(t, x, st, horizon_s, ts, row)


@njit(inline=True)
def _upto(t: np.ndarray, st: np.ndarray, newest_s: float) -> int:
    """The end of the rows that count: those stamped up to newest_s (lockstep), or all."""
    hi = st[HI]
    if newest_s < t[hi - 1]:
        return _bisect_right(t, st[LO], hi, newest_s)
    return hi


@njit(inline=True)
def _sample1(t: np.ndarray, x: np.ndarray, st: np.ndarray, kk: int, tq: float, extrapolate_s: float,
             out: np.ndarray) -> None:
    """out (d,) = x(tq) from rows [LO, kk), as :meth:`DelayLine.sample` (the line is not empty)."""
    lo = st[LO]
    d = x.shape[1]
    if kk == lo or tq <= t[lo]:
        for c in range(d):
            out[c] = x[lo, c]
        return
    last = kk - 1
    if tq >= t[last]:
        ahead = tq - t[last]
        if ahead > 0.0:
            st[STARVED] += 1
            if extrapolate_s > 0.0 and kk - lo >= 2 and ahead <= extrapolate_s:
                dt = t[last] - t[last - 1]
                for c in range(d):
                    out[c] = x[last, c] + ahead * ((x[last, c] - x[last - 1, c]) / dt)
                return
        for c in range(d):
            out[c] = x[last, c]
        return
    j = _bisect_right(t, lo, kk, tq)
    w = (tq - t[j - 1]) / (t[j] - t[j - 1])
    for c in range(d):
        out[c] = (1.0 - w) * x[j - 1, c] + w * x[j, c]


@njit
def line_sample_one(t: np.ndarray, x: np.ndarray, st: np.ndarray, tq: float, newest_s: float,
                    extrapolate_s: float) -> np.ndarray:
    """x(tq) (d,) (the line is not empty)."""
    out = np.empty(x.shape[1])
    _sample1(t, x, st, _upto(t, st, newest_s), tq, extrapolate_s, out)
    return out


@njit
def line_delayed(t: np.ndarray, x: np.ndarray, st: np.ndarray, ts: np.ndarray, kind: int, tau_s: float,
                 omega_rad_s: float, offset_s: float, harmonics: np.ndarray, newest_s: float,
                 extrapolate_s: float, out: np.ndarray) -> None:
    """out[q] = x(ts[q] - tau(ts[q])) (the line is not empty)."""
    kk = _upto(t, st, newest_s)
    for q in range(ts.shape[0]):
        tq = ts[q] - delay_at(kind, tau_s, omega_rad_s, offset_s, harmonics, ts[q])
        _sample1(t, x, st, kk, tq, extrapolate_s, out[q])


class DelayLine:
    """Samples of one link (sender j -> receiver i), kept in time order and bounded in memory.

    ``horizon_s`` is how much history is kept behind the newest sample; it must exceed the largest
    delay that will be asked for (plus one sample period). The samples live in preallocated arrays
    that the compiled kernels above fill and read (a packet's samples pushed in one call, a batch of
    periods' queries answered in one call: the bus's per-sample Python was most of a formation
    vehicle's time)."""

    def __init__(self, dim: int, horizon_s: float, extrapolate_s: float = 0.0) -> None:
        if dim < 0 or not (horizon_s > 0):
            raise ValueError("DelayLine needs dim >= 0 and horizon_s > 0")
        self.dim = dim
        self.horizon_s = float(horizon_s)
        # past the newest sample, predict linearly from the last two for at most this long (s):
        # a zero-delay link over a real transport is always a little behind
        self.extrapolate_s = float(extrapolate_s)
        self._t = np.empty(64)
        self._x = np.empty((64, dim))
        self._st = np.zeros(5, dtype=np.int64)

    def __len__(self) -> int:
        return int(self._st[HI] - self._st[LO])

    @property
    def pushed(self) -> int:
        return int(self._st[PUSHED])

    @property
    def dropped_stale(self) -> int:
        """Samples older than the kept history, or with a duplicate stamp."""
        return int(self._st[DROPPED])

    @property
    def starved(self) -> int:
        """Queries past the newest sample."""
        return int(self._st[STARVED])

    @property
    def stamps(self) -> np.ndarray:
        """The kept samples' stamps (n,) s, in order (a copy)."""
        return self._t[self._st[LO]:self._st[HI]].copy()

    @property
    def newest_time(self) -> float:
        st = self._st
        return float(self._t[st[HI] - 1]) if st[HI] > st[LO] else -math.inf

    def _room(self, k: int) -> None:
        """Arrays long enough for k more samples (doubled, the live rows moved to the front)."""
        st = self._st
        n = int(st[HI] - st[LO])
        if n + k < len(self._t):
            return
        cap = max(2 * len(self._t), n + k + 1)
        t, x = np.empty(cap), np.empty((cap, self.dim))
        t[:n], x[:n] = self._t[st[LO]:st[HI]], self._x[st[LO]:st[HI]]
        self._t, self._x = t, x
        st[LO], st[HI] = 0, n

    def push(self, t: float, x: np.ndarray) -> bool:
        """Insert a sample stamped t (s). Out-of-order samples are placed by stamp; a duplicate
        stamp or one older than the kept history is dropped and counted. Returns True if kept."""
        self._room(1)
        return bool(line_push_one(self._t, self._x, self._st, self.horizon_s, float(t), np.asarray(x, dtype=float)))

    def push_many(self, samples: np.ndarray, shift_s: float = 0.0) -> int:
        """Insert k samples (k, 1 + dim), each a stamp (s, moved by shift_s) and its values, as k
        pushes (a bus packet's body as it arrives); returns how many were kept."""
        self._room(len(samples))
        return int(line_push(self._t, self._x, self._st, self.horizon_s, samples, float(shift_s)))

    def sample(self, t_query: float, newest_s: float = math.inf) -> np.ndarray | None:
        """x(t_query) by linear interpolation; None if nothing has been received yet.

        Samples stamped after ``newest_s`` are ignored (lockstep: only what every vehicle is sure
        to have received counts, so that runs repeat exactly)."""
        if self._st[HI] == self._st[LO]:
            return None
        return line_sample_one(self._t, self._x, self._st, float(t_query), float(newest_s), self.extrapolate_s)

    def delayed(self, t: float, spec: DelaySpec, newest_s: float = math.inf) -> np.ndarray | None:
        """x(t - tau(t)) for the link's delay spec."""
        return self.sample(t - spec(t), newest_s)

    def delayed_many(self, ts: np.ndarray, spec: DelaySpec, newest_s: float = math.inf,
                     out: np.ndarray | None = None) -> np.ndarray | None:
        """x(ts[q] - tau(ts[q])) for each of ts (n,): (n, dim) (into ``out``); None if nothing
        has been received yet."""
        if self._st[HI] == self._st[LO]:
            return None
        if out is None:
            out = np.empty((len(ts), self.dim))
        kind, tau, omega, offset, harmonics = spec.packed()
        line_delayed(self._t, self._x, self._st, ts, kind, tau, omega, offset, harmonics, float(newest_s),
                     self.extrapolate_s, out)
        return out


def warm_kernels() -> None:
    """Load (or compile) the delay line's kernels, with the argument types the bus, the formation
    member and the runner call them with, before a clock runs."""
    line = DelayLine(2, 1.0, extrapolate_s=0.05)
    line.push(0.0, np.zeros(2))
    line.push_many(np.array([[0.01, 1.0, 1.0], [0.02, 2.0, 2.0]]), 0.0)
    line.sample(0.015)
    line.delayed_many(np.array([0.02, 0.03]), DelaySpec("abs_sine", 0.01))
