"""Benchmark of the vehicle process (issue target: >= 16 hovering vehicles in real time on this
2-core machine, each under 10 % of a core, with 50 Hz telemetry).

For each fleet size N it starts N real ``autopilot`` processes, arms them and takes them off over
MAVLink, lets them hover, then measures over a window: CPU share of each process (/proc), loop
slips (SYS_STATUS errors_count1 before and after the window), and the simulated time each vehicle
advanced against the wall clock; at the end the wake-up lateness percentiles each vehicle wrote to
its loop_stats.json. Every process is stopped by pid.

    python bench/fleet.py [--sizes 1,4,8,12,16,20,24] [--window 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from proc import cpu_seconds  # noqa: E402

from tests.sitl.harness import NAN, AutopilotProcess, Client, M  # noqa: E402


def fresh(c: Client, kind: str, timeout: float = 3.0):
    return c.latest(kind, timeout)


def run_fleet(n: int, window_s: float, root: Path) -> dict:
    procs: list[AutopilotProcess] = []
    clients: list[Client] = []
    try:
        for i in range(n):
            procs.append(AutopilotProcess(root / f"n{n}", instance=i, extra=["--no-log"]))
        for ap in procs:
            c = Client(ap.api_port)
            c.wait_heartbeat(60)
            clients.append(c)
        for c in clients:
            assert c.command(M.MAV_CMD_COMPONENT_ARM_DISARM, 1) == M.MAV_RESULT_ACCEPTED
            assert c.command(M.MAV_CMD_NAV_TAKEOFF, 0, 0, 0, NAN, NAN, NAN, NAN) == M.MAV_RESULT_ACCEPTED
        for c in clients:
            c.wait_for(lambda p: p.z < -2.2, 60)
        time.sleep(2.0)
        s0 = [fresh(c, "SYS_STATUS").errors_count1 for c in clients]
        t0 = [fresh(c, "LOCAL_POSITION_NED").time_boot_ms for c in clients]
        cpu0 = [cpu_seconds(ap.proc.pid) for ap in procs]
        w0 = time.monotonic()
        time.sleep(window_s)
        w1 = time.monotonic()
        cpu1 = [cpu_seconds(ap.proc.pid) for ap in procs]
        s1 = [fresh(c, "SYS_STATUS").errors_count1 for c in clients]
        t1 = [fresh(c, "LOCAL_POSITION_NED").time_boot_ms for c in clients]
        alts = [fresh(c, "LOCAL_POSITION_NED").z for c in clients]
        wall = w1 - w0
        # the sim-time probes are read sequentially after the window: allow for that read time
        rtf = [(b - a) / 1000.0 / (wall + (time.monotonic() - w1)) for a, b in zip(t0, t1, strict=True)]
        cpu = [(b - a) / wall for a, b in zip(cpu0, cpu1, strict=True)]
    finally:
        for c in clients:
            c.close()
        for ap in procs:
            ap.stop()
    lat = []
    for ap in procs:
        f = ap.state_dir / f"vehicle-{ap.sysid}" / "loop_stats.json"
        if f.is_file():
            lat.append(json.loads(f.read_text()))
    slips = [b - a for a, b in zip(s0, s1, strict=True)]
    return {
        "vehicles": n,
        "cpu_share_mean": sum(cpu) / n,
        "cpu_share_max": max(cpu),
        "slips_in_window": sum(slips),
        "sim_over_wall_min": min(rtf),
        "hover_alt_min_m": -max(alts),
        "wake_lateness_ms_p50_median": sorted(x["wake_lateness_ms_p50"] for x in lat)[len(lat) // 2] if lat else None,
        "wake_lateness_ms_p99_max": max(x["wake_lateness_ms_p99"] for x in lat) if lat else None,
        "real_time": sum(slips) == 0 and min(rtf) > 0.97,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="1,4,8,12,16,20,24")
    ap.add_argument("--window", type=float, default=10.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    results = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            r = run_fleet(n, args.window, Path(tmp))
            results.append(r)
            print(json.dumps(r), flush=True)
    held = [r["vehicles"] for r in results if r["real_time"]]
    summary = {"largest_fleet_in_real_time": max(held) if held else 0, "runs": results}
    print(f"largest fleet held in real time: {summary['largest_fleet_in_real_time']} vehicles "
          f"(control 500 Hz, physics 1 kHz, telemetry 50 Hz on two links each)")
    if args.json:
        Path(args.json).write_text(json.dumps(summary, indent=2))


if __name__ == "__main__":
    main()
