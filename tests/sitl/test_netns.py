"""Two hosts in two network namespaces joined by a veth pair (10.99.0.1 <-> 10.99.0.2; tc netem delay
and loss on the link where the kernel has netem, else the scenario's own emulated latency and loss),
meeting through `sitl router` on host A over TLS with the swarm's credentials: the formation flies;
a partition of 4 s (the link down) is detected on both sides (every cross-host link lost; host B's
vehicles, which meet through A's router, alone and holding) and the formation recovers when it
heals."""

from __future__ import annotations

import os
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.scenario import load_scenario
from sim.swarm.credentials import make_credentials
from tests.sitl.logs import events, formation_error, track

A, B = "vtolA", "vtolB"
ROUTER = "tls/10.99.0.1:7447"  # with the swarm's credentials (sitl credentials)
SPEED = 4.0


def _ip(*args: str) -> None:
    subprocess.run(["ip", *args], check=True, capture_output=True, timeout=10)


def _link(up: bool) -> None:
    _ip("netns", "exec", A, "ip", "link", "set", "vethA", "up" if up else "down")


@pytest.fixture
def two_hosts():
    if os.geteuid() != 0 or shutil.which("ip") is None or shutil.which("tc") is None:
        pytest.fail("this test makes two hosts in network namespaces: it needs root, ip and tc (iproute2)")
    for ns in (A, B):
        subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)
    try:
        _ip("netns", "add", A)
        _ip("netns", "add", B)
        _ip("link", "add", "vethA", "netns", A, "type", "veth", "peer", "name", "vethB", "netns", B)
        for ns, dev, addr in ((A, "vethA", "10.99.0.1/24"), (B, "vethB", "10.99.0.2/24")):
            _ip("netns", "exec", ns, "ip", "addr", "add", addr, "dev", dev)
            _ip("netns", "exec", ns, "ip", "link", "set", dev, "up")
            _ip("netns", "exec", ns, "ip", "link", "set", "lo", "up")
        netem = subprocess.run(["ip", "netns", "exec", A, "tc", "qdisc", "add", "dev", "vethA", "root", "netem",
                                "delay", "5ms", "loss", "1%"], capture_output=True, text=True, timeout=10)
        yield netem.returncode == 0
    finally:
        for ns in (A, B):
            subprocess.run(["ip", "netns", "del", ns], capture_output=True, timeout=10)


def _start(ns: str, args: list[str], log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    out = log.open("w")
    # `ip netns exec` execs the command: the pid is the command's own
    return subprocess.Popen(["ip", "netns", "exec", ns, sys.executable, "-m", "sim.cli", *args], stdout=out,
                            stderr=subprocess.STDOUT, env=env, start_new_session=True)


def _stop(p: subprocess.Popen) -> None:
    if p.poll() is None:
        os.kill(p.pid, signal.SIGTERM)
    try:
        p.wait(20)
    except subprocess.TimeoutExpired:
        os.killpg(p.pid, signal.SIGKILL)
        p.wait(10)


def test_two_hosts_through_a_router_detect_a_partition_and_recover(two_hosts, tmp_path):
    name = "thesis-6.1"
    scn = load_scenario(name)
    # the link's own delay and loss: netem's 5 ms / 1 % where the kernel has it, else the bus's emulation
    lossy = [] if two_hosts else ["--latency", "0.1,loss=0.01"]
    creds = tmp_path / "creds"
    make_credentials(creds, scn.n, hosts=["10.99.0.1"])
    procs = [_start(A, ["router", "--listen", ROUTER, "--credentials", str(creds)], tmp_path / "router.out")]
    time.sleep(1.0)
    # each host's launcher starts, its zygote loads the compiled kernels and forks its two vehicles
    # (a.out and b.out say how much of this lead was left: "formation starts in ... s")
    epoch = time.time() + 6.0
    common = ["up", "--formation", name, "--router", ROUTER, "--speed", str(SPEED), "--epoch", repr(epoch),
              "--swarm", "ns", "--bus-credentials", str(creds), *lossy]
    procs.append(_start(A, [*common, "--ids", "1,2", "--state-dir", str(tmp_path / "A")], tmp_path / "a.out"))
    procs.append(_start(B, [*common, "--ids", "3,4", "--first-instance", "2", "--state-dir", str(tmp_path / "B")],
                        tmp_path / "b.out"))
    t_cut = t_heal = 0.0
    try:
        def wait_sim(sim_s: float) -> None:
            while time.time() < epoch + sim_s / SPEED:
                assert all(p.poll() is None for p in procs), (tmp_path / "b.out").read_text()[-2000:]
                time.sleep(0.2)

        wait_sim(40.0)
        t_cut = (time.time() - epoch) * SPEED
        _link(False)  # the partition
        time.sleep(4.0)
        _link(True)
        t_heal = (time.time() - epoch) * SPEED
        wait_sim(76.0)
    finally:
        for p in reversed(procs):
            _stop(p)
    state = {1: tmp_path / "A", 2: tmp_path / "A", 3: tmp_path / "B", 4: tmp_path / "B"}
    # detected on both sides: 2 (host A) loses 3 and 4; 3 and 4 (host B, through A's router) are alone
    ev = {v: events(state[v], v) for v in state}
    lost_at = {v: [t for t, x in ev[v] if t_cut < t < t_heal + 2 and " lost" in x] for v in state}
    assert lost_at[2] and min(lost_at[2]) - t_cut < (2.0 + 1.0) * SPEED, ev[2]
    for v in (3, 4):
        assert any("no fresh neighbour" in x for t, x in ev[v] if t > t_cut), ev[v]
        assert any("neighbour back" in x for t, x in ev[v] if t > t_heal), ev[v]
    tracks = {v.vid: track(state[v.vid], v.vid) for v in scn.vehicles}
    slots = {v.vid: v.slot_ned_m for v in scn.vehicles}
    pairs = [(a, b) for a in slots for b in slots if a < b]
    assert formation_error(tracks, slots, pairs, t_cut - 1.0) < 0.05  # flying in formation before
    t_end = min(t[-1] for t, _ in tracks.values()) - 0.1
    final = formation_error(tracks, slots, pairs, t_end)
    print(f"partition {t_cut:.1f}-{t_heal:.1f} s sim: 2 lost 3/4 after {(min(lost_at[2]) - t_cut) / SPEED:.2f} s; "
          f"final formation error {final * 1000:.2f} mm at {t_end:.1f} s")
    assert final < 0.05
    for _t, p in tracks.values():
        assert np.all(np.isfinite(p))
