"""PX4's simulator protocol, the simulator's end: one vehicle's physics served over TCP to any
autopilot that speaks SimulatorMavlink (PX4 SITL, or this project's ``autopilot --simulator``).

    sitl plant --listen tcp://127.0.0.1:4560 [--rate 250] [--realtime] [--scenario F --vehicle-id N]

As Gazebo's and jMAVSim's bridges do (docs/research/simulator-boundary.md), the simulator listens
and the autopilot connects. Each step of 1/rate s:

- the simulator sends HIL_SENSOR(t) (accelerometer, gyro, magnetometer, barometer; every
  ``fields_updated`` group), HIL_GPS at ``gps_rate_hz`` and HIL_STATE_QUATERNION (ground truth) at
  the interval the autopilot asked for with SET_MESSAGE_INTERVAL (PX4 asks for 5 ms);
- it takes HIL_ACTUATOR_CONTROLS: ``controls[0..3]`` the rotors' normalised thrusts in PX4's quad-X
  order, held until the next;
- **lockstep**: once a HIL_ACTUATOR_CONTROLS with the lockstep flag answers the latest HIL_SENSOR
  (``time_usec`` at least its time), the simulator steps only when the autopilot has answered,
  so the autopilot's clock is the simulator's time stamps whatever either side's speed. A missing
  answer (``lockstep_timeout_s``) steps on with the last controls, as Gazebo does;
- **real time** (before the lockstep starts, with ``realtime``, or when the autopilot's controls
  carry no lockstep flag): a step every 1/rate s of wall time at ``speed``, with whatever controls
  arrived.

Lockstep is paced at ``speed`` too (Gazebo's real-time factor); ``speed`` 0 runs it as fast as
the autopilot answers (a swarm on its own lockstep clock).

A body spawned in the air (a formation's initial state) waits, the world paused at its first
sample, for the first HIL_ACTUATOR_CONTROLS: it would otherwise fall while its autopilot starts.
A new connection starts the vehicle again from its spawn.
"""

from __future__ import annotations

import argparse
import csv
import math
import select
import sys
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from autopilot.control.quaternion import rot_ned_to_body
from autopilot.dialect import vtol_formation as m
from autopilot.mavlink import hil
from autopilot.mavlink.geodesy import Home
from autopilot.mavlink.tcp import MavStream, StreamClosed
from autopilot.scenario import air_start_offset, translated
from autopilot.scenario.physical import QuadXParams, RigidBodyParams, initial_state

from .sitl import SimPlant

TRUTH_LOG_RATE_HZ = 100.0


@dataclass
class ServeOptions:
    """How the simulator serves (see the module docstring)."""

    rate_hz: float = 250.0  # physics step and HIL_SENSOR rate (PX4: 250 Hz)
    realtime: bool = False  # never lockstep: the wall clock at ``speed`` paces the steps
    speed: float = 1.0  # sim seconds per wall second; 0 in lockstep: as fast as the autopilot answers
    gps_rate_hz: float = 5.0  # HIL_GPS (Gazebo's and jMAVSim's 5 Hz)
    state_rate_hz: float = 50.0  # HIL_STATE_QUATERNION until the autopilot asks for its interval
    lockstep_timeout_s: float = 1.0
    pause_until_controls: bool = False  # an air spawn: the world paused until the first controls
    mag_noise_gauss: float = 0.0  # white, per axis
    baro_noise_m: float = 0.0  # white, on the pressure altitude
    home: Home = field(default_factory=Home)
    field_ned_gauss: tuple[float, float, float] = hil.EARTH_FIELD_NED_GAUSS

    def __post_init__(self) -> None:
        for name in ("rate_hz", "gps_rate_hz", "lockstep_timeout_s"):
            v = getattr(self, name)
            if not (math.isfinite(v) and v > 0):
                raise ValueError(f"{name} must be finite and > 0, got {v}")
        if not (math.isfinite(self.speed) and self.speed >= 0):
            raise ValueError(f"speed must be finite and >= 0, got {self.speed}")
        if self.realtime and self.speed == 0:
            raise ValueError("real time needs a speed > 0 (0: as fast as a lockstep autopilot answers)")
        if self.rate_hz > 10000:
            raise ValueError(f"rate_hz must be at most 10000, got {self.rate_hz}")


@dataclass
class ConnectionReport:
    """What one connection did (for the log and the tests)."""

    steps: int = 0
    sim_time_s: float = 0.0
    wall_s: float = 0.0
    lockstep: bool = False  # it ran in lockstep at its end
    lockstep_timeouts: int = 0
    controls: int = 0
    rx_bad: int = 0
    reason: str = ""


class PlantServer:
    """One vehicle's physics (a :class:`SimPlant` with its quad-X motors) behind PX4's simulator
    protocol. ``truth_log``: a CSV of the true state at TRUTH_LOG_RATE_HZ (one file per connection,
    the connection's number before the suffix after the first)."""

    def __init__(self, plant: SimPlant, options: ServeOptions, seed: int = 0, truth_log: Path | None = None) -> None:
        if plant.rigid_body or not plant.rotors_on:
            raise ValueError("a served plant takes rotor commands: it needs the quad-X motors (SIM_ROTORS 1)")
        self.plant = plant
        self.opt = options
        self.rng = np.random.default_rng(seed)
        self.spawn = plant.x.copy()
        self.truth_log = truth_log
        self.connections = 0
        self.step_us = int(round(1e6 / options.rate_hz))
        self.dt = self.step_us * 1e-6
        self._field = np.asarray(options.field_ned_gauss, float)

    # ---------------------------------------------------------------------------- samples
    def _send_samples(self, stream: MavStream, t_us: int, st: dict) -> None:
        p = self.plant
        s = p.sample
        x = p.x
        o = self.opt
        r_nb = np.array(rot_ned_to_body(x[6:10]))  # the field is sensed at the true attitude
        mag = r_nb @ self._field
        alt = o.home.alt_m - float(x[2])
        if o.mag_noise_gauss > 0:
            mag = mag + self.rng.normal(0.0, o.mag_noise_gauss, 3)
        if o.baro_noise_m > 0:
            alt += float(self.rng.normal(0.0, o.baro_noise_m))
        stream.send(hil.hil_sensor(t_us, s[13:16], s[10:13], mag, alt))
        if t_us >= st["next_gps"]:
            st["next_gps"] = t_us + int(round(1e6 / o.gps_rate_hz))
            stream.send(hil.hil_gps(t_us, o.home, s[0:3], s[3:6]))
        if st["state_us"] > 0 and t_us >= st["next_state"]:
            st["next_state"] = t_us + st["state_us"]
            acc_ned = r_nb.T @ s[13:16] + np.array([0.0, 0.0, p.body.gravity_m_s2])
            stream.send(hil.hil_state_quaternion(t_us, o.home, x[0:3], x[3:6], x[6:10], x[10:13], acc_ned))
        if st["log"] is not None and t_us >= st["next_log"]:
            st["next_log"] = t_us + int(round(1e6 / TRUTH_LOG_RATE_HZ))
            st["log"].writerow([f"{t_us * 1e-6:.6f}", *(f"{v:.9g}" for v in x[0:13]), *(f"{v:.6g}" for v in p.applied)])

    def _handle(self, msg, stream: MavStream, t_us: int, st: dict) -> bool:
        """One message from the autopilot; True when it is the lockstep answer to HIL_SENSOR(t_us)."""
        kind = msg.get_type()
        if kind == "HIL_ACTUATOR_CONTROLS":
            cmd = hil.actuator_command(msg)
            st["u"] = np.array(cmd.motors if cmd.armed else (0.0, 0.0, 0.0, 0.0))
            st["heard"] = True
            st["report"].controls += 1
            lockstep = cmd.lockstep and not self.opt.realtime
            if not lockstep:
                st["engaged"] = False
            return lockstep and cmd.time_usec >= t_us
        if kind == "COMMAND_LONG" and int(msg.command) == m.MAV_CMD_SET_MESSAGE_INTERVAL:
            if int(msg.param1) == hil.HIL_STATE_QUATERNION_ID:
                interval = float(msg.param2)
                st["state_us"] = (int(round(1e6 / self.opt.state_rate_hz)) if interval == 0 else
                                  -1 if interval < 0 else int(interval))
            stream.send(m.MAVLink_command_ack_message(int(msg.command), m.MAV_RESULT_ACCEPTED, 0, 0,
                                                      msg.get_srcSystem(), msg.get_srcComponent()))
        return False

    def _serve_until(self, stream: MavStream, wall_until: float, t_us: int, st: dict,
                     stop_on_answer: bool = False) -> bool:
        """Take the autopilot's messages until ``wall_until`` (time.monotonic()); True if one was
        the lockstep answer to HIL_SENSOR(t_us) (and, with ``stop_on_answer``, return at once)."""
        answered = False
        while True:
            left = wall_until - time.monotonic()
            for msg in stream.receive(left) if left > 0 else stream.receive(0.0):
                answered = self._handle(msg, stream, t_us, st) or answered
            if (answered and stop_on_answer) or time.monotonic() >= wall_until:
                return answered

    # ---------------------------------------------------------------------------- a connection
    def serve_connection(self, stream: MavStream, stop: Callable[[], bool] = lambda: False,
                         end_wall: float = math.inf) -> ConnectionReport:
        """Serve one autopilot from the spawn until it disconnects, ``stop()`` or ``end_wall``
        (time.monotonic())."""
        o, p = self.opt, self.plant
        self.connections += 1
        p.reset(self.spawn, hover=self.spawn[2] < 0.0)  # in the air: on its motors (not in free fall)
        report = ConnectionReport()
        log_file = None
        st = {"u": np.zeros(4), "heard": False, "engaged": False, "report": report, "next_gps": 0, "next_state": 0,
              "state_us": int(round(1e6 / o.state_rate_hz)), "next_log": 0, "log": None}
        if self.truth_log is not None:
            path = self.truth_log
            if self.connections > 1:
                path = path.with_name(f"{path.stem}-{self.connections}{path.suffix}")
            path.parent.mkdir(parents=True, exist_ok=True)
            log_file = path.open("w", newline="")
            st["log"] = csv.writer(log_file)
            st["log"].writerow(["t", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "qx", "qy", "qz", "qw",
                                "rate_x", "rate_y", "rate_z", "thrust_n", "torque_x", "torque_y", "torque_z"])
        t_us = self.step_us
        wall0 = time.monotonic()
        wall_step = self.dt / (o.speed if o.speed > 0 else 1.0)  # (speed 0 outside lockstep: real time)
        wall_next = wall0 + wall_step
        try:
            self._send_samples(stream, t_us, st)
            while not stop() and time.monotonic() < end_wall:
                answered = False
                if o.pause_until_controls and not st["heard"]:
                    for msg in stream.receive(0.05):  # the world paused at its first sample
                        if self._handle(msg, stream, t_us, st):
                            answered = True
                    if not st["heard"]:
                        continue
                    st["engaged"] = answered
                    wall_next = time.monotonic() + wall_step
                elif st["engaged"]:
                    deadline = time.monotonic() + o.lockstep_timeout_s
                    while not answered and st["engaged"]:
                        left = deadline - time.monotonic()
                        if left <= 0:
                            report.lockstep_timeouts += 1
                            break
                        for msg in stream.receive(left):
                            answered = self._handle(msg, stream, t_us, st) or answered
                    if o.speed > 0:  # paced at the speed factor, as Gazebo's real-time factor paces PX4's lockstep
                        self._serve_until(stream, wall_next, t_us, st)
                        wall_next = max(wall_next + wall_step, time.monotonic() - 0.1)
                    elif not st["engaged"]:  # the autopilot left lockstep: real time from here
                        wall_next = time.monotonic() + wall_step
                else:
                    answered = self._serve_until(stream, wall_next, t_us, st, stop_on_answer=True)
                    if answered:
                        st["engaged"] = True
                    wall_next = max(wall_next + wall_step, time.monotonic() - 0.1)  # catch up 0.1 s at most
                p.actuate(st["u"], self.dt)
                t_us += self.step_us
                report.steps += 1
                self._send_samples(stream, t_us, st)
            report.reason = "stopped"
        except StreamClosed as e:
            report.reason = f"autopilot disconnected ({e})"
        finally:
            if log_file is not None:
                log_file.close()
        report.sim_time_s = report.steps * self.dt
        report.wall_s = time.monotonic() - wall0
        report.lockstep = bool(st["engaged"])
        report.rx_bad = stream.stats.rx_bad
        return report


def build_served_plant(params: dict[str, float], seed: int, spawn_ned_m: np.ndarray | None = None, scenario=None,
                       vehicle_id: int | None = None) -> tuple[SimPlant, float | None]:
    """The plant a server serves, and the rate its scenario asks for (None: no scenario).

    ``params``: the vehicle parameters (VEH_* body, SIM_* realism, as a vehicle process has them).
    ``scenario`` with ``vehicle_id``: that vehicle's body and initial state, in the air as the
    document's simulations start (lifted as ``sitl up`` lifts a swarm), the scenario's realism with
    quad-X motors whatever it says (a served plant takes rotor commands)."""
    p = params
    body = RigidBodyParams(p["VEH_MASS"], np.diag([p["VEH_JXX"], p["VEH_JYY"], p["VEH_JZZ"]]))
    plant = SimPlant(body, seed)
    plant.apply_params(p)
    rotors = QuadXParams(max_thrust_per_rotor_n=p["SIM_ROTOR_FMAX"], motor_time_constant_s=p["SIM_MOTOR_TAU"])
    rate = None
    if scenario is not None:
        if scenario.rigid_body:
            raise ValueError(f"{scenario.name} flies rigid bodies (Chapter 3): PX4's protocol carries rotor commands")
        scn = translated(scenario, air_start_offset(scenario))
        ids = [v.vid for v in scn.vehicles]
        if vehicle_id not in ids:
            raise ValueError(f"{scn.name} has vehicles {ids}, not {vehicle_id}")
        me = scn.vehicles[scn.index_of(vehicle_id)]
        plant.use_realism(scn.realism, me.body, scn.physics_rate_hz)
        if scn.realism is not None and scn.realism.rotors is not None:
            rotors = scn.realism.rotors
        plant.use_rotors(rotors)
        plant.reset(me.x0, hover=True)
        rate = scn.control_rate_hz
    else:
        plant.use_rotors(rotors)
        plant.reset(initial_state(np.zeros(3) if spawn_ned_m is None else np.asarray(spawn_ned_m, float)))
    return plant, rate


def cmd_plant(args: argparse.Namespace) -> int:
    """``sitl plant --listen tcp://HOST:PORT ...``: serve one vehicle's physics to every autopilot that
    connects, one at a time (``--once``: the first), until a signal or ``--duration``; 2 if refused."""
    from autopilot.cli_args import parse_home, parse_param, parse_spawn, stop_on_signals
    from autopilot.flight.params import ParamStore
    from autopilot.mavlink.tcp import listen
    from autopilot.scenario import ScenarioError, load_scenario

    try:
        home = parse_home(args.home) if args.home else None
        params = ParamStore(None, dict(parse_param(p) for p in args.param))
        if params.load_errors:
            raise ValueError("; ".join(params.load_errors))
        if not params["SIM_ROTORS"]:
            raise ValueError("SIM_ROTORS 0: a served plant takes rotor commands (PX4's HIL_ACTUATOR_CONTROLS)")
        scn = None
        if args.scenario:
            if args.vehicle_id is None:
                raise ValueError("--scenario needs --vehicle-id")
            scn = load_scenario(args.scenario)
        elif args.vehicle_id is not None:
            raise ValueError("--vehicle-id needs --scenario")
        spawn = None if args.spawn is None else np.array([*parse_spawn(args.spawn), 0.0])
        plant, scn_rate = build_served_plant(params.values, int(params["SIM_SEED"]) * 1000 + args.seed, spawn, scn,
                                             args.vehicle_id)
        noise = params["SIM_NOISE"] if scn is None or (scn.realism and scn.realism.sensor_noise) else 0.0
        opts = ServeOptions(rate_hz=args.rate or scn_rate or 250.0, realtime=args.realtime, speed=args.speed,
                            lockstep_timeout_s=args.lockstep_timeout, pause_until_controls=scn is not None,
                            mag_noise_gauss=0.002 * noise, baro_noise_m=0.05 * noise,
                            **({"home": home} if home else {}))
        server = PlantServer(plant, opts, seed=args.seed, truth_log=Path(args.truth_log) if args.truth_log else None)
        srv = listen(args.listen)
    except (ValueError, OSError, ScenarioError, argparse.ArgumentTypeError) as e:
        print(f"sitl plant: {e}", file=sys.stderr)
        return 2
    stopped = stop_on_signals()
    end = math.inf if args.duration is None else time.monotonic() + args.duration
    print(f"sitl plant: serving quad-X physics on {args.listen} at {opts.rate_hz:g} Hz, "
          f"{'real time' if args.realtime else 'lockstep when the autopilot asks'}"
          + (f", {scn.name} vehicle {args.vehicle_id}" if scn else ""), flush=True)
    try:
        while not stopped() and time.monotonic() < end:
            if not select.select([srv], [], [], 0.2)[0]:
                continue
            conn, addr = srv.accept()
            stream = MavStream(conn)
            print(f"sitl plant: autopilot connected from {addr[0]}:{addr[1]}", flush=True)
            rep = server.serve_connection(stream, stopped, end)
            stream.close()
            print(f"sitl plant: {rep.reason}: {rep.steps} steps, {rep.sim_time_s:.2f} s simulated in "
                  f"{rep.wall_s:.2f} s ({rep.sim_time_s / max(rep.wall_s, 1e-9):.2f}x), "
                  f"{'lockstep' if rep.lockstep else 'real time'}, {rep.lockstep_timeouts} lockstep timeouts, "
                  f"{rep.rx_bad} bad frames", flush=True)
            if args.once:
                break
    finally:
        srv.close()
    return 0
