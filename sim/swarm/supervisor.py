"""The swarm's supervisor (``sitl up --respawn``, ``sitl supervise``): it keeps a swarm's vehicles
running, each restarted with its own command line, and swarm.json listing the running pids."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from collections import deque
from pathlib import Path

from .launcher import COMPANION_MODULE, Member, is_vehicle, stop_pids, vehicle_command, write_swarm
from .zygote import ForkedProcess, is_zygote
from .zygote import spawn as zygote_spawn

RESPAWN_MAX = 5  # restarts of one vehicle within RESPAWN_WINDOW_S before the supervisor gives up on it
RESPAWN_WINDOW_S = 60.0


class Supervisor:
    """Keeps a swarm's vehicles running (``sitl up --respawn``): a vehicle that exits is started again
    with its own command line (it rejoins on the swarm's clock: sim time runs from the common epoch),
    at most RESPAWN_MAX times within RESPAWN_WINDOW_S; swarm.json always lists the running pids, so
    that ``sitl down`` stops the respawned ones too. ``procs``: the Popen objects of the vehicles this
    process started (None: watch pids it did not start, as ``sitl supervise`` does)."""

    def __init__(self, state_dir: Path, respawn: bool = True, procs: list[subprocess.Popen] | None = None) -> None:
        self.state_dir = state_dir
        self.respawn = respawn
        self.info = json.loads((state_dir / "swarm.json").read_text())
        self.members = [Member(**m) for m in self.info.pop("members")]
        self.procs: dict[int, subprocess.Popen] = {p.pid: p for p in procs or []}
        self.restarts: dict[int, deque] = {m.sysid: deque() for m in self.members}
        self.gave_up: set[int] = set()
        self.companions_exited: set[int] = set()  # (a companion is not respawned: its vehicle holds)
        if self.info.get("lockstep") and respawn:
            raise ValueError("--respawn: a lockstep swarm cannot take a vehicle back mid-run")
        self._prefix, self._env = vehicle_command()

    def _alive(self, pid: int, module=None) -> bool:
        p = self.procs.get(pid)
        if p is not None:
            return p.poll() is None
        return is_vehicle(pid, self.state_dir) if module is None else is_vehicle(pid, self.state_dir, module)

    def poll(self) -> list[str]:
        """Check every vehicle once; returns what happened (one line each)."""
        notes = []
        changed = False
        for mem in self.members:
            cp = mem.companion_pid
            if cp and mem.sysid not in self.companions_exited and not self._alive(cp, COMPANION_MODULE):
                self.companions_exited.add(mem.sysid)
                code = self.procs[cp].poll() if cp in self.procs else "?"
                notes.append(f"companion of vehicle {mem.sysid} (pid {cp}) exited ({code})")
            if mem.sysid in self.gave_up or self._alive(mem.pid):
                continue
            p = self.procs.get(mem.pid)
            code = p.poll() if p is not None else "?"
            if not self.respawn or not mem.cmd:
                notes.append(f"vehicle {mem.sysid} (pid {mem.pid}) exited ({code})")
                self.gave_up.add(mem.sysid)
                continue
            now = time.monotonic()
            times = self.restarts[mem.sysid]
            while times and now - times[0] > RESPAWN_WINDOW_S:
                times.popleft()
            if len(times) >= RESPAWN_MAX:
                notes.append(f"vehicle {mem.sysid} exited ({code}) {RESPAWN_MAX} times in {RESPAWN_WINDOW_S:g} s: "
                             "not restarted")
                self.gave_up.add(mem.sysid)
                continue
            times.append(now)
            new = self._respawn(mem)
            self.procs[new.pid] = new
            notes.append(f"vehicle {mem.sysid} (pid {mem.pid}) exited ({code}): respawned as pid {new.pid}")
            mem.pid = new.pid
            mem.respawns += 1
            changed = True
        if changed:
            write_swarm(self.state_dir, self.info, self.members)
        return notes

    def _respawn(self, mem: Member):
        """The vehicle again: forked by the swarm's zygote while it runs, else its own interpreter."""
        out_path = self.state_dir / f"vehicle-{mem.sysid}.out"
        z = self._zygote()
        prefix = self._prefix
        if z and mem.cmd[:len(prefix)] == prefix:
            try:
                return ForkedProcess(zygote_spawn(Path(z["socket"]), mem.cmd[len(prefix):], out_path), self.state_dir)
            except OSError:
                pass  # the zygote is gone or refused: a process of its own
        with out_path.open("a") as out:
            return subprocess.Popen(mem.cmd, stdout=out, stderr=subprocess.STDOUT, env=self._env,
                                    start_new_session=True)

    def pids(self) -> list[int]:
        return [m.pid for m in self.members]

    def stop(self, timeout_s: float = 10.0) -> None:
        """Stop every companion (each hands its vehicle back to HOLD) and every vehicle, then the
        swarm's zygote (no respawn is asked of it meanwhile)."""
        stop_pids([m.companion_pid for m in self.members if m.companion_pid] + self.pids(), timeout_s)
        z = self._zygote()
        if z:
            stop_pids([z["pid"]], timeout_s)

    def _zygote(self) -> dict | None:
        """The swarm's zygote ({pid, socket}) while it runs (never a recycled pid), else None."""
        z = self.info.get("zygote")
        return z if z and is_zygote(z["pid"]) and is_vehicle(z["pid"], self.state_dir) else None


def start_supervisor(state_dir: Path) -> int:
    """``sitl supervise`` in the background for the swarm in ``state_dir``; its pid (in swarm.json)."""
    prefix, env = vehicle_command()
    out = (state_dir / "supervisor.out").open("a")
    p = subprocess.Popen([sys.executable, "-P", "-m", "sim.cli", "supervise", "--state-dir", str(state_dir)],
                         stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    out.close()
    return p.pid
