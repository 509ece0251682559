"""Start and stop real ``autopilot`` processes for the tests, and talk to them with pymavlink.

Every process is started by the test, on ports chosen free on 127.0.0.1, and stopped by pid with a
timeout (SIGTERM, then SIGKILL).
"""

from __future__ import annotations

import math
import time
from pathlib import Path

from pymavlink import mavutil

from sim.testing import VehicleProcess, free_udp_port  # noqa: F401 (the tests' port helper)

M = mavutil.mavlink


_BUS_PORT = [17600]


def bus_port(n: int) -> int:
    """The first of n+3 TCP ports for a swarm's bus endpoints, distinct for every call in a session."""
    _BUS_PORT[0] += n + 3
    return _BUS_PORT[0]


def fly_lockstep(state: Path, name: str, sim_s: float, step_s: float):
    """The scenario's swarm on the lockstep clock for ``sim_s`` simulated seconds in steps of
    ``step_s``, its state (logs) in ``state``; every process stopped by pid at the end.
    Returns (scenario, simulated seconds done, wall seconds)."""
    from autopilot.scenario import load_scenario
    from sim.swarm.launcher import run_clock, start_swarm, stop_pids

    scn = load_scenario(name)
    port = bus_port(scn.n)
    members, procs, _ = start_swarm(None, state, name, 1.0, swarm=f"ls{port}", bus_port=port,
                                    gcs_port=free_udp_port(), api_base=free_udp_port(), lockstep=True)
    try:
        sim_done, wall = run_clock([m.sysid for m in members], f"ls{port}", [m.bus_endpoint for m in members],
                                   step_s, sim_s)
    finally:
        stop_pids([p.pid for p in procs])
    return scn, sim_done, wall


class AutopilotProcess(VehicleProcess):
    """One ``autopilot`` subprocess with its own ground-station and API ports (the package's public
    :class:`sim.testing.VehicleProcess`, which the plugin's fixtures use too)."""

    def __init__(self, state_dir: Path, instance: int = 0, extra: list[str] | None = None,
                 gcs_port: int | None = None, api_port: int | None = None) -> None:
        super().__init__(state_dir, instance, extra=extra, gcs_port=gcs_port, api_port=api_port)


class Client:
    """A pymavlink ground station listening where the vehicle sends (udpin)."""

    def __init__(self, port: int, sysid: int = 255) -> None:
        self.conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=sysid, source_component=190)
        self.target = 1

    def wait_heartbeat(self, timeout: float = 30.0):
        hb = self.conn.wait_heartbeat(timeout=timeout)
        if hb is None:
            raise TimeoutError("no heartbeat")
        self.target = hb.get_srcSystem()
        return hb

    def recv(self, kind: str | list[str], timeout: float = 5.0, cond=None):
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            msg = self.conn.recv_match(type=kind, blocking=True, timeout=max(0.01, end - time.monotonic()))
            if msg is not None and (cond is None or cond(msg)):
                return msg
        return None

    def latest(self, kind: str, timeout: float = 3.0):
        """The freshest message of a kind: drain what is queued, then wait for a new one."""
        while self.conn.recv_match(blocking=False) is not None:
            pass
        return self.recv(kind, timeout)

    def command(self, command: int, *params: float, timeout: float = 5.0, retries: int = 3) -> int | None:
        p = list(params) + [0.0] * (7 - len(params))
        for attempt in range(retries):
            self.conn.mav.command_long_send(self.target, 1, command, attempt, *p)
            ack = self.recv("COMMAND_ACK", timeout / retries, cond=lambda a: a.command == command)
            if ack is not None:
                return ack.result
        return None

    def wait_for(self, pred, timeout: float, kind: str = "LOCAL_POSITION_NED"):
        """First message of `kind` for which pred(msg) holds, within timeout."""
        end = time.monotonic() + timeout
        last = None
        while time.monotonic() < end:
            msg = self.recv(kind, max(0.05, end - time.monotonic()))
            if msg is None:
                continue
            last = msg
            if pred(msg):
                return msg
        raise TimeoutError(f"condition not met within {timeout} s; last {kind}: {last}")

    def set_mode_px4(self, main: int, sub: int = 0) -> int | None:
        return self.command(M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED, main, sub)

    def close(self) -> None:
        self.conn.close()


NAN = math.nan


async def until(agen, pred, timeout: float):
    """The first value of the async iterator ``agen`` (a MAVSDK subscription) for which ``pred``
    holds, within ``timeout`` s (asyncio.TimeoutError otherwise)."""
    import asyncio

    async def first():
        async for v in agen:
            if pred(v):
                return v
    return await asyncio.wait_for(first(), timeout)


def run_gcs(capsys, *argv: str) -> tuple[int, str]:
    """``gcs ARGV`` in this process: (exit code, what it printed)."""
    from gcs.cli import main as gcs

    try:
        code = gcs(list(argv))
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 2
        print(e.code if not isinstance(e.code, int) else "")
    return code, capsys.readouterr().out


async def mavsdk_autopilot(sdk, api_port: int):
    """The autopilot MAVSDK finds listening on ``api_port`` (``udpin://127.0.0.1``), within 30 s."""
    await sdk.add_any_connection(f"udpin://127.0.0.1:{api_port}")
    system = await sdk.first_autopilot(timeout_s=30.0)
    assert system is not None, "MAVSDK found no autopilot"
    return system
