"""The parsed formation/scenario: plain data that every program passes on instead of the file.

A :class:`Scenario` is what :func:`autopilot.spec.parse_scenario` returns: the law, the reference,
each vehicle's slot, gains, body and initial state, the links with their latency, the plant's
realism layers, and the verdict of every condition the theorem needs. Vehicles are indexed by
position (``index``) in ``vehicles``; ``vid`` is the MAVLink system id.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np

from autopilot.control import conditions as cond
from autopilot.control.delay_line import DelaySpec
from autopilot.control.laws import LawSpec
from autopilot.control.reference import HarmonicReference
from autopilot.control.types import Gains

from .latency import LinkEmulation
from .plant import QuadXParams, RigidBodyParams, SensorNoiseParams, WindParams


@dataclass
class VehicleSetup:
    """One vehicle of a scenario: identity, slot, gains, body, initial state."""

    vid: int
    slot_ned_m: np.ndarray
    gains: Gains
    body: RigidBodyParams
    max_thrust_n: float | None
    x0: np.ndarray  # (13,) initial physics state
    aux0: np.ndarray  # (8, 3)
    aux_pos_rows: tuple[int, ...] = ()  # rows of aux0 given as "pos" (start at the vehicle's position)


@dataclass
class Link:
    """An undirected link (i, j) by vehicle index, with weight k_ij and an emulation per direction.

    ``emu_ij`` is what i sees of j's data (tau_ij: i receives x_j(t - tau_ij))."""

    i: int
    j: int
    weight: float
    emu_ij: LinkEmulation
    emu_ji: LinkEmulation

    @property
    def delay_ij(self) -> DelaySpec:
        return self.emu_ij.delay

    @property
    def delay_ji(self) -> DelaySpec:
        return self.emu_ji.delay


@dataclass
class Realism:
    """The plant's optional layers (all off in the document's scenarios): rotors, ground plane
    (down coordinate, m), wind, sensor noise, and the seed of every random draw."""

    rotors: QuadXParams | None = None
    ground_down_m: float | None = None
    wind: WindParams | None = None
    sensor_noise: SensorNoiseParams | None = None
    seed: int = 0


@dataclass
class Scenario:
    """A validated scenario; ``verdicts`` holds every condition checked (passed or not)."""

    name: str
    description: str
    law: LawSpec
    duration_s: float
    control_rate_hz: float
    physics_rate_hz: float
    matched_damping: bool
    log_rate_hz: float
    reference: HarmonicReference
    vehicles: list[VehicleSetup]
    links: list[Link]
    delay_bound_s: float
    realism: Realism
    source: str = ""
    verdicts: list[cond.Verdict] = field(default_factory=list)

    @property
    def n(self) -> int:
        return len(self.vehicles)

    @property
    def has_delays(self) -> bool:
        """Some link has a delay, jitter or loss (the runner then routes samples through delay lines)."""
        return any(not (lk.emu_ij.is_ideal and lk.emu_ji.is_ideal) for lk in self.links)

    def index_of(self, vid: int) -> int | None:
        """Position of vehicle ``vid`` in ``vehicles`` (None if it is not a member)."""
        return next((k for k, v in enumerate(self.vehicles) if v.vid == vid), None)

    @property
    def refused(self) -> list[cond.Verdict]:
        """The conditions that failed (empty: the theorem covers this scenario)."""
        return [v for v in self.verdicts if not v.passed]
