"""Emulated communication links: delay, jitter and loss of one direction of a formation link.

Pure (no I/O, no clock): the bus receiver (``autopilot.bus``) and the single-process runner
(``sim.runner``) apply the same emulation, so a scenario means the same thing in both.

A link direction j -> i is described by :class:`LinkEmulation`:

- ``delay``: the document's delay tau_ij(t) (constant, tau~|sin(omega t)|, periodic), applied by
  the receiver's :class:`~autopilot.control.delay_line.DelayLine` in simulation time;
- ``jitter_s``: an extra delay drawn uniformly in [0, jitter_s] per packet, delivered in order
  (as zenoh's TCP transport does), so the total delay stays within ``delay + jitter_s``;
- ``loss``: the long-run fraction of packets lost; ``burst_s`` the mean length (s of simulation
  time) of a loss burst: 0 gives independent losses, > 0 a two-state Gilbert-Elliott chain in
  continuous time, so the statistics do not depend on how often packets are sent.

The law interpolates across lost packets (a lost packet is a longer gap between samples).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from autopilot.control.delay_line import DelaySpec

_EPS_S = 1e-9  # keeps the shifted stamps strictly increasing


@dataclass(frozen=True)
class LinkEmulation:
    """One direction of a link: what the receiver does to the sender's packets."""

    delay: DelaySpec = field(default_factory=DelaySpec)
    jitter_s: float = 0.0
    loss: float = 0.0
    burst_s: float = 0.0

    def __post_init__(self) -> None:
        if not (math.isfinite(self.jitter_s) and self.jitter_s >= 0):
            raise ValueError(f"jitter_s must be >= 0, got {self.jitter_s}")
        if not (0.0 <= self.loss < 1.0):
            raise ValueError(f"loss must be in [0, 1), got {self.loss}")
        if not (math.isfinite(self.burst_s) and self.burst_s >= 0):
            raise ValueError(f"burst_s must be >= 0, got {self.burst_s}")

    def bound_s(self) -> float:
        """Largest total delay (s) a sample can see: the delay bound plus the jitter."""
        return self.delay.bound_s() + self.jitter_s

    @property
    def is_ideal(self) -> bool:
        """No delay, no jitter, no loss."""
        return self.delay.is_constant and self.delay.tau_s == 0 and self.jitter_s == 0 and self.loss == 0

    def describe(self) -> str:
        d = self.delay
        s = f"{d.tau_s:g} s" if d.is_constant else (
            f"{d.tau_s:g}|sin({d.omega_rad_s:g} t)| s" if d.kind == "abs_sine" else f"periodic <= {d.bound_s():g} s")
        if self.jitter_s:
            s += f" + jitter {self.jitter_s * 1000:g} ms"
        if self.loss:
            s += f", loss {self.loss:.0%}" + (f" in {self.burst_s * 1000:g} ms bursts" if self.burst_s else "")
        return s


class LinkEmulator:
    """The state of one emulated link direction (loss chain, last jitter), seeded for repeatability."""

    def __init__(self, emu: LinkEmulation, rng: np.random.Generator) -> None:
        self.emu = emu
        self.rng = rng
        self._bad = False
        self._t_prev = -math.inf
        self._arrival_prev = -math.inf  # last shifted stamp handed out
        self.lost = 0
        self.passed = 0

    def _lost(self, t_s: float) -> bool:
        e = self.emu
        if e.loss <= 0:
            return False
        if e.burst_s <= 0:
            return bool(self.rng.random() < e.loss)
        # continuous-time two-state chain with stationary P(bad) = loss and mean bad time burst_s
        dt = max(0.0, t_s - self._t_prev) if math.isfinite(self._t_prev) else math.inf
        good_s = e.burst_s * (1.0 - e.loss) / e.loss
        decay = math.exp(-dt * (1.0 / e.burst_s + 1.0 / good_s))
        p_bad = e.loss + (1.0 - e.loss) * decay if self._bad else e.loss * (1.0 - decay)
        self._bad = bool(self.rng.random() < p_bad)
        return self._bad

    def admit(self, t_first_s: float, t_last_s: float) -> float | None:
        """A packet of samples stamped t_first_s..t_last_s (simulation s): None if it is lost,
        else the shift (s, >= 0) to add to its stamps so that it arrives late by the jitter."""
        lost = self._lost(t_last_s)
        self._t_prev = t_last_s
        if lost:
            self.lost += 1
            return None
        self.passed += 1
        if self.emu.jitter_s <= 0:
            return 0.0
        shift = self.rng.random() * self.emu.jitter_s
        # in order: a packet cannot overtake the one before it
        shift = max(shift, self._arrival_prev + _EPS_S - t_first_s)
        self._arrival_prev = t_last_s + shift
        return shift


def link_rng(seed: int, receiver: int, sender: int) -> np.random.Generator:
    """The generator of link sender -> receiver: independent of the order packets arrive in."""
    return np.random.default_rng([int(seed), int(receiver), int(sender), 0x5EED])
