"""``sitl demo``: the whole product in one command, on loopback with embedded defaults.

Four vehicle processes (real UDP MAVLink, Zenoh peers on 127.0.0.1), the ground station takes them
off, uploads the document's square with the Chapter 6 latencies of Table 6.1 (Theorem 6.1,
Section 6.6), starts formation flight at one common time, shows the live view, stops, lands, and
leaves a report: report.json (figures), flight.tlog (MAVLink telemetry log), PNG plots.
"""

from __future__ import annotations

import json
import socket
import time
from pathlib import Path

import numpy as np

FORMATION = "thesis-6.1"


def _free_port(preferred: int) -> int:
    for port in (preferred, 0):
        s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
        try:
            s.bind(("127.0.0.1", port))
            return s.getsockname()[1]
        except OSError:
            continue
        finally:
            s.close()
    raise OSError("no free UDP port")


def run_demo(out: Path, speed: float = 2.0, fly_s: float = 40.0, live: bool = True) -> dict:
    from rich.console import Console
    from rich.live import Live

    from autopilot.dialect import vtol_formation as m
    from autopilot.scenario import builtin_path, load_scenario
    from gcs.formation import switch, upload
    from gcs.link import GroundLink, tlog_entry
    from gcs.plot import formation_errors, plot, read_tracks
    from gcs.watch import render

    from .swarm.launcher import start_swarm, stop_pids

    console = Console()
    out.mkdir(parents=True, exist_ok=True)
    scn = load_scenario(FORMATION)
    port = _free_port(14550)
    tlog = (out / "flight.tlog").open("wb")
    link = GroundLink(port, recorder=lambda t, data: tlog.write(tlog_entry(t, data)))
    console.print(f"[bold]sitl demo[/]: 4 vehicles, {scn.name} ({scn.description}), speed {speed:g}x, "
                  f"ground station on udp 127.0.0.1:{port}")
    members, procs, epoch = start_swarm(4, out / "state", None, speed, swarm="demo", gcs_port=port,
                                        api_base=14540, log=True)
    report: dict = {"formation": scn.name, "speed": speed}
    try:
        while time.time() < epoch + 0.5:
            link.poll(0.05)
        ids = [mb.sysid for mb in members]
        link.discover(15.0, want=set(ids))
        res = upload(link, builtin_path(FORMATION).read_text(), ids)
        console.print(f"upload: {'ok' if res.ok else 'FAILED'} in {res.seconds:.2f} s, version {res.version}")
        if not res.ok:
            raise RuntimeError(f"upload failed: {res.per_vehicle}")
        report["upload_s"] = res.seconds
        for name, cmd, p in (("arm", m.MAV_CMD_COMPONENT_ARM_DISARM, [1.0]),
                             ("takeoff", m.MAV_CMD_NAV_TAKEOFF, [float("nan")] * 6 + [3.0])):
            r = link.commands(ids, cmd, p)
            if any(v[0] != m.MAV_RESULT_ACCEPTED for v in r.values()):
                raise RuntimeError(f"{name} refused: {r}")
        end = time.monotonic() + 30.0
        while time.monotonic() < end and any(link.vehicles[s].mode != "HOLD" for s in ids):
            link.poll(0.1)
        console.print("all four in HOLD at 3 m: starting formation flight")
        sw = switch(link, ids, True, delay_s=1.0)
        if not sw.ok:
            raise RuntimeError(f"start refused: {sw.per_vehicle}")
        t_start = time.time() + 1.0
        end = time.monotonic() + 1.0 + fly_s / speed
        latency: dict[int, float] = {}
        link.add_handler(lambda msg: latency.__setitem__(msg.get_srcSystem(), msg.value)
                         if msg.get_type() == "NAMED_VALUE_FLOAT" and msg.name == "BUS_P99_MS" else None)
        if live:
            with Live(render(link.vehicles, scn, latency), console=console, refresh_per_second=4) as lv:
                while time.monotonic() < end:
                    link.poll(0.25)
                    lv.update(render(link.vehicles, scn, latency))
        else:
            while time.monotonic() < end:
                link.poll(0.25)
        switch(link, ids, False, delay_s=0.2)
        time.sleep(0.5)
        r = link.commands(ids, m.MAV_CMD_NAV_LAND, [0.0, 0.0, 0.0, float("nan")] + [float("nan")] * 3)
        end = time.monotonic() + 40.0
        while time.monotonic() < end and any(link.vehicles[s].landed != "on ground" for s in ids):
            link.poll(0.1)
        report["landed"] = all(link.vehicles[s].landed == "on ground" for s in ids)
        report["bus_p99_ms"] = {str(k): v for k, v in latency.items()}
    finally:
        link.close()
        tlog.close()
        stop_pids([p.pid for p in procs])
    tracks = read_tracks(out / "flight.tlog")
    t, err, verr = formation_errors(tracks, scn)
    t_form = (t_start - epoch) * speed  # sim time of the start
    sel = t >= t_form
    tt, ee, vv = t[sel] - t_form, err[sel], verr[sel]
    report["formation_error_m"] = {f"{c:g}s": float(np.interp(c, tt, ee)) for c in (0, 10, 20, 30, fly_s - 1)
                                   if len(tt) and c <= tt[-1]}
    report["final_formation_error_m"] = float(np.interp(fly_s - 1, tt, ee)) if len(tt) else None
    report["final_velocity_error_m_s"] = float(np.interp(fly_s - 1, tt, vv)) if len(tt) else None
    report["plots"] = [str(f) for f in plot(out / "flight.tlog", out, scn)]
    (out / "report.json").write_text(json.dumps(report, indent=1))
    console.print_json(json.dumps(report))
    console.print(f"report in {out}/ (report.json, flight.tlog, PNG plots; vehicle logs in {out}/state)")
    return report

