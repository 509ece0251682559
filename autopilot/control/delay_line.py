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

import bisect
import math
from dataclasses import dataclass, field

import numpy as np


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


class DelayLine:
    """Samples of one link (sender j -> receiver i), kept in time order and bounded in memory.

    ``horizon_s`` is how much history is kept behind the newest sample; it must exceed the largest
    delay that will be asked for (plus one sample period).
    """

    def __init__(self, dim: int, horizon_s: float, extrapolate_s: float = 0.0) -> None:
        if dim < 0 or not (horizon_s > 0):
            raise ValueError("DelayLine needs dim >= 0 and horizon_s > 0")
        self.dim = dim
        self.horizon_s = float(horizon_s)
        # past the newest sample, predict linearly from the last two for at most this long (s):
        # a zero-delay link over a real transport is always a little behind
        self.extrapolate_s = float(extrapolate_s)
        self._t: list[float] = []
        self._x: list[np.ndarray] = []
        self.pushed = 0
        self.dropped_stale = 0  # older than the kept history, or duplicate stamp
        self.starved = 0  # queries past the newest sample

    def __len__(self) -> int:
        return len(self._t)

    @property
    def newest_time(self) -> float:
        return self._t[-1] if self._t else -math.inf

    def push(self, t: float, x: np.ndarray) -> bool:
        """Insert a sample stamped t (s). Out-of-order samples are placed by stamp; a duplicate
        stamp or one older than the kept history is dropped and counted. Returns True if kept."""
        if not math.isfinite(t):
            self.dropped_stale += 1
            return False
        if self._t and t <= self._t[-1]:
            if t < self._t[-1] - self.horizon_s:
                self.dropped_stale += 1
                return False
            k = bisect.bisect_left(self._t, t)
            if k < len(self._t) and self._t[k] == t:
                self.dropped_stale += 1
                return False
            self._t.insert(k, t)
            self._x.insert(k, np.array(x, dtype=float))
        else:
            self._t.append(t)
            self._x.append(np.array(x, dtype=float))
        self.pushed += 1
        # trim history older than the horizon, keeping one sample before it for interpolation
        cut = self._t[-1] - self.horizon_s
        k = bisect.bisect_left(self._t, cut) - 1
        if k > 0:
            del self._t[:k]
            del self._x[:k]
        return True

    def sample(self, t_query: float, newest_s: float = math.inf) -> np.ndarray | None:
        """x(t_query) by linear interpolation; None if nothing has been received yet.

        Samples stamped after ``newest_s`` are ignored (lockstep: only what every vehicle is sure
        to have received counts, so that runs repeat exactly)."""
        if not self._t:
            return None
        ts = self._t
        if newest_s < ts[-1]:
            k = bisect.bisect_right(ts, newest_s)
            if k == 0:
                return self._x[0].copy()
            if k < len(ts):
                return self._sample_upto(t_query, k)
        if t_query <= ts[0]:
            return self._x[0].copy()
        if t_query >= ts[-1]:
            if t_query > ts[-1]:
                self.starved += 1
                ahead = t_query - ts[-1]
                if self.extrapolate_s > 0 and len(ts) >= 2 and ahead <= self.extrapolate_s:
                    slope = (self._x[-1] - self._x[-2]) / (ts[-1] - ts[-2])
                    return self._x[-1] + ahead * slope
            return self._x[-1].copy()
        k = bisect.bisect_right(ts, t_query)
        t0, t1 = ts[k - 1], ts[k]
        w = (t_query - t0) / (t1 - t0)
        return (1.0 - w) * self._x[k - 1] + w * self._x[k]

    def _sample_upto(self, t_query: float, k: int) -> np.ndarray:
        """Interpolate (or extrapolate) using only the first k samples."""
        ts = self._t
        if t_query <= ts[0]:
            return self._x[0].copy()
        if t_query >= ts[k - 1]:
            ahead = t_query - ts[k - 1]
            if ahead > 0:
                self.starved += 1
                if self.extrapolate_s > 0 and k >= 2 and ahead <= self.extrapolate_s:
                    slope = (self._x[k - 1] - self._x[k - 2]) / (ts[k - 1] - ts[k - 2])
                    return self._x[k - 1] + ahead * slope
            return self._x[k - 1].copy()
        j = bisect.bisect_right(ts, t_query, 0, k)
        w = (t_query - ts[j - 1]) / (ts[j] - ts[j - 1])
        return (1.0 - w) * self._x[j - 1] + w * self._x[j]

    def delayed(self, t: float, spec: DelaySpec, newest_s: float = math.inf) -> np.ndarray | None:
        """x(t - tau(t)) for the link's delay spec."""
        return self.sample(t - spec(t), newest_s)
