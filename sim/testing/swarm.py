"""SITL vehicles and swarms for your own tests and scripts: start, wait until every vehicle
heartbeats, stop everything by pid with timeouts.

    from sim.testing import Swarm

    with Swarm(4, speed=2.0) as swarm:            # or Swarm(formation="thesis-5.1"), lockstep=True
        swarm.wait_heartbeats()                   # every vehicle heard, within the timeout
        for v in swarm.vehicles:                  # sysid, api_url (MAVSDK), gcs_port (QGC, pymavlink)
            ...
    # leaving the block stops every process (SIGTERM, then SIGKILL after the timeout)

Every vehicle is a real ``autopilot`` process (``python -P -m sim.swarm.vehicle_process``) on 127.0.0.1,
sending its ground-station link to ``gcs_port`` (all vehicles to one port, as PX4 SITL does) and
its API link to its own ``api_port``; the ports are chosen free unless given. The package's pytest
plugin (``sim.testing.pytest_plugin``, registered on install) wraps these in the ``sitl_vehicle`` and
``sitl_swarm`` fixtures.
"""

from __future__ import annotations

import signal
import socket
import subprocess
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from autopilot.dialect import vtol_formation as m
from autopilot.swarm.auth import Secret

from ..swarm.launcher import Member, run_clock, start_swarm, stop_pids, vehicle_command

HEARTBEAT_TIMEOUT_S = 60.0  # a first run compiles the laws (about a minute on two cores)


def _free_ports(n: int, start: int, kind: int = socket.SOCK_DGRAM, stop: int = 60000) -> int:
    """The first of ``n`` consecutive ports (UDP, or TCP for ``SOCK_STREAM``) free on 127.0.0.1 now."""
    base = start
    while base + n < stop:
        socks = []
        try:
            for k in range(n):
                s = socket.socket(socket.AF_INET, kind)
                socks.append(s)
                s.bind(("127.0.0.1", base + k))
            return base
        except OSError:
            base += len(socks) + 1
        finally:
            for s in socks:
                s.close()
    raise OSError(f"no {n} consecutive free ports in {start}..{stop}")


def free_udp_port() -> int:
    """A UDP port on 127.0.0.1 that the kernel says is free now (its own choice, so that vehicles
    started together do not pick the same one)."""
    s = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    s.bind(("127.0.0.1", 0))
    port = s.getsockname()[1]
    s.close()
    return port


def _free_udp_ports(n: int, start: int = 20000) -> int:
    return _free_ports(n, start, socket.SOCK_DGRAM)


def _free_tcp_ports(n: int, start: int = 30000) -> int:
    return _free_ports(n, start, socket.SOCK_STREAM)


@dataclass(frozen=True)
class SitlVehicle:
    """One running vehicle: its MAVLink system id, ports and process id."""

    sysid: int
    instance: int
    pid: int
    gcs_port: int  # the vehicle sends its ground-station link here (QGroundControl, MAVProxy, pymavlink)
    api_port: int  # and its API link here (MAVSDK)

    @property
    def api_url(self) -> str:
        """What MAVSDK connects to: ``await sdk.add_any_connection(v.api_url)``."""
        return f"udpin://127.0.0.1:{self.api_port}"

    @property
    def gcs_url(self) -> str:
        """What pymavlink connects to: ``mavutil.mavlink_connection(v.gcs_url)``."""
        return f"udpin:127.0.0.1:{self.gcs_port}"


class VehicleProcess:
    """One vehicle process on its own (no swarm clock, no bus): PX4 SITL's single vehicle.

    ``extra``: more ``autopilot`` options (``--param NAME=VALUE``, ``--home LAT,LON,ALT``...); the
    ports are chosen free unless given; ``state_dir`` holds its parameters and flight logs."""

    def __init__(self, state_dir: Path | None = None, instance: int = 0, speed: float = 1.0,
                 extra: list[str] | None = None, gcs_port: int | None = None, api_port: int | None = None,
                 log: bool = True) -> None:
        self._tmp = tempfile.TemporaryDirectory(prefix="sitl-vehicle-") if state_dir is None else None
        self.state_dir = Path(state_dir if state_dir is not None else self._tmp.name)
        self.instance = instance
        self.sysid = instance + 1
        self.gcs_port = gcs_port or free_udp_port()
        self.api_port = api_port or free_udp_port()
        prefix, env = vehicle_command()
        cmd = [*prefix, "--instance", str(instance), "--state-dir", str(self.state_dir), "--speed", repr(speed),
               "--gcs-url", f"udp://127.0.0.1:{self.gcs_port}", "--api-url", f"udp://127.0.0.1:{self.api_port}",
               *([] if log else ["--no-log"]), *(extra or [])]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True, env=env)
        self.banner = self.proc.stdout.readline().strip()
        if not self.banner.startswith("autopilot instance"):
            out = self.banner + (self.proc.stdout.read() if self.proc.poll() is not None else "")
            self.stop()
            raise RuntimeError(f"autopilot did not start: {out}")

    @property
    def pid(self) -> int:
        return self.proc.pid

    @property
    def vehicle(self) -> SitlVehicle:
        return SitlVehicle(self.sysid, self.instance, self.proc.pid, self.gcs_port, self.api_port)

    def wait_heartbeat(self, timeout_s: float = HEARTBEAT_TIMEOUT_S) -> float:
        """Block until the vehicle's heartbeat arrives on its ground-station port; the seconds waited."""
        return _wait_heartbeats(self.gcs_port, {self.sysid}, [self.proc], timeout_s, self.state_dir)

    def stop(self, timeout_s: float = 10.0) -> int | None:
        """SIGTERM, then SIGKILL after ``timeout_s``; the exit code."""
        if self.proc.poll() is None:
            self.proc.send_signal(signal.SIGTERM)
            try:
                self.proc.wait(timeout_s)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait(timeout_s)
        if self.proc.stdout:
            self.proc.stdout.close()
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None
        return self.proc.returncode

    def __enter__(self) -> VehicleProcess:
        return self

    def __exit__(self, *exc: object) -> None:
        self.stop()


def _wait_heartbeats(port: int, want: set[int], procs: list, timeout_s: float, state_dir: Path) -> float:
    heard: set[int] = set()
    t0 = time.monotonic()
    sock = socket.socket(socket.AF_INET, socket.SOCK_DGRAM)
    sock.bind(("127.0.0.1", port))
    sock.settimeout(0.2)
    parser = m.MAVLink(None)
    parser.robust_parsing = True
    try:
        while heard < want:
            if any(p.poll() is not None for p in procs):
                raise RuntimeError(f"a vehicle process exited; see its output in {state_dir}")
            if time.monotonic() - t0 > timeout_s:
                raise TimeoutError(f"no heartbeat from vehicle(s) {sorted(want - heard)} in {timeout_s:g} s")
            try:
                data = sock.recv(65535)
            except TimeoutError:
                continue
            for msg in parser.parse_buffer(data) or []:
                if msg.get_type() == "HEARTBEAT":
                    heard.add(msg.get_srcSystem())
    finally:
        sock.close()
    return time.monotonic() - t0


class Swarm:
    """``n`` vehicles (or the members of ``formation``, a built-in name or a YAML file) on loopback.

    ``speed``: sim time per wall second; ``lockstep``: the vehicles advance only on the swarm's
    clock (:meth:`run_clock`); ``start``: "air" (a formation's initial states, in formation at the
    epoch) or "ground"; ``latency``: replaces every link's latency (``sitl up --latency`` syntax);
    without a formation the vehicles spawn on ``spawn`` ("line", "grid", "point") ``spacing_m`` apart;
    ``state_dir``: parameters and flight logs (default: a temporary folder); ``log``: flight logs;
    ``router``: a zenoh router's endpoint the vehicles meet through (``sitl router``), with
    ``bus_credentials`` (``sitl credentials``) to authenticate to it; ``bus_key``: the swarm's key file
    (every bus message sealed)."""

    def __init__(self, n: int | None = None, formation: str | None = None, speed: float = 1.0,
                 lockstep: bool = False, start: str = "air", latency: str | None = None,
                 state_dir: Path | None = None, gcs_port: int | None = None, api_base: int | None = None,
                 log: bool = True, start_delay_s: float | None = None, spawn: str = "line",
                 spacing_m: float = 3.0, router: str | None = None, bus_key: Path | None = None,
                 bus_credentials: Path | None = None) -> None:
        if n is None and formation is None:
            raise ValueError("give a vehicle count or a formation")
        self.n, self.formation, self.speed, self.lockstep = n, formation, speed, lockstep
        self.start_mode, self.latency, self.log, self.start_delay_s = start, latency, log, start_delay_s
        self.spawn, self.spacing_m = spawn, spacing_m
        self.router, self.bus_key, self.bus_credentials = router, bus_key, bus_credentials
        self._tmp = None
        if state_dir is None:
            self._tmp = tempfile.TemporaryDirectory(prefix="sitl-swarm-")
            state_dir = Path(self._tmp.name)
        self.state_dir = Path(state_dir)
        self.gcs_port = gcs_port
        self.api_base = api_base
        self.members: list[Member] = []
        self.epoch: float | None = None
        self.swarm_name = f"s{id(self) & 0xFFFFF:x}"
        self.bus_endpoints: list[str] = []
        self._procs: list = []

    # ------------------------------------------------------------------------------ lifecycle
    def start(self) -> Swarm:
        """Start every vehicle (returns at once; see :meth:`wait_heartbeats`)."""
        count = self.n if self.n is not None else 250
        if self.gcs_port is None:
            self.gcs_port = free_udp_port()
        if self.api_base is None:
            self.api_base = _free_udp_ports(min(count, 250))
        bus = _free_tcp_ports(min(count, 250) + 1)
        self.members, self._procs, self.epoch = start_swarm(
            self.n, self.state_dir, self.formation, self.speed, swarm=self.swarm_name, bus_port=bus,
            gcs_port=self.gcs_port, api_base=self.api_base, log=self.log, start_delay_s=self.start_delay_s,
            lockstep=self.lockstep, latency=self.latency, start=self.start_mode, spawn=self.spawn,
            spacing_m=self.spacing_m, router=self.router, bus_key=self.bus_key, bus_credentials=self.bus_credentials)
        self.bus_endpoints = [mb.bus_endpoint for mb in self.members]
        return self

    @property
    def vehicles(self) -> list[SitlVehicle]:
        return [SitlVehicle(mb.sysid, mb.instance, mb.pid, mb.gcs_port, mb.api_port) for mb in self.members]

    @property
    def pids(self) -> list[int]:
        return [mb.pid for mb in self.members]

    def wait_heartbeats(self, timeout_s: float = HEARTBEAT_TIMEOUT_S) -> float:
        """Block until every vehicle's heartbeat has arrived on the ground-station port; returns the
        seconds waited. Raises TimeoutError naming the silent ones, RuntimeError if one died. (It
        listens on ``gcs_port`` meanwhile: start your own ground station afterwards.)"""
        return _wait_heartbeats(self.gcs_port, {mb.sysid for mb in self.members}, self._procs, timeout_s,
                                self.state_dir)

    def run_clock(self, duration_s: float, step_s: float = 0.02, timeout_s: float = 30.0) -> tuple[float, float]:
        """A lockstep swarm: advance it ``duration_s`` of sim time in steps of ``step_s``; returns
        (sim seconds, wall seconds)."""
        if not self.lockstep:
            raise ValueError("run_clock needs Swarm(..., lockstep=True)")
        key = Secret.from_file(self.bus_key) if self.bus_key is not None else None
        return run_clock([mb.sysid for mb in self.members], self.swarm_name, self.bus_endpoints, step_s,
                         duration_s, timeout_s, key=key, credentials_dir=self.bus_credentials)

    def stop(self, timeout_s: float = 10.0) -> None:
        """SIGTERM every vehicle, SIGKILL what is left after ``timeout_s``; then their zygote; reap them."""
        stop_pids(self.pids, timeout_s)
        stop_pids([p.pid for p in self._procs if p.pid not in self.pids], timeout_s)  # the zygote
        for p in self._procs:
            try:
                p.wait(timeout_s)
            except Exception:  # noqa: BLE001 - already killed above; nothing more to do
                pass
        self.members, self._procs = [], []
        if self._tmp is not None:
            self._tmp.cleanup()
            self._tmp = None

    def __enter__(self) -> Swarm:
        return self.start()

    def __exit__(self, *exc: object) -> None:
        self.stop()
