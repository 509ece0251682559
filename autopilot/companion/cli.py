"""``autopilot-companion``: the document's formation law on a companion computer, flying the vehicle
behind a MAVLink connection string through OFFBOARD attitude and thrust setpoints.

    autopilot-companion --connect udpin://127.0.0.1:14540 --formation thesis-6.1 --id 1 \\
        --epoch T --bus-listen tcp/127.0.0.1:7501 --bus-connect tcp/127.0.0.1:7500

Composition root: the connection, the bus session (:class:`autopilot.swarm.bus.FormationBus`), the
clock and the loop; the flying is :class:`autopilot.companion.companion.Companion`'s.
"""

from __future__ import annotations

import os

os.environ.setdefault("OPENBLAS_NUM_THREADS", "1")  # as the vehicle process: the kernels are 3x3
os.environ.setdefault("OMP_NUM_THREADS", "1")

import argparse
import json
import select
import sys
import time
from pathlib import Path

from autopilot.cli_args import parse_param, stop_on_signals
from autopilot.flight.member import BusEndpoints
from autopilot.flight.params import write_durably
from autopilot.scenario import ScenarioError, load_scenario
from autopilot.swarm.auth import Secret

from .companion import Companion, CompanionSetup, member_params, takeoff_altitude
from .link import VehicleConnection

LOOP_WAKE_S = 0.01  # the loop wakes at least this often (a sample arriving wakes it earlier)


def _open_bus(*args, **kwargs):
    from autopilot.swarm.bus import FormationBus

    return FormationBus(*args, **kwargs)


def _triple(s: str) -> tuple[float, float, float]:
    try:
        n, e, d = (float(v) for v in s.split(","))
    except ValueError:
        raise argparse.ArgumentTypeError(f"expected N,E,D in metres, got {s!r}") from None
    return n, e, d


def main(argv: list[str] | None = None) -> int:
    sys.setswitchinterval(0.0005)  # the bus callbacks' thread gets the GIL within 0.5 ms (as a vehicle)
    ap = argparse.ArgumentParser(prog="autopilot-companion",
                                 description="fly a formation law on a PX4-style vehicle through OFFBOARD attitude "
                                             "setpoints, neighbours over the Zenoh bus")
    ap.add_argument("--connect", required=True,
                    help="the vehicle: a MAVLink connection string (udpin://127.0.0.1:14540 for PX4 SITL's or this "
                         "project's API link, udpout://HOST:PORT, tcp://HOST:PORT, serial:///dev/ttyACM0:921600)")
    ap.add_argument("--formation", required=True, help="the formation: a built-in scenario name or a YAML file")
    ap.add_argument("--id", type=int, required=True, help="this vehicle's id in the formation")
    ap.add_argument("--sysid", type=int, help="the vehicle's MAVLink system id (default: the first autopilot heard)")
    ap.add_argument("--epoch", type=float, help="the swarm's clock: time.time() at its time 0 (default: now; every "
                                                "companion of a formation must be given the same)")
    ap.add_argument("--start-at", type=float, default=0.0,
                    help="the formation's start on the swarm's clock (s): the law's reference time 0 (default 0)")
    ap.add_argument("--takeoff-alt", type=float,
                    help="take off to this height above home (m; default: the vehicle's initial height in the "
                         "document's flight, lifted as sitl up lifts it)")
    ap.add_argument("--no-takeoff", action="store_true", help="the vehicle is flying already: no arming or takeoff")
    ap.add_argument("--local-offset", type=_triple, default=(0.0, 0.0, 0.0), metavar="N,E,D",
                    help="the vehicle's local origin in the formation's frame (PX4 SITL multi-vehicle: each "
                         "instance's spawn point; default 0,0,0)")
    ap.add_argument("--hover-thrust", type=float, help="normalised hover thrust (default: the vehicle's MPC_THR_HOVER)")
    ap.add_argument("--latency", help="replace every link's latency (as sitl up --latency)")
    ap.add_argument("--bus-listen", default="", help="zenoh endpoints to listen on, comma separated")
    ap.add_argument("--bus-connect", default="", help="zenoh endpoints to connect to, comma separated")
    ap.add_argument("--bus-mode", choices=("peer", "client"), default="peer")
    ap.add_argument("--bus-key", type=Path, help="the swarm's key file (mode 0600): every bus message sealed")
    ap.add_argument("--swarm", default="default", help="swarm name in the bus key space")
    ap.add_argument("--param", type=parse_param, action="append", default=[],
                    help="FORM_NB_STALE_T=S or FORM_NB_LOST_T=S (the link states' thresholds)")
    ap.add_argument("--state-dir", type=Path, help="write STATE_DIR/vehicle-ID/companion.json at exit")
    ap.add_argument("--duration", type=float, help="stop (handing the vehicle back to HOLD) after this many wall s")
    args = ap.parse_args(argv)

    try:
        scn = load_scenario(args.formation, latency=args.latency)
        bad = [v for v in scn.verdicts if not v.passed]
        if bad:
            raise ValueError(f"formation {scn.name} refused: {bad[0].equation}: {bad[0].detail}")
        if scn.rigid_body:
            raise ValueError(f"{scn.name} is a rigid-body formation (Chapter 3): no thrust to command")
        if args.id not in [v.vid for v in scn.vehicles]:
            raise ValueError(f"vehicle id {args.id} is not in {scn.name}")
        if args.hover_thrust is not None and not 0.05 <= args.hover_thrust <= 0.95:
            raise ValueError(f"--hover-thrust {args.hover_thrust:g}: expected 0.05..0.95")
        params = member_params(dict(args.param))
        alt = None if args.no_takeoff else (args.takeoff_alt if args.takeoff_alt is not None
                                            else takeoff_altitude(scn, args.id))
        if alt is not None and not 0.5 <= alt <= 100.0:
            raise ValueError(f"takeoff altitude {alt:g} m: expected 0.5..100 (--takeoff-alt)")
        key = Secret.from_file(args.bus_key) if args.bus_key else None
    except (ScenarioError, ValueError, OSError) as e:
        print(f"autopilot-companion: {e}", file=sys.stderr)
        return 2
    epoch = args.epoch if args.epoch is not None else time.time()
    endpoints = BusEndpoints([e for e in args.bus_listen.split(",") if e],
                             [e for e in args.bus_connect.split(",") if e], args.swarm, args.bus_mode, key)
    setup = CompanionSetup(scn, args.id, epoch, args.start_at, alt, args.local_offset, args.hover_thrust, params,
                           endpoints)

    def say(text: str) -> None:
        print(f"companion {args.id}: {text}", flush=True)

    companion = Companion(VehicleConnection(args.connect, args.sysid), setup, _open_bus, time.time, time.monotonic,
                          say)
    stopped = stop_on_signals()
    try:
        companion.start()
    except (ValueError, OSError, ConnectionError) as e:
        print(f"autopilot-companion: {e}", file=sys.stderr)
        companion.close()
        return 2
    say(f"{scn.name} vehicle {args.id}, law {scn.law.name} at {scn.control_rate_hz:g} Hz; vehicle at {args.connect}"
        + (f", takeoff to {alt:g} m" if alt is not None else "") + f", start at t = {args.start_at:g} s")
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while not companion.done:
            if stopped() or (end is not None and time.monotonic() >= end):
                companion.stop()
                break
            companion.tick()
            fd = companion.conn.fileno()
            try:
                select.select([fd] if fd >= 0 else [], [], [], LOOP_WAKE_S)
            except InterruptedError:
                pass
    finally:
        report = companion.report()
        companion.close()
        if args.state_dir is not None:
            out = args.state_dir / f"vehicle-{args.id}" / "companion.json"
            out.parent.mkdir(parents=True, exist_ok=True)
            write_durably(out, json.dumps(report, indent=1))
    return 0 if companion.ok else 1


if __name__ == "__main__":
    sys.exit(main())
