"""``sitl up`` / ``sitl down``: start and stop a swarm of vehicle processes on this machine.

Each vehicle is one ``autopilot`` process: instance i, API link to 14540+i, ground-station link to
14550 (every vehicle, as PX4 SITL does), and for a formation a Zenoh peer listening on
``tcp/127.0.0.1:BUS_PORT+i`` that connects to every earlier vehicle's endpoint (a full mesh with
no scouting). The swarm's processes and ports are written to ``STATE_DIR/swarm.json`` so that
``sitl down`` (or Ctrl-C on ``sitl up``) stops every one of them by pid.
"""

from __future__ import annotations

import json
import math
import os
import signal
import subprocess
import sys
import threading
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

import autopilot
from autopilot.companion.companion import takeoff_altitude
from autopilot.control.jit import cache_root
from autopilot.flight.params import write_durably
from autopilot.scenario import Scenario, load_scenario
from autopilot.scenario.rigid_body import check_start
from autopilot.scenario.user_laws import absolute_reference, load_law
from autopilot.swarm import lockstep
from autopilot.swarm.bus import zenoh_config
from autopilot.swarm.credentials import BusCredentials, vehicle_identity

from .vehicle_process import build_vehicle
from .zygote import PROGRESS_FILE, ForkedProcess, compile_kernels, is_zygote, start_time, wait_ready
from .zygote import spawn as zygote_spawn

BUS_PORT = 7447
SPAWN_SPACING_M = 3.0  # PX4's multi-vehicle SITL scripts: 3 m apart




@dataclass
class Member:
    instance: int
    sysid: int
    pid: int
    api_port: int
    gcs_port: int
    bus_endpoint: str
    cmd: list[str] | None = None  # the vehicle's command line (a respawn runs it again)
    respawns: int = 0
    companion_pid: int | None = None  # its companion process (sitl up --companions)
    companion_cmd: list[str] | None = None


def write_swarm(state_dir: Path, info: dict, members: list[Member]) -> None:
    write_durably(state_dir / "swarm.json", json.dumps(dict(info, members=[m.__dict__ for m in members]), indent=1))


# a vehicle's command line: its own interpreter's, or (forked) its zygote's
VEHICLE_MODULES = (b"sim.swarm.vehicle_process", b"sim.swarm.zygote")
COMPANION_MODULE = b"autopilot.companion.cli"


def is_vehicle(pid: int, state_dir: Path | None = None, module: bytes | tuple[bytes, ...] = VEHICLE_MODULES) -> bool:
    """``pid`` is a vehicle process or its zygote (or, with ``module=b"supervise"``, a supervisor)
    of the swarm in ``state_dir`` if given: never signal a recycled pid."""
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
    except OSError:
        return False
    modules = (module,) if isinstance(module, bytes) else module
    if not any(mod in args for mod in modules):
        return False
    if state_dir is None:
        return True
    try:
        given = Path(args[args.index(b"--state-dir") + 1].decode()).resolve()
    except (ValueError, IndexError):
        return False
    return given == state_dir.resolve()


def swarm_vehicle_pids(state_dir: Path, module: bytes | tuple[bytes, ...] = VEHICLE_MODULES) -> list[int]:
    """Every running vehicle process (or supervisor) of the swarm in ``state_dir``, recorded or not
    (a respawned or restarted one included), found by its command line."""
    pids = []
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit() and int(entry.name) != os.getpid() and is_vehicle(int(entry.name), state_dir,
                                                                                   module):
            pids.append(int(entry.name))
    return sorted(pids)


def start_swarm(
    n: int | None, state_dir: Path, scenario: str | None = None, speed: float = 1.0, swarm: str = "default",
    bus_port: int = BUS_PORT, gcs_port: int = 14550, api_base: int = 14540, log: bool = True,
    start_delay_s: float | None = None, lockstep: bool = False, router: str | None = None,
    ids: list[int] | None = None, epoch: float | None = None, first_instance: int = 0,
    latency: str | None = None, start: str = "air", spawn: str = "line", spacing_m: float = SPAWN_SPACING_M,
    bus_key: Path | None = None, bus_credentials: Path | None = None, zygote: bool = True,
    laws: list[str] | None = None, companions: bool = False, companion_start_s: float | None = None,
    progress=None,
) -> tuple[list[Member], list[subprocess.Popen], float | None]:
    """Start the processes; returns the members, their process objects (then the zygote's, if
    any: stop them all) and the formation epoch.

    With ``zygote`` (the default) the vehicles are forked from one warmed-up parent
    (:mod:`sim.swarm.zygote`): they share its imports and compiled kernels and start in milliseconds;
    without it each is an interpreter of its own.

    With ``router`` every vehicle connects only to that Zenoh router (vehicles on several hosts);
    ``ids`` starts only those vehicles of the formation (this host's share) and ``epoch`` gives the
    swarm's common start time (the same on every host). ``latency`` replaces every link's latency
    (``sitl up --latency``); ``bus_key`` is the swarm's key file (every bus and clock message
    sealed); ``bus_credentials`` the swarm's zenoh credentials directory (sitl credentials; with a
    ``router`` only: each vehicle authenticates to it as vehicle-ID); ``start`` is "air" (the
    scenario's initial states, formation at the epoch) or "ground" (on the ground, FORMATION
    entered from HOLD by command). Without a formation the vehicles spawn on a ``spawn`` layout
    ("line", "grid" or "point") ``spacing_m`` apart, each with its home there (a formation's
    vehicles spawn below their initial positions). ``laws``: laws from outside the package
    (``FILE.py:NAME``, relative to the current directory, or entry points) that every vehicle
    loads at start, so that formations of them can be uploaded; each is loaded here first, and a
    bad one refused before any vehicle starts.

    With ``companions`` each vehicle of the formation is a plain PX4-style vehicle (on the ground
    below its initial position, no formation of its own) and one ``autopilot-companion`` process
    flies the formation's law on it through OFFBOARD (:mod:`autopilot.companion`): it takes off to
    the initial height and engages at ``companion_start_s`` on the swarm's clock (default:
    :func:`companion_start_s`).

    ``progress`` is called with the zygote's reports while it loads, or on a cold cache compiles,
    the kernels (:func:`sim.swarm.zygote.read_progress`: loaded, compiled, expected, elapsed_s,
    done): ``sitl up`` draws them as a progress bar."""
    laws = [law_reference(ref) for ref in laws or []]
    vids = list(range(1, (n or 0) + 1))
    scn = None
    if scenario is not None:
        if Path(scenario).is_file():  # the vehicles load it, and a law file beside it, from any directory
            scenario = str(Path(scenario).resolve())
        scn = load_scenario(scenario, latency=latency)
        bad = [v for v in scn.verdicts if not v.passed]
        if bad:
            raise ValueError(f"formation {scn.name} refused: {bad[0].equation}: {bad[0].detail}")
        vids = [v.vid for v in scn.vehicles]
        if ids is not None:
            unknown = sorted(set(ids) - set(vids))
            if unknown:
                raise ValueError(f"vehicle ids {unknown} are not in {scn.name}")
            vids = [v for v in vids if v in ids]
        if n is not None and n != len(vids):
            raise ValueError(f"scenario {scn.name} has {len(vids)} vehicles, -n says {n}")
    if not vids:
        raise ValueError("nothing to start: give -n N or a formation")
    if companions:
        why = ("--companions needs --formation" if scn is None else
               "--companions: a rigid-body formation (Chapter 3) has no thrust for a companion to command"
               if scn.rigid_body else "--companions: not with --lockstep (a companion flies on the wall clock)"
               if lockstep else "--companions: not with --router yet (the companions meet in a mesh)"
               if router is not None else None)
        if why:
            raise ValueError(why)
    why = capacity_refusal(len(vids), speed, lockstep, zygote)
    if why:
        raise ValueError(why)
    state_dir.mkdir(parents=True, exist_ok=True)
    if lockstep and scenario is None:
        raise ValueError("--lockstep needs --formation")
    if scn is not None:
        check_start(scn, start)
    if lockstep and start != "air":
        raise ValueError("--lockstep flies the formation from the scenario's initial states (--start air)")
    if latency is not None and scenario is None:
        raise ValueError("--latency needs --formation")
    if bus_credentials is not None:
        if router is None:
            raise ValueError("--bus-credentials authenticate to a router: they need --router")
        for vid in vids:
            BusCredentials(bus_credentials, vehicle_identity(vid)).check([], [router])
    prefix, env = vehicle_command()
    zproc = sock = None
    cold = False
    if zygote:  # it loads (or compiles) every kernel before it forks the first vehicle
        if laws or (scn is not None and scn.law.source != "document"):
            # a law from a file: the zygote preloads the document's dispatch, each vehicle takes the
            # one with this law once it has loaded the file: compiled (or loaded) here first, so that
            # the vehicles load it from the disk cache before the epoch
            precompile(scn if scn is not None else "thesis-6.1", state_dir)
        sock = zygote_socket_path(first_instance)
        zproc, cold = start_zygote(state_dir, sock, prefix, env, progress=progress)
    else:
        # compile (or load) every kernel here once, so that no vehicle misses the start compiling
        # (the kernels serve every law: any formation warms them)
        precompile(scn if scn is not None else "thesis-6.1", state_dir)
    start_file = state_dir / START_FILE
    start_file.unlink(missing_ok=True)  # an earlier swarm's start is not this one's
    # a cold zygote compiles after it has forked the vehicles, which initialise meanwhile (MAVLink,
    # arming refused): the epoch is set once the kernels are in the disk cache
    epoch_given = epoch
    delay = start_delay_s if start_delay_s is not None else default_start_delay_s(len(vids), zygote)
    if not lockstep and epoch is None and not cold:  # one clock for the swarm, formation or not
        epoch = time.time() + delay
    wait_args = ["--start-file", str(start_file), "--kernel-progress", str(state_dir / PROGRESS_FILE)]
    clock_args = wait_args if cold else ["--epoch", repr(epoch)]  # how each vehicle learns the epoch
    members: list[Member] = []
    procs: list[subprocess.Popen] = []
    endpoints = [f"tcp/127.0.0.1:{bus_port + first_instance + i}" for i in range(len(vids))]
    spots = spawn_positions(len(vids), spawn, spacing_m)
    for i, vid in enumerate(vids):
        inst = first_instance + i
        cmd = [*prefix, "--instance", str(inst), "--sysid", str(vid),
               "--state-dir", str(state_dir), "--speed", str(speed),
               "--gcs-url", f"udp://127.0.0.1:{gcs_port}", "--api-url", f"udp://127.0.0.1:{api_base + inst}",
               "--swarm", swarm]
        if not log:
            cmd.append("--no-log")
        if bus_key is not None:
            cmd += ["--bus-key", str(bus_key)]
        if bus_credentials is not None:
            cmd += ["--bus-credentials", str(bus_credentials)]
        for ref in laws:
            cmd += ["--law", ref]
        if companions:  # a plain vehicle below its initial position; the formation is its companion's
            x0 = next(v.x0 for v in scn.vehicles if v.vid == vid)
            cmd += [*clock_args, "--spawn", f"{float(x0[0])!r},{float(x0[1])!r}"]
        elif scenario is not None:
            if router is not None:  # clients of the router: they meet only through it
                cmd += ["--scenario", scenario, "--vehicle-id", str(vid), "--bus-connect", router,
                        "--bus-mode", "client"]
            else:
                cmd += ["--scenario", scenario, "--vehicle-id", str(vid),
                        "--bus-listen", endpoints[i], "--bus-connect", ",".join(endpoints[:i])]
            cmd += ["--lockstep", *(wait_args if cold else [])] if lockstep else clock_args
            cmd += ["--start", start] + (["--latency", latency] if latency is not None else [])
        else:  # bus endpoints for a formation that gcs uploads later
            cmd += [*clock_args, "--spawn", f"{spots[i][0]!r},{spots[i][1]!r}"]
            cmd += (["--bus-connect", router, "--bus-mode", "client"] if router is not None else
                    ["--bus-listen", endpoints[i], "--bus-connect", ",".join(endpoints[:i])])
        out_path = state_dir / f"vehicle-{vid}.out"
        if zproc is not None:
            out_path.write_text("")
            p = ForkedProcess(zygote_spawn(sock, cmd[len(prefix):], out_path), state_dir)
        else:
            out = out_path.open("w")
            # a new session: Ctrl-C reaches the launcher, which stops the vehicles in order
            p = subprocess.Popen(cmd, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
            out.close()
        procs.append(p)
        bus = router if router else endpoints[i]
        members.append(Member(inst, vid, p.pid, api_base + inst, gcs_port, bus, cmd))
    if cold:
        try:
            compile_kernels(sock, zproc, state_dir, progress=progress)
        except (OSError, TimeoutError) as e:
            stop_pids([*(p.pid for p in procs), zproc.pid])
            raise OSError(f"{e}: see {state_dir / 'zygote.out'}") from None
        if not lockstep and epoch_given is None:
            # each vehicle now loads the kernels from the disk cache itself (a copy of its own)
            epoch = time.time() + delay + COLD_LOAD_S * len(vids) / max(1, os.cpu_count() or 1)
        write_durably(start_file, json.dumps({"epoch": epoch}))
    if companions:
        start_at = companion_start_s if companion_start_s is not None else default_companion_start_s(scn)
        for i, mem in enumerate(members):
            ccmd = [sys.executable, "-P", "-m", "autopilot.companion.cli", "--connect",
                    f"udpin://127.0.0.1:{mem.api_port}", "--formation", scenario, "--id", str(mem.sysid),
                    "--sysid", str(mem.sysid), "--epoch", repr(epoch), "--start-at", repr(start_at),
                    "--bus-listen", endpoints[i], "--bus-connect", ",".join(endpoints[:i]), "--swarm", swarm,
                    "--state-dir", str(state_dir)]
            ccmd += (["--latency", latency] if latency is not None else []) + (
                ["--bus-key", str(bus_key)] if bus_key is not None else [])
            with (state_dir / f"companion-{mem.sysid}.out").open("w") as out:
                cp = subprocess.Popen(ccmd, stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
            procs.append(cp)
            mem.companion_pid, mem.companion_cmd = cp.pid, ccmd
    write_swarm(state_dir, {"swarm": swarm, "scenario": scenario, "latency": latency, "start": start,
                             "epoch": epoch, "lockstep": lockstep, "companions": companions,
                             "zygote": {"pid": zproc.pid, "socket": str(sock)} if zproc is not None else None},
                 members)
    if zproc is not None:
        procs.append(zproc)
    return members, procs, epoch


def default_companion_start_s(scn: Scenario) -> float:
    """When companions start the formation (s on the swarm's clock): time for every companion to start
    and arm its vehicle (about 5 s on two busy cores) and for the vehicle to climb to its initial
    height (MPC_Z_VEL_MAX_UP 2 m/s, jerk-limited: under 1 s per metre). A companion ready later
    starts when it is ready, on the same reference time."""
    highest = max(takeoff_altitude(scn, v.vid) for v in scn.vehicles)
    return round(6.0 + 1.0 * highest, 1)


def law_reference(ref: str) -> str:
    """Load law ``ref`` here (a ScenarioError names the file, the line and what is wrong) and
    return it as every vehicle can load it from any directory: a file's path made absolute."""
    ref = absolute_reference(ref)
    load_law(ref)
    return ref


def zygote_socket_path(first_instance: int = 0) -> Path:
    """A socket path of its own for each launch (two launches may share a state folder, as two
    "hosts" of one machine do), short enough for AF_UNIX (108 bytes), in a folder only this user
    may enter."""
    import tempfile

    d = Path(tempfile.gettempdir()) / f"sitl-zygote-{os.getuid()}"
    d.mkdir(mode=0o700, exist_ok=True)
    if d.stat().st_uid != os.getuid() or d.stat().st_mode & 0o077:
        raise OSError(f"{d} is not this user's alone: remove it")
    return d / f"{os.getpid()}-{first_instance}-{time.monotonic_ns() % 10**9}.sock"


START_FILE = "swarm-start.json"  # the epoch, written once a cold zygote's kernels are compiled
COLD_LOAD_S = 1.0  # a vehicle's load of the kernels from the disk cache after a cold start (0.7 s, 2 cores)


def default_start_delay_s(n: int, zygote: bool) -> float:
    """Wall seconds from the launch to a swarm's epoch, enough for ``n`` vehicles to be up: forked
    from a ready zygote each is flying its loop 0.1-0.55 s after the launch (4 vehicles, this
    2-core machine); an interpreter of its own imports for about 2 s first."""
    return 1.5 + 0.1 * n if zygote else 3.0 + 0.3 * n


def start_zygote(state_dir: Path, sock: Path, prefix: list[str], env: dict[str, str],
                 timeout_s: float = 180.0, progress=None) -> tuple[subprocess.Popen, bool]:
    """The swarm's zygote (``python -m sim.swarm.zygote``, with the vehicles' interpreter options from their
    command ``prefix`` and their environment), ready to fork vehicles, and whether it is cold (it
    compiles when asked: :func:`sim.swarm.zygote.compile_kernels`). ``progress`` is called with
    its reports while it loads the kernels (:func:`sim.swarm.zygote.read_progress`)."""
    out = (state_dir / "zygote.out").open("w")
    (state_dir / PROGRESS_FILE).unlink(missing_ok=True)  # an earlier zygote's reports are not this one's
    p = subprocess.Popen([*prefix[:-1], "sim.swarm.zygote", str(sock), "--state-dir", str(state_dir)], stdout=out,
                         stderr=subprocess.STDOUT, env=env, start_new_session=True)
    out.close()
    try:
        cold = wait_ready(sock, p, timeout_s, progress, state_dir)
    except (OSError, TimeoutError) as e:
        stop_pids([p.pid])
        raise OSError(f"{e}: see {state_dir / 'zygote.out'}") from None
    return p, cold


VEHICLE_MEMORY_GB = 0.25  # resident memory of one vehicle process (bench/fleet.py: 236 MB RSS)
VEHICLE_FORKED_MEMORY_GB = 0.025  # forked from the zygote: PSS 13.5-18.7 MB in a 16-swarm (bench/memory.py)
ZYGOTE_MEMORY_GB = 0.2  # the zygote itself (190 MB resident, shared out among its vehicles)
VEHICLE_CPU_AT_1X = 0.05  # of a core, per vehicle at 1x real time (bench/bus.py, bench/fleet.py: 3.4-6.7 %)


def capacity_refusal(n: int, speed: float, lockstep: bool = False, zygote: bool = True) -> str | None:
    """Why ``n`` vehicle processes at ``speed`` cannot run on this machine (None: they can): their
    memory beyond 90 % of what is available (forked from a zygote they share most of it), or (real
    time) their CPU beyond 1.5 times the cores (lockstep waits for the slowest, so only memory
    counts there)."""
    try:
        avail_gb = next(int(line.split()[1]) for line in Path("/proc/meminfo").read_text().splitlines()
                        if line.startswith("MemAvailable:")) / 2**20
    except (OSError, StopIteration, ValueError):
        avail_gb = math.inf
    cores = len(os.sched_getaffinity(0)) if hasattr(os, "sched_getaffinity") else (os.cpu_count() or 1)
    need_gb = ZYGOTE_MEMORY_GB + n * VEHICLE_FORKED_MEMORY_GB if zygote else n * VEHICLE_MEMORY_GB
    if need_gb > 0.9 * avail_gb:
        return (f"{n} vehicles need about {need_gb:.1f} GB of memory, this machine has {avail_gb:.1f} GB available: "
                "start fewer")
    need_cores = n * VEHICLE_CPU_AT_1X * speed
    if not lockstep and need_cores > 1.5 * cores:
        return (f"{n} vehicles at {speed:g}x real time need about {need_cores:.1f} cores, this machine has {cores}: "
                "start fewer, lower --speed, or use --lockstep")
    return None


def spawn_positions(n: int, layout: str = "line", spacing_m: float = SPAWN_SPACING_M) -> list[tuple[float, float]]:
    """Where ``n`` vehicles spawn (north, east in metres of the swarm's frame), as PX4's multi-vehicle
    scripts place them: on a line eastwards, on a square-ish grid, or all at one point."""
    if layout not in ("line", "grid", "point"):
        raise ValueError(f"spawn layout must be line, grid or point, got {layout!r}")
    if not (math.isfinite(spacing_m) and spacing_m >= 0):
        raise ValueError(f"spawn spacing must be >= 0 m, got {spacing_m}")
    if layout == "point":
        return [(0.0, 0.0)] * n
    if layout == "line":
        return [(0.0, k * spacing_m) for k in range(n)]
    cols = math.ceil(math.sqrt(n))
    return [(float((k // cols) * spacing_m), float((k % cols) * spacing_m)) for k in range(n)]


def bytecode_cache_dir() -> Path:
    """Where vehicle processes keep their compiled bytecode: $XDG_CACHE_HOME/vtol-sitl/pycache."""
    return cache_root() / "pycache"


def seed_bytecode_cache(prefix: Path | None = None) -> int:
    """Copy into the bytecode cache ``prefix`` (default :func:`bytecode_cache_dir`) the compiled
    bytecode of every module this process has imported that has it beside its sources (what pip
    compiled in site-packages): under PYTHONPYCACHEPREFIX Python looks only there, and a new cache
    would otherwise compile numpy, numba and pymavlink again (3.5 s more before the first
    heartbeat of a cold start, on this 2-core machine). Returns how many it copied."""
    import importlib.util
    import shutil

    prefix = Path(prefix or bytecode_cache_dir())
    copied = 0
    old = sys.pycache_prefix
    try:
        for mod in list(sys.modules.values()):
            src, cached = getattr(mod, "__file__", None), getattr(mod, "__cached__", None)
            if not src or not cached or not src.endswith(".py") or "__pycache__" not in cached:
                continue
            sys.pycache_prefix = str(prefix)
            dest = Path(importlib.util.cache_from_source(src))
            sys.pycache_prefix = old
            if dest.exists() or not os.path.isfile(cached):
                continue
            try:
                dest.parent.mkdir(parents=True, exist_ok=True)
                shutil.copy2(cached, dest)  # its header holds the source's mtime and size: still valid
                copied += 1
            except OSError:
                pass  # a cache we cannot write: the vehicles compile it
    finally:
        sys.pycache_prefix = old
    return copied


def vehicle_command() -> tuple[list[str], dict[str, str]]:
    """The command (without its options) and environment of a vehicle process.

    The vehicles import the very copy of the package this launcher runs from (a checkout, or
    site-packages): -P keeps the current directory off their sys.path. Run from a source tree
    with the package installed, they would otherwise import the tree, whose compiled kernels
    precompile() did not cache, and compile them, four at once, while the swarm's clock runs."""
    env = dict(os.environ, PYTHONUNBUFFERED="1")
    env.setdefault("OPENBLAS_NUM_THREADS", "1")  # 3x3 algebra: a BLAS thread pool per vehicle only costs
    # bytecode in a cache of our own (never beside the sources): a vehicle then starts in 0.45 s
    # instead of 0.70 s where the environment says PYTHONDONTWRITEBYTECODE (many containers do)
    env.pop("PYTHONDONTWRITEBYTECODE", None)
    env.setdefault("PYTHONPYCACHEPREFIX", str(bytecode_cache_dir()))
    if env["PYTHONPYCACHEPREFIX"] == str(bytecode_cache_dir()):
        seed_bytecode_cache()
    root = Path(autopilot.__file__).resolve().parents[1]
    env["PYTHONPATH"] = os.pathsep.join(p for p in (str(root), os.environ.get("PYTHONPATH", "")) if p)
    return [sys.executable, "-P", "-m", "sim.swarm.vehicle_process"], env


def precompile(scenario: str | Scenario, state_dir: Path, latency: str | None = None) -> None:
    """Compile (or load) the vehicle kernels once here, so that every vehicle process starts from the
    disk cache in about a second and none misses the common start time compiling."""
    scn = load_scenario(scenario, latency=latency) if isinstance(scenario, str) else scenario
    v = build_vehicle(0, sysid=scn.vehicles[0].vid, state_dir=state_dir / "precompile", log=False,
                      gcs_url="udp://127.0.0.1:9", api_url="udp://127.0.0.1:9")
    try:
        v.formation.setup_formation(scn, scn.vehicles[0].vid)
        v.warm_up()
    finally:
        v.close()


def run_clock(
    sysids: list[int], swarm: str, endpoints: list[str], step_s: float, duration_s: float,
    timeout_s: float = 30.0, should_stop=lambda: False, key=None, credentials_dir: Path | None = None,
) -> tuple[float, float]:
    """The lockstep clock: GO(k, k*step) to every vehicle, then wait for every DONE(k).

    Returns (simulated seconds, wall seconds from the first GO). Raises TimeoutError if a vehicle
    does not answer within ``timeout_s``. ``key``: the swarm's key (autopilot.swarm.auth.Secret);
    ``credentials_dir``: the swarm's zenoh credentials (the clock authenticates to the router as "clock")."""
    import zenoh  # here: the launcher's other commands start without zenoh's runtime

    creds = None if credentials_dir is None else BusCredentials(credentials_dir, "clock")
    session = zenoh.open(zenoh_config([], endpoints, credentials=creds))
    done: deque = deque()
    arrived = threading.Event()

    def on_done(smp) -> None:
        done.append(smp.payload.to_bytes())
        arrived.set()

    sub = session.declare_subscriber(lockstep.done_key(swarm), on_done)
    pub = session.declare_publisher(lockstep.go_key(swarm), congestion_control=zenoh.CongestionControl.BLOCK,
                                    express=True)
    try:
        def wait_for(k: int) -> None:
            seen: set[int] = set()
            deadline = time.monotonic() + timeout_s
            while True:
                arrived.clear()  # before reading: a DONE appended after this sets it again
                while done:
                    try:
                        kk, sysid = lockstep.decode_done(done.popleft(), key)
                    except lockstep.ClockFormatError:
                        continue  # not a DONE: dropped
                    if kk == k:
                        seen.add(sysid)
                if len(seen) >= len(sysids):
                    return
                if time.monotonic() > deadline:
                    missing = sorted(set(sysids) - seen)
                    raise TimeoutError(f"lockstep: vehicles {missing} did not finish step {k}")
                if should_stop():
                    raise KeyboardInterrupt
                arrived.wait(0.05)

        wait_for(0)  # every vehicle is up and holds its neighbours' initial values
        steps = int(round(duration_s / step_s))
        wall0 = time.monotonic()
        for k in range(1, steps + 1):
            pub.put(lockstep.encode_go(k, k * step_s, key))
            wait_for(k)
        return steps * step_s, time.monotonic() - wall0
    finally:
        del sub
        session.close()


def stop_pids(pids: list[int], timeout_s: float = 10.0) -> None:
    """SIGTERM each pid, wait, then SIGKILL what is left. A pid counts as stopped once it is gone,
    a zombie (exited, another process's child not yet reaped) or another process (reused): its
    kernel start time, read before the SIGTERM, is no longer there."""
    started = {pid: start_time(pid) for pid in pids}
    for pid in pids:
        try:
            os.kill(pid, signal.SIGTERM)
        except ProcessLookupError:
            pass
    end = time.monotonic() + timeout_s
    alive = set(pids)
    while alive and time.monotonic() < end:
        for pid in list(alive):
            try:  # our own child: reaped here
                done, _ = os.waitpid(pid, os.WNOHANG)
                if done:
                    alive.discard(pid)
                    continue
            except ChildProcessError:
                pass
            if started[pid] is None or start_time(pid) != started[pid]:
                alive.discard(pid)
        if alive:
            time.sleep(0.05)
    for pid in alive:
        if start_time(pid) == started[pid]:
            try:
                os.kill(pid, signal.SIGKILL)
            except ProcessLookupError:
                pass


def stop_swarm(state_dir: Path) -> list[int]:
    """Stop the swarm in STATE_DIR: its supervisor first (no respawn while stopping), then every
    vehicle recorded in swarm.json and every other vehicle process of that state folder (respawned or
    restarted by hand), then its zygote; returns the vehicle pids it signalled."""
    f = state_dir / "swarm.json"
    supervisors = swarm_vehicle_pids(state_dir, b"supervise")
    if supervisors:
        stop_pids(supervisors)
    info = json.loads(f.read_text()) if f.is_file() else {}  # (the pids a supervisor respawned last)
    pids = {m["pid"] for m in info.get("members", []) if is_vehicle(m["pid"])}
    pids |= set(swarm_vehicle_pids(state_dir))
    # the companions first (each hands its vehicle back to HOLD); their command lines name the folder
    stop_pids(swarm_vehicle_pids(state_dir, COMPANION_MODULE))
    zygotes = {p for p in pids if is_zygote(p)}
    vehicles = sorted(pids - zygotes)
    stop_pids(vehicles)
    stop_pids(sorted(zygotes))
    f.unlink(missing_ok=True)
    return vehicles


def print_table(members: list[Member], epoch: float | None, formation: bool = True, width: int | None = None) -> None:
    """The swarm's processes and ports, narrow enough for an 80-column terminal (every port is on
    127.0.0.1: the ports alone), then when its clock starts."""
    from rich import box
    from rich.console import Console
    from rich.table import Table

    companions = any(m.companion_pid for m in members)
    t = Table(title="swarm (MAVLink ports on 127.0.0.1)", box=box.SIMPLE_HEAD, pad_edge=False)
    for col in ("inst", "sysid", "pid", "API udp (MAVSDK)", "GCS udp", "bus") + (("companion",) if companions else ()):
        t.add_column(col, no_wrap=True)
    for m in members:
        bus = m.bus_endpoint or "-"
        if bus.startswith("tcp/127.0.0.1:"):
            bus = "tcp " + bus.rsplit(":", 1)[1]
        t.add_row(str(m.instance), str(m.sysid), str(m.pid), str(m.api_port), str(m.gcs_port), bus,
                  *((f"pid {m.companion_pid}",) if companions else ()))
    console = Console(width=width)
    console.print(t)
    if epoch is not None:
        wait = max(0.0, epoch - time.time())
        console.print(f"formation starts in {wait:.1f} s" if formation else
                      f"swarm clock starts in {wait:.1f} s (sim time 0 of every vehicle)")
