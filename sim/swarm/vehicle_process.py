"""The ``autopilot`` process: one simulated VTOL (the plant) under the flight software, behind MAVLink.

Composition root: builds the plant (:class:`sim.plants.sitl.SimPlant`: rigid body with RK4, quad-X
motors, ground, wind and sensors, with its compiled loops), the two MAVLink links and the
:class:`autopilot.vehicle.Vehicle`, then runs the real-time or the lockstep clock.

    autopilot --instance N [--sysid S] [--gcs-url URL] [--api-url URL] [--home LAT,LON,ALT] [--speed K]
"""

from __future__ import annotations

import os

# The kernels multiply 3x3 matrices: a BLAS thread pool only spins. Must precede the numpy import.
os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import signal
import sys
from pathlib import Path

import numpy as np

from autopilot.cli_args import parse_home, parse_param, parse_spawn
from autopilot.clocks import run_initialising, run_lockstep, run_realtime, run_simulated
from autopilot.control.mixer import AIRFRAME_QUAD_X
from autopilot.dialect.vtol_formation import MAV_SEVERITY_NOTICE
from autopilot.flight.member import BusEndpoints
from autopilot.flight.params import ParamStore
from autopilot.mavlink.geodesy import Home
from autopilot.mavlink.link import open_link
from autopilot.mavlink.server import SIGNING_KEY_FILE
from autopilot.mavlink.signing import SigningKey
from autopilot.mavlink.simulator import SimulatorLost, SimulatorPlant
from autopilot.mavlink.tcp import MavStream
from autopilot.plant import Airframe
from autopilot.scenario import ScenarioError, load_scenario
from autopilot.scenario.physical import QuadXParams, RigidBodyParams, initial_state
from autopilot.scenario.user_laws import load_law
from autopilot.swarm.auth import Secret
from autopilot.swarm.credentials import BusCredentials, vehicle_identity
from autopilot.vehicle import Vehicle, vehicle_state_dir

from ..plants.sitl import SimPlant
from ..plants.sitl_loops import warm_rigid_body_kernels


def build_vehicle(
    instance: int, sysid: int | None = None, gcs_url: str | None = None, api_url: str | None = None,
    home: Home | None = None, speed: float = 1.0, state_dir: Path | None = None,
    param_overrides: dict[str, float] | None = None, log: bool = True, simulator: str | None = None,
    simulator_lockstep: bool = True, plant_kind: str = "sim",
) -> Vehicle:
    """A simulated vehicle with its parameters (persisted in its state folder), its plant and its two
    UDP links: the ground-station link (``udp://127.0.0.1:14550``) and the API link
    (``udp://127.0.0.1:14540+N``), as PX4 SITL has them.

    The plant: this project's in-process physics (:class:`sim.plants.sitl.SimPlant`), or with
    ``simulator`` (``tcp://HOST:PORT``) whatever listens there speaking PX4's simulator protocol
    (:class:`autopilot.mavlink.simulator.SimulatorPlant`; lockstep asked for unless
    ``simulator_lockstep`` is false); with ``plant_kind`` "rotorpy", RotorPy's Hummingbird
    (:class:`sim.plants.rotorpy_plant.RotorPyPlant`, whose body the VEH_* parameters must be)."""
    sysid = sysid if sysid is not None else instance + 1
    if not 1 <= sysid <= 250:
        raise ValueError(f"sysid must be in 1..250, got {sysid}")
    params = ParamStore(vehicle_state_dir(state_dir, sysid) / "params.json", param_overrides)
    p = params.values
    if simulator is not None:
        plant = _connect_simulator(simulator, p, home or Home(), simulator_lockstep)
    elif plant_kind == "rotorpy":
        from ..plants.rotorpy_plant import RotorPyPlant  # the optional extra, imported only when asked for

        plant = RotorPyPlant(initial_state(np.zeros(3)), ground=True)
        plant.apply_params(p)
        plant.check_body(RigidBodyParams(p["VEH_MASS"], np.diag([p["VEH_JXX"], p["VEH_JYY"], p["VEH_JZZ"]])))
    else:
        body = RigidBodyParams(p["VEH_MASS"], np.diag([p["VEH_JXX"], p["VEH_JYY"], p["VEH_JZZ"]]))
        plant = SimPlant(body, int(p["SIM_SEED"]) * 1000 + instance)
        plant.apply_params(p)
    links = [open_link("gcs", gcs_url or "udp://127.0.0.1:14550", sysid),
             open_link("api", api_url or f"udp://127.0.0.1:{14540 + instance}", sysid)]
    try:
        return Vehicle(instance, plant, links, params, sysid, home, speed, state_dir, log)
    except Exception:
        for link in links:
            link.close()
        if simulator is not None:
            plant.close()
        raise


def _connect_simulator(url: str, p: dict[str, float], home: Home, lockstep: bool) -> SimulatorPlant:
    """Connect to a simulator speaking PX4's protocol and wait for its first samples."""
    rotors = QuadXParams(max_thrust_per_rotor_n=p["SIM_ROTOR_FMAX"])
    airframe = Airframe(AIRFRAME_QUAD_X, rotors.arm_m, rotors.yaw_moment_per_thrust_m, rotors.max_thrust_per_rotor_n)
    try:
        stream = MavStream.connect(url)
    except ConnectionError as e:
        raise OSError(str(e)) from None
    plant = SimulatorPlant(stream, home, airframe, lockstep)
    plant.apply_params(p)
    try:
        plant.start()
    except SimulatorLost as e:
        plant.close()
        raise OSError(f"simulator at {url}: {e}") from None
    return plant


ROTORPY_HUMMINGBIRD_PARAMS = {"VEH_MASS": 0.5, "VEH_JXX": 0.00365, "VEH_JYY": 0.00368, "VEH_JZZ": 0.00703,
                              "SIM_ROTOR_FMAX": 12.5325, "CTL_RATE_HZ": 250.0}


def _link_text(link) -> str:
    """``127.0.0.1:LOCAL -> HOST:PORT`` for a UDP link, its URL for a stream link."""
    if not hasattr(link, "remote"):
        return link.url
    return f"127.0.0.1:{link.local_port} -> {link.remote[0]}:{link.remote[1]}"


PRELOAD_PARTS = ("tracking", "formation", "rigid")


def preload(state_dir: Path, parts: tuple[str, ...] = PRELOAD_PARTS) -> None:
    """Import and load everything a vehicle process needs before it flies (its compiled kernels
    from the disk cache, for tracking and for every formation law of both bodies: one kernel serves
    each body's laws),
    without keeping a socket or opening a bus session: what the zygote does before it forks.
    ``parts``: of PRELOAD_PARTS, the tracking loop (every law's dispatch: the largest), a formation
    member's kernels and a rigid body's (Chapter 3), which share fewer kernels with the others
    (a cold zygote compiles them in a second process meanwhile)."""
    import zenoh  # noqa: F401 (the module only: its runtime starts with a session, in each child)
    from pymavlink import mavutil  # noqa: F401

    from autopilot.control.packed import AUX_ROWS
    from autopilot.flight.member import warm_formation_kernels

    scn = load_scenario("thesis-6.1")
    v = build_vehicle(0, sysid=1, state_dir=state_dir, log=False, gcs_url="udp://127.0.0.1:9",
                      api_url="udp://127.0.0.1:9")
    try:
        if "tracking" in parts:
            v.load_kernels()
        if "formation" in parts:
            warm_formation_kernels(v.plant, scn.reference, scn.law.law_id, scn.law.msg_dim, v.dt_ctrl,
                                   np.zeros((AUX_ROWS, 3)), scn.vehicles[0].x0, v.gain_row, v.k_axis,
                                   v.body.inertia_kg_m2, np.zeros((2, 3)), v.current_mixer())
        if "rigid" in parts:
            warm_rigid_body_kernels()
    finally:
        v.close()


def main(argv: list[str] | None = None) -> int:
    # the bus callbacks run on a zenoh thread that needs the GIL: hand it over within 0.5 ms, not 5
    sys.setswitchinterval(0.0005)
    ap = argparse.ArgumentParser(prog="autopilot", description="one simulated VTOL behind MAVLink (PX4-style SITL)")
    ap.add_argument("--instance", type=int, default=0, help="instance N: API port 14540+N, sysid N+1")
    ap.add_argument("--sysid", type=int, help="MAVLink system id (default N+1)")
    ap.add_argument("--gcs-url", default="udp://127.0.0.1:14550",
                    help="ground-station link (default %(default)s; udpin://HOST:PORT to listen, tcpin://HOST:PORT "
                         "to serve TCP as ArduPilot SITL's 5760, serial:///dev/DEVICE:BAUD)")
    ap.add_argument("--api-url", help="API link for MAVSDK-style clients (default udp://127.0.0.1:14540+N)")
    ap.add_argument("--home", type=parse_home, default=Home(), help="home LAT,LON,ALT (deg, deg, m AMSL)")
    ap.add_argument("--speed", type=float, default=1.0, help="simulation speed factor K")
    ap.add_argument("--state-dir", type=Path, help="parameters and flight logs (default ./sitl_state)")
    ap.add_argument("--param", type=parse_param, action="append", default=[], help="NAME=VALUE at start")
    ap.add_argument("--duration", type=float, help="stop after this many wall seconds")
    ap.add_argument("--no-log", action="store_true", help="no flight log")
    ap.add_argument("--scenario", help="fly this vehicle of a scenario (built-in name or YAML) in formation mode")
    ap.add_argument("--vehicle-id", type=int, help="the scenario's vehicle id this process flies (default: sysid)")
    ap.add_argument("--epoch", type=float, help="wall-clock time (time.time()) at which the swarm's sim time is 0")
    ap.add_argument("--bus-listen", default="", help="zenoh endpoints to listen on, comma separated")
    ap.add_argument("--bus-connect", default="", help="zenoh endpoints to connect to, comma separated")
    ap.add_argument("--swarm", default="default", help="swarm name in the bus key space")
    ap.add_argument("--bus-mode", choices=("peer", "client"), default="peer",
                    help="zenoh mode: peer (mesh, default) or client (through a router)")
    ap.add_argument("--lockstep", action="store_true", help="advance on the swarm's shared clock (sitl up --lockstep)")
    ap.add_argument("--start", choices=("air", "ground"),
                    help="air (default): the scenario's initial state, in formation at the epoch (the document's); "
                         "ground: on the ground below it, FORMATION entered from HOLD by a mode command")
    ap.add_argument("--spawn", type=parse_spawn, help="N,E: where the vehicle spawns (m, swarm frame; its home)")
    ap.add_argument("--bus-key", type=Path, help="the swarm's key file (mode 0600): every formation-bus and lockstep "
                                                 "message sealed with its MAC, unsealed ones refused")
    ap.add_argument("--bus-credentials", type=Path,
                    help="the swarm's zenoh credentials directory (sitl credentials): authenticate to the router as "
                         "vehicle-ID by password and, on tls/ endpoints, certificate (needs --bus-mode client)")
    ap.add_argument("--signing-key", type=Path, help="MAVLink 2 signing: a file (mode 0600) holding the passphrase "
                                                     "(key = sha256, as MAVProxy's 'signing key')")
    ap.add_argument("--signing-links", default="gcs,api",
                    help="the links that sign and require signatures (default gcs,api; 'gcs' leaves the API link "
                         "open for MAVSDK, which cannot sign)")
    ap.add_argument("--latency", help="replace every link's latency: DELAY[,jitter=S][,loss=P][,burst=S] "
                                      "(DELAY: seconds or abs_sine:TAU[:OMEGA])")
    ap.add_argument("--law", action="append", default=[], metavar="FILE.py:NAME",
                    help="load this law (a file, or an entry point of vtol_sitl.laws) at start, so that a formation "
                         "of it can be uploaded; repeatable")
    ap.add_argument("--simulator", metavar="tcp://HOST:PORT",
                    help="fly on a simulator speaking PX4's simulator protocol there (sitl plant, Gazebo's or "
                         "jMAVSim's PX4 bridge) instead of the in-process physics; its clock is the simulator's")
    ap.add_argument("--simulator-realtime", action="store_true",
                    help="with --simulator: do not ask for lockstep (the simulator's real time paces the loop)")
    ap.add_argument("--plant", choices=("sim", "rotorpy"), default="sim",
                    help="the in-process physics: this project's (default) or RotorPy 3.0's Hummingbird (the rotorpy "
                         "extra; its body, rotors and 250 Hz unless --param says otherwise)")
    ap.add_argument("--start-file", type=Path,
                    help="initialise until this file exists (a cold start: the swarm's kernels are being compiled): "
                         "serve MAVLink with arming refused, then fly from the epoch it holds")
    ap.add_argument("--kernel-progress", type=Path,
                    help="with --start-file: the zygote's progress reports, for the pre-arm reason")
    args = ap.parse_args(argv)
    if args.instance < 0 or args.instance > 249:
        ap.error("--instance must be in 0..249")
    if not args.scenario:
        # options that only act on a formation member are refused, not ignored
        idle = [opt for opt, val in (("--latency", args.latency), ("--vehicle-id", args.vehicle_id),
                                     ("--lockstep", args.lockstep or None), ("--start", args.start))
                if val is not None]
        if idle:
            ap.error(f"{', '.join(idle)} need --scenario")
    if args.simulator:
        why = ("--spawn: the simulator spawns the vehicle" if args.spawn is not None else
               "--speed: the simulator's clock paces the vehicle" if args.speed != 1.0 else
               "--scenario needs --lockstep (the swarm's clock) on simulators" if args.scenario and not args.lockstep
               else None)
        if why:
            ap.error(f"--simulator: {why}")
        if not any(name == "CTL_RATE_HZ" for name, _ in args.param):
            args.param.append(("CTL_RATE_HZ", 250.0))  # PX4's simulators step at 250 Hz (a scenario: its rate)
    elif args.simulator_realtime:
        ap.error("--simulator-realtime needs --simulator")
    if args.plant == "rotorpy":
        if args.simulator:
            ap.error("--plant rotorpy and --simulator: one plant at a time")
        given = {name for name, _ in args.param}
        # RotorPy's Hummingbird (rotorpy/vehicles/hummingbird_params.py) and a rate its RK45 step affords
        for name, value in ROTORPY_HUMMINGBIRD_PARAMS.items():
            if name not in given:
                args.param.append((name, value))
    for ref in args.law:  # before the vehicle: a formation uploaded before a restart may fly one of them
        try:
            load_law(ref, Path.cwd())
        except ScenarioError as e:
            print(f"autopilot: --law {ref}: {e}", file=sys.stderr)
            return 2
    # a SIGTERM or SIGINT while the vehicle is being set up (sitl down right after sitl up) stops it
    # cleanly once it is built, not half-way with the default action
    early: list[int] = []
    for sig in (signal.SIGTERM, signal.SIGINT):
        signal.signal(sig, lambda signum, _frame: early.append(signum))
    signal.pthread_sigmask(signal.SIG_UNBLOCK, {signal.SIGTERM, signal.SIGINT})  # held since the zygote's fork
    try:
        v = build_vehicle(args.instance, args.sysid, args.gcs_url, args.api_url, args.home, args.speed,
                          args.state_dir, dict(args.param), log=not args.no_log, simulator=args.simulator,
                          simulator_lockstep=not args.simulator_realtime, plant_kind=args.plant)
    except (ValueError, OSError, RuntimeError) as e:
        print(f"autopilot: {e}", file=sys.stderr)
        return 2
    for e in v.params.load_errors:  # in full here; STATUSTEXT carries them too
        print(f"autopilot: {e}", file=sys.stderr)
    links = tuple(x for x in args.signing_links.split(",") if x)
    stored = v.state_dir / SIGNING_KEY_FILE
    try:
        if set(links) - {"gcs", "api"}:
            raise ValueError(f"--signing-links: gcs and/or api, got {args.signing_links!r}")
        key_file = args.signing_key or (stored if stored.is_file() else None)
        v.server.enable_signing(SigningKey.from_file(key_file) if key_file else None, links)
    except (ValueError, OSError) as e:
        v.close()
        print(f"autopilot: {e}", file=sys.stderr)
        return 2
    if args.param:
        ok, why = v.pre_arm_ok()
        if not ok:
            # the stored parameters stay as they were: overrides that cannot fly are not persisted
            v.params.path = None
            v.close()
            print(f"autopilot: --param {' '.join(f'{n}={x:g}' for n, x in args.param)} fails the pre-arm check: "
                  f"{why}; nothing saved", file=sys.stderr)
            return 2
    if args.start_file is not None:
        if early:
            v.close()
            return 0
        for sig in (signal.SIGTERM, signal.SIGINT):
            signal.signal(sig, v.stop)
        v.say(MAV_SEVERITY_NOTICE, "initialising: compiling the flight kernels")
        start = run_initialising(v, args.start_file, args.kernel_progress)
        if start is None:  # stopped while it initialised
            v.close()
            return 0
        if start.get("epoch") is not None:
            args.epoch = float(start["epoch"])
    # a swarm member: one clock from the epoch, and bus endpoints for a formation uploaded later
    v.epoch = args.epoch
    try:
        bus_key = Secret.from_file(args.bus_key) if args.bus_key else None
        if args.bus_credentials is not None:
            if args.bus_mode != "client":
                raise ValueError("--bus-credentials authenticate to a router: they need --bus-mode client")
            vid = args.vehicle_id if args.vehicle_id is not None else v.sysid  # the id the bus publishes
            BusCredentials(args.bus_credentials, vehicle_identity(vid)).check(
                [e for e in args.bus_listen.split(",") if e], [e for e in args.bus_connect.split(",") if e])
    except (ValueError, OSError) as e:
        v.close()
        print(f"autopilot: {e}", file=sys.stderr)
        return 2
    v.member.endpoints = BusEndpoints([e for e in args.bus_listen.split(",") if e],
                                      [e for e in args.bus_connect.split(",") if e], args.swarm, args.bus_mode,
                                      bus_key, args.bus_credentials)
    if not args.scenario:  # a formation uploaded before a restart is flown again
        note = v.formation.resume()
        if note:
            print(f"autopilot: {note}", file=sys.stderr)
    if args.spawn is not None:
        if args.scenario:
            print("autopilot: --spawn is for a vehicle without --scenario (a formation spawns its own)",
                  file=sys.stderr)
            v.close()
            return 2
        v.place_at_home(np.array([args.spawn[0], args.spawn[1], 0.0]))
    if args.scenario:
        try:
            scn = load_scenario(args.scenario, latency=args.latency)
            bad = [x for x in scn.verdicts if not x.passed]
            if bad:
                raise ValueError(f"scenario refused: {bad[0].equation}: {bad[0].detail}")
            vid = args.vehicle_id if args.vehicle_id is not None else v.sysid
            v.formation.setup_formation(scn, vid, epoch=args.epoch, start=args.start or "air")
        except (ScenarioError, ValueError) as e:
            print(f"autopilot: {e}", file=sys.stderr)
            v.close()
            return 2
    signal.signal(signal.SIGTERM, v.stop)
    signal.signal(signal.SIGINT, v.stop)
    if early:
        v.stop()
    gcs, api = v.links
    print(f"autopilot instance {v.instance} sysid {v.sysid}: gcs link {_link_text(gcs)}, api link {_link_text(api)}, "
          f"speed {v.speed:g}x, log {v.log_path}"
          + (f", signed links: {', '.join(v.signed_links)}" if v.signing_key else ""), flush=True)
    if args.lockstep:
        if v.member.bus is None:
            print("autopilot: --lockstep needs --scenario", file=sys.stderr)
            v.close()
            return 2
        if args.start not in (None, "air"):
            print("autopilot: --lockstep flies the scenario from its initial state (--start air)", file=sys.stderr)
            v.close()
            return 2
        try:
            run_lockstep(v)
        except SimulatorLost as e:
            print(f"autopilot: simulator lost: {e}", file=sys.stderr)
            v.close()
            return 1
    elif args.simulator:
        run_simulated(v, args.duration)
    else:
        run_realtime(v, args.duration)
    return 0


if __name__ == "__main__":  # python -m sim.swarm.vehicle_process (what the launcher starts)
    sys.exit(main())
