"""Benchmark of the formation bus (issue target: one-way transport latency p99 under 2 ms for 16
vehicles at 100 Hz).

For each fleet size N it writes a Chapter 6 formation of N vehicles (Theorem 6.1 on a ring graph,
k_ij = 0.5, constant delays 0.1 s, the law and the bus at 100 Hz), starts it with the launcher (N
autopilot processes, one Zenoh peer each on 127.0.0.1, full mesh, no scouting), lets it fly, and
reads back what every vehicle measured: one-way transport latency of every packet it received
(wall clock at reception minus wall clock at sending, both CLOCK_REALTIME on this machine), late
and starved samples, loop slips, and the CPU share of each process. Latency counts from 1 s of
simulated time on (not the start-up); ``latency_ms_p99_all`` pools every packet of every vehicle
(from the histograms in loop_stats.json), ``latency_ms_p99_max`` is the worst vehicle's own p99.

With ``--floor`` (default on) the same ring is flown by bare processes first: one zenoh session
each, configured as a vehicle's (loopback, runtime threads, callback on the receive thread), that
only publish a packet of the same size every 10 ms and time what they receive. Its p99 is what the
transport and this machine give at that moment without any vehicle work: on a shared 2-core
machine the figures of both move together with the load of the host.

Then the lockstep real-time factor: thesis-5.1 (4 vehicles, law at 1 kHz) and the rings of N
vehicles (law at 100 Hz), on the launcher's clock in steps of --step simulated seconds.
``host_reference_s`` (first and last line) times a fixed Python loop: when it is well above its
quiet value (0.06 s here) the host is busy and every figure is worse with it.

    python bench/bus.py [--sizes 4,16] [--seconds 20] [--rate 100] [--step 0.02] [--no-floor] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from proc import cpu_seconds, emit, host_reference_s, save  # noqa: E402

from sim.swarm.launcher import start_swarm, stop_pids  # noqa: E402
from sim.swarm.zygote import is_zygote  # noqa: E402 (the vehicles' parent: not a vehicle)


def ring_formation(n: int, rate_hz: float) -> dict:
    r = 2.0 * n / math.pi
    vehicles, initial, links = [], [], []
    rng = np.random.default_rng(n)
    for i in range(n):
        a = 2 * math.pi * i / n
        slot = [round(r * math.cos(a), 3), round(r * math.sin(a), 3), 0.0]
        vehicles.append({"id": i + 1, "slot_ned_m": slot})
        p0 = [s + float(d) for s, d in zip(slot, rng.uniform(-2, 2, 3), strict=True)]
        initial.append({"id": i + 1, "pos_ned_m": p0, "vel_ned_m_s": [0.0, 0.0, 0.0]})
        links.append({"between": [i + 1, (i + 1) % n + 1], "weight": 0.5})
    return {
        "name": f"bench-ring-{n}", "duration_s": 60,
        "sim": {"control_rate_hz": rate_hz, "physics_rate_hz": 1000.0 if 1000 % rate_hz == 0 else rate_hz},
        "formation": {"law": "thm6.1", "gains": {"k_v": 3, "k_p": 1, "k_d": 1, "k_beta": 20, "k_q": 20, "k_omega": 10},
                      "reference": {"type": "rest"}, "vehicles": vehicles, "links": links,
                      "latency": {"default": 0.1, "bound_s": 0.1}},
        "initial": {"vehicles": initial},
    }


def run(n: int, seconds: float, rate: float, tmp: Path) -> dict:
    f = tmp / f"ring{n}.yaml"
    f.write_text(yaml.safe_dump(ring_formation(n, rate)))
    state = tmp / f"state{n}"
    members, procs, epoch = start_swarm(None, state, str(f), 1.0, swarm=f"bench{n}", bus_port=17800 + 40 * n,
                                        gcs_port=19550, api_base=19600, log=False,
                                        start_delay_s=3.0 + 0.8 * n)  # every process loaded before the start
    try:
        while time.time() < epoch + 2.0:
            time.sleep(0.1)
        c0 = [cpu_seconds(p.pid) for p in procs if not is_zygote(p.pid)]
        w0 = time.monotonic()
        time.sleep(seconds)
        c1 = [cpu_seconds(p.pid) for p in procs if not is_zygote(p.pid)]
        wall = time.monotonic() - w0
    finally:
        stop_pids([p.pid for p in procs])
    from autopilot.swarm.bus import LATENCY_BINS_MS

    lat_p50, lat_p99, late, starved, slips, received = [], [], 0, 0, 0, 0
    hist = np.zeros(len(LATENCY_BINS_MS) - 1)
    for m in members:
        s = json.loads((state / f"vehicle-{m.sysid}" / "loop_stats.json").read_text())
        slips += s["slips"]
        b = s["bus"]
        if b["latency"]:
            lat_p50.append(b["latency"]["p50_ms"])
            lat_p99.append(b["latency"]["p99_ms"])
            hist += np.array(b["latency"]["histogram"])
        for nb in b["neighbours"].values():
            late += nb["late"]
            starved += nb["starved"]
            received += nb["received"]
    cpu = [(b - a) / wall for a, b in zip(c0, c1, strict=True)]
    cdf = np.cumsum(hist) / max(1.0, hist.sum())

    def pooled(q: float) -> float:  # upper edge of the bin where the pooled CDF passes q
        return float(LATENCY_BINS_MS[1 + int(np.searchsorted(cdf, q))])

    return {
        "vehicles": n, "rate_hz": rate, "packets_received": received,
        "latency_ms_p50_all": pooled(0.5), "latency_ms_p99_all": pooled(0.99), "latency_ms_p999_all": pooled(0.999),
        "latency_ms_p50_median": float(np.median(lat_p50)), "latency_ms_p99_max": float(max(lat_p99)),
        "late_samples": late, "starved_queries": starved, "loop_slips": slips,
        "cpu_share_mean": float(np.mean(cpu)), "cpu_share_max": float(max(cpu)),
    }


def _floor_worker(i: int, n: int, port: int, epoch: float, seconds: float, out: str) -> None:
    """One bare ring member: publish every 10 ms from the epoch on, time what the two neighbours send."""
    import struct
    from collections import deque

    import zenoh

    from autopilot.swarm.bus import zenoh_config  # also the vehicles' zenoh runtime threads

    eps = [f"tcp/127.0.0.1:{port + k}" for k in range(n)]
    session = zenoh.open(zenoh_config([eps[i]], eps[:i]))
    lat: deque = deque()

    def on(sample) -> None:
        t = time.time()
        sent = struct.unpack_from("<d", sample.payload.to_bytes(), 8)[0]
        if sent >= epoch + 1.0:  # as for the vehicles: not the start-up
            lat.append(t - sent)

    subs = [session.declare_subscriber(f"floor/{j}", zenoh.handlers.Callback(on, indirect=False))
            for j in {(i - 1) % n, (i + 1) % n}]
    pub = session.declare_publisher(f"floor/{i}", congestion_control=zenoh.CongestionControl.BLOCK, express=True)
    pad = bytes(8 * 8)  # a Theorem 6.1 sample: header, stamp and six values
    k = 0
    while True:
        t_next = epoch + (k + (i * 0.6180339887) % 1.0) * 0.01
        if t_next > epoch + seconds:
            break
        time.sleep(max(0.0, t_next - time.time()))
        pub.put(struct.pack("<Qd", k, time.time()) + pad)
        k += 1
    Path(out).write_text(json.dumps([x * 1000.0 for x in lat]))
    del subs
    session.close()


def floor(n: int, seconds: float, tmp: Path) -> dict:
    """p50/p99 of the bare transport ring of n processes (see the module docstring)."""
    import subprocess

    epoch = time.time() + 2.0 + 0.3 * n  # every process up and connected before the first packet
    procs = [subprocess.Popen([sys.executable, __file__, "--floor-worker", f"{i},{n},{17500},{epoch!r},{seconds},"
                               f"{tmp / f'floor{i}.json'}"]) for i in range(n)]
    try:
        for p in procs:
            p.wait(timeout=seconds + 30)
    finally:
        stop_pids([p.pid for p in procs if p.poll() is None])
    lat = np.concatenate([np.array(json.loads((tmp / f"floor{i}.json").read_text())) for i in range(n)])
    return {"floor_vehicles": n, "packets": int(lat.size), "latency_ms_p50": float(np.percentile(lat, 50)),
            "latency_ms_p99": float(np.percentile(lat, 99)), "latency_ms_p999": float(np.percentile(lat, 99.9))}


def lockstep(scenario: str, n: int, sim_s: float, step: float, tmp: Path) -> dict:
    """Lockstep real-time factor: simulated seconds per wall second on the launcher's clock."""
    from sim.swarm.launcher import run_clock

    state = tmp / f"ls-{n}-{Path(scenario).stem}"
    port = 18400 + 40 * n
    members, procs, _ = start_swarm(None, state, scenario, 1.0, swarm=f"ls{n}", bus_port=port, gcs_port=19551,
                                    api_base=19700, log=False, lockstep=True)
    # the vehicles, decided once: a process just forked from the zygote still has its name for a moment
    vehicles = [p.pid for p in procs if not is_zygote(p.pid)]
    c0 = [cpu_seconds(pid) for pid in vehicles]
    try:
        sim_done, wall = run_clock([m.sysid for m in members], f"ls{n}", [m.bus_endpoint for m in members], step,
                                   sim_s)
        c1 = [cpu_seconds(pid) for pid in vehicles]
    finally:
        stop_pids([p.pid for p in procs])
    return {"lockstep": Path(scenario).stem, "vehicles": n, "step_s": step, "simulated_s": sim_done,
            "wall_s": wall, "real_time_factor": sim_done / wall,
            "cpu_share_mean": float(np.mean([(b - a) / wall for a, b in zip(c0, c1, strict=True)]))}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="4,16")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--rate", type=float, default=100.0)
    ap.add_argument("--json")
    ap.add_argument("--step", type=float, default=0.02, help="lockstep step (simulated s)")
    ap.add_argument("--no-floor", action="store_true", help="skip the bare-transport ring")
    ap.add_argument("--floor-worker", help=argparse.SUPPRESS)
    args = ap.parse_args()
    if args.floor_worker:
        i, n, port, epoch, seconds, path = args.floor_worker.split(",", 5)
        _floor_worker(int(i), int(n), int(port), float(epoch), float(seconds), path)
        return
    out = []
    # the host's speed now (about 0.06 s on the development machine when it is quiet)
    emit(out, {"host_reference_s": host_reference_s()})
    with tempfile.TemporaryDirectory() as tmp:
        for n in (int(s) for s in args.sizes.split(",")):
            if not args.no_floor:
                r = floor(n, min(args.seconds, 10.0), Path(tmp))
                emit(out, r)
            r = run(n, args.seconds, args.rate, Path(tmp))
            emit(out, r)
        r = lockstep("thesis-5.1", 4, 20.0, args.step, Path(tmp))
        emit(out, r)
        for n in (int(s) for s in args.sizes.split(",")):
            f = Path(tmp) / f"ring{n}.yaml"
            r = lockstep(str(f), n, 20.0, args.step, Path(tmp))
            emit(out, r)
    emit(out, {"host_reference_s": host_reference_s()})
    save(args.json, out)


if __name__ == "__main__":
    main()
