"""``sitl`` command line: run the document's scenarios (and, later, start swarms)."""

from __future__ import annotations

import argparse
import sys
import time
from pathlib import Path

from autopilot.cli_args import stop_on_signals


def _cmd_scenario(args: argparse.Namespace) -> int:
    from rich.console import Console
    from rich.table import Table

    from autopilot.scenario import ScenarioError, builtin_names, load_scenario

    from .runners import PlantRunner, Runner, ScenarioRefused, write_outputs
    from .runners.sync_runner import AttitudeRunner

    console = Console(stderr=False)
    if args.list:
        for n in builtin_names():
            console.print(n)
        return 0
    if not args.name:
        console.print("[red]error:[/] give a scenario name or file (see --list)")
        return 2
    try:
        scn = load_scenario(args.name)
        if args.plant != "sim":
            runner = PlantRunner(scn, args.plant, check=not args.unchecked)
        else:
            runner = (AttitudeRunner if scn.rigid_body else Runner)(scn, check=not args.unchecked)
    except (ScenarioError, ScenarioRefused, ValueError, RuntimeError) as e:
        console.print(f"[red]refused:[/] {e}")
        return 2
    out = Path(args.out) if args.out else Path("runs") / scn.name
    duration = args.duration if args.duration is not None else scn.duration_s
    if duration <= 0:
        console.print("[red]error:[/] --duration must be > 0")
        return 2
    console.print(f"[bold]{scn.name}[/]: {scn.description}")
    damping = "" if scn.rigid_body else f" ({'matched' if scn.matched_damping else 'ZOH'} damping)"
    physics = (f"physics RK4 {scn.physics_rate_hz:g} Hz" if args.plant == "sim" else
               f"physics {args.plant} (each vehicle on its own plant)")
    console.print(f"law {scn.law.name} {scn.law.equations}, {scn.n} {scn.vehicle_type} vehicle(s), {duration:g} s "
                  f"simulated, control {scn.control_rate_hz:g} Hz{damping}, {physics}")
    try:
        res = runner.run(duration, progress=not args.quiet)
    except FloatingPointError as e:
        console.print(f"[red]diverged:[/] {e}")
        return 1
    files = write_outputs(res, out, plots=not args.no_plots)
    s = res.summary
    table = Table(title=f"{scn.name} summary", show_header=False)
    if scn.rigid_body:
        for a, b in _attitude_rows(s):
            table.add_row(a, b)
        console.print(table)
        console.print(f"wrote {', '.join(str(f) for f in files)}")
        return 0
    single = s["final_formation_error_m"] is None
    err_name = "tracking" if single else "formation"
    final_err = s["final_tracking_error_m"] if single else s["final_formation_error_m"]
    t1cm = s["time_to_formation_1cm_s"]
    rows = [
        (f"final {err_name} error (m)", f"{final_err:.3e}"),
        ("final velocity error (m/s)", f"{s['final_velocity_error_m_s']:.3e}"),
        ("time to 1 cm (s)", "not reached" if t1cm is None else f"{t1cm:.2f}"),
        ("max thrust (N)", f"{s['max_thrust_n']:.2f}"),
        ("a-priori thrust bound (N)", f"{s['thrust_bound_n']:.2f}"),
        ("min extraction margin gamma2 (m/s^2)", f"{s['min_extraction_margin_m_s2']:.3f}"),
        ("conditions", "all pass" if s["conditions_passed"] else "FAILED (run with --unchecked)"),
        ("wall time (s) / real-time factor", f"{s['wall_time_s']:.2f} / {s['real_time_factor']:.1f}x"),
    ]
    for k, v in s["checkpoints"].items():
        rows.append((f"{err_name} error at {k} (m)", f"{v['formation_error_m']:.3e}"))
    for a, b in rows:
        table.add_row(a, b)
    console.print(table)
    console.print(f"wrote {', '.join(str(f) for f in files)}")
    return 0


def _attitude_rows(s: dict) -> list[tuple[str, str]]:
    """The summary table of a rigid-body run (sim.runners.sync_runner)."""
    def deg(v: float | None) -> str:
        return "-" if v is None else f"{v:.3g}"

    def when(v: float | None) -> str:
        return "not reached" if v is None else f"{v:.2f}"

    bound = s["torque_bound_nm"]
    rows = [
        ("final relative attitude (deg, largest pair)", deg(s["final_relative_attitude_deg"])),
        ("time to 1 deg relative (s)", when(s["time_to_relative_1deg_s"])),
    ]
    if s["final_tracking_attitude_deg"] is not None:
        rows += [("final tracking error (deg)", deg(s["final_tracking_attitude_deg"])),
                 ("time to 1 deg tracking (s)", when(s["time_to_tracking_1deg_s"]))]
    rows += [
        ("final rates |omega_i| (rad/s)", ", ".join(f"{v:.3g}" for v in s["final_rate_norms_rad_s"])),
        ("final rate spread (rad/s)", f"{s['final_rate_spread_rad_s']:.2e}"),
        ("max |torque| (N m)", f"{s['max_torque_nm']:.1f}"),
        ("a-priori torque bound (N m)", "none (the chapter gives none)" if bound is None else f"{bound:.1f}"),
        ("Lyapunov V(0) -> V(T)", f"{s['lyapunov_initial']:.4g} -> {s['lyapunov_final']:.3g}"),
        ("conditions", "all pass" if s["conditions_passed"] else "FAILED (run with --unchecked)"),
        ("wall time (s) / real-time factor", f"{s['wall_time_s']:.2f} / {s['real_time_factor']:.0f}x"),
    ]
    for k, v in s["checkpoints"].items():
        trk = "" if v["tracking_attitude_deg"] is None else f", tracking {deg(v['tracking_attitude_deg'])}"
        rows.append((f"at {k}: relative (deg){', tracking' if trk else ''}, |omega| max",
                     f"{deg(v['relative_attitude_deg'])}{trk}, {v['max_rate_rad_s']:.3g}"))
    return rows


def _cmd_batch(args: argparse.Namespace) -> int:
    import numpy as np
    from rich.console import Console

    from autopilot.scenario import ScenarioError

    from .runners import ScenarioRefused
    from .runners.batch import BatchRunner
    from .runners.generate import generate, load_batch
    from .runners.plots import plot_batch
    from .runners.sync_runner import AttitudeRunner

    console = Console()
    try:
        base = load_batch(args.scenario, apply_generate=args.n is None)
        scn = base if args.n is None else generate(base, args.n, args.graph, args.slots, args.spacing,
                                                     args.radius, args.duration)
        if scn.rigid_body:
            # every body logged at 1 / --trajectory-every Hz; V (Python per link) for small formations only
            runner = AttitudeRunner(scn, check=not args.unchecked, log_rate_hz=1.0 / args.trajectory_every,
                                    lyapunov_samples=400 if scn.n <= 64 else 0)
        else:
            sel = [int(v) - 1 for v in args.log_vehicles.split(",")] if args.log_vehicles else None
            runner = BatchRunner(scn, check=not args.unchecked, log_vehicles=sel,
                                 trajectory_every_s=args.trajectory_every, threads=args.threads)
    except (ScenarioError, ValueError, ScenarioRefused) as e:
        console.print(f"[red]refused:[/] {e}")
        return 2
    duration = args.duration if args.duration is not None else scn.duration_s
    if duration <= 0:
        console.print("[red]error:[/] --duration must be > 0")
        return 2
    console.print(f"[bold]{scn.name}[/]: {scn.description}; law {scn.law.name}, {duration:g} s at "
                  f"{scn.control_rate_hz:g} Hz")
    res = runner.run(duration, progress=not args.quiet)
    out = Path(args.out) if args.out else Path("runs") / scn.name
    out.mkdir(parents=True, exist_ok=True)
    if scn.rigid_body:
        return _batch_rigid_outputs(args, scn, res, duration, out, console)
    s = res.summary
    _write_summary(out, s)
    np.savez_compressed(out / "batch.npz", t=res.t, formation_error_m=res.formation_error_m,
                        velocity_error_m_s=res.velocity_error_m_s, thrust_max_n=res.thrust_max_n,
                        selected_ids=res.selected + 1, x_selected=res.x_selected, traj_t=res.traj_t, traj=res.traj)
    files = [out / "summary.json", out / "batch.npz"]
    if not args.no_plots:
        files += plot_batch(res, scn, out)
    _print_figures(console, f"{scn.name}: {s['vehicles']} vehicles, {s['links']} links", files, (
        ("formation error over links, initial -> final (m)",
         f"{s['initial_formation_error_m']:.3e} -> {s['final_formation_error_m']:.3e}"),
        ("final velocity error (m/s)", f"{s['final_velocity_error_m_s']:.3e}"),
        ("max thrust / a-priori bound (N)", f"{s['max_thrust_n']:.2f} / {s['thrust_bound_n']:.2f}"),
        ("samples lost on links", f"{s['link_samples_lost']} ({100 * s['link_loss_fraction']:.2f} %)"),
        ("wall time (s) / real-time factor", f"{s['wall_time_s']:.2f} / {s['real_time_factor']:.2f}x"),
        ("cost per vehicle-step (us)", f"{s['cost_per_vehicle_step_us']:.3f}"),
    ))
    return 0


def _print_figures(console, title: str, files: list[Path], rows) -> None:
    """The run's figures as a two-column table, then the files written."""
    from rich.table import Table

    table = Table(title=title)
    table.add_column("figure")
    table.add_column("value", justify="right")
    for name, val in rows:
        table.add_row(name, val)
    console.print(table)
    console.print(f"wrote {', '.join(str(f) for f in files)}")


def _write_summary(out: Path, s: dict) -> None:
    """summary.json, atomically (a temp file, then a rename)."""
    import json

    tmp = out / "summary.json.tmp"
    tmp.write_text(json.dumps(s, indent=2))
    tmp.replace(out / "summary.json")


def _batch_rigid_outputs(args: argparse.Namespace, scn, res, duration: float, out: Path, console) -> int:
    """``sitl batch`` of a rigid-body formation (Chapter 3, :class:`sim.runners.sync_runner.AttitudeRunner`):
    summary.json, batch.npz (every body at the log rate), relative_attitude.png, the table."""
    import numpy as np

    from .runners.plots import plot_attitude_batch

    s = dict(res.summary)
    s["links"] = len(scn.links)
    s["cost_per_vehicle_step_us"] = 1e6 * res.wall_s / (scn.n * duration * scn.control_rate_hz)
    del s["final_rates_frd_rad_s"], s["torque_limited"]
    s["final_rate_norms_rad_s"] = {"max": max(s["final_rate_norms_rad_s"]), "min": min(s["final_rate_norms_rad_s"])}
    _write_summary(out, s)
    np.savez_compressed(out / "batch.npz", t=res.t, relative_attitude_deg=res.relative_attitude_deg,
                        link_angles_deg=res.link_angles_deg, quat_xyzw=res.x[:, :, 6:10],
                        rate_frd_rad_s=res.x[:, :, 10:13])
    files = [out / "summary.json", out / "batch.npz"]
    if not args.no_plots:
        files += plot_attitude_batch(res, out)
    t1 = s["time_to_relative_1deg_s"]
    _print_figures(console, f"{scn.name}: {scn.n} rigid bodies, {len(scn.links)} links", files, (
        ("largest relative attitude, initial -> final (deg)",
         f"{s['initial_relative_attitude_deg']:.3g} -> {s['final_relative_attitude_deg']:.3g}"),
        ("time to 1 deg (s)", "not reached" if t1 is None else f"{t1:.2f}"),
        ("final |omega| min / max (rad/s)",
         f"{s['final_rate_norms_rad_s']['min']:.3g} / {s['final_rate_norms_rad_s']['max']:.3g}"),
        ("max |torque| (N m)", f"{s['max_torque_nm']:.1f}"),
        ("wall time (s) / real-time factor", f"{s['wall_time_s']:.2f} / {s['real_time_factor']:.2f}x"),
        ("cost per vehicle-step (us)", f"{s['cost_per_vehicle_step_us']:.3f}"),
    ))
    return 0


class KernelProgress:
    """``sitl up``'s progress bar while the zygote loads or compiles the flight kernels (a cold
    cache: a minute of compiling, silent before). Drawn on stderr once the zygote has taken
    SHOW_AFTER_S, with a bar when the last preload's count is known, else a count; gone when done."""

    SHOW_AFTER_S = 1.0

    def __init__(self) -> None:
        self.progress = None
        self.task = None

    def __call__(self, report: dict) -> None:
        if self.progress is None:
            if report.get("done") or report.get("elapsed_s", 0.0) < self.SHOW_AFTER_S:
                return
            from rich.console import Console
            from rich.progress import BarColumn, Progress, TextColumn, TimeElapsedColumn

            self.progress = Progress(TextColumn("{task.description}"), BarColumn(), TextColumn("{task.fields[counts]}"),
                                     TimeElapsedColumn(), console=Console(stderr=True), transient=True)
            self.progress.start()
            self.task = self.progress.add_task("flight kernels", total=report.get("expected"), counts="")
        done = report["loaded"] + report["compiled"]
        what = "compiling" if report["compiled"] else "loading"
        self.progress.update(self.task, completed=done, description=f"{what} the flight kernels",
                             counts=f"{report['loaded']} loaded, {report['compiled']} compiled")
        if report.get("done"):
            self.close()

    def close(self) -> None:
        if self.progress is not None:
            self.progress.stop()
            self.progress = None


def _cmd_up(args: argparse.Namespace) -> int:
    from .swarm.launcher import print_table, start_swarm, stop_pids

    state = Path(args.state_dir)
    key = None
    bus_key = Path(args.bus_key).resolve() if args.bus_key else None
    creds = Path(args.bus_credentials).resolve() if args.bus_credentials else None
    kernels = KernelProgress()
    try:
        if bus_key is not None:
            from autopilot.swarm.auth import Secret

            key = Secret.from_file(bus_key)
        ids = [int(v) for v in args.ids.split(",")] if args.ids else None
        members, procs, epoch = start_swarm(args.n, state, args.formation, args.speed, args.swarm,
                                            log=not args.no_log, lockstep=args.lockstep, router=args.router,
                                            ids=ids, epoch=args.epoch, first_instance=args.first_instance,
                                            latency=args.latency, start=args.start, spawn=args.spawn,
                                            spacing_m=args.spacing, bus_key=bus_key,
                                            bus_credentials=creds, zygote=not args.no_zygote, laws=args.law,
                                            companions=args.companions, companion_start_s=args.companion_start,
                                            progress=kernels)
    except (ValueError, OSError) as e:
        print(f"sitl up: {e}", file=sys.stderr)
        return 2
    finally:
        kernels.close()
    print_table(members, epoch, formation=args.formation is not None and not args.companions)
    if args.companions:
        cmd = members[0].companion_cmd
        print(f"companions (log: {state}/companion-ID.out) arm, take off and fly the formation from "
              f"t = {float(cmd[cmd.index('--start-at') + 1]):g} s")
    if args.lockstep:
        from .swarm.launcher import run_clock

        try:
            sim_s, wall_s = run_clock([m.sysid for m in members], args.swarm, [m.bus_endpoint for m in members],
                                      args.step, args.duration or 60.0, key=key, credentials_dir=creds)
            print(f"lockstep: {sim_s:.2f} s simulated in {wall_s:.2f} s wall = {sim_s / wall_s:.1f}x real time")
        except (TimeoutError, KeyboardInterrupt) as e:
            print(f"sitl up: {e}", file=sys.stderr)
        finally:
            stop_pids([p.pid for p in procs])
            (state / "swarm.json").unlink(missing_ok=True)
        return 0
    if args.detach:
        if args.respawn:  # a supervisor in the background keeps them running
            from .swarm.supervisor import start_supervisor

            pid = start_supervisor(state)
            print(f"supervisor pid {pid} respawns a vehicle that exits")
        print(f"running in the background; stop with: sitl down --state-dir {state}")
        return 0
    from .swarm.supervisor import Supervisor

    try:
        supervisor = Supervisor(state, respawn=args.respawn, procs=procs)
    except ValueError as e:
        stop_pids([p.pid for p in procs])
        print(f"sitl up: {e}", file=sys.stderr)
        return 2
    stopped = stop_on_signals()
    end = None if args.duration is None else time.monotonic() + args.duration
    try:
        while not stopped() and (end is None or time.monotonic() < end):
            for note in supervisor.poll():
                print(f"sitl up: {note}", flush=True)
            if len(supervisor.gave_up) == len(supervisor.members):
                break
            time.sleep(0.2)
    finally:
        supervisor.stop()
        (state / "swarm.json").unlink(missing_ok=True)
    codes = [supervisor.procs[pid].poll() for pid in supervisor.pids() if pid in supervisor.procs]
    print(f"stopped {len(codes)} vehicles (exit codes {codes})")
    return 0


def _cmd_supervise(args: argparse.Namespace) -> int:
    """The background supervisor of ``sitl up --detach --respawn`` (stopped by ``sitl down``)."""
    from .swarm.supervisor import Supervisor

    stopped = stop_on_signals()
    supervisor = Supervisor(Path(args.state_dir))
    while not stopped() and len(supervisor.gave_up) < len(supervisor.members):
        for note in supervisor.poll():
            print(f"sitl supervise: {note}", flush=True)
        time.sleep(0.2)
    return 0


def _cmd_down(args: argparse.Namespace) -> int:
    from .swarm.launcher import stop_swarm

    pids = stop_swarm(Path(args.state_dir))
    print(f"stopped {len(pids)} vehicle process(es)" if pids else "no swarm running here")
    return 0


def main(argv: list[str] | None = None) -> int:
    parser = argparse.ArgumentParser(prog="sitl", description="VTOL formation SITL")
    # (the metavar lists the commands a user runs: supervise is sitl up --detach --respawn's own)
    sub = parser.add_subparsers(dest="command", required=True,
                                metavar="{scenario,batch,up,down,demo,router,credentials,plant}")
    sc = sub.add_parser("scenario", help="run a scenario in one process (built-in name or YAML file)")
    sc.add_argument("name", nargs="?", help="built-in name (thesis-5.1, ...) or a scenario YAML file")
    sc.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    sc.add_argument("--out", help="output directory (default: runs/NAME)")
    sc.add_argument("--list", action="store_true", help="list the built-in scenarios")
    sc.add_argument("--unchecked", action="store_true", help="run even if a condition of the theorem fails")
    sc.add_argument("--no-plots", action="store_true", help="skip the PNG plots")
    sc.add_argument("--quiet", action="store_true", help="no progress bar")
    sc.add_argument("--plant", choices=("sim", "rotorpy"), default="sim",
                    help="the physics: this project's engine (default) or RotorPy 3.0's multirotor (the rotorpy extra; "
                         "each vehicle's flight software on its own plant)")
    bt = sub.add_parser("batch", help="fly a large formation in one compiled pass per period (N up to 10 000)")
    bt.add_argument("scenario", nargs="?", default="thesis-5.1",
                    help="the scenario (a file may hold generate: {n, graph, slots, spacing_m, radius_m}), or with -n "
                         "the base whose law, gains, reference and latency are copied")
    bt.add_argument("-n", type=int, help="generate a formation of N vehicles from the scenario")
    bt.add_argument("--graph", choices=("ring", "grid", "rgg", "tree"), default="ring",
                    help="links (with -n; tree: the binary heap, for the Chapter 3 laws that need one)")
    bt.add_argument("--slots", choices=("circle", "grid"), default="circle", help="slot layout (with -n)")
    bt.add_argument("--spacing", type=float, default=3.0, help="slot spacing in m (with -n)")
    bt.add_argument("--radius", type=float, help="rgg: link slots closer than this (m; default 1.6 x spacing)")
    bt.add_argument("--duration", type=float, help="simulated seconds (default: the scenario's)")
    bt.add_argument("--log-vehicles", help="vehicle ids logged in full at the log rate (default: 1-4)")
    bt.add_argument("--trajectory-every", type=float, default=1.0,
                    help="every vehicle's state every this many s (0: statistics only; default 1)")
    bt.add_argument("--out", help="output directory (default: runs/NAME)")
    bt.add_argument("--threads", type=int,
                    help="threads of the pass (default: every core from 16 vehicles, one below; same results)")
    bt.add_argument("--unchecked", action="store_true", help="run even if a condition of the theorem fails")
    bt.add_argument("--no-plots", action="store_true")
    bt.add_argument("--quiet", action="store_true", help="no progress bar")
    up = sub.add_parser("up", help="start a swarm of vehicle processes")
    up.add_argument("-n", type=int, help="number of vehicles (default: the formation's)")
    up.add_argument("--formation", help="fly this scenario's formation over the bus (built-in name or YAML)")
    up.add_argument("--speed", type=float, default=1.0, help="simulation speed factor")
    up.add_argument("--state-dir", default="sitl_state", help="parameters, logs and swarm.json")
    up.add_argument("--swarm", default="default")
    up.add_argument("--duration", type=float, help="stop the swarm after this many wall seconds")
    up.add_argument("--detach", action="store_true", help="leave the swarm running; stop with sitl down")
    up.add_argument("--bus-key", help="the swarm's key file (mode 0600; e.g. from 'gcs signing keygen'): every "
                                      "formation-bus and lockstep message authenticated")
    up.add_argument("--bus-credentials", help="the swarm's zenoh credentials directory (sitl credentials), with "
                                              "--router: each vehicle authenticates as vehicle-ID")
    up.add_argument("--respawn", action="store_true",
                    help="restart a vehicle that dies (it rejoins on the swarm's clock); sitl down stops them all")
    up.add_argument("--law", action="append", default=[], metavar="FILE.py:NAME",
                    help="a law from outside the package that every vehicle loads, so that a formation of it can "
                         "be uploaded (gcs formation upload); a file or an entry point of vtol_sitl.laws; repeatable")
    up.add_argument("--companions", action="store_true",
                    help="with --formation: each vehicle a plain PX4-style vehicle, and one autopilot-companion "
                         "process per vehicle flies the law through OFFBOARD attitude setpoints")
    up.add_argument("--companion-start", type=float, metavar="S",
                    help="with --companions: the formation's start on the swarm's clock (default: time to take off)")
    up.add_argument("--no-log", action="store_true")
    up.add_argument("--no-zygote", action="store_true",
                    help="start each vehicle as an interpreter of its own (default: forked from one warmed-up "
                         "parent, sharing its memory)")
    up.add_argument("--latency", help="every link's latency: DELAY[,jitter=S][,loss=P][,burst=S], DELAY in "
                                      "seconds or abs_sine:TAU[:OMEGA] (default: the formation file's)")
    up.add_argument("--spawn", choices=("line", "grid", "point"), default="line",
                    help="without a formation: where the vehicles spawn, each with its home (default: a line east)")
    up.add_argument("--spacing", type=float, default=3.0, help="spawn spacing in metres (default 3, as PX4)")
    up.add_argument("--start", choices=("air", "ground"), default="air",
                    help="air: the formation's initial states, flying it at once (default); ground: vehicles on "
                         "the ground, FORMATION entered from HOLD by a mode command")
    clock = up.add_mutually_exclusive_group()
    clock.add_argument("--realtime", action="store_true", help="real-time clock at --speed (the default)")
    clock.add_argument("--lockstep", action="store_true",
                    help="advance all vehicles on one shared clock, as fast as they can (needs --formation); "
                         "--duration is then simulated seconds")
    up.add_argument("--step", type=float, default=0.02,
                    help="lockstep step (simulated s); zero-delay links are predicted over at most one step")
    up.add_argument("--router", help="connect every vehicle only to this zenoh router endpoint (several hosts)")
    up.add_argument("--ids", help="start only these vehicle ids of the formation (this host's share)")
    up.add_argument("--epoch", type=float, help="common start time (time.time()) shared by every host")
    up.add_argument("--first-instance", type=int, default=0, help="instance number of the first vehicle here")
    dm = sub.add_parser("demo", help="four vehicles: take off, upload the square, fly it, land, report")
    dm.add_argument("--speed", type=float, default=2.0, help="simulation speed factor")
    dm.add_argument("--seconds", type=float, default=40.0, help="simulated seconds of formation flight")
    dm.add_argument("--out", default="runs/demo", help="report directory")
    dm.add_argument("--no-live", action="store_true", help="no live view (for logs and CI)")
    rt = sub.add_parser("router", help="run a zenoh router for vehicles on several hosts")
    rt.add_argument("--listen", default="tcp/127.0.0.1:7446", help="endpoints, comma separated")
    rt.add_argument("--credentials", help="the swarm's credentials directory (sitl credentials): only its "
                                          "identities connect, each vehicle publishes only its own state")
    cr = sub.add_parser("credentials", help="make the swarm's zenoh credentials (CA, certificates, passwords)")
    cr.add_argument("dir", help="directory to make or complete (mode 0700)")
    cr.add_argument("-n", type=int, required=True, help="vehicles 1..N (and the lockstep clock)")
    cr.add_argument("--host", action="append", default=[],
                    help="an address or name the router serves on, besides 127.0.0.1 (repeatable)")
    down = sub.add_parser("down", help="stop the swarm started with sitl up")
    down.add_argument("--state-dir", default="sitl_state")
    pl = sub.add_parser("plant", help="serve one vehicle's physics over PX4's simulator protocol (TCP, lockstep)")
    pl.add_argument("--listen", default="tcp://127.0.0.1:4560", help="where the autopilot connects (%(default)s)")
    pl.add_argument("--rate", type=float, help="physics and HIL_SENSOR rate in Hz (default 250, PX4's; with "
                                               "--scenario its control rate)")
    pl.add_argument("--realtime", action="store_true", help="never lockstep: step at the wall clock at --speed")
    pl.add_argument("--speed", type=float, default=1.0,
                    help="sim seconds per wall second (default 1, as Gazebo's real-time factor); 0 in lockstep: as "
                         "fast as the autopilot answers")
    pl.add_argument("--lockstep-timeout", type=float, default=1.0,
                    help="in lockstep, step on with the last controls after this many s without an answer")
    pl.add_argument("--home", help="home LAT,LON,ALT (the GNSS origin; the autopilot's --home must match)")
    pl.add_argument("--spawn", help="N,E: where the vehicle spawns on the ground (m about home)")
    pl.add_argument("--scenario", help="spawn a scenario's vehicle in the air at its initial state (with --vehicle-id)")
    pl.add_argument("--vehicle-id", type=int, help="the scenario's vehicle this plant is")
    pl.add_argument("--param", action="append", default=[], metavar="NAME=VALUE",
                    help="a vehicle parameter for the physics (VEH_* body, SIM_* realism); repeatable")
    pl.add_argument("--seed", type=int, default=0, help="seed of the wind and sensor noise")
    pl.add_argument("--truth-log", help="CSV of the true state at 100 Hz")
    pl.add_argument("--duration", type=float, help="stop after this many wall seconds")
    pl.add_argument("--once", action="store_true", help="exit when the first autopilot disconnects")
    sv = sub.add_parser("supervise")  # no help: not listed (an internal command)
    sv.add_argument("--state-dir", default="sitl_state")
    args = parser.parse_args(argv)
    if args.command == "scenario":
        return _cmd_scenario(args)
    if args.command == "up":
        return _cmd_up(args)
    if args.command == "batch":
        return _cmd_batch(args)
    if args.command == "down":
        return _cmd_down(args)
    if args.command == "plant":
        from .plants.px4_server import cmd_plant

        return cmd_plant(args)
    if args.command == "supervise":
        return _cmd_supervise(args)
    if args.command == "demo":
        from .demo import run_demo

        try:
            rep = run_demo(Path(args.out), args.speed, args.seconds, live=not args.no_live)
        except (RuntimeError, OSError) as e:
            print(f"sitl demo: {e}", file=sys.stderr)
            return 1
        return 0 if rep.get("landed") and (rep.get("final_formation_error_m") or 1) < 0.05 else 1
    if args.command == "router":
        from .swarm.router import serve

        return serve([e for e in args.listen.split(",") if e],
                     Path(args.credentials) if args.credentials else None)
    if args.command == "credentials":
        from autopilot.swarm.credentials import CredentialsError

        from .swarm.credentials import make_credentials

        try:
            made = make_credentials(Path(args.dir), args.n, args.host)
        except (CredentialsError, OSError) as e:
            print(f"sitl credentials: {e}", file=sys.stderr)
            return 2
        print(f"{args.dir}: {', '.join(made) if made else 'nothing new'}; copy ca.pem and vehicle-N.* to the "
              f"host that flies vehicle N, users.txt and router.* to the router's")
        return 0
    parser.error(f"unknown command {args.command}")
    return 2


if __name__ == "__main__":
    sys.exit(main())
