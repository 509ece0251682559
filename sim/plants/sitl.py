"""The in-process SITL plant: the simulated body of one vehicle process, and its compiled loops.

:class:`SimPlant` is the simulator under a vehicle's flight software (the boundary of
:class:`autopilot.plant.Plant`): the rigid body with RK4, quad-X motors, the ground, wind and the
sensors of :mod:`sim.physics`. :meth:`SimPlant.actuate` holds actuators over one period;
:meth:`SimPlant.run` flies a controller of :mod:`autopilot.control.controllers` for a batch of
periods in one compiled loop that composes the controller step (:mod:`autopilot.control.step`)
with the plant step (:func:`sim.physics.vtol.vtol_period`, :func:`sim.physics.torque_body.spacecraft_period`),
with the semantics of :func:`autopilot.plant.run_periods`.
"""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.controllers import FormationController, SyncController, TrackingController
from autopilot.control.mixer import AIRFRAME_QUAD_X, AIRFRAME_TORQUE
from autopilot.plant import Airframe, Battery, run_periods
from autopilot.scenario import Realism
from autopilot.scenario.physical import QuadXParams, RigidBodyParams, SensorNoiseParams, WindParams, initial_state

from ..physics import torque_body
from ..physics.vtol import sense
from ..physics.world import Sensors, Wind
from .sitl_loops import actuate_period, formation_periods, sync_vehicle_periods, vehicle_periods


class SimPlant:
    """The simulated body of one vehicle process (the boundary of :class:`autopilot.plant.Plant`).

    The vehicle's own parameters (SIM_*) set the realism layers; a formation flown from a
    scenario's initial state (``use_realism``) takes the scenario's instead, as the single-process
    runner has them. ``seed`` makes the wind and the sensor noise repeatable."""

    def __init__(self, body: RigidBodyParams, seed: int) -> None:
        self.body = body
        rng = np.random.default_rng(seed)
        self.wind = Wind(WindParams(), rng)
        self.sensors = Sensors(SensorNoiseParams(), rng)
        self.x = initial_state(np.zeros(3))
        self.rotor_thrust_n = np.zeros(4)
        self._set_rotors(QuadXParams())
        self.rotors_on = False  # SIM_ROTORS, or a formation's realism: the quad-X motors (else ideal)
        # a vehicle process always has the ground (D = 0) below it: an air start is lifted clear of it
        # (autopilot.scenario.air_start_offset), and a formation may end in a landing
        self.ground_on = True
        self.physics_rate_hz = 1000.0
        self.rigid_body = False  # the torque-actuated body of Chapter 3 (use_realism)
        self.max_torque_nm = math.inf  # its torque limit (norm)
        self.applied = np.zeros(4)  # the wrench acting (T N, G FRD N m): the accelerometer's input
        self.landed = 0  # in ground contact, supported
        self.battery = Battery()  # BAT_CAPACITY, BAT_N_CELLS (apply_params)
        self.crashes = 0  # the simulator's resets after a crash (Plant.crashes)
        self.crash_reason = ""
        self.spawn_ned_m = np.zeros(3)  # where a crash puts the body back: the ground below its last reset
        self.sample = np.zeros(16)  # the last sensor sample (autopilot.plant layout)
        self._lag_key: tuple = ()
        self._lag_value = 0.0
        self._calm_for: tuple = (None, None, False)
        self._zero_force = np.zeros(3)
        self._zeros = np.zeros((1, 12))

    def _set_rotors(self, rotors: QuadXParams) -> None:
        self.rotors = rotors
        self.alloc = rotors.allocation()

    @property
    def airframe(self) -> Airframe:
        """The actuators this plant takes: the quad-X rotors (normalised) with the motor model on,
        the ideal thrust and torque otherwise."""
        r = self.rotors
        if self.rigid_body:
            return Airframe(AIRFRAME_TORQUE)
        if not self.rotors_on:
            return Airframe.ideal()
        return Airframe(AIRFRAME_QUAD_X, r.arm_m, r.yaw_moment_per_thrust_m, r.max_thrust_per_rotor_n)

    def apply_params(self, values: dict[str, float]) -> None:
        p = values
        noise = p["SIM_NOISE"]
        # an RTK-grade estimator's errors (smooth, correlated over 0.2 s) and white gyro noise
        self.sensors.params = SensorNoiseParams(0.01 * noise, 0.005 * noise, 0.0005 * noise, 0.002 * noise, 0.0,
                                                corr_time_s=0.2)
        self.wind.params = WindParams(np.array([p["SIM_WIND_N"], p["SIM_WIND_E"], 0.0]), p["SIM_GUST"], 2.0,
                                      p["SIM_DRAG"])
        self._set_rotors(QuadXParams(max_thrust_per_rotor_n=p["SIM_ROTOR_FMAX"],
                                     motor_time_constant_s=p["SIM_MOTOR_TAU"]))
        self.rotors_on = bool(p["SIM_ROTORS"])
        self._params_rotors_on = self.rotors_on
        self.battery.set_pack(p)

    def use_realism(self, realism: Realism | None, body: RigidBodyParams | None = None,
                    physics_rate_hz: float = 1000.0, rigid_body: bool = False,
                    max_torque_nm: float = math.inf) -> None:
        """The simulator set up for a formation: a scenario's body, physics rate and realism layers
        (None: the vehicle's own parameters'; the ground is always there); ``rigid_body``: the
        torque-actuated body of Chapter 3 with its torque limit."""
        if body is not None:
            self.body = body
        self.physics_rate_hz = physics_rate_hz
        self.rigid_body = rigid_body
        self.max_torque_nm = max_torque_nm
        if realism is None:
            self.rotors_on = self._params_rotors_on
            return
        if realism.rotors is not None:
            self._set_rotors(realism.rotors)
            self.rotor_thrust_n = np.full(4, self.body.mass_kg * self.body.gravity_m_s2 / 4)
        self.wind.params = realism.wind if realism.wind is not None else WindParams()
        self.sensors.params = realism.sensor_noise if realism.sensor_noise is not None else SensorNoiseParams()
        self.rotors_on = realism.rotors is not None

    def use_rotors(self, rotors: QuadXParams) -> None:
        """The quad-X motors on, with these rotors (a plant served over PX4's protocol takes rotor
        commands whatever the realism says)."""
        self._set_rotors(rotors)
        self.rotors_on = True
        self._params_rotors_on = True

    def reset(self, x: np.ndarray, hover: bool = False) -> None:
        """Put the body at state ``x`` (13,), its motors at rest (``hover``: holding its weight, a
        body spawned in flight), and sample its sensors there."""
        self.x = np.array(x, float)
        self.spawn_ned_m = np.array([self.x[0], self.x[1], max(0.0, self.x[2])])
        self.applied = np.zeros(4)
        self.landed = int(self.x[2] >= 0.0)  # placed on the ground (down = 0) or in the air
        b = self.body
        self.rotor_thrust_n[:] = 0.0
        if hover:
            self.applied[0] = b.mass_kg * b.gravity_m_s2
            self.rotor_thrust_n[:] = self.applied[0] / 4
        self.sample = np.array(sense(self.x, np.zeros(12), self.sensors.scales(), self.sensors.gyro_bias,
                                     self.applied[0], np.zeros(3), b.mass_kg, b.gravity_m_s2, self.landed))


    def _lag(self, dt_ctrl: float, n_sub: int) -> float:
        key = (dt_ctrl, n_sub, self.rotors.motor_time_constant_s)
        if key != self._lag_key:  # exp once per setting, not per batch
            tau = key[2]
            self._lag_key, self._lag_value = key, (math.exp(-dt_ctrl / n_sub / tau) if tau > 0 else 0.0)
        return self._lag_value

    def _environment(self, n: int, dt_ctrl: float, dry: bool) -> tuple[np.ndarray, float, np.ndarray]:
        """(wind NED m/s (3,), drag coefficient N per m/s, noise draws (n, 12)) for the next n periods."""
        sp, wp = self.sensors.params, self.wind.params
        if self._calm_for[0] is not sp or self._calm_for[1] is not wp:
            # no noise, no gust, no drag (the document's scenarios): the same zeros every batch
            self._calm_for = (sp, wp, not sp.enabled and wp.gust_sigma_m_s == 0 and wp.drag_n_per_m_s == 0)
        if dry or self._calm_for[2]:
            if self._zeros.shape[0] != n:
                self._zeros = np.zeros((n, 12))
            return self._zero_force, 0.0, self._zeros
        return self.wind.step(n * dt_ctrl), wp.drag_n_per_m_s, self.sensors.draw(n, dt_ctrl)

    def n_sub(self, dt_ctrl: float) -> int:
        """Physics steps per control period of ``dt_ctrl`` s."""
        return max(1, int(round(self.physics_rate_hz * dt_ctrl)))

    def run(self, ctl, n: int, dry: bool = False) -> None:
        """``n`` periods of a controller (:mod:`autopilot.control.controllers`) in one compiled loop
        of its controller step and this plant's step; any other controller one period at a time.
        ``dry``: on copies, without noise, nothing kept on either side (loads the compiled code
        before the clock starts)."""
        fused = self._fused.get(type(ctl))
        if fused is None:
            run_periods(self, ctl, n)  # (actuate drains the battery period by period)
        else:
            fused(self, ctl, n, dry)
            if not dry:
                self._after(n * ctl.dt_ctrl)

    def _after(self, dt_s: float) -> None:
        """After ``dt_s`` s flown: the battery drained at the thrust acting (the motors on while they
        push), and a body whose state is no longer finite (a law or a command that blew it up)
        crashed: put back at rest on the ground below its spawn point, as a simulator resets its
        model, and counted (:attr:`crashes`) for the flight software to see."""
        thrust = float(self.applied[0])
        self.battery.drain(thrust, thrust > 0.0, dt_s)
        if not math.isfinite(float(self.x.sum())):  # NaN and inf propagate through a sum
            self.crash("the body's state became non-finite")

    def crash(self, why: str) -> None:
        """Reset the body to rest on the ground below its spawn point and count the crash."""
        self.crashes += 1
        self.crash_reason = why
        self.reset(initial_state(self.spawn_ned_m))

    def idle(self) -> None:
        """Nothing: in process, time moves only when the flight software runs periods."""

    def close(self) -> None:
        """Nothing to release."""

    def warm_up(self, ctl) -> None:
        """Load the compiled loop of a controller on copies (changes nothing)."""
        self.run(ctl, 1, dry=True)

    def actuate(self, u: np.ndarray, dt_ctrl: float) -> None:
        """Hold the actuators ``u`` (4,) over one period; the sensors sampled at its end."""
        if self.rigid_body:  # [0, torque]: the torque-actuated body of Chapter 3
            self.x, tq = torque_body.torque_period(self.x, np.asarray(u, float), self.body.inertia_kg_m2,
                                                  self.body.inertia_inv, dt_ctrl, self.n_sub(dt_ctrl),
                                                  self.max_torque_nm)
            self.applied = np.concatenate([[0.0], tq])
            self.sample = np.concatenate([self.x, np.zeros(3)])
            self._after(dt_ctrl)
            return
        wind, drag, noise = self._environment(1, dt_ctrl, False)
        b = self.body
        self.x, self.landed, self.sample = actuate_period(
            self.x, np.asarray(u, float), b.inertia_kg_m2, b.inertia_inv, b.mass_kg, b.gravity_m_s2, wind, drag,
            dt_ctrl, self.n_sub(dt_ctrl), self.rotors_on, self.rotor_thrust_n, self.alloc,
            self.rotors.max_thrust_per_rotor_n, self._lag(dt_ctrl, self.n_sub(dt_ctrl)), self.ground_on, noise[0],
            self.sensors.scales(), self.sensors.gyro_bias, self.applied)
        self._after(dt_ctrl)

    def _batch_inputs(self, ctl, n: int, dry: bool) -> tuple:
        """What a fused loop over ``n`` periods takes from the plant: (wind, drag, noise rows, physics
        substeps, rotor thrusts, applied wrench, the actuators' output array); a dry run works on
        copies, so that it changes nothing."""
        wind, drag, noise = self._environment(n, ctl.dt_ctrl, dry)
        rt = self.rotor_thrust_n.copy() if dry else self.rotor_thrust_n
        applied = self.applied.copy() if dry else self.applied
        return wind, drag, noise, self.n_sub(ctl.dt_ctrl), rt, applied, np.zeros(4)

    def _run_tracking(self, ctl: TrackingController, n: int, dry: bool) -> None:
        wind, drag, noise, n_sub, rt, applied, u = self._batch_inputs(ctl, n, dry)
        b = self.body
        mx = ctl.mixer
        x, aux, ref, cmd, margin, sat, landed, est, sample, mc_int = vehicle_periods(
            n, ctl.law_id, ctl.flying, ctl.idle_thrust_n, ctl.aux, self.x, ctl.ref, ctl.target_pos, ctl.target_vel,
            ctl.level, ctl.sp, ctl.mc_gains, ctl.mc_int, ctl.limits, ctl.gain_row, ctl.inertia_kg_m2, ctl.inertia_inv,
            ctl.k_axis, mx.airframe, mx.inverse, mx.rotor_max_n, b.mass_kg, b.inertia_kg_m2, b.inertia_inv,
            b.gravity_m_s2, wind, drag, ctl.dt_ctrl, n_sub, self.rotors_on, rt, self.alloc,
            self.rotors.max_thrust_per_rotor_n, self._lag(ctl.dt_ctrl, n_sub), self.sample, noise,
            self.sensors.scales(), self.sensors.gyro_bias, applied, self.landed, u,
        )
        if dry:
            return
        self.x, self.sample, self.landed = x, sample, landed
        ctl.aux, ctl.ref, ctl.cmd, ctl.u, ctl.margin, ctl.saturated, ctl.est = aux, ref, cmd, u, margin, bool(sat), est
        ctl.mc_int = mc_int

    def _run_formation(self, ctl: FormationController, n: int, dry: bool) -> None:
        wind, drag, noise, n_sub, rt, applied, u = self._batch_inputs(ctl, n, dry)
        b = self.body
        mx = ctl.mixer
        x, aux, cmd, margin, msgs, sat, landed, est, sample = formation_periods(
            n, ctl.law_id, ctl.aux, self.x, ctl.refs, ctl.weight, ctl.nb_offset, ctl.nb_msgs, ctl.gain_row,
            ctl.inertia_kg_m2, ctl.inertia_inv, ctl.k_axis, mx.airframe, mx.inverse, mx.rotor_max_n, b.mass_kg,
            b.inertia_kg_m2, b.inertia_inv, b.gravity_m_s2, wind, drag,
            ctl.dt_ctrl, n_sub, ctl.msg_dim, self.rotors_on, rt, self.alloc, self.rotors.max_thrust_per_rotor_n,
            self._lag(ctl.dt_ctrl, n_sub), self.ground_on, self.sample, noise, self.sensors.scales(),
            self.sensors.gyro_bias,
            applied, self.landed, u,
        )
        if dry:
            return
        self.x, self.sample, self.landed = x, sample, landed
        ctl.aux, ctl.cmd, ctl.u, ctl.margin, ctl.msgs, ctl.saturated, ctl.est = (aux, cmd, u, margin, msgs, bool(sat),
                                                                                 est)

    def _run_sync(self, ctl: SyncController, n: int, dry: bool) -> None:
        b = self.body
        x, aux, link_qbar, cmd, applied, msgs, worst = sync_vehicle_periods(
            n, ctl.law_id, ctl.aux, ctl.link_qbar, self.x, ctl.ref_params, ctl.ref_t0, ctl.gain_row,
            ctl.inertia_kg_m2, ctl.weight_p, ctl.weight_d, ctl.nb_rows, ctl.dt_ctrl, ctl.bus_dim, ctl.first_entry,
            b.inertia_kg_m2, b.inertia_inv, self.max_torque_nm, self.n_sub(ctl.dt_ctrl))
        if dry:
            return
        self.x, self.sample = x, np.concatenate([x, np.zeros(3)])
        self.applied = np.concatenate([[0.0], applied])
        ctl.aux, ctl.link_qbar, ctl.cmd, ctl.msgs, ctl.sync_error_rad, ctl.est = (
            aux, link_qbar, np.concatenate([[0.0], cmd]), msgs, worst, x.copy())

    _fused = {TrackingController: _run_tracking, FormationController: _run_formation, SyncController: _run_sync}

    def hold(self, u: np.ndarray, n: int, dt_ctrl: float) -> None:
        """``n`` periods with the actuators ``u`` (4,) held (a rigid body outside its law: no torque)."""
        if self.rigid_body and not np.any(u):  # drifting: one compiled call for the whole batch
            self.x = torque_body.coast_periods(n, self.x, self.body.inertia_kg_m2, self.body.inertia_inv, dt_ctrl,
                                              self.n_sub(dt_ctrl))
            self.sample = np.concatenate([self.x, np.zeros(3)])
            self.applied = np.zeros(4)
            self._after(n * dt_ctrl)
            return
        for _ in range(n):
            self.actuate(u, dt_ctrl)
