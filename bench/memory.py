"""Benchmark of the vehicle process's memory (issue target: under 60 MB PSS per vehicle in a swarm of
16, with CPU per vehicle no higher than before).

Part 1, where the memory goes: a fresh interpreter's resident set after each import a vehicle
makes (numpy, numba, the compiled kernels loaded from the disk cache, pymavlink, zenoh), from
/proc/self/status.

Part 2, a swarm: ``sitl up -n N`` (the launcher's processes, real UDP MAVLink on 127.0.0.1; with
--formation a formation over Zenoh as well), let it settle, then per vehicle process Pss, Rss,
private and shared memory from /proc/PID/smaps_rollup, and the CPU share over a window.

    python bench/memory.py [--sizes 16] [--formation ring] [--window 10] [--json out.json]
"""

from __future__ import annotations

import argparse
import subprocess
import sys
import tempfile
import time
from pathlib import Path

sys.path.insert(0, str(Path(__file__).resolve().parents[1]))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from proc import cpu_seconds, emit, save  # noqa: E402

STAGES = [
    ("python", ""),
    ("numpy", "import numpy"),
    ("numba", "import numba"),
    ("kernels", "import sim.runners.engine; from sim.swarm.vehicle_process import build_vehicle"),
    ("pymavlink", "from pymavlink import mavutil"),
    ("zenoh", "import zenoh"),
]


def rollup(pid: int) -> dict:
    """kB figures of /proc/PID/smaps_rollup."""
    out = {}
    for line in Path(f"/proc/{pid}/smaps_rollup").read_text().splitlines()[1:]:
        k, v = line.split(":", 1)
        out[k.strip()] = int(v.split()[0])
    return out


def import_stages() -> dict:
    code = [f"import sys; sys.path.insert(0, {str(Path(__file__).resolve().parents[1])!r})",
            "def rss():\n    for l in open('/proc/self/status'):\n        if l.startswith('VmRSS'):"
            "\n            return int(l.split()[1]) / 1024"]
    for name, stmt in STAGES:
        if stmt:
            code.append(stmt)
        code.append(f"print({name!r}, rss())")
    r = subprocess.run([sys.executable, "-c", "\n".join(code)], capture_output=True, text=True, timeout=300)
    return {line.split()[0]: float(line.split()[1]) for line in r.stdout.splitlines()}


def swarm(n: int, formation: bool, window: float) -> dict:
    from sim.swarm.launcher import start_swarm, stop_pids
    from sim.testing import free_udp_port

    with tempfile.TemporaryDirectory() as tmp:
        state = Path(tmp)
        scn = None
        if formation:
            import yaml
            from bus import ring_formation  # the bench's Chapter 6 ring of N vehicles

            (state / "ring.yaml").write_text(yaml.safe_dump(ring_formation(n, 100.0)))
            scn = str(state / "ring.yaml")
        members, procs, epoch = start_swarm(None if scn else n, state, scn, 1.0, swarm=f"mem{n}",
                                            gcs_port=free_udp_port(), api_base=20000 + 10 * n, log=False)
        try:
            while epoch is not None and time.time() < epoch + 5.0:
                time.sleep(0.2)
            c0 = {p.pid: cpu_seconds(p.pid) for p in procs}
            t0 = time.monotonic()
            time.sleep(window)
            cpu = {p.pid: (cpu_seconds(p.pid) - c0[p.pid]) / (time.monotonic() - t0) * 100 for p in procs}
            from sim.swarm.zygote import is_zygote

            vehicles = [p for p in procs if not is_zygote(p.pid)]
            zyg = [rollup(p.pid) for p in procs if is_zygote(p.pid)]
            mems = [rollup(p.pid) for p in vehicles]
            cpu = {p.pid: cpu[p.pid] for p in vehicles}
        finally:
            stop_pids([p.pid for p in procs])
    mb = lambda key: sorted(m[key] / 1024 for m in mems)  # noqa: E731
    pss = mb("Pss")
    return {
        "bench": "memory", "vehicles": n, "formation": formation,
        "pss_mb_median": pss[len(pss) // 2], "pss_mb_max": pss[-1],
        "rss_mb_median": mb("Rss")[n // 2],
        "private_mb_median": sorted((m["Private_Clean"] + m["Private_Dirty"]) / 1024 for m in mems)[n // 2],
        "shared_mb_median": sorted((m["Shared_Clean"] + m["Shared_Dirty"]) / 1024 for m in mems)[n // 2],
        "cpu_pct_median": sorted(cpu.values())[n // 2], "cpu_pct_max": max(cpu.values()),
        "zygote_pss_mb": zyg[0]["Pss"] / 1024 if zyg else None,
        "total_pss_mb_per_vehicle": (sum(m["Pss"] for m in mems + zyg) / 1024) / n,
    }


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="16")
    ap.add_argument("--formation", choices=("none", "ring", "both"), default="both")
    ap.add_argument("--window", type=float, default=10.0)
    ap.add_argument("--json")
    args = ap.parse_args()
    out: list[dict] = []
    emit(out, {"bench": "memory_imports_rss_mb", **import_stages()})
    for n in [int(v) for v in args.sizes.split(",") if v]:
        for f in ((False, True) if args.formation == "both" else (args.formation == "ring",)):
            emit(out, swarm(n, f, args.window))
    save(args.json, out)


if __name__ == "__main__":
    main()
