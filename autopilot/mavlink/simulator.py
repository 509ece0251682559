"""A simulator behind PX4's simulator protocol as this autopilot's plant (``autopilot --simulator URL``).

The autopilot's end of SimulatorMavlink (docs/research/simulator-boundary.md): it connects over
TCP to a simulator that listens (``sitl plant``, Gazebo's or jMAVSim's PX4 bridge), takes
HIL_SENSOR and HIL_GPS, and answers every HIL_SENSOR with HIL_ACTUATOR_CONTROLS (the rotors'
normalised thrusts from the flight software's quad-X mixer, the lockstep flag set unless real
time was asked for). The simulator's time stamps are the autopilot's sim time.

The flight software here sees only sensors: the estimate is the complementary filter's
(:class:`autopilot.control.estimator.InertialEstimator`) of the IMU, magnetometer, barometer and the
5 Hz fixes. HIL_STATE_QUATERNION, the simulator's ground truth, is never read.
"""

from __future__ import annotations

import time

import numpy as np

from autopilot.control.estimator import InertialEstimator
from autopilot.control.mixer import AIRFRAME_QUAD_X, quad_x_allocation
from autopilot.dialect import vtol_formation as m
from autopilot.plant import Airframe, Battery, PeriodByPeriod

from . import hil
from .geodesy import Home
from .tcp import MavStream, StreamClosed

# how long a sample may take before the simulator counts as gone (a lockstep simulator answers in
# microseconds; a real-time one at its rate; a loaded machine a little later)
SENSOR_TIMEOUT_S = 5.0
LANDED_ALT_M = 0.1  # the estimate this close above home's ground, at rest: landed
LANDED_SPEED_M_S = 0.3


class SimulatorLost(ConnectionError):
    """The simulator closed the stream or stopped sending."""


class SimulatorPlant(PeriodByPeriod):
    """The plant behind a TCP stream of PX4's simulator protocol (the :class:`autopilot.plant.Plant`
    boundary). ``home``: the geodetic origin the fixes are converted about (the simulator's);
    ``rotors``: the airframe the simulator flies (quad-X, PX4's order); ``lockstep``: ask for it."""

    rigid_body = False

    def __init__(self, stream: MavStream, home: Home, rotors: Airframe, lockstep: bool = True,
                 field_ned_gauss: tuple[float, float, float] = hil.EARTH_FIELD_NED_GAUSS) -> None:
        if rotors.kind != AIRFRAME_QUAD_X:
            raise ValueError("a simulator behind PX4's protocol takes rotor commands: a quad-X airframe")
        self.stream = stream
        self.home = home
        self.airframe = rotors
        self.lockstep = lockstep
        self.estimator = InertialEstimator(field_ned_gauss)
        self.sample = np.zeros(16)
        self.landed = 1
        self.applied = np.zeros(4)  # the wrench the commanded rotor thrusts make (T N, G FRD N m)
        self.rotor_thrust_n = np.zeros(4)  # commanded
        self.battery = Battery()  # the protocol carries none: run here, as PX4's SITL runs its own
        self.crashes = 0  # an outside simulator's crashes and resets are its own business
        self.crash_reason = ""
        self._alloc = quad_x_allocation(rotors.arm_m, rotors.yaw_moment_per_thrust_m)
        self.t_us: int | None = None  # the newest HIL_SENSOR's time stamp
        self.t0_us: int | None = None  # the first one's
        self.interval_us: int | None = None  # between the last two HIL_SENSORs
        self.sensors = 0
        self.fixes = 0
        self._gyro = np.zeros(3)
        self._accel = np.zeros(3)
        self._mag = None
        self._fix: tuple | None = None
        self._lost = ""

    # ---------------------------------------------------------------------------- the stream
    @property
    def time_s(self) -> float:
        """Sim time: the simulator's, from its first sample."""
        return 0.0 if self.t_us is None else (self.t_us - self.t0_us) * 1e-6

    def start(self, timeout_s: float = SENSOR_TIMEOUT_S) -> None:
        """Introduce the autopilot (HEARTBEAT, as PX4 does; jMAVSim waits for one) and wait for the
        first IMU sample and fix, which start the estimator."""
        self.stream.send(m.MAVLink_heartbeat_message(m.MAV_TYPE_QUADROTOR, m.MAV_AUTOPILOT_PX4, 0, 0,
                                                     m.MAV_STATE_STANDBY, 3))
        deadline = time.monotonic() + timeout_s
        while not self.estimator.started:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SimulatorLost(f"no HIL_SENSOR and HIL_GPS from the simulator within {timeout_s:g} s")
            self._read(min(left, 0.1))
            if self._fix is not None and self.t_us is not None and self._mag is not None:
                pos, vel = self._fix
                self.estimator.start(self._accel, self._mag, pos, vel)
                self._fix = None
                self.sample[:] = self.estimator.sample
                self._update_landed()

    def _read(self, timeout_s: float) -> int:
        """Take what arrived (waiting up to ``timeout_s`` for it): how many HIL_SENSORs it held."""
        try:
            msgs = self.stream.receive(timeout_s)
        except StreamClosed as e:
            raise SimulatorLost(str(e)) from None
        n = 0
        for msg in msgs:
            kind = msg.get_type()
            if kind == "HIL_SENSOR":
                n += self._take_sensor(msg)
            elif kind == "HIL_GPS":
                self._take_fix(msg)
        return n

    def _take_sensor(self, msg) -> int:
        s = hil.sensor_sample(msg)
        if s.sensor_id != 0 or s.gyro_frd_rad_s is None or s.accel_frd_m_s2 is None:
            return 0  # only id 0 drives the clock (PX4's rule); the IMU groups are needed
        if self.t_us is not None and s.time_usec <= self.t_us:
            return 0  # not newer: a repeat
        dt = None if self.t_us is None else (s.time_usec - self.t_us) * 1e-6
        if self.t_us is not None:
            self.interval_us = s.time_usec - self.t_us
        else:
            self.t0_us = s.time_usec
        self.t_us = s.time_usec
        self.sensors += 1
        self._gyro[:] = s.gyro_frd_rad_s
        self._accel[:] = s.accel_frd_m_s2
        if s.mag_frd_gauss is not None:
            self._mag = np.array(s.mag_frd_gauss)
        est = self.estimator
        if est.started and dt is not None:
            est.imu(self._gyro, self._accel, self._mag, dt)
            if s.baro_alt_amsl_m is not None:
                est.baro(self.home.alt_m - s.baro_alt_amsl_m)
            self.sample[:] = est.sample
            self._update_landed()
        return 1

    def _take_fix(self, msg) -> None:
        if int(msg.fix_type) < 3:
            return
        pos = self.home.to_ned(msg.lat * 1e-7, msg.lon * 1e-7, msg.alt * 1e-3)
        vel = (msg.vn * 0.01, msg.ve * 0.01, msg.vd * 0.01)
        self.fixes += 1
        if self.estimator.started:  # the fix of the newest sample's time (the simulator sends it after)
            self.estimator.fix(pos, vel)
            self.sample[0:10] = self.estimator.sample[0:10]
        else:
            self._fix = (pos, vel)

    def _update_landed(self) -> None:
        s = self.sample
        self.landed = int(s[2] > -LANDED_ALT_M and float(np.linalg.norm(s[3:6])) < LANDED_SPEED_M_S)

    # ---------------------------------------------------------------------------- the plant
    def actuate(self, u: np.ndarray, dt_ctrl: float) -> None:
        """Send the rotor commands ``u`` (4,) (0..1, PX4's order) as the answer to the newest
        HIL_SENSOR and wait for the next one (the simulator's step)."""
        u = np.clip(np.asarray(u, float), 0.0, 1.0)
        armed = bool(np.any(u > 0.0))  # disarmed, the flight software commands nothing at all
        self.rotor_thrust_n = u * self.airframe.rotor_max_n
        self.applied = self._alloc @ self.rotor_thrust_n
        self.battery.drain(float(self.applied[0]), armed, dt_ctrl)
        try:
            self.stream.send(hil.hil_actuator_controls(self.t_us or 0, u, armed, self.lockstep))
        except StreamClosed as e:
            raise SimulatorLost(str(e)) from None
        deadline = time.monotonic() + SENSOR_TIMEOUT_S
        got = 0
        while not got:
            left = deadline - time.monotonic()
            if left <= 0:
                raise SimulatorLost(f"no HIL_SENSOR from the simulator for {SENSOR_TIMEOUT_S:g} s")
            got = self._read(left)
        while self._read(0.0):  # a real-time simulator may have sent more meanwhile: the newest counts
            pass

    def idle(self) -> None:
        """Between batches (the clock waiting): keep the estimator on the stream's samples."""
        while self._read(0.0):
            pass

    def reset(self, x: np.ndarray) -> None:
        """The simulator owns the body: it is where the simulator spawned it (nothing moves here)."""

    def use_realism(self, *args, **kwargs) -> None:
        """The simulator's realism is its own (nothing to set here)."""

    def apply_params(self, values: dict[str, float]) -> None:
        """SIM_ROTOR_FMAX: the full thrust the commands are normalised to; the battery pack's."""
        self.battery.set_pack(values)
        a = self.airframe
        self.airframe = Airframe(a.kind, a.arm_m, a.yaw_moment_per_thrust_m, values["SIM_ROTOR_FMAX"])


    def close(self) -> None:
        self.stream.close()
