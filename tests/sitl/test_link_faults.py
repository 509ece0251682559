"""Faulty formation links between real vehicle processes over real Zenoh: 20 % independent loss and
5 % bursty loss on every link (the formation still converges, as the runner with the same emulation
does), and a transport slower than a link's declared delay (detected and reported)."""

from __future__ import annotations

import json
import time

import pytest

from autopilot.scenario import load_scenario
from sim.runners import Runner
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import bus_port, free_udp_port
from tests.sitl.logs import events, formation_error, track

SPEED = 5.0


def _fly(tmp_path, name: str, latency: str, sim_s: float, speed: float = SPEED):
    scn = load_scenario(name, latency=latency)
    state = tmp_path / "swarm"
    members, procs, epoch = start_swarm(None, state, name, speed, swarm=f"f{bus_port(0)}", bus_port=bus_port(scn.n),
                                        gcs_port=free_udp_port(), api_base=free_udp_port(), latency=latency)
    try:
        while time.time() < epoch + sim_s / speed + 0.5:
            assert all(p.poll() is None for p in procs), "a vehicle process died"
            time.sleep(0.2)
    finally:
        stop_pids([p.pid for p in procs])
    return scn, state


@pytest.mark.parametrize("latency", ["0.1,loss=0.2", "0.1,loss=0.05,burst=0.08"])
def test_lossy_links_still_converge(tmp_path, latency):
    scn, state = _fly(tmp_path, "thesis-6.1", latency, 40.0)
    slots = {v.vid: v.slot_ned_m for v in scn.vehicles}
    tracks = {v.vid: track(state, v.vid) for v in scn.vehicles}
    pairs = [(a, b) for a in slots for b in slots if a < b]
    t_end = min(t[-1] for t, _ in tracks.values()) - 0.1
    final = formation_error(tracks, slots, pairs, t_end)
    ref = Runner(scn).run(t_end)
    print(f"{latency}: final formation error {final * 100:.2f} cm at {t_end:.1f} s "
          f"(runner with the same emulation: {ref.formation_error_m[-1] * 100:.2f} cm)")
    assert final < max(0.02, 2 * ref.formation_error_m[-1])
    lost = [nb["lost_emulated"] / max(1, nb["lost_emulated"] + nb["received"])
            for v in scn.vehicles
            for nb in json.loads((state / f"vehicle-{v.vid}" / "loop_stats.json").read_text())["bus"][
                "neighbours"].values()]
    expected = 0.2 if "0.2" in latency else 0.05
    assert abs(sum(lost) / len(lost) - expected) < 0.5 * expected  # the emulation did drop that much


def test_a_transport_slower_than_the_declared_delay_is_reported(tmp_path):
    # a declared delay of 0.1 ms at 10x: 0.01 ms of wall time, below any transport
    scn, state = _fly(tmp_path, "thesis-6.1", "0.0001", 8.0, speed=10.0)
    for v in scn.vehicles:
        ev = events(state, v.vid)
        assert any("later than the link's declared delay 0.1 ms" in text for _, text in ev), (v.vid, ev)
        stats = json.loads((state / f"vehicle-{v.vid}" / "loop_stats.json").read_text())["bus"]
        assert all(nb["late"] > 0 for nb in stats["neighbours"].values())
