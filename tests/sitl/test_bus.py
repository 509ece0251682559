"""The document's formations flown by separate autopilot processes that meet only over real Zenoh
sessions on 127.0.0.1, compared with the single-process runner; bad bus input; a silent neighbour."""

from __future__ import annotations

import csv
import json
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.control.laws import law_version
from autopilot.scenario import AIR_START_MIN_ALT_M, air_start_offset, load_scenario
from autopilot.swarm.bus import zenoh_config
from autopilot.swarm.packet import encode
from sim.runners import Runner
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import Client, bus_port, fly_lockstep, free_udp_port
from tests.sitl.logs import events
from tests.sitl.logs import scenario_formation_error as _formation_error


def _logs(state: Path, scn) -> dict[int, tuple[np.ndarray, np.ndarray]]:
    out = {}
    for v in scn.vehicles:
        f = sorted((state / f"vehicle-{v.vid}").glob("flight-*.csv"))[-1]
        rows = list(csv.DictReader(f.open()))
        t = np.array([float(r["t"]) for r in rows])
        p = np.array([[float(r["pos_n"]), float(r["pos_e"]), float(r["pos_d"])] for r in rows])
        out[v.vid] = (t, p)
    return out


def _fly(tmp_path: Path, name: str, sim_seconds: float, speed: float, gcs_port: int | None = None, at_end=None):
    """Fly the scenario's swarm; ``at_end(gcs_port)`` runs 3.5 s (wall) before the end."""
    scn = load_scenario(name)
    state = tmp_path / "swarm"
    gcs_port = gcs_port or free_udp_port()
    members, procs, epoch = start_swarm(None, state, name, speed, swarm=f"t{bus_port(0)}",
                                        bus_port=bus_port(scn.n), gcs_port=gcs_port, api_base=free_udp_port())
    try:
        end = epoch + sim_seconds / speed + 1.0
        while time.time() < end:
            assert all(p.poll() is None for p in procs), "a vehicle process died"
            if at_end is not None and time.time() > end - 3.5:
                at_end(gcs_port)
                at_end = None
            time.sleep(0.2)
    finally:
        stop_pids([p.pid for p in procs])
    return scn, state, _logs(state, scn)


# (scenario, simulated seconds, speed, checkpoint times) -- the bus run must match the runner at
# the checkpoints within 10 % + 5 mm and end below 1 cm.
CASES = [
    # the zero-delay formations at 2x (a vehicle more than 50 ms behind the swarm's clock is held, not
    # predicted, by its neighbours): at 1 kHz a vehicle takes 4-5 % of a core at 1x since issue 24
    # (13-26 % before); at 2x the bus run is within 0.2 % of its tolerance of the runner at every check
    ("thesis-5.1", 22, 2.0, (10, 15, 20)),
    ("thesis-5.3", 32, 2.0, (20, 26, 30)),
    # the delayed formations faster than real time: their links are 0.1 s or more behind, which the
    # transport never is; 6.1, the most delay-sensitive, at 2x (at 4x its vehicles use 1.7 of 2 cores)
    ("thesis-6.1", 40, 2.0, (10, 20, 30, 40)),
    ("thesis-6.2", 40, 4.0, (10, 20, 30, 40)),
    ("thesis-6.3", 40, 4.0, (10, 20, 30, 40)),
    ("thesis-6.4", 30, 4.0, (10, 20, 30)),
]


@pytest.mark.parametrize("name,sim_s,speed,checks", CASES)
def test_formation_over_zenoh_matches_single_process(tmp_path, name, sim_s, speed, checks):
    seen = {}

    def watch(port: int) -> None:  # the ground station's live view, as JSON, near the end (6.1 only)
        import subprocess
        import sys

        out = subprocess.run([sys.executable, "-m", "gcs.cli", "--port", str(port), "watch", "--json", "--wait",
                              "2.5", "--formation", name], capture_output=True, text=True, timeout=30)
        seen["watch"] = json.loads(out.stdout)

    scn, state, logs = _fly(tmp_path, name, sim_s, speed, at_end=watch if name == "thesis-6.1" else None)
    if name == "thesis-6.1":
        w = seen["watch"]
        assert sorted(v["sysid"] for v in w["vehicles"]) == [1, 2, 3, 4]
        assert all(v["mode"] == "FORMATION" and v["armed"] for v in w["vehicles"])
        f = w["formation"]
        assert [lk["link"] for lk in f["links"]] == [[1, 2], [1, 3], [2, 3], [2, 4]] and not f["missing"]
        assert f["max_error_m"] < 0.05 and max(f["velocity_error_m_s"].values()) < 0.05, f  # about 35 s in
        assert sorted(w["bus_p99_ms"]) == ["1", "2", "3", "4"] and all(0 < x < 50 for x in w["bus_p99_ms"].values())
    ref = Runner(load_scenario(name)).run(sim_s)
    for tc in checks:
        k = int(np.argmin(np.abs(ref.t - tc)))
        bus_err = _formation_error(logs, scn, tc)
        assert abs(bus_err - ref.formation_error_m[k]) <= 0.1 * ref.formation_error_m[k] + 0.005, (
            tc, bus_err, ref.formation_error_m[k])
    # the end: where every vehicle's log still runs (a process a little behind when stopped would
    # otherwise be held at its last logged position while the others fly on)
    t_end = min(sim_s - 0.1, min(t[-1] for t, _ in logs.values()) - 0.05)
    assert t_end > sim_s - 1.0, "a vehicle fell far behind the swarm's clock"
    final = _formation_error(logs, scn, t_end)
    limit = 0.05 if name == "thesis-6.3" else 0.01
    assert final < limit
    # the document's flight, lifted: every vehicle at least AIR_START_MIN_ALT_M above its home
    # (D = 0) for the whole run, its trajectory the runner's moved by the lift
    lift = air_start_offset(scn)
    for v in scn.vehicles:
        t, p = logs[v.vid]
        assert p[:, 2].max() < -AIR_START_MIN_ALT_M + 0.5, (v.vid, p[:, 2].max())
        k = int(np.argmin(np.abs(ref.t - t[0])))
        np.testing.assert_allclose(p[0], ref.x[k, scn.index_of(v.vid), 0:3] + lift, atol=0.05)
    for v in scn.vehicles:
        stats = json.loads((state / f"vehicle-{v.vid}" / "loop_stats.json").read_text())
        # slips (a loaded machine) do not break the swarm's common clock: the agreement above is
        # what counts here; real-time capacity is measured by bench/fleet.py and bench/bus.py
        assert stats["bus"]["rx_bad"] == 0
        assert all(nb["received"] > 0 for nb in stats["bus"]["neighbours"].values())


def test_bad_bus_input_dropped_and_silent_neighbour_detected(tmp_path):
    import zenoh

    name = "thesis-6.1"
    scn = load_scenario(name)
    law, ver = scn.law.law_id, law_version(scn.law)  # what the vehicles' packets carry
    state = tmp_path / "swarm"
    gcs = free_udp_port()
    watcher = Client(gcs)
    port = bus_port(scn.n)
    swarm = f"t{port}"
    members, procs, epoch = start_swarm(None, state, name, 2.0, swarm=swarm, bus_port=port, gcs_port=gcs,
                                        api_base=free_udp_port())
    intruder = None
    try:
        intruder = zenoh.open(zenoh_config([], [f"tcp/127.0.0.1:{port}"]))
        while time.time() < epoch + 2.0:
            time.sleep(0.1)
        key = f"sitl/{swarm}/{scn.name}/state"
        pub2 = intruder.declare_publisher(f"{key}/2")  # vehicle 1 listens to 2
        for k in range(50):
            pub2.put(b"\x01garbage")  # does not parse
            pub2.put(encode(law, ver, 2, 10**6 + k, time.time(), np.array([1.0]), np.full((1, 6), np.nan)))  # NaN
            pub2.put(encode(law, ver, 7, k, time.time(), np.array([1.0]), np.zeros((1, 6))))  # foreign sender
            pub2.put(encode(law, ver, 2, k, time.time(), np.array([1.0]), np.full((1, 6), 1e9)))  # impossible
            time.sleep(0.01)
        # vehicle 4 goes silent: its neighbour 2 must say so. The watcher has not read the four
        # vehicles' telemetry since the start: drain it, or a full socket buffer drops the text
        while watcher.conn.recv_match(blocking=False) is not None:
            pass
        t_kill = time.monotonic()
        stop_pids([procs[3].pid])
        st = watcher.recv("STATUSTEXT", 10, cond=lambda s: "neighbour 4 silent" in s.text)
        assert st is not None and st.get_srcSystem() == 2
        detected_after = time.monotonic() - t_kill
        assert detected_after < 2.0
    finally:
        if intruder is not None:
            intruder.close()
        stop_pids([p.pid for p in procs])
        watcher.close()
    stats = json.loads((state / "vehicle-1" / "loop_stats.json").read_text())["bus"]
    assert stats["rx_bad"] >= 50 and stats["rx_invalid"] >= 100 and stats["rx_foreign"] >= 50
    # the formation kept flying on good data only
    logs = _logs(state, scn)
    assert np.all(np.isfinite(logs[1][1]))


def test_lockstep_is_deterministic_and_matches_the_runner(tmp_path):
    states = [tmp_path / tag for tag in ("a", "b")]
    runs = [fly_lockstep(st, "thesis-5.1", 12.0, 0.02) for st in states]
    scn = runs[0][0]
    for v in scn.vehicles:
        rows = [sorted((st / f"vehicle-{v.vid}").glob("flight-*.csv"))[-1].read_text().splitlines()
                for st in states]
        assert len(rows[0]) > 500
        assert rows[0][1:] == rows[1][1:], f"vehicle {v.vid}: the two lockstep runs differ"
    ref = Runner(load_scenario("thesis-5.1")).run(12.0)
    logs = _logs(states[0], scn)
    for tc in (5.0, 10.0):
        k = int(np.argmin(np.abs(ref.t - tc)))
        assert abs(_formation_error(logs, scn, tc) - ref.formation_error_m[k]) < 0.02 * ref.formation_error_m[k] + 1e-3
    assert all(r[1] == pytest.approx(12.0) for r in runs)


def test_two_hosts_meeting_only_through_a_router(tmp_path):
    """Vehicles 1-2 and 3-4 started as two separate swarms ("hosts") whose zenoh sessions connect
    only to a router session the project starts itself; the formation still converges as in the
    single-process runner."""
    import subprocess
    import sys

    name, sim_s, speed = "thesis-6.1", 24.0, 2.0
    scn = load_scenario(name)
    port = bus_port(1)
    router_ep = f"tcp/127.0.0.1:{port}"
    router = subprocess.Popen([sys.executable, "-m", "sim.swarm.router", "--listen", router_ep], stdout=subprocess.PIPE,
                              text=True)
    procs = []
    try:
        assert "router listening" in router.stdout.readline()
        epoch = time.time() + 8.0
        swarm = f"r{port}"
        gcs = free_udp_port()
        for ids, first in (([1, 2], 0), ([3, 4], 2)):
            _, p, _ = start_swarm(None, tmp_path / "swarm", name, speed, swarm=swarm, gcs_port=gcs,
                                  api_base=free_udp_port(), router=router_ep, ids=ids, epoch=epoch,
                                  first_instance=first)
            procs += p
        end = epoch + sim_s / speed + 1.0
        while time.time() < end:
            assert all(p.poll() is None for p in procs), "a vehicle process died"
            time.sleep(0.2)
    finally:
        stop_pids([p.pid for p in procs])
        router.terminate()
        router.wait(10)
    logs = _logs(tmp_path / "swarm", scn)
    ref = Runner(load_scenario(name)).run(sim_s)
    for tc in (10.0, 20.0):
        k = int(np.argmin(np.abs(ref.t - tc)))
        assert abs(_formation_error(logs, scn, tc) - ref.formation_error_m[k]) <= 0.1 * ref.formation_error_m[k] + 0.005
    for v in scn.vehicles:
        stats = json.loads((tmp_path / "swarm" / f"vehicle-{v.vid}" / "loop_stats.json").read_text())
        assert all(nb["received"] > 0 for nb in stats["bus"]["neighbours"].values())


def _ack_from(client: Client, sysid: int, command: int, *params: float, timeout: float = 6.0) -> int | None:
    """COMMAND_LONG to one vehicle of the swarm; its own COMMAND_ACK (retried)."""
    p = list(params) + [0.0] * (7 - len(params))
    for attempt in range(3):
        client.conn.mav.command_long_send(sysid, 1, command, attempt, *p)
        ack = client.recv("COMMAND_ACK", timeout / 3,
                          cond=lambda a: a.command == command and a.get_srcSystem() == sysid)
        if ack is not None:
            return ack.result
    return None


def _positions(client: Client, sysids: list[int], timeout: float = 5.0) -> dict[int, np.ndarray]:
    """The freshest LOCAL_POSITION_NED (pos, vel) of every vehicle (the swarm's common frame)."""
    out: dict[int, np.ndarray] = {}
    while client.conn.recv_match(blocking=False) is not None:
        pass
    end = time.monotonic() + timeout
    while len(out) < len(sysids) and time.monotonic() < end:
        msg = client.recv("LOCAL_POSITION_NED", 0.5)
        if msg is not None and msg.get_srcSystem() in sysids:
            out[msg.get_srcSystem()] = np.array([msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz])
    assert len(out) == len(sysids), f"no position from {set(sysids) - set(out)}"
    return out


def _modes(client: Client, sysids: list[int]) -> dict[int, int]:
    out: dict[int, int] = {}
    end = time.monotonic() + 5.0
    while len(out) < len(sysids) and time.monotonic() < end:
        hb = client.recv("HEARTBEAT", 0.5)
        if hb is not None and hb.get_srcSystem() in sysids:
            out[hb.get_srcSystem()] = hb.custom_mode
    return out


def test_ground_start_spawns_below_the_formation_and_refuses_formation_on_the_ground(tmp_path):
    """``sitl up --start ground``: each vehicle on the ground below its scenario position, its home
    there; FORMATION refused until it flies (flying into formation from HOLD and back to HOLD is
    tests/sitl/test_formation_upload.py, at one common time, and DO_SET_MODE there too)."""
    from autopilot.flight.modes import Mode
    from autopilot.mavlink.px4_modes import px4_custom_mode
    from tests.sitl.harness import M

    name = "thesis-6.1"
    scn = load_scenario(name)
    ids = [v.vid for v in scn.vehicles]
    gcs = free_udp_port()
    client = Client(gcs)
    state = tmp_path / "swarm"
    members, procs, epoch = start_swarm(None, state, name, 2.0, swarm=f"t{bus_port(0)}", bus_port=bus_port(4),
                                        gcs_port=gcs, api_base=free_udp_port(), start="ground", start_delay_s=3.0)
    try:
        while time.time() < epoch + 0.5:
            time.sleep(0.1)
        pos = _positions(client, ids)
        for v in scn.vehicles:
            np.testing.assert_allclose(pos[v.vid][:2], v.x0[:2], atol=0.05)
            assert abs(pos[v.vid][2]) < 0.1
        home = client.recv("HOME_POSITION", 5.0, cond=lambda h: h.get_srcSystem() == 1)
        assert home is not None and abs(home.x - scn.vehicles[0].x0[0]) < 1e-3
        formation = px4_custom_mode(Mode.FORMATION)
        assert _ack_from(client, 1, M.MAV_CMD_DO_SET_MODE, M.MAV_MODE_FLAG_CUSTOM_MODE_ENABLED,
                         (formation >> 16) & 0xFF, formation >> 24) == M.MAV_RESULT_TEMPORARILY_REJECTED
    finally:
        stop_pids([p.pid for p in procs])
        client.close()


def test_an_authenticated_bus_refuses_impersonation_and_a_future_stamp_freezes_nothing(tmp_path):
    import zenoh

    from autopilot.swarm.auth import Secret, write_key_file

    name, speed = "thesis-6.1", 4.0
    scn = load_scenario(name)
    law, ver = scn.law.law_id, law_version(scn.law)  # what the vehicles' packets carry
    key_file = tmp_path / "swarm.key"
    write_key_file(key_file, "the swarm's passphrase")
    key = Secret.from_file(key_file)
    state = tmp_path / "swarm"
    port = bus_port(scn.n)
    swarm = f"a{port}"
    members, procs, epoch = start_swarm(None, state, name, speed, swarm=swarm, bus_port=port,
                                        gcs_port=free_udp_port(), api_base=free_udp_port(), bus_key=key_file)
    intruder = None
    try:
        intruder = zenoh.open(zenoh_config([], [f"tcp/127.0.0.1:{port}"]))
        while time.time() < epoch + 10.0 / speed:
            time.sleep(0.1)
        pub2 = intruder.declare_publisher(f"sitl/{swarm}/{scn.name}/state/2")  # vehicle 1 listens to 2
        # without the key: plausible samples that would pull vehicle 1 off its slot, all refused
        for k in range(100):
            t_sim = (time.time() - epoch) * speed
            pub2.put(encode(law, ver, 2, 10**6 + k, time.time(), np.array([t_sim]), np.full((1, 6), 5.0)))
            time.sleep(0.005)
        # with the key (a member turned hostile, or a bug): one sample stamped far ahead, and one
        # sent far ahead; both refused, and 2's genuine samples keep coming through
        t_sim = (time.time() - epoch) * speed
        pub2.put(key.seal(encode(law, ver, 2, 1, time.time(), np.array([t_sim + 1e6]), np.zeros((1, 6)))))
        pub2.put(key.seal(encode(law, ver, 2, 2, time.time() + 1e6, np.array([t_sim]), np.zeros((1, 6)))))
        t_attack = (time.time() - epoch) * speed
        while time.time() < epoch + 40.0 / speed + 0.5:
            assert all(p.poll() is None for p in procs)
            time.sleep(0.2)
    finally:
        if intruder is not None:
            intruder.close()
        stop_pids([p.pid for p in procs])
    stats = json.loads((state / "vehicle-1" / "loop_stats.json").read_text())["bus"]
    assert stats["rx_unauth"] >= 100 and stats["rx_future"] == 2
    assert stats["links"]["2"] == "fresh"
    # the link never went stale or lost (a transport hiccup on a loaded host may still be announced
    # as a late sample: that is the bus's latency report, not a frozen link)
    assert not any(t > t_attack and x.startswith(("neighbour 2 silent", "neighbour 2 lost"))
                   for t, x in events(state, 1))
    logs = _logs(state, scn)
    assert _formation_error(logs, scn, 39.0) < 0.01  # as without the intruder
