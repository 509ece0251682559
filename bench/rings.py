"""Benchmark of formation vehicle processes at the document's rates (issue 24: a vehicle at 1 kHz in a
ring of 16 at 2 % of a core or less, 32 of them in real time on two cores, 64 at 250 Hz).

For each ring size N and law rate R it writes a Chapter 6 ring (Theorem 6.1, k_ij = 0.5, constant
0.1 s delays: bench/bus.py's ``ring_formation``), starts it with the launcher (one ``autopilot``
process per vehicle, forked from the zygote, one Zenoh peer each on 127.0.0.1), waits 2 s past the
epoch, and measures over ``--seconds``:

- the CPU share of each vehicle process (/proc, user + system): median and max;
- sim time over wall time: each vehicle's sim time when it stopped over the wall time from the
  swarm's epoch to the stop request (the smallest of the vehicles; 1.0 is real time);
- loop slips (a batch more than 50 ms of sim time behind the clock), summed over the vehicles;
- the bus's one-way latency p99, pooled over every packet of every vehicle (from the histograms in
  loop_stats.json), and how many neighbour queries were starved (data not there in time).

A ring the launcher refuses (too many vehicles for the machine) is reported with the reason.

    python bench/rings.py [--sizes 16,32,64] [--rates 1000,250] [--seconds 20] [--json out.json]
"""

from __future__ import annotations

import argparse
import json
import sys
import tempfile
import time
from pathlib import Path

import numpy as np
import yaml

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from bus import ring_formation  # noqa: E402
from proc import cpu_seconds, emit, host_reference_s, save  # noqa: E402

from sim.swarm.launcher import start_swarm, stop_pids  # noqa: E402
from sim.swarm.zygote import is_zygote  # noqa: E402


def ring(n: int, rate: float, seconds: float, tmp: Path) -> dict:
    f = tmp / f"ring{n}-{rate:g}.yaml"
    f.write_text(yaml.safe_dump(ring_formation(n, rate)))
    state = tmp / f"state{n}-{rate:g}"
    try:
        members, procs, epoch = start_swarm(None, state, str(f), 1.0, swarm=f"rings{n}", bus_port=21000 + 70 * n,
                                            gcs_port=22550, api_base=22600, log=False,
                                            start_delay_s=3.0 + 0.3 * n)
    except ValueError as e:
        return {"vehicles": n, "rate_hz": rate, "refused": str(e)}
    vehicles = [p.pid for p in procs if not is_zygote(p.pid)]
    try:
        while time.time() < epoch + 2.0:
            time.sleep(0.1)
        c0 = [cpu_seconds(pid) for pid in vehicles]
        w0 = time.monotonic()
        time.sleep(seconds)
        c1 = [cpu_seconds(pid) for pid in vehicles]
        wall = time.monotonic() - w0
        t_stop = time.time()
    finally:
        stop_pids([p.pid for p in procs])
    from autopilot.swarm.bus import LATENCY_BINS_MS

    hist = np.zeros(len(LATENCY_BINS_MS) - 1)
    slips = starved = 0
    ratios = []
    for m in members:
        s = json.loads((state / f"vehicle-{m.sysid}" / "loop_stats.json").read_text())
        slips += s["slips"]
        ratios.append(s["sim_time_s"] / (t_stop - epoch))
        lat = s["bus"]["latency"]
        if lat:
            hist += np.array(lat["histogram"])
        starved += sum(nb["starved"] for nb in s["bus"]["neighbours"].values())
    cpu = [(b - a) / wall for a, b in zip(c0, c1, strict=True)]
    cdf = np.cumsum(hist) / max(1.0, hist.sum())
    return {
        "vehicles": n, "rate_hz": rate, "cpu_share_median": float(np.median(cpu)), "cpu_share_max": float(max(cpu)),
        "sim_over_wall_min": float(min(ratios)), "loop_slips": int(slips),
        "bus_p99_ms": float(LATENCY_BINS_MS[1 + int(np.searchsorted(cdf, 0.99))]), "starved_queries": int(starved),
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="16,32,64")
    ap.add_argument("--rates", default="1000,250")
    ap.add_argument("--seconds", type=float, default=20.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    out: list = []
    emit(out, {"host_reference_s": host_reference_s()})
    with tempfile.TemporaryDirectory() as tmp:
        for rate in (float(r) for r in args.rates.split(",")):
            for n in (int(s) for s in args.sizes.split(",")):
                emit(out, ring(n, rate, args.seconds, Path(tmp)))
    emit(out, {"host_reference_s": host_reference_s()})
    save(args.json, out)


if __name__ == "__main__":
    main()
