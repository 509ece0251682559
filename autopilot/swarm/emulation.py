"""Emulated communication links: delay, jitter and loss of one direction of a formation link.

Pure (no I/O, no clock): the bus receiver (``autopilot.swarm.bus``) and the single-process runner
(``sim.runners.runner``) apply the same emulation, so a scenario means the same thing in both.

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

import numpy as np

from autopilot.scenario.latency import LinkEmulation

_EPS_S = 1e-9  # keeps the shifted stamps strictly increasing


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
