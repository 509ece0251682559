"""Benchmark of the ground station: time from `formation upload` to every vehicle acknowledged
(staged and committed) for 4 and 16 vehicles, and the command round-trip time.

For each fleet size N it starts N vehicle processes with the launcher (real UDP MAVLink on
127.0.0.1, real time), uploads a Chapter 6 ring formation of N vehicles (the file of
bench/bus.py) --repeat times with gcs.formation.upload, and times COMMAND_LONG ->
COMMAND_ACK (MAV_CMD_REQUEST_MESSAGE for AUTOPILOT_VERSION) to each vehicle.

    python bench/gcs.py [--sizes 4,16] [--repeat 5] [--json out.json]
"""

from __future__ import annotations

import argparse
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

# this file is named like the gcs package: take its own folder off the path, the repository on
_HERE = Path(__file__).resolve().parent
sys.path = [p for p in sys.path if Path(p or ".").resolve() != _HERE]
sys.path.insert(0, str(_HERE.parent))
sys.path.append(str(_HERE))  # last, after the gcs package: bench/proc.py


def _ring_formation(n: int, rate: float) -> dict:
    import importlib.util

    sys.path.insert(1, str(_HERE))  # bench/bus.py imports proc from here
    spec = importlib.util.spec_from_file_location("bench_bus", _HERE / "bus.py")
    mod = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(mod)
    return mod.ring_formation(n, rate)


from proc import emit, save  # noqa: E402

from autopilot.dialect import vtol_formation as m  # noqa: E402
from gcs.formation import upload  # noqa: E402
from gcs.link import GroundLink  # noqa: E402
from sim.swarm.launcher import start_swarm, stop_pids  # noqa: E402


def run(n: int, repeat: int, tmp: Path) -> dict:
    text = yaml.safe_dump(_ring_formation(n, 100.0))
    port = 19650 + n
    members, procs, epoch = start_swarm(n, tmp / f"g{n}", None, 1.0, swarm=f"g{n}", bus_port=18900 + 40 * n,
                                        gcs_port=port, api_base=19800, log=False, start_delay_s=3.0 + 0.8 * n)
    link = GroundLink(port)
    try:
        while time.time() < epoch + 1.0:
            link.poll(0.05)
        ids = [mb.sysid for mb in members]
        link.discover(10.0, want=set(ids))
        up = []
        for _ in range(repeat):
            out = upload(link, text, ids)
            assert out.ok, out.per_vehicle
            up.append(out.seconds)
        rtt = []
        for _ in range(repeat):
            for s in ids:
                t0 = time.perf_counter()
                r = link.commands([s], m.MAV_CMD_REQUEST_MESSAGE, [float(m.MAVLINK_MSG_ID_AUTOPILOT_VERSION)])
                rtt.append(time.perf_counter() - t0)
                assert r[s][0] == m.MAV_RESULT_ACCEPTED, r
    finally:
        link.close()
        stop_pids([p.pid for p in procs])
    return {"vehicles": n, "formation_bytes": len(text), "upload_s_median": float(np.median(up)),
            "upload_s_max": float(max(up)), "command_rtt_ms_p50": 1000 * float(np.percentile(rtt, 50)),
            "command_rtt_ms_p99": 1000 * float(np.percentile(rtt, 99))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="4,16")
    ap.add_argument("--repeat", type=int, default=5)
    ap.add_argument("--json")
    args = ap.parse_args()
    out = []
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            emit(out, run(n, args.repeat, Path(tmp)))
    save(args.json, out)


if __name__ == "__main__":
    main()
