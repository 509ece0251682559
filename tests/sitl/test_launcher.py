"""``sitl up`` / ``sitl down`` as a user runs them: every process they start is gone afterwards."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from sim.swarm.launcher import VEHICLE_MODULES


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        args = Path(f"/proc/{pid}/cmdline").read_bytes().split(b"\0")
        return any(mod in args for mod in VEHICLE_MODULES)  # (a forked vehicle has its zygote's)
    except OSError:
        return False


def _name(pid: int) -> str:
    return Path(f"/proc/{pid}/comm").read_text().strip()


def _zygote(state: Path) -> int:
    return json.loads((state / "swarm.json").read_text())["zygote"]["pid"]


def _wait_swarm(state: Path, timeout: float = 30.0) -> list[int]:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        f = state / "swarm.json"
        if f.is_file():
            return [m["pid"] for m in json.loads(f.read_text())["members"]]
        time.sleep(0.1)
    raise TimeoutError("no swarm.json")


def test_up_detach_then_down(tmp_path):
    state = tmp_path / "s"
    r = subprocess.run([sys.executable, "-m", "sim.cli", "up", "-n", "2", "--detach", "--state-dir", str(state)],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 0 and "sitl down" in r.stdout
    pids = _wait_swarm(state)
    assert len(pids) == 2 and all(_alive(p) for p in pids)
    zygote = _zygote(state)
    assert _alive(zygote) and _name(zygote) == "sitl-zygote"
    assert sorted(_name(p) for p in pids) == ["autopilot-1", "autopilot-2"]  # forked from it
    r = subprocess.run([sys.executable, "-m", "sim.cli", "down", "--state-dir", str(state)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "stopped 2" in r.stdout
    assert not any(_alive(p) for p in [*pids, zygote])


def test_ctrl_c_leaves_no_process_behind(tmp_path):
    state = tmp_path / "s"
    up = subprocess.Popen([sys.executable, "-m", "sim.cli", "up", "-n", "3", "--state-dir", str(state)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        pids = _wait_swarm(state)
        zygote = _zygote(state)
        time.sleep(1.0)
        assert all(_alive(p) for p in [*pids, zygote])
        up.send_signal(signal.SIGINT)
        out, _ = up.communicate(timeout=30)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(10)
    assert "stopped 3 vehicles" in out
    assert not any(_alive(p) for p in [*pids, zygote])
    assert not (state / "swarm.json").exists()


def test_a_forked_vehicle_reports_how_it_ended(tmp_path):
    from sim.swarm.launcher import start_swarm, stop_pids
    from sim.swarm.zygote import ForkedProcess
    from sim.testing import free_udp_port

    members, procs, _ = start_swarm(2, tmp_path / "s", gcs_port=free_udp_port(), api_base=free_udp_port(),
                                    log=False)
    try:
        v1, v2 = procs[0], procs[1]
        assert isinstance(v1, ForkedProcess) and v1.poll() is None and v2.poll() is None
        os.kill(v1.pid, signal.SIGKILL)
        assert v1.wait(10) == -signal.SIGKILL  # the zygote reaped it and recorded the signal
        v2.terminate()
        assert v2.wait(20) == 0  # a vehicle stopped by SIGTERM exits cleanly
        assert procs[2].poll() is None  # the zygote lives on for respawns
    finally:
        stop_pids([p.pid for p in procs])


def test_a_vehicle_stopped_while_it_is_being_set_up_exits_cleanly(tmp_path):
    """SIGTERM at once after the fork (sitl down right after sitl up): held until the vehicle has
    its own handlers, then a clean stop (exit 0, its loop statistics written), never the default
    action or the zygote's handler."""
    from sim.swarm.launcher import start_swarm, stop_pids
    from sim.testing import free_udp_port

    members, procs, _ = start_swarm(3, tmp_path / "s", gcs_port=free_udp_port(), api_base=free_udp_port(),
                                    log=False)
    try:
        vehicles = procs[:3]
        for v in vehicles:
            v.terminate()
        assert [v.wait(20) for v in vehicles] == [0, 0, 0]
        for mb in members:
            assert (tmp_path / "s" / f"vehicle-{mb.sysid}" / "loop_stats.json").is_file()
        assert procs[3].poll() is None  # the zygote lives on
    finally:
        stop_pids([p.pid for p in procs])


def test_vehicles_heartbeat_before_the_swarms_start(tmp_path):
    """A swarm's sim time starts at its epoch; its vehicles serve MAVLink, the heartbeat first, from
    the moment they run (as PX4 does from boot), not from the epoch."""
    from pymavlink import mavutil

    from sim.swarm.launcher import start_swarm, stop_pids
    from sim.testing import free_udp_port

    port = free_udp_port()
    conn = mavutil.mavlink_connection(f"udpin:127.0.0.1:{port}", source_system=255)
    _, procs, epoch = start_swarm(4, tmp_path / "s", gcs_port=port, api_base=free_udp_port(), log=False,
                                  start_delay_s=60.0)
    try:
        seen: set[int] = set()
        deadline = time.monotonic() + 30.0
        while len(seen) < 4 and time.monotonic() < deadline:
            m = conn.recv_match(type="HEARTBEAT", blocking=True, timeout=0.5)
            if m is not None:
                seen.add(m.get_srcSystem())
        assert seen == {1, 2, 3, 4} and time.time() < epoch
    finally:
        stop_pids([p.pid for p in procs])
        conn.close()


def test_the_zygote_reports_its_kernels_while_it_prepares(tmp_path):
    """The zygote's progress (what `sitl up` draws as a bar on a cold cache): reports of the kernels
    loaded and compiled, the last one "done" once it is ready, and the count kept for the next start."""
    from autopilot.control.jit import kernel_cache_dir
    from sim.cli import KernelProgress
    from sim.swarm.launcher import start_swarm, stop_pids
    from sim.swarm.zygote import EXPECTED_FILE
    from tests.sitl.harness import bus_port, free_udp_port

    reports: list[dict] = []
    bar = KernelProgress()

    def seen(report: dict) -> None:
        reports.append(report)
        bar(report)

    members, procs, _ = start_swarm(2, tmp_path / "s", gcs_port=free_udp_port(), api_base=free_udp_port(),
                                    bus_port=bus_port(2), swarm=f"zp{bus_port(0)}", log=False, start_delay_s=1.0,
                                    progress=seen)
    try:
        assert len(members) == 2
    finally:
        bar.close()
        stop_pids([p.pid for p in procs])
    assert reports and reports[-1]["done"], reports
    last = reports[-1]
    assert last["loaded"] + last["compiled"] > 10 and last["elapsed_s"] > 0
    assert all(r["loaded"] + r["compiled"] <= last["loaded"] + last["compiled"] for r in reports)
    kept = json.loads((kernel_cache_dir() / EXPECTED_FILE).read_text())
    assert kept["kernels"] == last["loaded"] + last["compiled"]


def test_a_cold_zygote_forks_first_and_its_vehicles_initialise_until_the_kernels_are_compiled(tmp_path,
                                                                                              monkeypatch):
    """On a cold kernel cache (here: the delay lines' kernels gone, and no record of a preload) the
    zygote forks the vehicles before it compiles: each heartbeats in MAV_STATE_BOOT while it
    compiles, arming is refused with "initialising", and once the kernels are in the disk cache the
    vehicles load them, stand by, and arm."""
    import shutil
    import threading

    from autopilot.control.jit import cache_root, kernel_cache_dir
    from autopilot.dialect import vtol_formation as mav
    from sim.swarm.launcher import start_swarm, stop_pids
    from sim.swarm.zygote import EXPECTED_FILE, read_progress
    from tests.sitl.harness import Client, bus_port, free_udp_port

    cold = tmp_path / "cache"
    if kernel_cache_dir().is_dir():
        shutil.copytree(kernel_cache_dir(), cold / "vtol-sitl" / kernel_cache_dir().relative_to(cache_root()),
                        ignore=shutil.ignore_patterns(EXPECTED_FILE, "autopilot.control.delay_line"))
    monkeypatch.setenv("XDG_CACHE_HOME", str(cold))
    gcs_port, api_base = free_udp_port(), free_udp_port()
    gcs, api = Client(gcs_port), Client(api_base)  # api_base + 0: vehicle 1's API link
    seen: dict[int, list[tuple[float, int]]] = {}
    texts: list[str] = []
    arm_while_booting: list[int | None] = []
    done = threading.Event()

    def watch() -> None:  # the ground-station link: every vehicle's heartbeats and texts
        end = time.monotonic() + 240
        while not done.is_set() and time.monotonic() < end:
            msg = gcs.conn.recv_match(type=["HEARTBEAT", "STATUSTEXT"], blocking=True, timeout=0.2)
            if msg is not None and msg.get_type() == "HEARTBEAT":
                seen.setdefault(msg.get_srcSystem(), []).append((time.monotonic(), msg.system_status))
            elif msg is not None:
                texts.append(msg.text)

    def arm_early() -> None:  # vehicle 1's API link: an arm command while it boots
        hb = api.recv("HEARTBEAT", 120, cond=lambda h: h.system_status == mav.MAV_STATE_BOOT)
        if hb is not None:
            api.target = hb.get_srcSystem()
            arm_while_booting.append(api.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1))

    threads = [threading.Thread(target=watch, daemon=True), threading.Thread(target=arm_early, daemon=True)]
    for t in threads:
        t.start()
    procs: list = []
    try:
        members, procs, _ = start_swarm(2, tmp_path / "s", gcs_port=gcs_port, api_base=api_base,
                                        bus_port=bus_port(2), swarm=f"zc{bus_port(0)}", log=False,
                                        start_delay_s=1.0)
        compiled_at = time.monotonic()
        report = read_progress(tmp_path / "s")
        assert report and report["done"] and report["compiled"] > 0, report
        threads[1].join(30)
        # both heartbeated, in BOOT, before the compile was over; vehicle 1 refused to arm then
        assert set(seen) == {1, 2}, seen
        for sysid, beats in seen.items():
            assert beats[0][1] == mav.MAV_STATE_BOOT and beats[0][0] < compiled_at, (sysid, beats[:3])
        assert arm_while_booting and arm_while_booting[0] not in (None, mav.MAV_RESULT_ACCEPTED), arm_while_booting
        assert any("initialising" in t for t in texts), texts
        # then they load the kernels, stand by and arm
        hb = api.recv("HEARTBEAT", 60, cond=lambda h: h.system_status == mav.MAV_STATE_STANDBY)
        assert hb is not None, "vehicle 1 never left BOOT"
        assert api.command(mav.MAV_CMD_COMPONENT_ARM_DISARM, 1) == mav.MAV_RESULT_ACCEPTED
        end = time.monotonic() + 30
        while time.monotonic() < end and not all(b[-1][1] in (mav.MAV_STATE_STANDBY, mav.MAV_STATE_ACTIVE)
                                                 for b in seen.values()):
            time.sleep(0.1)
        assert all(b[-1][1] in (mav.MAV_STATE_STANDBY, mav.MAV_STATE_ACTIVE) for b in seen.values()), seen
    finally:
        done.set()
        stop_pids([p.pid for p in procs])
        for t in threads:
            t.join(5)
        gcs.close()
        api.close()
