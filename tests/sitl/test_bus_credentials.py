"""Zenoh's own security on the router set-up: `sitl credentials` (a CA, certificates, passwords),
`sitl router --credentials` on a TLS endpoint, vehicles authenticating as vehicle-N. A formation
flies through it; sessions without the swarm's credentials (no certificate, a wrong password, plain
TCP) cannot join; a session holding vehicle 1's credentials cannot publish as vehicle 2 (the
router's access control drops it: no bus key here, so nothing else would have)."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest

from autopilot.control.laws import law_version
from autopilot.scenario import load_scenario
from autopilot.swarm.bus import zenoh_config
from autopilot.swarm.credentials import BusCredentials
from autopilot.swarm.packet import encode, parse
from sim.runners import Runner
from sim.swarm.credentials import make_credentials
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import bus_port, free_udp_port
from tests.sitl.logs import formation_error, track

# 2x, not 4x: four vehicles at 4x keep each at a busy fraction of 0.43 (1.7 of the 2 cores) and on a
# loaded CI machine the late bus samples lengthen 6.1's delays (40.6 mm against the runner's 29.2)
SPEED = 2.0


def _router(endpoint: str, creds: Path, log: Path) -> subprocess.Popen:
    env = dict(os.environ, PYTHONPATH=str(Path(__file__).resolve().parents[2]))
    out = log.open("w")
    p = subprocess.Popen([sys.executable, "-m", "sim.cli", "router", "--listen", endpoint, "--credentials",
                          str(creds)], stdout=out, stderr=subprocess.STDOUT, env=env, start_new_session=True)
    out.close()
    deadline = time.monotonic() + 20
    while "listening" not in log.read_text():
        assert p.poll() is None and time.monotonic() < deadline, log.read_text()
        time.sleep(0.1)
    return p


def _refused(cfg) -> bool:
    import zenoh

    try:
        zenoh.open(cfg).close()
    except zenoh.ZError:
        return True
    return False


def test_formation_through_an_authenticating_router_and_no_impersonation(tmp_path):
    import zenoh

    name = "thesis-6.1"
    scn = load_scenario(name)
    law, ver = scn.law.law_id, law_version(scn.law)  # what the vehicles' packets carry
    creds = tmp_path / "creds"
    made = make_credentials(creds, scn.n)
    assert {"ca", "router", "clock", "vehicle-1", "vehicle-4"} <= set(made)
    assert make_credentials(creds, scn.n) == []  # a second run keeps every identity
    assert oct(os.stat(creds / "vehicle-2.key").st_mode & 0o777) == "0o600"
    port = bus_port(1)
    endpoint = f"tls/127.0.0.1:{port}"
    swarm = f"cr{port}"
    router = _router(endpoint, creds, tmp_path / "router.out")
    procs = []
    sessions = []
    try:
        # who cannot join: plain TCP to the TLS port, TLS without a client certificate, a wrong password
        assert _refused(zenoh_config([], [f"tcp/127.0.0.1:{port}"], mode="client"))
        no_cert = zenoh_config([], [endpoint], mode="client")
        no_cert.insert_json5("transport/link/tls/root_ca_certificate", json.dumps(str(creds / "ca.pem")))
        assert _refused(no_cert)
        wrong = tmp_path / "wrong"
        wrong.mkdir(mode=0o700)
        for f in ("ca.pem", "vehicle-1.pem", "vehicle-1.key"):
            (wrong / f).write_bytes((creds / f).read_bytes())
            os.chmod(wrong / f, 0o600)
        (wrong / "vehicle-1.pass").write_text("not-the-password\n")
        os.chmod(wrong / "vehicle-1.pass", 0o600)
        assert _refused(zenoh_config([], [endpoint], mode="client",
                                     credentials=BusCredentials(wrong, "vehicle-1")))

        _, procs, epoch = start_swarm(None, tmp_path / "swarm", name, SPEED, swarm=swarm, gcs_port=free_udp_port(),
                                      api_base=free_udp_port(), router=endpoint, bus_credentials=creds)
        # vehicle 1's credentials, stolen: they connect, and may publish vehicle 1's own keys only
        thief = zenoh.open(zenoh_config([], [endpoint], mode="client",
                                        credentials=BusCredentials(creds, "vehicle-1")))
        observer = zenoh.open(zenoh_config([], [endpoint], mode="client", credentials=BusCredentials(creds, "clock")))
        sessions = [thief, observer]
        heard: dict[str, list[int]] = {"2": [], "probe": []}

        def on_state(smp) -> None:
            k = str(smp.key_expr)
            if k.endswith("/state/2"):
                heard["2"].append(parse(smp.payload.to_bytes())[3])  # the sequence number
            else:
                heard["probe"].append(1)

        observer.declare_subscriber(f"sitl/{swarm}/{scn.name}/state/2", on_state)
        observer.declare_subscriber(f"sitl/{swarm}/probe/state/1", on_state)
        while time.time() < epoch + 8.0 / SPEED:
            assert all(p.poll() is None for p in procs)
            time.sleep(0.1)
        forged = thief.declare_publisher(f"sitl/{swarm}/{scn.name}/state/2")
        probe = thief.declare_publisher(f"sitl/{swarm}/probe/state/1")
        shifted = np.full((1, scn.law.msg_dim), 5.0)  # vehicle 2's state, 5 m off
        for k in range(200):
            forged.put(encode(law, ver, 2, 10**8 + k, time.time(), np.array([(time.time() - epoch) * SPEED]),
                              shifted))
            probe.put(b"probe")
            time.sleep(0.01)
        while time.time() < epoch + 30.0 / SPEED:
            assert all(p.poll() is None for p in procs)
            time.sleep(0.1)
    finally:
        for s in sessions:
            s.close()
        stop_pids([p.pid for p in procs])
        stop_pids([router.pid], 15.0)  # SIGTERM, then SIGKILL, reaped
    # the thief was connected (its probe on vehicle 1's own key passed) but nothing as vehicle 2 did
    assert len(heard["probe"]) > 150, heard["probe"][:3]
    assert heard["2"] and max(heard["2"]) < 10**8, "a forged vehicle-2 sample passed the router"
    tracks = {v.vid: track(tmp_path / "swarm", v.vid) for v in scn.vehicles}
    slots = {v.vid: v.slot_ned_m for v in scn.vehicles}
    pairs = [(a, b) for a in slots for b in slots if a < b]
    t_end = min(t[-1] for t, _ in tracks.values()) - 0.1
    final = formation_error(tracks, slots, pairs, t_end)
    print(f"through a TLS router with credentials: final formation error {final * 1000:.2f} mm at {t_end:.1f} s; "
          f"{len(heard['2'])} genuine vehicle-2 samples, 0 of 200 forged passed")
    assert t_end > 25.0 and final < 0.05
    ref = Runner(scn).run(t_end + 0.1)  # the same flight as the single-process runner's
    k = int(np.argmin(np.abs(ref.t - t_end)))
    assert abs(final - ref.formation_error_m[k]) < 0.1 * ref.formation_error_m[k] + 0.005
    for v in scn.vehicles:
        stats = json.loads((tmp_path / "swarm" / f"vehicle-{v.vid}" / "loop_stats.json").read_text())["bus"]
        assert all(nb["received"] > 0 for nb in stats["neighbours"].values()), (v.vid, stats)
        assert stats["rx_bad"] == 0 and stats["rx_invalid"] == 0, stats


def test_credentials_refused_with_the_reason(tmp_path, capsys):
    from sim.cli import main

    creds = tmp_path / "c"
    assert main(["credentials", str(creds), "-n", "2", "--host", "10.99.0.1"]) == 0
    os.chmod(creds / "vehicle-2.pass", 0o644)
    with pytest.raises(ValueError, match="readable by others"):
        BusCredentials(creds, "vehicle-2").check([], ["tls/127.0.0.1:1"])
    with pytest.raises(ValueError, match="no such file"):
        BusCredentials(creds, "vehicle-3").check([], ["tcp/127.0.0.1:1"])
    with pytest.raises(ValueError, match="vehicle-N"):
        BusCredentials(creds, "vehicle-0")
    assert main(["credentials", str(creds), "-n", "251"]) == 2
    assert "1..250" in capsys.readouterr().err
    r = subprocess.run(["openssl", "x509", "-in", str(creds / "router.pem"), "-noout", "-ext", "subjectAltName"],
                       capture_output=True, text=True, timeout=20)
    assert "10.99.0.1" in r.stdout and "127.0.0.1" in r.stdout
    r = subprocess.run(["openssl", "verify", "-CAfile", str(creds / "ca.pem"), str(creds / "vehicle-1.pem")],
                       capture_output=True, text=True, timeout=20)
    assert r.returncode == 0, r.stderr
