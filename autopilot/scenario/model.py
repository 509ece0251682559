"""The parsed formation/scenario: plain data that every program passes on instead of the file.

A :class:`Scenario` is what :func:`autopilot.scenario.parse_scenario` returns: the law, the reference,
each vehicle's slot, gains, body and initial state, the links with their latency, the plant's
realism layers, and the verdict of every condition the theorem needs. Vehicles are indexed by
position (``index``) in ``vehicles``; ``vid`` is the MAVLink system id.
"""

from __future__ import annotations

import dataclasses
from dataclasses import dataclass, field

import numpy as np

from autopilot.control import conditions as cond
from autopilot.control.attitude_sync import SyncGains
from autopilot.control.delay_line import DelaySpec
from autopilot.control.laws import LawSpec
from autopilot.control.reference import HarmonicReference, SpinReference
from autopilot.control.types import AUX_NAMES, Gains

from .latency import LinkEmulation
from .physical import QuadXParams, RigidBodyParams, SensorNoiseParams, WindParams

# With ``--start air`` the document's flight is lifted so that its lowest point, over the whole
# scenario (the Chapter 5 reference descends at 1 m/s), stays this high above the vehicles' homes
AIR_START_MIN_ALT_M = 10.0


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
    # a rigid body (Chapter 3): its gains, packed aux (11,) and the Q-bar_ij(0) of its links (4,)
    sync_gains: SyncGains | None = None
    sync_aux0: np.ndarray | None = None
    link_qbar0: np.ndarray | None = None
    max_torque_nm: float | None = None  # norm of the torque vector the actuators can apply


@dataclass
class Link:
    """An undirected link (i, j) by vehicle index, with weight k_ij and an emulation per direction.

    ``emu_ij`` is what i sees of j's data (tau_ij: i receives x_j(t - tau_ij))."""

    i: int
    j: int
    weight: float
    emu_ij: LinkEmulation
    emu_ji: LinkEmulation
    weight_d: float = 0.0  # k^d_ij of a rigid-body formation (Chapter 3's second graph G_d)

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
    vehicle_type: str = "vtol"  # or "rigid-body" (Chapter 3)
    attitude_reference: SpinReference | None = None  # Q_d(t) of a rigid-body law that tracks one

    @property
    def rigid_body(self) -> bool:
        return self.vehicle_type == "rigid-body"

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


def translated(scn: Scenario, offset_ned_m: np.ndarray) -> Scenario:
    """The same flight moved by ``offset_ned_m`` (3,) NED m: every initial position, the auxiliary
    states given as "pos" and the law's position states (``LawSpec.position_states``) move with it.
    The document's formation laws are invariant under it: the vehicles fly the same trajectories,
    moved (tests/closed_loop/test_translation.py)."""
    d = np.asarray(offset_ned_m, float).reshape(3)
    return dataclasses.replace(scn, vehicles=[moved(v, scn.law, d) for v in scn.vehicles])


def moved(v: VehicleSetup, law: LawSpec, offset_ned_m: np.ndarray) -> VehicleSetup:
    """Vehicle ``v`` with its initial position, its auxiliary states given as "pos" and ``law``'s
    position states moved by ``offset_ned_m`` (3,) NED m (its slot unchanged)."""
    d = np.asarray(offset_ned_m, float).reshape(3)
    x0 = v.x0.copy()
    x0[0:3] += d
    aux0 = v.aux0.copy()
    for r in {AUX_NAMES.index(name) for name in law.position_states} | set(v.aux_pos_rows):
        aux0[r] += d
    return dataclasses.replace(v, x0=x0, aux0=aux0)


def air_start_offset(scn: Scenario, min_alt_m: float = AIR_START_MIN_ALT_M) -> np.ndarray:
    """The lift (NED m, (3,): (0, 0, -h), h >= 0) that keeps the document's flight at least
    ``min_alt_m`` above a ground through D = 0 for the scenario's duration: the lowest initial
    vehicle plus the reference's descent (a formation translates with v_d)."""
    ts = np.linspace(0.0, scn.duration_s, 1 + max(1, int(scn.duration_s * 10)))
    pd = scn.reference.arrays(ts)[:, 0, 2]
    descent = float(np.max(pd - pd[0]))
    lowest = max(float(v.x0[2]) for v in scn.vehicles) + max(0.0, descent)
    return np.array([0.0, 0.0, -max(0.0, lowest + min_alt_m)])
