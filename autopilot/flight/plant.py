"""What the flight software flies: the plant interface the vehicle composition is given.

In SITL the plant is the simulated body (``sim.sitl_vehicle.SimPlant``): its batch methods run the
sensors, the flight core (reference generator and law, from ``autopilot.control``) and the physics
for ``n`` control periods in one compiled call, the law's command held over the physics steps
(zero-order hold). The flight software owns the law's states (``aux``, ``ref``) and passes them in;
the plant owns the true state ``x`` and the estimate ``est`` it measures.

Arrays: ``x``/``est`` (13,) in the layout of :mod:`autopilot.spec.plant`; ``aux`` (AUX_ROWS, 3);
``ref`` (5, 3) = p_d, v_d and its three derivatives (NED, SI); ``cmd``/``applied`` (4,) =
thrust (N) and torque (FRD, N m), commanded and acting after the rotors.
"""

from __future__ import annotations

from typing import NamedTuple, Protocol

import numpy as np

from autopilot.spec import Realism
from autopilot.spec.plant import RigidBodyParams


class TrackingStep(NamedTuple):
    """What ``tracking_periods`` returns (the flight software keeps aux and ref)."""

    aux: np.ndarray
    ref: np.ndarray
    cmd: np.ndarray
    applied: np.ndarray
    margin: float  # smallest extraction margin gamma2 of (4.10) over the batch
    rotor_saturated: bool
    landed: bool


class FormationStep(NamedTuple):
    """What ``formation_periods`` returns; ``msgs`` (n, msg_dim) are the variables to publish."""

    aux: np.ndarray
    cmd: np.ndarray
    applied: np.ndarray
    margin: float
    msgs: np.ndarray


class SyncStep(NamedTuple):
    """What ``sync_periods`` returns (a rigid body's Chapter 3 law): the law's states, the command
    and applied torque as (4,) [0, torque], the bus rows to publish (n, bus_dim), and the largest
    relative angle to a neighbour seen (rad)."""

    aux: np.ndarray  # (11,) packed SyncAux
    link_qbar: np.ndarray  # (L, 4)
    cmd: np.ndarray
    applied: np.ndarray
    msgs: np.ndarray
    sync_error_rad: float


class Plant(Protocol):
    """The body under one vehicle's flight software."""

    body: RigidBodyParams
    x: np.ndarray  # (13,) true state
    est: np.ndarray  # (13,) the last estimate the flight software saw
    rotor_thrust_n: np.ndarray  # (4,) rotor thrusts (N), quad-X order

    def apply_params(self, values: dict[str, float]) -> None:
        """Take the SIM_* parameters (noise, wind, rotors) and the VEH_* body."""

    def use_realism(self, realism: Realism | None) -> None:
        """A scenario's plant layers for formation flight (None: the vehicle's own parameters)."""

    def reset(self, x: np.ndarray) -> None:
        """Put the body at state ``x`` (13,), estimate included."""

    def airspeed_m_s(self) -> float:
        """|v - mean wind| (m/s)."""

    def tracking_periods(self, n: int, dt_ctrl: float, n_sub: int, law_id: int, flying: bool, idle_n: float,
                         aux: np.ndarray, ref: np.ndarray, target_pos: np.ndarray, target_vel: np.ndarray,
                         limits: np.ndarray, gain_row: np.ndarray, k_axis: np.ndarray,
                         dry: bool = False) -> TrackingStep:
        """``n`` periods of the tracking law (Theorem 4.1/4.2) behind the reference generator.
        ``dry``: on copies, without noise, nothing kept (loads the compiled code before the clock starts)."""

    def formation_periods(self, n: int, dt_ctrl: float, n_sub: int, law_id: int, aux: np.ndarray, refs: np.ndarray,
                          weight: np.ndarray, nb_offset: np.ndarray, nb_msgs: np.ndarray, gain_row: np.ndarray,
                          k_axis: np.ndarray, msg_dim: int, dry: bool = False) -> FormationStep:
        """``n`` periods of a formation law with the neighbours' (already delayed) data."""

    def sync_periods(self, n: int, dt_ctrl: float, n_sub: int, law_id: int, aux: np.ndarray, link_qbar: np.ndarray,
                     ref_params: np.ndarray, ref_t0: float, gain_row: np.ndarray, max_torque_nm: float,
                     weight_p: np.ndarray, weight_d: np.ndarray, nb_rows: np.ndarray, bus_dim: int,
                     first_entry: int, dry: bool = False) -> SyncStep:
        """``n`` periods of a rigid body's Chapter 3 law (sim.spacecraft.sync_vehicle_periods)."""

    def coast_periods(self, n: int, dt_ctrl: float, n_sub: int) -> None:
        """``n`` periods of a rigid body without torque."""
