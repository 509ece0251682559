"""The vehicle's clocks: real time (at a speed factor, a swarm on its common epoch) and lockstep (the
swarm's GO/DONE clock), sharing one loop body (``Vehicle.serve``: MAVLink, the formation switch,
the upload receiver).

The scheduling a swarm on a few cores needs is :mod:`autopilot.scheduling`'s.
"""

from __future__ import annotations

import json
import math
import os
import select
import time
from collections import deque
from pathlib import Path
from typing import TYPE_CHECKING

from autopilot.dialect import vtol_formation as m

from .flight.modes import Mode
from .mavlink.simulator import SimulatorLost
from .scheduling import yield_to_bus_threads
from .swarm import lockstep
from .swarm.bus import wake

if TYPE_CHECKING:  # the composition imports this module; the type only is needed here
    from .vehicle import Vehicle

# Wall-clock batching of control periods: the loop wakes as often as its fastest telemetry stream
# asks (TEL_RATE_HZ, 50 Hz by default: every 20 ms; SET_MESSAGE_INTERVAL may ask for more), within
# these bounds. A MAVLink message wakes it at once (select), so commands and setpoints do not wait
# for the batch. In formation mode a batch is also no longer than FormationMember.batch_wall_s (a
# neighbour's data are a batch old when they arrive). Each wake-up costs a vehicle its fixed Python
# (serving the links, the mode logic, the bus's packet): with 10 ms batches instead of 20 a hovering
# vehicle took 5.9 % of a core instead of 3.9, a Theorem 6.1 ring's 9.0 % instead of 4.0-5.0
# (bench/fleet.py, bench/rings.py).
WAKE_MIN_S = 0.002
WAKE_MAX_S = 0.02


def wake_period_s(v: Vehicle, in_formation: bool) -> float:
    """How long (wall s) the loop sleeps between batches: its fastest stream's interval, bounded by
    WAKE_MIN_S and WAKE_MAX_S; in formation mode at most the member's batch, and at least a period."""
    wake = min(WAKE_MAX_S, max(WAKE_MIN_S, v.streams.fastest_s))
    if in_formation:
        wake = max(min(wake, v.member.batch_wall_s(v.speed)), v.member.dt_ctrl / v.speed)
    return wake


# a vehicle whose clock starts this long after the swarm's epoch says so (a formation flown from the
# scenario's initial states then starts from them later than its neighbours)
LATE_JOIN_NOTICE_S = 0.05


def run_realtime(v: Vehicle, duration_s: float | None = None) -> None:
    """The real-time clock at the vehicle's ``speed``: batches of control periods paced by the wall
    clock (a swarm's sim time runs from its common epoch and is never dropped), MAVLink served
    between them in ``select``; returns after ``duration_s`` of wall time or on ``stop()``."""
    v.warm_up()
    bus = v.member.bus
    if bus is not None:
        yield_to_bus_threads()
    wall0 = time.monotonic()
    end = None if duration_s is None else wall0 + duration_s
    sim0 = v.sim_t
    # sim time is the swarm's (shared from the epoch, never dropped) when it has one
    swarm = bus is not None or v.epoch is not None
    if v.epoch is not None:
        wall0 += v.epoch - time.time()
        # the swarm's sim time is 0 at the epoch: a vehicle started after it (respawned) joins the
        # swarm's time now instead of flying the past to catch up
        sim0 = 0.0
        late_s = time.time() - v.epoch
        v.sim_t = max(v.sim_t, late_s * v.speed)
        if late_s > LATE_JOIN_NOTICE_S:  # respawned, or started too slowly for the swarm's start
            v.say(m.MAV_SEVERITY_NOTICE, f"joined the swarm {late_s:.2f} s after its start (sim time {v.sim_t:.2f} s)")
    next_hello = 0.0
    t_boot = time.monotonic()
    restart_streams = False
    # a swarm shares one clock: spread the vehicles' wake-ups over the period so that they do not
    # all compete for the cores at the same instant (a packet is then read while its receiver idles)
    spread = (v.instance * 0.6180339887) % 1.0 if swarm else 0.0
    next_wake = wall0
    slip_reported = -math.inf
    readable: list = []
    while not v.stop_requested:
        now = time.monotonic()
        v.stats.add_lateness(max(0.0, (now - next_wake) * 1000.0))
        v.stats.wakes += 1
        busy0 = now
        v.serve(readable, now)
        bus = v.member.bus  # a committed upload opens a new session
        in_form = v.member.active
        if in_form and v.modes.mode != Mode.FORMATION:
            v.leave_formation()  # a command (land, RTL, reposition) took the vehicle out
            in_form = False
        dt = v.member.dt_ctrl if in_form else v.dt_ctrl
        wake = wake_period_s(v, in_form)
        batch = max(1, int(round(wake * v.speed / dt)))
        target = sim0 + (now - wall0) * v.speed
        due = int((target - v.sim_t) / dt + 0.5)
        if swarm and target < 0.0:
            # before the start: neighbours get our initial values
            if in_form and bus is not None and now >= next_hello:
                next_hello = now + 0.05
                v.formation.say_hello()
            if bus is not None:
                bus.drain(v.speed, v.sim_t)
        elif in_form:
            v.formation_batch(min(max(due, 0), 4 * batch))
        else:
            if bus is not None:
                bus.drain(v.speed, v.sim_t)  # keep the queue short while not in formation
            v.control_batch(min(max(due, 0), 4 * batch))
        if target - v.sim_t > 0.05 * v.speed:
            v.stats.slips += 1
            if not swarm:  # do not spiral: drop the backlog (a swarm keeps its common clock)
                sim0 = v.sim_t
                wall0 = now
            if now - slip_reported > 5.0:
                slip_reported = now
                v.say(m.MAV_SEVERITY_WARNING, f"loop slipping: {1 / dt:g} Hz not held in real time")
        for tick_note in v.mission.tick(now):
            v.say(m.MAV_SEVERITY_WARNING, tick_note)
        v.sync_mission()
        if swarm and target < 0.0:
            # before the swarm's start sim time stands still: telemetry (the heartbeat first) runs
            # on the time since this process started, as PX4's does from boot
            v.send_streams((now - t_boot) * v.speed)
            restart_streams = True
        else:
            if restart_streams:
                v.streams.restart()
                restart_streams = False
            v.send_streams()
        v.stats.busy_s += time.monotonic() - busy0
        if end is not None and now >= end:
            break
        phase = spread * batch * dt / v.speed
        next_wake = wall0 + (v.sim_t - sim0 + batch * dt) / v.speed + phase
        if target < 0.0:  # before the swarm's start: serve MAVLink, say hello, wait for the epoch
            next_wake = min(now + max(wake, 0.01), wall0 - sim0 / v.speed)
        timeout = max(0.0, next_wake - time.monotonic())
        try:
            readable = select.select(v.links, [], [], timeout)[0]
        except InterruptedError:
            readable = []
    v.close()

INITIALISING_WAKE_S = 0.05


def run_initialising(v: Vehicle, start_file: Path, progress_file: Path | None = None) -> dict | None:
    """Before the flight kernels exist (a cold cache: the swarm's zygote compiles them), serve
    MAVLink as PX4 does while it boots: HEARTBEAT with MAV_STATE_BOOT, SYS_STATUS without the
    pre-arm bit, parameters, and commands, with arming refused for "initialising: ..." (the
    kernels compiled so far, from ``progress_file``, the zygote's reports). No period is flown and
    nothing compiled is called. Returns what the launcher wrote to ``start_file`` once the kernels
    are in the disk cache ({"epoch": time.time() of the swarm's sim time 0, or None}), or None if
    the vehicle was stopped first."""
    t_boot = time.monotonic()
    next_check = 0.0
    readable: list = []
    try:
        while not v.stop_requested:
            now = time.monotonic()
            if now >= next_check:
                next_check = now + 0.25
                start = read_json(start_file)
                if start is not None:
                    return start
                report = read_json(progress_file) if progress_file is not None else None
                done = (report or {}).get("loaded", 0) + (report or {}).get("compiled", 0)
                expected = (report or {}).get("expected")
                v.initialising = ("initialising: compiling the flight kernels"
                                  + (f" ({done} of {expected})" if expected else f" ({done} so far)" if done else ""))
            v.serve(readable, now)
            v.send_streams((now - t_boot) * v.speed)
            try:
                readable = select.select(v.links, [], [], INITIALISING_WAKE_S)[0]
            except InterruptedError:
                readable = []
        return None
    finally:
        v.initialising = None
        v.streams.restart()


def read_json(path: Path) -> dict | None:
    """The JSON object in ``path``, None if it is missing, unreadable or not an object."""
    try:
        data = json.loads(Path(path).read_text())
    except (OSError, ValueError):
        return None
    return data if isinstance(data, dict) else None


SIMULATOR_BATCH_S = 0.01  # sim time between two passes of MAVLink and telemetry on a simulator's clock


def run_simulated(v: Vehicle, duration_s: float | None = None) -> None:
    """The simulator's clock (``autopilot --simulator``): the plant blocks each period until the
    simulator's next sample (in lockstep or in its real time), so the loop only runs batches of
    SIMULATOR_BATCH_S of sim time and serves MAVLink between them; sim time is the simulator's
    time stamps. Returns after ``duration_s`` of wall time, on ``stop()`` or when the simulator goes."""
    v.warm_up()
    plant = v.plant
    end = None if duration_s is None else time.monotonic() + duration_s
    try:
        while not v.stop_requested:
            now = time.monotonic()
            v.stats.wakes += 1
            readable = select.select(v.links, [], [], 0.0)[0]
            v.serve(readable, now)
            in_form = v.member.active
            if in_form and v.modes.mode != Mode.FORMATION:
                v.leave_formation()
                in_form = False
            dt = v.member.dt_ctrl if in_form else v.dt_ctrl
            n = max(1, int(round(SIMULATOR_BATCH_S / dt)))
            try:
                if in_form:
                    v.formation_batch(n)
                else:
                    v.control_batch(n)
            except SimulatorLost as e:
                v.say(m.MAV_SEVERITY_CRITICAL, f"simulator lost: {e}")
                break
            v.sim_t = plant.time_s  # the simulator's clock, whatever the periods counted
            for tick_note in v.mission.tick(now):
                v.say(m.MAV_SEVERITY_WARNING, tick_note)
            v.sync_mission()
            v.send_streams()
            v.stats.busy_s += time.monotonic() - now
            if end is not None and now >= end:
                break
    finally:
        v.close()


def run_lockstep(v: Vehicle, timeout_s: float = 30.0) -> None:
    """Advance only when the swarm's clock says so (``sitl up --lockstep``): on GO(k, T_k) wait
    for every neighbour's samples up to T_(k-1), fly to T_k using only those (deterministic
    whatever the transport did), publish, answer DONE(k). MAVLink is served between steps."""
    v.warm_up()
    yield_to_bus_threads()
    go: deque = deque()
    # a v-pipe woken by every bus sample and every GO: the loop blocks in select() on it and
    # on the MAVLink sockets instead of polling (the cores are the vehicles')
    rfd, wfd = os.pipe()
    os.set_blocking(rfd, False)
    os.set_blocking(wfd, False)
    bus = v.member.bus
    key = v.member.endpoints.key
    bus.wakeup_fd = wfd

    def on_go(smp) -> None:
        go.append(smp.payload.to_bytes())
        wake(wfd)

    def drain_pipe() -> None:
        try:
            while os.read(rfd, 4096):
                pass
        except BlockingIOError:
            pass

    swarm = bus.prefix.split("/")[1]
    sub = bus.session.declare_subscriber(lockstep.go_key(swarm), on_go)
    done_pub = bus.session.declare_publisher(lockstep.done_key(swarm, v.sysid))
    t_prev = 0.0
    next_ready = 0.0
    started = False
    try:
        while not v.stop_requested:
            now = time.monotonic()
            readable = select.select([*v.links, rfd], [], [], 0.05 if started else 0.01)[0]
            if rfd in readable:
                drain_pipe()
            v.serve([ln for ln in readable if ln is not rfd], now)
            bus.drain(1.0, v.sim_t)
            if not started and now >= next_ready:
                # initial values for the neighbours, and "ready" for the clock, until the first GO
                next_ready = now + 0.05
                v.formation.say_hello()
                if all(nb.newest_raw >= 0.0 for nb in bus.neighbours.values()):
                    done_pub.put(lockstep.encode_done(0, v.sysid, key))
            while go:
                try:
                    k, t_k = lockstep.decode_go(go.popleft(), key)
                except lockstep.ClockFormatError as e:
                    v.say(m.MAV_SEVERITY_WARNING, f"lockstep: {e}")
                    continue
                started = True
                deadline = time.monotonic() + timeout_s
                # every neighbour's last sample of the previous step (stamped t_prev - dt) must be
                # here; nothing newer is used, whether or not it has arrived
                dt = v.member.dt_ctrl
                need = t_prev - 1.5 * dt
                cutoff = t_prev - 0.5 * dt
                # newest_raw: a packet the emulation drops still tells that the sender got that far
                while any(nb.newest_raw < need for nb in bus.neighbours.values()):
                    left = deadline - time.monotonic()
                    if left <= 0:
                        v.say(m.MAV_SEVERITY_WARNING, f"lockstep: neighbour data for {t_prev:.3f} s missing")
                        break
                    if select.select([rfd], [], [], min(left, 0.05))[0]:
                        drain_pipe()
                    bus.drain(1.0, v.sim_t)
                n = int(round((t_k - v.sim_t) / dt))
                v.formation_batch(n, newest_s=cutoff if t_prev > 0 else 0.0)
                t_prev = t_k
                done_pub.put(lockstep.encode_done(k, v.sysid, key))
            v.send_streams()
    finally:
        bus.wakeup_fd = None
        del sub
        os.close(rfd)
        os.close(wfd)
    v.close()
