"""The boundary between the flight software and the simulator: sensors in, actuators out.

The simulator owns time and physics (body, motors, sensors, wind, battery, ground contact, crashes);
the flight software owns what it makes of the sensors (the estimate), the reference generator, the
law and its states, the attitude loop and the mixer. What crosses:

- **sensor samples** (plant -> flight software), packed as 16 floats:

  ========  ==================================================  =====================
  index     quantity                                            unit, frame
  ========  ==================================================  =====================
  0:3       position of the navigation fix                      m, NED
  3:6       velocity of the navigation fix                      m/s, NED
  6:10      attitude sensor, body-to-NED quaternion             x, y, z, w (document order)
  10:13     gyro: body rate (bias included)                     rad/s, FRD
  13:16     accelerometer: specific force                       m/s^2, FRD
  ========  ==================================================  =====================

  The first 13 are in the layout of the true state (:mod:`autopilot.scenario.physical`), so the direct
  estimate (:func:`autopilot.control.estimator.direct`) reads them in place.
- **actuator commands** (flight software -> plant), 4 floats for a VTOL, in the plant's
  :class:`Airframe`: four rotor thrusts normalised 0..1 in PX4's quad-X order, or, for the ideal
  airframe of the document's simulations, [T N, Gx, Gy, Gz N m] as commanded; for the rigid body
  of Chapter 3, [0, Gx, Gy, Gz N m].

Neither side hands the other a law, a gain or a neighbour's data.
"""

from __future__ import annotations

import copy
from dataclasses import dataclass
from typing import Protocol

import numpy as np

from autopilot.control import mixer as _mixer

SAMPLE_DIM = 16
POS = slice(0, 3)
VEL = slice(3, 6)
ATT = slice(6, 10)
GYRO = slice(10, 13)
ACCEL = slice(13, 16)


@dataclass(frozen=True)
class Airframe:
    """The actuators a plant takes, and the geometry the flight software's mixer needs for them."""

    kind: int  # autopilot.control.mixer.AIRFRAME_IDEAL or AIRFRAME_QUAD_X
    arm_m: float = 0.25
    yaw_moment_per_thrust_m: float = 0.016
    rotor_max_n: float = 15.0  # a rotor's full thrust (N): the normalisation of its command

    @staticmethod
    def ideal() -> Airframe:
        return Airframe(_mixer.AIRFRAME_IDEAL)

    @property
    def name(self) -> str:
        return {_mixer.AIRFRAME_QUAD_X: "quad-X", _mixer.AIRFRAME_TORQUE: "torque"}.get(self.kind, "ideal")

    def mixer(self) -> _mixer.Mixer:
        """The flight software's mixer for these actuators."""
        if self.kind == _mixer.AIRFRAME_QUAD_X:
            return _mixer.quad_x(self.arm_m, self.yaw_moment_per_thrust_m, self.rotor_max_n)
        return _mixer.ideal()


@dataclass
class Battery:
    """A battery pack as a plant reports it (``Plant.battery``): the current the rotors' thrust
    draws (momentum theory, power ~ T^1.5: a 3 kg hover draws about 20 A), the charge used, the
    voltage of ``n_cells`` falling from 4.2 to 3.5 V per cell with the charge. The in-process plant
    and RotorPy's run it; behind PX4's simulator protocol, which carries no battery, the autopilot's
    end runs it as PX4's SITL runs its own battery simulator."""

    capacity_mah: float = 5000.0
    n_cells: int = 4
    used_mah: float = 0.0
    current_a: float = 0.1  # idle, motors off

    def set_pack(self, values: dict[str, float]) -> None:
        """BAT_CAPACITY (mAh) and BAT_N_CELLS from the vehicle parameters."""
        self.capacity_mah = float(values["BAT_CAPACITY"])
        self.n_cells = int(values["BAT_N_CELLS"])

    def drain(self, thrust_n: float, motors_on: bool, dt_s: float) -> None:
        """``dt_s`` s at ``thrust_n`` N of thrust (motors on) or idle."""
        self.current_a = 0.25 + 20.0 * (max(0.0, thrust_n) / 29.4) ** 1.5 if motors_on else 0.1
        self.used_mah += self.current_a * dt_s / 3.6

    @property
    def remaining(self) -> float:
        """State of charge, 0..1."""
        return max(0.0, 1.0 - self.used_mah / self.capacity_mah)

    @property
    def volts(self) -> float:
        return self.n_cells * (3.5 + 0.7 * self.remaining)


class Controller(Protocol):
    """What a plant runs for a batch (:mod:`autopilot.control.controllers`)."""

    dt_ctrl: float

    def begin(self) -> None: ...

    def step(self, k: int, sample: np.ndarray) -> np.ndarray: ...


class Plant(Protocol):
    """The simulator under one vehicle's flight software.

    ``sample`` (SAMPLE_DIM,) is the latest sensor sample, ``landed`` the ground contact (supported,
    at rest), ``airframe`` the actuators it takes. :meth:`actuate` holds actuators (4,) over one
    control period of ``dt_ctrl`` s and takes the next sample; :meth:`run` flies a controller for
    ``n`` periods (:func:`run_periods`, or a plant's own compiled loop of the same semantics);
    ``battery`` the pack's state, drained by the periods flown; ``crashes`` how many times the
    simulator has reset the body after a crash (``crash_reason`` the last one's reason): the flight
    software sees the count change and starts over on the ground."""

    airframe: Airframe
    sample: np.ndarray
    landed: int
    battery: Battery
    crashes: int
    crash_reason: str

    def actuate(self, u: np.ndarray, dt_ctrl: float) -> None: ...

    def run(self, controller: Controller, n: int) -> None: ...

    def idle(self) -> None:
        """Between batches, while the flight software's clock waits (an outside simulator's stream
        kept drained; nothing for an in-process plant)."""

    def close(self) -> None:
        """Release the plant's connection (if it has one)."""


def run_periods(plant: Plant, controller: Controller, n: int) -> None:
    """``n`` periods of ``controller`` on ``plant``, one at a time: each period the controller's
    step on the plant's sample, its actuators held over the period."""
    controller.begin()
    for k in range(n):
        plant.actuate(controller.step(k, plant.sample), controller.dt_ctrl)


class PeriodByPeriod:
    """What a plant that steps one period at a time (``actuate``, ``sample``) does for the rest of
    the boundary: a batch is :func:`run_periods`, a hold repeats ``actuate``, and the warm-up runs
    the controller's compiled step once on a copy (changes nothing)."""

    def run(self, controller: Controller, n: int) -> None:
        run_periods(self, controller, n)

    def hold(self, u: np.ndarray, n: int, dt_ctrl: float) -> None:
        for _ in range(n):
            self.actuate(u, dt_ctrl)

    def warm_up(self, controller: Controller) -> None:
        c = copy.deepcopy(controller)
        c.begin()
        c.step(0, self.sample.copy())
