"""Benchmark of start-up (issue target: ``sitl up -n 16``: every vehicle heartbeating within 10 s of
the command, after the first compile).

Runs the real command, ``sitl up -n N --detach`` in a fresh state folder, with a pymavlink ground
station listening on the port the vehicles send to (udpin, 127.0.0.1), and times from just before
the command to the first HEARTBEAT of every system id 1..N; then ``sitl down``. The first
``--repeat`` run includes whatever the disk caches hold; the figure is the median.

``--cold N`` also times a cold start of N vehicles: a copy of the package (its sources only) in a
new folder, an empty ``XDG_CACHE_HOME`` (no compiled kernels, no bytecode): the first HEARTBEAT of
every vehicle (target: within 5 s; they report MAV_STATE_BOOT while the kernels compile), the
command's return (the compile over) and the first MAV_STATE_STANDBY of every vehicle (flying).

    python bench/startup.py [--sizes 16] [--repeat 3] [--cold 4] [--json out.json]
"""

from __future__ import annotations

import argparse
import os
import statistics
import subprocess
import sys
import tempfile
import time
from pathlib import Path

ROOT = Path(__file__).resolve().parents[1]
sys.path.insert(0, str(ROOT))
sys.path.insert(0, str(Path(__file__).resolve().parent))

from proc import emit, save  # noqa: E402


def once(n: int, zygote: bool) -> float:
    from pymavlink import mavutil

    with tempfile.TemporaryDirectory() as tmp:
        state = Path(tmp) / "s"
        # the vehicles send to udp 127.0.0.1:14550 (PX4's port); listen there
        conn = mavutil.mavlink_connection("udpin:127.0.0.1:14550", source_system=255)
        env = dict(os.environ, PYTHONPATH=str(ROOT))
        cmd = [sys.executable, "-m", "sim.cli", "up", "-n", str(n), "--detach", "--state-dir", str(state),
               "--no-log"] + ([] if zygote else ["--no-zygote"])
        t0 = time.monotonic()
        up = subprocess.Popen(cmd, env=env, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        seen: set[int] = set()
        try:
            deadline = t0 + 120.0
            while len(seen) < n and time.monotonic() < deadline:
                m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
                if m is not None and 1 <= m.get_srcSystem() <= n:
                    seen.add(m.get_srcSystem())
            elapsed = time.monotonic() - t0
            up.wait(60)
        finally:
            subprocess.run([sys.executable, "-m", "sim.cli", "down", "--state-dir", str(state)], env=env,
                           capture_output=True, timeout=60)
            conn.close()
        if len(seen) < n:
            raise RuntimeError(f"only {len(seen)} of {n} vehicles heartbeated")
        return elapsed


def cold_once(n: int) -> dict:
    """``sitl up -n N --detach`` from a copy of the package with no caches (module docstring)."""
    import shutil

    from pymavlink import mavutil

    with tempfile.TemporaryDirectory() as tmp:
        pkg = Path(tmp) / "pkg"
        for part in ("autopilot", "sim", "gcs"):
            shutil.copytree(ROOT / part, pkg / part, ignore=shutil.ignore_patterns("__pycache__"))
        state, cache = Path(tmp) / "s", Path(tmp) / "cache"
        conn = mavutil.mavlink_connection("udpin:127.0.0.1:14550", source_system=255)
        env = dict(os.environ, PYTHONPATH=str(pkg), XDG_CACHE_HOME=str(cache))
        cmd = [sys.executable, "-P", "-m", "sim.cli", "up", "-n", str(n), "--detach", "--state-dir", str(state),
               "--no-log"]
        t0 = time.monotonic()
        up = subprocess.Popen(cmd, env=env, cwd=tmp, stdout=subprocess.DEVNULL, stderr=subprocess.STDOUT)
        first: dict[int, float] = {}
        ready: dict[int, float] = {}
        returned = None
        try:
            deadline = t0 + 300.0
            while len(ready) < n and time.monotonic() < deadline:
                if returned is None and up.poll() is not None:
                    returned = time.monotonic() - t0
                m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.2)
                if m is None or not 1 <= m.get_srcSystem() <= n:
                    continue
                first.setdefault(m.get_srcSystem(), time.monotonic() - t0)
                if m.system_status == mavutil.mavlink.MAV_STATE_STANDBY:
                    ready.setdefault(m.get_srcSystem(), time.monotonic() - t0)
            up.wait(60)
        finally:
            subprocess.run([sys.executable, "-P", "-m", "sim.cli", "down", "--state-dir", str(state)], env=env,
                           cwd=tmp, capture_output=True, timeout=60)
            conn.close()
        if len(ready) < n:
            raise RuntimeError(f"only {len(ready)} of {n} vehicles stood by")
        return {"bench": "startup_cold", "vehicles": n, "first_heartbeat_s_max": max(first.values()),
                "first_heartbeat_s": sorted(first.values()), "command_returned_s": returned,
                "standby_s_max": max(ready.values())}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--sizes", default="16")
    ap.add_argument("--repeat", type=int, default=3)
    ap.add_argument("--cold", type=int, default=0, help="also a cold start of this many vehicles")
    ap.add_argument("--json")
    args = ap.parse_args()
    out = []
    if args.cold:
        emit(out, cold_once(args.cold))
    for n in [int(v) for v in args.sizes.split(",") if v]:
        for zygote in (True, False):
            runs = [once(n, zygote) for _ in range(args.repeat)]
            emit(out, {"bench": "startup", "vehicles": n, "zygote": zygote,
                       "heartbeats_s_median": statistics.median(runs), "runs_s": runs})
    save(args.json, out)


if __name__ == "__main__":
    main()
