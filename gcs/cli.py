"""``gcs`` command line: the ground station of a swarm.

    gcs vehicles [--wait S] [--json]              every vehicle heard on the ground-station port
    gcs arm|disarm|land|rtl (--sysid N ... | --all)
    gcs takeoff [ALT] (--sysid N | --all)
    gcs mode NAME (--sysid N | --all)            HOLD, FORMATION, LAND, RTL, MISSION, OFFBOARD, ...
    gcs goto (--ned N E D | --geo LAT LON ALT) --sysid N
    gcs param list|get NAME|set NAME VALUE (--sysid N | --all)
    gcs watch [--formation FILE] [--once|--json]  live view: vehicles, formation error per link, latency
    gcs record FILE.tlog [--seconds S]           a standard MAVLink telemetry log
    gcs plot FILE.tlog [--formation FILE]         PNG: 3-D trajectories, formation and velocity error
    gcs formation check FILE                      a formation or scenario file against its theorem
    gcs formation upload FILE                     deliver it to every vehicle: all commit or none does
    gcs formation start|stop [--delay S]          in or out of FORMATION at one common time

Every command waits for COMMAND_ACK from each vehicle, resending up to --retries times, and prints
the result per vehicle; the exit code is 0 only if every vehicle accepted.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from pathlib import Path

from autopilot.cli_args import stop_on_signals


def _link(args: argparse.Namespace, recorder=None):
    from .link import GroundLink

    key = None
    if getattr(args, "signing_key", None):
        from autopilot.mavlink.signing import SigningKey

        try:
            key = SigningKey.from_file(Path(args.signing_key))
        except (ValueError, OSError) as e:
            raise SystemExit(f"gcs: {e}") from None
    connect = getattr(args, "connect", None)
    try:
        return GroundLink(args.port, recorder=recorder, signing_key=key, connect=connect)
    except ValueError as e:
        raise SystemExit(f"gcs: {e}") from None
    except OSError as e:
        where = connect or f"udpin://127.0.0.1:{args.port}"
        raise SystemExit(f"gcs: cannot open {where}: {e} (another ground station?)") from None


# --all: a vehicle in real time heartbeats once a second, so this long after the last new one was
# heard every live one has been too
ALL_SETTLE_S = 1.5


def _targets(link, args: argparse.Namespace) -> list[int]:
    """Discover, then the vehicles the command is for (--sysid list or --all); exits if one is missing."""
    want = None if getattr(args, "all", False) or not getattr(args, "sysid", None) else set(args.sysid)
    link.discover(args.wait, want=want, settle_s=ALL_SETTLE_S)
    if want is None:
        if not getattr(args, "all", False):
            raise SystemExit("gcs: say which vehicles: --sysid N [N ...] or --all")
        ids = sorted(link.vehicles)
        if not ids:
            raise SystemExit(f"gcs: no vehicle heard on 127.0.0.1:{args.port} in {args.wait:g} s")
        return ids
    missing = sorted(want - set(link.vehicles))
    if missing:
        raise SystemExit(f"gcs: vehicle(s) {missing} not heard on 127.0.0.1:{args.port} in {args.wait:g} s "
                         f"(heard: {sorted(link.vehicles) or 'none'})")
    return sorted(want)


def _cmd_vehicles(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    link = _link(args)
    try:
        link.discover(args.wait, settle_s=ALL_SETTLE_S)
        vs = [link.vehicles[k] for k in sorted(link.vehicles)]
        if args.json:
            print(json.dumps([v.as_dict() for v in vs], indent=1))
            return 0 if vs else 1
        t = Table(title=f"vehicles heard on 127.0.0.1:{link.port}")
        for col in ("sysid", "mode", "armed", "landed", "N (m)", "E (m)", "D (m)", "battery", "link", "lost"):
            t.add_column(col, justify="right" if col not in ("mode", "landed") else "left")
        for v in vs:
            p = v.pos_ned_m or (math.nan,) * 3
            t.add_row(str(v.sysid), v.mode, "yes" if v.armed else "no", v.landed, *(f"{x:.2f}" for x in p),
                      "?" if v.battery_pct is None else f"{v.battery_pct} %", f"{100 * v.link_quality:.1f} %",
                      str(v.lost))
        Console().print(t)
        if not vs:
            print(f"no vehicle heard in {args.wait:g} s")
        return 0 if vs else 1
    finally:
        link.close()


def _print_results(name: str, results: dict) -> int:
    from .link import result_name

    ok = True
    for sysid in sorted(results):
        res, text, attempts = results[sysid]
        accepted = res == 0
        ok &= accepted
        extra = f" ({text})" if text else ""
        tries = f" after {attempts} tries" if attempts > 1 else ""
        print(f"vehicle {sysid}: {name} {result_name(res)}{extra}{tries}")
    return 0 if ok else 1


def _cmd_command(args: argparse.Namespace) -> int:
    from autopilot.dialect import vtol_formation as m

    from .link import mode_by_name

    nan = math.nan
    cmd = args.command
    use_int = False
    if cmd == "arm":
        c, p = m.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]
    elif cmd == "disarm":
        c, p = m.MAV_CMD_COMPONENT_ARM_DISARM, [0.0, 21196.0 if args.force else 0.0]
    elif cmd == "takeoff":
        if args.alt is not None and not (0.5 <= args.alt <= 1000):
            raise SystemExit("gcs: takeoff altitude must be within 0.5..1000 m")
        # PX4: param7 is AMSL; our vehicles (like MAVProxy's) also take a height below home's AMSL
        c, p = m.MAV_CMD_NAV_TAKEOFF, [nan] * 6 + [nan if args.alt is None else float(args.alt)]
    elif cmd == "land":
        c, p = m.MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, nan, nan, nan, nan]
    elif cmd == "rtl":
        c, p = m.MAV_CMD_NAV_RETURN_TO_LAUNCH, []
    elif cmd == "mode":
        try:
            main, sub = mode_by_name(args.name)
        except ValueError as e:
            raise SystemExit(f"gcs: {e}") from None
        c, p = m.MAV_CMD_DO_SET_MODE, [float(m.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED), float(main), float(sub)]
    else:
        raise SystemExit(f"gcs: unknown command {cmd}")
    link = _link(args)
    try:
        ids = _targets(link, args)
        results = link.commands(ids, c, p, retries=args.retries, timeout_s=args.timeout, use_int=use_int)
        return _print_results(cmd if cmd != "mode" else f"mode {args.name.upper()}", results)
    finally:
        link.close()


def _cmd_goto(args: argparse.Namespace) -> int:
    from autopilot.dialect import vtol_formation as m
    from autopilot.mavlink.geodesy import Home

    link = _link(args)
    try:
        ids = _targets(link, args)
        end = time.monotonic() + args.wait
        while time.monotonic() < end and any(link.vehicles[s].lat_deg is None or link.vehicles[s].pos_ned_m is None
                                              for s in ids):
            link.poll(0.05)
        results = {}
        for s in ids:
            v = link.vehicles[s]
            if args.geo:
                lat, lon, alt = args.geo
            else:
                if v.lat_deg is None or v.pos_ned_m is None:
                    results[s] = (None, "no position heard", 0)
                    continue
                # the local frame's origin from one point known in both frames (flat earth near it)
                origin = Home(v.lat_deg, v.lon_deg, v.alt_m + v.pos_ned_m[2])
                for _ in range(3):
                    n0, e0, _d = origin.to_ned(v.lat_deg, v.lon_deg, origin.alt_m)
                    dn, de = v.pos_ned_m[0] - n0, v.pos_ned_m[1] - e0
                    lat0, lon0, _a = origin.to_geodetic(-dn, -de, 0.0)
                    origin = Home(lat0, lon0, origin.alt_m)
                lat, lon, alt = origin.to_geodetic(*args.ned)
            r = link.commands([s], m.MAV_CMD_DO_REPOSITION, [-1.0, 1.0, 0.0, math.nan, lat * 1e7, lon * 1e7, alt],
                              retries=args.retries, timeout_s=args.timeout, use_int=True)
            results.update(r)
        return _print_results("goto", results)
    finally:
        link.close()


def _cmd_param(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from .params import exchange, read_all

    link = _link(args)
    try:
        ids = _targets(link, args)
        if args.action == "list":
            tables = {s: read_all(link, s, args.timeout, args.retries) for s in ids}
            if args.json:
                print(json.dumps({str(s): v for s, v in tables.items()}, indent=1))
            else:
                names = sorted(set().union(*[set(v) for v in tables.values()]))
                t = Table(title="parameters")
                t.add_column("name")
                for s in ids:
                    t.add_column(f"vehicle {s}", justify="right")
                for n in names:
                    t.add_row(n, *(f"{tables[s][n]:g}" if n in tables[s] else "-" for s in ids))
                Console().print(t)
            return 0 if all(tables.values()) else 1
        ok = True
        for s in ids:
            if args.action == "get":
                v, _ = exchange(link, s, args.name, None, args.timeout, args.retries)
                ok &= v is not None
                print(f"vehicle {s}: {args.name} = {'no answer' if v is None else f'{v:g}'}")
            else:
                v, why = exchange(link, s, args.name, args.value, args.timeout, args.retries)
                if v is None:
                    ok = False
                    print(f"vehicle {s}: {args.name} no answer")
                elif abs(v - args.value) <= 1e-6 * max(1.0, abs(args.value)):
                    print(f"vehicle {s}: {args.name} = {v:g} (set)")
                else:
                    ok = False
                    print(f"vehicle {s}: {args.name} refused, kept {v:g}" + (f": {why}" if why else ""))
        return 0 if ok else 1
    finally:
        link.close()


def _cmd_record(args: argparse.Namespace) -> int:
    """A .tlog: each MAVLink frame as it arrived, after its time (:func:`gcs.link.tlog_entry`)."""
    from .link import tlog_entry

    out = Path(args.file)
    out.parent.mkdir(parents=True, exist_ok=True)
    f = out.open("wb")
    n = {"packets": 0}

    def record(t: float, data: bytes) -> None:
        f.write(tlog_entry(t, data))
        n["packets"] += 1

    link = _link(args, recorder=record)
    stopped = stop_on_signals()
    end = None if args.seconds is None else time.monotonic() + args.seconds
    try:
        while not stopped() and (end is None or time.monotonic() < end):
            link.poll(0.1)
            f.flush()
    finally:
        link.close()
        f.close()
    print(f"recorded {n['packets']} packets from {len(link.vehicles)} vehicle(s) to {out}")
    return 0


def _cmd_formation_upload(args: argparse.Namespace) -> int:
    from autopilot.scenario import ScenarioError, load_scenario
    from autopilot.scenario.files import upload_text

    from .check import suggested_changes
    from .formation import upload

    try:
        scn = load_scenario(args.file)
    except ScenarioError as e:
        print(f"refused, nothing uploaded: {e}")
        return 2
    bad = [v for v in scn.verdicts if not v.passed]
    if bad:
        for v in bad:
            print(f"refused, nothing uploaded: {v.equation}: {v.detail}")
        sug = suggested_changes(args.file)
        if sug:
            print("nearest gains that pass: " + ", ".join(f"{k} = {v:.4g} (was {g0:g})" for k, (v, g0) in sug.items()))
        return 2
    # the file's law by name, with the version of its code here (the vehicles refuse another version)
    text = upload_text(scn)
    ids = [v.vid for v in scn.vehicles]
    link = _link(args)
    try:
        link.discover(args.wait, want=set(ids))
        missing = [s for s in ids if s not in link.vehicles]
        if missing:
            print(f"refused, nothing uploaded: vehicle(s) {missing} of {scn.name} are not there "
                  f"(heard: {sorted(link.vehicles) or 'none'})")
            return 2
        out = upload(link, text, ids, timeout_s=args.timeout, retries=args.retries)
        for s in sorted(out.per_vehicle):
            print(f"vehicle {s}: {out.per_vehicle[s]}")
        print(f"{'uploaded' if out.ok else 'NOT uploaded'}: {scn.name} version {out.version} to {len(ids)} vehicles "
              f"in {out.seconds:.2f} s")
        return 0 if out.ok else 1
    finally:
        link.close()


def _cmd_formation_switch(args: argparse.Namespace) -> int:
    from .formation import switch

    link = _link(args)
    try:
        ids = _targets(link, args)
        out = switch(link, ids, args.action == "start", args.delay, args.timeout, args.retries)
        for s in sorted(out.per_vehicle):
            print(f"vehicle {s}: {args.action} {out.per_vehicle[s]}")
        print(f"formation {args.action}: {'all accepted' if out.ok else 'CALLED OFF'}")
        return 0 if out.ok else 1
    finally:
        link.close()


def _cmd_plot(args: argparse.Namespace) -> int:
    from .plot import plot

    scn = None
    if args.formation:
        from autopilot.scenario import ScenarioError, load_scenario

        try:
            scn = load_scenario(args.formation)
        except ScenarioError as e:
            raise SystemExit(f"gcs: {e}") from None
    tlog = Path(args.file)
    try:
        files = plot(tlog, Path(args.out) if args.out else tlog.with_suffix(""), scn)
    except (OSError, ValueError) as e:
        raise SystemExit(f"gcs: {e}") from None
    print("wrote " + ", ".join(str(f) for f in files))
    return 0


def _cmd_watch(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.live import Live

    from .watch import formation_status, render

    scn = None
    if args.formation:
        from autopilot.scenario import ScenarioError, load_scenario

        try:
            scn = load_scenario(args.formation)
        except ScenarioError as e:
            raise SystemExit(f"gcs: {e}") from None
    latency: dict[int, float] = {}

    def on_msg(msg) -> None:
        if msg.get_type() == "NAMED_VALUE_FLOAT" and msg.name == "BUS_P99_MS":
            latency[msg.get_srcSystem()] = msg.value

    link = _link(args)
    link.add_handler(on_msg)
    try:
        link.discover(args.wait)
        if args.once or args.json:
            if args.json:
                out = {"vehicles": [link.vehicles[k].as_dict() for k in sorted(link.vehicles)],
                       "bus_p99_ms": {str(k): v for k, v in latency.items()}}
                if scn is not None:
                    out["formation"] = formation_status(link.vehicles, scn)
                print(json.dumps(out, indent=1))
            else:
                Console().print(render(link.vehicles, scn, latency))
            return 0 if link.vehicles else 1
        end = None if args.seconds is None else time.monotonic() + args.seconds
        with Live(render(link.vehicles, scn, latency), refresh_per_second=4) as live:
            try:
                while end is None or time.monotonic() < end:
                    t_next = time.monotonic() + args.interval
                    while time.monotonic() < t_next:
                        link.poll(0.05)
                    live.update(render(link.vehicles, scn, latency))
            except KeyboardInterrupt:
                pass
        return 0
    finally:
        link.close()


def _cmd_signing(args: argparse.Namespace) -> int:
    import secrets

    from autopilot.mavlink.signing import SigningKey, timestamp_now
    from autopilot.swarm.auth import write_key_file

    if args.action == "keygen":
        path = Path(args.file)
        if path.exists():
            raise SystemExit(f"gcs: {path} exists (a key is not overwritten)")
        write_key_file(path, secrets.token_urlsafe(32))
        print(f"wrote a new signing passphrase to {path} (mode 0600); give it to the vehicle with "
              f"'autopilot --signing-key {path}' or 'gcs signing setup {path}', to MAVProxy with 'signing key'")
        return 0
    try:
        key = SigningKey.from_file(Path(args.file))
    except (ValueError, OSError) as e:
        raise SystemExit(f"gcs: {e}") from None
    link = _link(args)
    sysids = _targets(link, args)
    for s in sysids:
        link.send(s, link.mav.setup_signing_encode(s, 1, list(key.secret), timestamp_now()))
    print(f"SETUP_SIGNING sent to {', '.join(map(str, sysids))}: use --signing-key {args.file} from now on")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="gcs", description="VTOL formation ground station")
    parser.add_argument("--port", type=int, default=14550, help="ground-station UDP port on 127.0.0.1 (udpin)")
    parser.add_argument("--connect", metavar="URL",
                        help="a MAVLink connection string instead of --port, as MAVSDK and MAVProxy take them: "
                             "udpin://HOST:PORT, udpout://HOST:PORT, tcp://HOST:PORT, tcpin://HOST:PORT, "
                             "serial:///dev/ttyUSB0:57600")
    parser.add_argument("--signing-key", help="MAVLink 2 signing: a file (mode 0600) holding the passphrase")
    sub = parser.add_subparsers(dest="command", required=True)

    def common(p: argparse.ArgumentParser, targets: bool = True) -> None:
        p.add_argument("--wait", type=float, default=3.0,
                       help="at most this many seconds to listen for the vehicles first (--all: until "
                            f"{ALL_SETTLE_S:g} s after the last new one was heard, a heartbeat period and a margin)")
        p.add_argument("--retries", type=int, default=3)
        p.add_argument("--timeout", type=float, default=1.0, help="seconds to wait for each answer")
        if targets:
            p.add_argument("--sysid", type=int, nargs="+", help="the vehicles' system ids")
            p.add_argument("--all", action="store_true", help="every vehicle heard")

    vh = sub.add_parser("vehicles", help="list every vehicle heard")
    vh.add_argument("--wait", type=float, default=3.0,
                    help=f"at most this many seconds to listen ({ALL_SETTLE_S:g} s after the last new vehicle heard)")
    vh.add_argument("--json", action="store_true")
    for name in ("arm", "disarm", "land", "rtl"):
        common(sub.add_parser(name, help=f"{name} one vehicle or all"))
    sub.choices["disarm"].add_argument("--force", action="store_true", help="disarm in the air (PX4's 21196)")
    to = sub.add_parser("takeoff", help="take off to ALT metres above home (default MIS_TAKEOFF_ALT)")
    to.add_argument("alt", type=float, nargs="?")
    common(to)
    mo = sub.add_parser("mode", help="switch mode: HOLD, FORMATION, LAND, RTL, MISSION, OFFBOARD, TAKEOFF, READY")
    mo.add_argument("name")
    common(mo)
    go = sub.add_parser("goto", help="fly to a point and hold there (DO_REPOSITION)")
    where = go.add_mutually_exclusive_group(required=True)
    where.add_argument("--ned", type=float, nargs=3, metavar=("N", "E", "D"), help="local NED metres")
    where.add_argument("--geo", type=float, nargs=3, metavar=("LAT", "LON", "ALT"), help="degrees, metres AMSL")
    common(go)
    pa = sub.add_parser("param", help="parameters of one vehicle or all")
    psub = pa.add_subparsers(dest="action", required=True)
    pl = psub.add_parser("list")
    pl.add_argument("--json", action="store_true")
    common(pl)
    pg = psub.add_parser("get")
    pg.add_argument("name")
    common(pg)
    ps = psub.add_parser("set")
    ps.add_argument("name")
    ps.add_argument("value", type=float)
    common(ps)
    wa = sub.add_parser("watch", help="live view of the swarm (and of a formation's errors with --formation)")
    wa.add_argument("--formation", help="formation or scenario file (or built-in name) to measure against")
    wa.add_argument("--wait", type=float, default=2.0, help="seconds to listen before the first frame")
    wa.add_argument("--interval", type=float, default=0.5, help="seconds between frames")
    wa.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")
    wa.add_argument("--once", action="store_true", help="print one frame and exit")
    wa.add_argument("--json", action="store_true", help="one frame as JSON")
    pl2 = sub.add_parser("plot", help="PNG plots of a .tlog (trajectories; formation error with --formation)")
    pl2.add_argument("file")
    pl2.add_argument("--formation", help="formation file (or built-in name) for the error plots")
    pl2.add_argument("--out", help="directory (default: next to the log)")
    rec = sub.add_parser("record", help="write a MAVLink telemetry log (.tlog) of everything heard")
    rec.add_argument("file")
    rec.add_argument("--seconds", type=float, help="stop after this long (default: Ctrl-C)")
    fm = sub.add_parser("formation", help="formation files")
    fsub = fm.add_subparsers(dest="action", required=True)
    ck = fsub.add_parser("check", help="check a formation/scenario file against its theorem's conditions")
    ck.add_argument("file")
    ck.add_argument("--json", action="store_true", help="machine-readable verdicts")
    up = fsub.add_parser("upload", help="check, then deliver a formation to every vehicle (all or none)")
    up.add_argument("file")
    common(up, targets=False)
    for name in ("start", "stop"):
        sp = fsub.add_parser(name, help=f"{name} formation flight on every vehicle at one common time")
        sp.add_argument("--delay", type=float, default=2.0, help="seconds from now (wall clock)")
        common(sp)
    sg = sub.add_parser("signing", help="MAVLink 2 signing keys")
    ssub = sg.add_subparsers(dest="action", required=True)
    kg = ssub.add_parser("keygen", help="write a new random passphrase to FILE (mode 0600)")
    kg.add_argument("file")
    st = ssub.add_parser("setup", help="send SETUP_SIGNING with FILE's key to vehicles (disarmed, unsigned ones "
                                       "or signed with --signing-key)")
    st.add_argument("file")
    common(st)
    args = parser.parse_args(argv)
    if args.command == "signing":
        return _cmd_signing(args)
    if args.command == "formation" and args.action == "check":
        from .check import cmd_formation_check

        return cmd_formation_check(args)
    if args.command == "formation" and args.action == "upload":
        return _cmd_formation_upload(args)
    if args.command == "formation" and args.action in ("start", "stop"):
        if not args.sysid:  # start/stop concern the whole swarm unless told otherwise
            args.all = True
        return _cmd_formation_switch(args)
    if args.command == "vehicles":
        return _cmd_vehicles(args)
    if args.command in ("arm", "disarm", "takeoff", "land", "rtl", "mode"):
        return _cmd_command(args)
    if args.command == "goto":
        return _cmd_goto(args)
    if args.command == "param":
        if args.action == "set" and not math.isfinite(args.value):
            raise SystemExit("gcs: a parameter value must be finite")
        return _cmd_param(args)
    if args.command == "record":
        return _cmd_record(args)
    if args.command == "watch":
        return _cmd_watch(args)
    if args.command == "plot":
        return _cmd_plot(args)
    parser.error("unknown command")
    return 2


if __name__ == "__main__":
    sys.exit(main())
