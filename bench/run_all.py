"""Every benchmark of the project in one run, one table, written to bench/results.json.

Runs each benchmark script in its own interpreter, one after the other (never two at once: they
measure the same two cores), with ``--json`` into a scratch folder, then gathers one row per
figure: (figure, value, unit, target, whether it is met, the host reference). The host reference
(bench/proc.py: a fixed Python loop, 0.06 s on this machine when quiet) is timed before and after
each benchmark, so that a figure measured on a busy host says so.

    python bench/run_all.py [--quick] [--only batch,scenario,...] [--out bench/results.json]

``--quick`` shortens the windows (for a smoke run; the figures are then rougher).
"""

from __future__ import annotations

import argparse
import json
import platform
import subprocess
import sys
import tempfile
import time
from pathlib import Path

HERE = Path(__file__).resolve().parent
sys.path.insert(0, str(HERE))

from proc import host_reference_s  # noqa: E402

# name -> (script, arguments, quick arguments)
BENCHES = {
    "scenario": ("scenario.py", [], ["--repeat", "1"]),
    "batch": ("batch.py", ["--sizes", "4,100,1000,10000"], ["--sizes", "4,100,1000"]),
    "vehicle": ("fleet.py", ["--sizes", "1,4,8,16,24,32"], ["--sizes", "4,16", "--window", "5"]),
    "memory": ("memory.py", ["--sizes", "16"], ["--sizes", "16", "--window", "5"]),
    "bus": ("bus.py", ["--sizes", "4,16"], ["--sizes", "4,16", "--seconds", "10", "--no-floor"]),
    "gcs": ("gcs.py", ["--sizes", "4,16"], ["--sizes", "4,16", "--repeat", "2"]),
    "startup": ("startup.py", ["--sizes", "16", "--cold", "4"], ["--sizes", "16", "--repeat", "1"]),
    "peer": ("peer_rotorpy.py", [], ["--seconds", "5"]),
    "chapter3": ("chapter3.py", [], ["--quick"]),
    "rings": ("rings.py", ["--sizes", "16,32,64", "--rates", "1000,250"], ["--sizes", "16", "--rates", "1000",
                                                                          "--seconds", "8"]),
}


def _load(path: Path):
    if not path.is_file():
        return []
    data = json.loads(path.read_text())
    if isinstance(data, dict) and "runs" in data:  # bench/fleet.py: {"largest_fleet_in_real_time", "runs"}
        data = data["runs"]
    return data if isinstance(data, list) else [data]


def rows_for(name: str, data: list[dict]) -> list[tuple]:
    """(figure, value, unit, target text, met: bool | None) from one benchmark's JSON."""
    out: list[tuple] = []
    if name == "scenario":
        for d in data:
            out += [("runner thesis-5.1 real-time factor (4 vehicles, 1 kHz)", d["real_time_factor"], "x", ">= 100",
                     d["real_time_factor"] >= 100),
                    ("runner thesis-5.1, per-period loop", d["real_time_factor_per_period_loop"], "x", "", None),
                    ("law thm5.1 per call", d["law_us_per_call"], "us", "", None),
                    ("RK4 physics per step", d["physics_rk4_us_per_step"], "us", "", None),
                    ("runner overhead per vehicle-step", d["runner_overhead_us_per_vehicle_step"], "us", "", None)]
    elif name == "batch":
        for d in data:
            if d.get("bench") != "batch":
                continue
            n = d["vehicles"]
            th = d.get("threads", 1)
            if th == 1:
                target = {1000: 1.0}.get(n)
                where, cost = "one core", ""
            else:  # the figures of one core keep their names (the history); these are new
                target = {1000: 3.0, 10000: 0.3}.get(n)
                where, cost = f"{th} cores", f", {th} cores"
            out += [(f"batch {n} vehicles real-time factor (ring, 1 kHz, {where})", d["real_time_factor"], "x",
                     f">= {target:g}" if target else "", d["real_time_factor"] >= target if target else None),
                    (f"batch {n} vehicles cost per vehicle-step{cost}", d["cost_per_vehicle_step_us"], "us", "",
                     None)]
            if th == 1:
                out.append((f"batch {n} vehicles: of it law / physics / rest (exchange, links, statistics)",
                            f"{d['law_us']:.3f} / {d['physics_us']:.3f} / {d['overhead_us']:.3f}", "us", "", None))
    elif name == "vehicle":
        held = [d["vehicles"] for d in data if d.get("real_time")]
        for d in data:
            if d["vehicles"] == 16:
                out += [("vehicle process CPU, 16 hovering (mean)", 100 * d["cpu_share_mean"], "% core",
                         "<= 6.7", 100 * d["cpu_share_mean"] <= 6.7),
                        ("loop wake lateness p99, 16 vehicles (worst)", d["wake_lateness_ms_p99_max"], "ms", "", None)]
        out.append(("largest fleet of vehicle processes held in real time", max(held) if held else 0, "vehicles",
                    ">= 16", bool(held) and max(held) >= 16))
    elif name == "memory":
        for d in data:
            if d.get("bench") != "memory":
                continue
            tag = "formation" if d["formation"] else "hover"
            out += [(f"vehicle PSS in a 16-swarm ({tag})", d["pss_mb_median"], "MB", "< 60", d["pss_mb_median"] < 60),
                     (f"vehicle RSS in a 16-swarm ({tag})", d["rss_mb_median"], "MB", "", None),
                     (f"PSS per vehicle with its share of the zygote ({tag})", d["total_pss_mb_per_vehicle"], "MB", "",
                      None),
                     (f"vehicle CPU in a 16-swarm ({tag}, median)", d["cpu_pct_median"], "% core", "", None)]
    elif name == "bus":
        for d in data:
            if "latency_ms_p99_all" in d:
                n = d["vehicles"]
                out += [(f"bus latency p50, {n} vehicles", d["latency_ms_p50_all"], "ms", "", None),
                        (f"bus latency p99, {n} vehicles", d["latency_ms_p99_all"], "ms",
                         "< 2" if n == 16 else "", d["latency_ms_p99_all"] < 2 if n == 16 else None)]
            elif "lockstep" in d:
                label = "thesis-5.1" if d["lockstep"] == "thesis-5" else d["lockstep"]  # (bus.py: Path.stem)
                out.append((f"lockstep real-time factor, {label} ({d['vehicles']} vehicles)",
                            d["real_time_factor"], "x", "", None))
    elif name == "gcs":
        for d in data:
            big = d["vehicles"] == 16
            out += [(f"formation upload, {d['vehicles']} vehicles (median)", d["upload_s_median"], "s",
                     "<= 0.5" if big else "", d["upload_s_median"] <= 0.5 if big else None),
                    (f"formation upload, {d['vehicles']} vehicles (slowest: the first opens the bus sessions)",
                     d["upload_s_max"], "s", "", None)]
    elif name == "startup":
        for d in data:
            if d["bench"] == "startup_cold":
                n = d["vehicles"]
                out += [(f"cold start (no caches), sitl up -n {n}: every vehicle's first heartbeat",
                         d["first_heartbeat_s_max"], "s", "< 5", d["first_heartbeat_s_max"] < 5),
                        (f"cold start, sitl up -n {n}: the compile over (the command returns)",
                         d["command_returned_s"], "s", "", None),
                        (f"cold start, sitl up -n {n}: every vehicle standing by (kernels loaded)",
                         d["standby_s_max"], "s", "", None)]
                continue
            how = "forked from the zygote" if d["zygote"] else "an interpreter each"
            out.append((f"sitl up -n {d['vehicles']} until every heartbeat ({how})", d["heartbeats_s_median"], "s",
                        "< 10" if d["zygote"] else "", d["heartbeats_s_median"] < 10 if d["zygote"] else None))
    elif name == "peer":
        for d in data:
            p = d["rotorpy"]
            if not p.get("available"):
                out.append(("RotorPy 3.0 (peer)", None, "", p.get("why", ""), None))
                continue
            out += [("RotorPy 3.0, one quadrotor, its SE(3) controller", p["real_time_factor"], "x", "", None),
                    ("this project, one vehicle (thesis-4.1), same rate", d["ours"]["real_time_factor"], "x", "", None),
                    ("ratio per vehicle (ours / RotorPy)", d["ratio_per_vehicle"], "", "", None),
                    ("ratio per vehicle, our per-period loop", d["ratio_per_vehicle_per_period_loop"], "", "", None)]
    elif name == "chapter3":
        for d in data:
            if d.get("figure") == "chapter3_runner_real_time_factor":
                out.append((f"runner {d['scenario']} real-time factor (4 rigid bodies, 1 kHz)", d["value"], "x", "",
                            None))
            elif d.get("figure") == "chapter3_batch":
                out += [(f"batch {d['vehicles']} rigid bodies real-time factor ({d['law']}, ring, 1 kHz)",
                         d["real_time_factor"], "x", "", None),
                        (f"batch {d['vehicles']} rigid bodies cost per vehicle-step", d["cost_per_vehicle_step_us"],
                         "us", "", None)]
            elif d.get("as_shipped"):
                out.append((f"{d['scenario']} time to 1 deg relative attitude (files as shipped)",
                            d["time_to_1deg_s"], "s", "", None))
    elif name == "rings":
        for d in data:
            if "vehicles" not in d:
                continue
            ring = f"ring of {d['vehicles']} at {d['rate_hz']:g} Hz (Theorem 6.1, 0.1 s delays)"
            if "refused" in d:
                out.append((f"{ring}: refused by the launcher ({d['refused']})", None, "", "runs", False))
                continue
            first = d["vehicles"] == 16 and d["rate_hz"] == 1000
            held = d["sim_over_wall_min"] >= 0.99 and d["loop_slips"] == 0
            out += [(f"{ring}: vehicle CPU (median)", 100 * d["cpu_share_median"], "% core",
                     "<= 2" if first else "", 100 * d["cpu_share_median"] <= 2 if first else None),
                    (f"{ring}: sim over wall (least), slips", f"{d['sim_over_wall_min']:.3f}, {d['loop_slips']}", "",
                     ">= 0.99, 0", held),
                    (f"{ring}: bus p99", d["bus_p99_ms"], "ms", "< 1" if d["vehicles"] == 16 else "",
                     d["bus_p99_ms"] < 1 if d["vehicles"] == 16 else None)]
    return out


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--quick", action="store_true")
    ap.add_argument("--only", help="comma-separated subset of " + ",".join(BENCHES))
    ap.add_argument("--out", default=str(HERE / "results.json"))
    args = ap.parse_args()
    names = [n for n in (args.only.split(",") if args.only else BENCHES) if n]
    unknown = set(names) - set(BENCHES)
    if unknown:
        ap.error(f"unknown benchmarks {sorted(unknown)}")
    table = []
    raw = {}
    with tempfile.TemporaryDirectory() as tmp:
        for name in names:
            script, full, quick = BENCHES[name]
            out = Path(tmp) / f"{name}.json"
            ref0 = host_reference_s()
            t0 = time.monotonic()
            r = subprocess.run([sys.executable, str(HERE / script), *(quick if args.quick else full), "--json",
                                str(out)], capture_output=True, text=True, timeout=3600)
            ref1 = host_reference_s()
            data = _load(out)
            host = f"{ref0:.3f}/{ref1:.3f} s"
            raw[name] = {"returncode": r.returncode, "seconds": time.monotonic() - t0, "results": data,
                         "host_reference": host, "stderr_tail": r.stderr[-2000:] if r.returncode else ""}
            if r.returncode:
                table.append((f"{name}: FAILED (exit {r.returncode})", None, "", "", False, host))
                print(r.stderr[-2000:], file=sys.stderr)
            try:
                for row in rows_for(name, data):
                    table.append((*row, host))
            except (KeyError, TypeError, ValueError) as e:  # a figure it cannot read: say so, keep the rest
                table.append((f"{name}: unreadable output ({e!r})", None, "", "", False, host))
            print(f"{name}: done in {time.monotonic() - t0:.0f} s", file=sys.stderr, flush=True)
    if args.only and Path(args.out).is_file():
        # a partial run: the other benchmarks' rows of the last full run stay
        old = json.loads(Path(args.out).read_text())
        kept = {k: v for k, v in old.get("raw", {}).items() if k not in raw}
        raw = {**kept, **raw}
        table = [row for name in BENCHES if name in kept for row in _rows_from_raw(name, kept[name])] + table
    result = {
        "host": {"machine": platform.machine(), "python": platform.python_version(), "cpus": _cpus(),
                 "host_reference_quiet_s": 0.06, "quick": args.quick},
        "figures": [{"figure": f, "value": v, "unit": u, "target": t, "met": m, "host_reference": h}
                    for f, v, u, t, m, h in table],
        "raw": raw,
    }
    tmp_out = Path(args.out).with_suffix(".json.tmp")
    tmp_out.write_text(json.dumps(result, indent=2))
    tmp_out.replace(args.out)
    from rich.console import Console
    from rich.table import Table

    t = Table(title=f"benchmarks ({'quick' if args.quick else 'full'}), {result['host']['cpus']} cores")
    for col in ("figure", "value", "unit", "target", "met", "host ref (before/after)"):
        t.add_column(col)
    for f, v, u, tg, m, h in table:
        val = "-" if v is None else (f"{v:.4g}" if isinstance(v, float) else str(v))
        t.add_row(f, val, u, tg, {True: "yes", False: "NO", None: ""}[m], h)
    Console().print(t)
    print(f"wrote {args.out}")


def _rows_from_raw(name: str, entry: dict) -> list[tuple]:
    data = entry.get("results", [])
    if isinstance(data, dict) and "runs" in data:
        data = data["runs"]
    host = entry.get("host_reference", "")
    return [(*row, host) for row in rows_for(name, data if isinstance(data, list) else [data])]


def _cpus() -> int:
    import os

    return len(os.sched_getaffinity(0))


if __name__ == "__main__":
    main()
