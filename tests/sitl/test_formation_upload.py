"""The formation-upload protocol end to end: four real vehicle processes started without a
formation, the document's square uploaded (all commit or none), flown from HOLD into formation at
one common time, stopped, landed; bad files refused with nothing uploaded; an upload during which
one vehicle stops answering activates nothing."""

from __future__ import annotations

import copy
import json
import os
import signal
import time

import numpy as np
import pytest
import yaml

from gcs.cli import main as gcs
from sim.swarm.launcher import start_swarm, stop_pids
from tests.sitl.harness import bus_port, free_udp_port

SQUARE = "thesis-6.1"


def _run(capsys, *argv: str) -> tuple[int, str]:
    try:
        code = gcs(list(argv))
    except SystemExit as e:
        code = e.code if isinstance(e.code, int) else 2
        print("" if isinstance(e.code, int) else e.code)
    return code, capsys.readouterr().out


def _file(tmp_path, data: dict, name: str) -> str:
    f = tmp_path / f"{name}.yaml"
    f.write_text(yaml.safe_dump(data))
    return str(f)


def test_bad_formations_are_refused_before_anything_is_sent(tmp_path, capsys):
    from autopilot.scenario import builtin_path

    base = yaml.safe_load(builtin_path(SQUARE).read_text())
    port = str(free_udp_port())  # nobody there: a refusal must not even need the vehicles
    cases = []
    d = copy.deepcopy(base)
    d["formation"]["links"] = [{"between": [1, 2]}, {"between": [3, 4]}]
    cases.append((d, "2 components"))
    d = copy.deepcopy(base)
    d["formation"]["offsets"] = [{"pair": p, "delta_ned_m": o} for p, o in (
        ([1, 2], [4, 0, 0]), ([2, 3], [0, 4, 0]), ([1, 3], [1, 1, 0]), ([3, 4], [-4, 0, 0]))]
    cases.append((d, "cycle"))
    d = copy.deepcopy(base)
    d["formation"]["offsets"] = [{"pair": p, "delta_ned_m": o} for p, o in (
        ([1, 2], [4, 0, 0]), ([2, 1], [4, 0, 0]), ([2, 3], [0, 4, 0]), ([3, 4], [-4, 0, 0]))]
    cases.append((d, "must equal -delta_ji"))
    d = copy.deepcopy(base)
    d["formation"]["law"] = "thm9.9"
    cases.append((d, "unknown law"))
    d = copy.deepcopy(base)
    d["formation"]["gains"].update(k_p=5, k_d=5)
    cases.append((d, "(6.13)"))
    d = copy.deepcopy(base)
    d["formation"]["latency"] = {"default": 2.5}
    cases.append((d, "(6.14)"))
    for k, (data, text) in enumerate(cases):
        code, out = _run(capsys, "--port", port, "formation", "upload", _file(tmp_path, data, f"bad{k}"), "--wait", "0")
        assert code == 2 and "refused, nothing uploaded" in out and text in out, (text, out)
    # a vehicle that is not there
    code, out = _run(capsys, "--port", port, "formation", "upload", SQUARE, "--wait", "0.5")
    assert code == 2 and "vehicle(s) [1, 2, 3, 4] of thesis-6.1 are not there" in out, out


def _watch(capsys, port: str) -> dict:
    code, out = _run(capsys, "--port", port, "watch", "--json", "--wait", "1.5", "--formation", SQUARE)
    assert code == 0, out
    return json.loads(out)


def test_upload_start_fly_stop_and_an_upload_that_one_vehicle_misses(tmp_path, capsys):
    gport = free_udp_port()
    port = str(gport)
    speed = 4.0
    members, procs, epoch = start_swarm(4, tmp_path / "swarm", None, speed, swarm=f"u{bus_port(0)}",
                                        bus_port=bus_port(4), gcs_port=gport, api_base=free_udp_port(),
                                        start_delay_s=2.0)
    try:
        while time.time() < epoch + 0.5:
            time.sleep(0.1)
        code, out = _run(capsys, "--port", port, "formation", "upload", SQUARE)
        assert code == 0 and out.count("active") == 4 and "uploaded: thesis-6.1 version" in out, out
        version = int(out.split("version ")[-1].split()[0])
        # START before take-off is refused, and called off everywhere
        code, out = _run(capsys, "--port", port, "formation", "start")
        assert code == 1 and "not flying" in out and "CALLED OFF" in out, out
        # the estimates' own error (SIM_NOISE 1: 1 cm, correlated) is about the bound checked below: the
        # law's convergence is read without it
        assert _run(capsys, "--port", port, "param", "set", "SIM_NOISE", "0", "--all")[0] == 0
        assert _run(capsys, "--port", port, "arm", "--all")[0] == 0
        assert _run(capsys, "--port", port, "takeoff", "3", "--all")[0] == 0
        end = time.monotonic() + 20
        while time.monotonic() < end and {v["mode"] for v in _watch(capsys, port)["vehicles"]} != {"HOLD"}:
            time.sleep(0.2)
        w0 = _watch(capsys, port)
        assert {v["mode"] for v in w0["vehicles"]} == {"HOLD"}
        code, out = _run(capsys, "--port", port, "formation", "start", "--delay", "1.0")
        assert code == 0 and out.count(f"version {version}") == 4, out
        time.sleep(1.5)
        assert {v["mode"] for v in _watch(capsys, port)["vehicles"]} == {"FORMATION"}
        time.sleep(34.0 / speed)
        w = _watch(capsys, port)
        f = w["formation"]
        with capsys.disabled():
            print(f"formation error after 34 s: {f['max_error_m']:.4f} m")
        assert f["max_error_m"] < 0.05, (w0["formation"]["max_error_m"], f)  # from about 7 m in HOLD
        assert max(f["velocity_error_m_s"].values()) < 0.05, f
        code, out = _run(capsys, "--port", port, "formation", "stop", "--delay", "0.5")
        assert code == 0, out
        time.sleep(1.5)
        assert {v["mode"] for v in _watch(capsys, port)["vehicles"]} == {"HOLD"}
        # vehicle 4 stops answering during the next upload: nobody switches to the new version
        os.kill(members[3].pid, signal.SIGSTOP)
        try:
            from autopilot.scenario import builtin_path

            d = yaml.safe_load(builtin_path(SQUARE).read_text())
            for lk in d["formation"]["links"]:
                lk["weight"] = 0.6
            code, out = _run(capsys, "--port", port, "formation", "upload", _file(tmp_path, d, "new"), "--wait", "1",
                             "--timeout", "1", "--retries", "2")
        finally:
            os.kill(members[3].pid, signal.SIGCONT)
        assert code != 0, out
        assert "NOT uploaded" in out or "not there" in out, out
        # every vehicle still holds the first version: a start names it
        code, out = _run(capsys, "--port", port, "formation", "start", "--delay", "1.0")
        assert code == 0 and out.count(f"version {version}") == 4, out
        time.sleep(1.5)
        code, out = _run(capsys, "--port", port, "mode", "HOLD", "--all")  # DO_SET_MODE out of formation
        assert code == 0, out
        code, out = _run(capsys, "--port", port, "mode", "FORMATION", "--sysid", "1")  # ... and back in
        assert code == 0 and "mode FORMATION ACCEPTED" in out, out
        assert {v["sysid"]: v["mode"] for v in _watch(capsys, port)["vehicles"]}[1] == "FORMATION"
        assert _run(capsys, "--port", port, "mode", "HOLD", "--sysid", "1")[0] == 0
        assert _run(capsys, "--port", port, "land", "--all")[0] == 0
        end = time.monotonic() + 20
        while time.monotonic() < end:
            vs = _watch(capsys, port)["vehicles"]
            if all(v["landed"] == "on ground" for v in vs):
                break
        assert all(v["landed"] == "on ground" for v in vs), vs
        pos = np.array([v["pos_ned_m"] for v in vs])
        assert np.all(np.isfinite(pos)) and np.all(np.abs(pos[:, 2]) < 0.1)
    finally:
        for mb in members:
            try:
                os.kill(mb.pid, signal.SIGCONT)
            except ProcessLookupError:
                pass
        stop_pids([p.pid for p in procs])


@pytest.mark.parametrize("n", [1])
def test_dialect_matches_its_xml(tmp_path, n):
    """The generated module is what mavgen makes of the XML beside it (ids, fields, CRC extras)."""
    import importlib.util

    from autopilot.dialect import vtol_formation as committed
    from autopilot.dialect.generate import generate

    out = generate(tmp_path)
    spec = importlib.util.spec_from_file_location("fresh_dialect", out)
    fresh = importlib.util.module_from_spec(spec)
    spec.loader.exec_module(fresh)
    for name in ("FORMATION_UPLOAD", "FORMATION_REQUEST", "FORMATION_CHUNK", "FORMATION_ACK", "FORMATION_COMMAND"):
        a = getattr(committed, f"MAVLink_{name.lower()}_message")
        b = getattr(fresh, f"MAVLink_{name.lower()}_message")
        assert (a.id, a.fieldnames, a.crc_extra) == (b.id, b.fieldnames, b.crc_extra)


def test_a_restarted_vehicle_resumes_the_committed_formation(tmp_path, capsys):
    from sim.swarm.supervisor import Supervisor

    gport = free_udp_port()
    state = tmp_path / "swarm"
    members, procs, epoch = start_swarm(4, state, None, 2.0, swarm=f"p{bus_port(0)}", bus_port=bus_port(4),
                                        gcs_port=gport, api_base=free_udp_port(), start_delay_s=2.0)
    supervisor = Supervisor(state, respawn=True, procs=procs)
    try:
        while time.time() < epoch + 0.5:
            time.sleep(0.1)
        code, out = _run(capsys, "--port", str(gport), "formation", "upload", SQUARE)
        assert code == 0 and out.count("active") == 4, out
        version = int(out.split("version ")[-1].split()[0])
        saved = json.loads((state / "vehicle-3" / "formation.json").read_text())
        assert saved["version"] == version and "thesis-6.1" in saved["text"]
        os.kill(supervisor.members[2].pid, signal.SIGKILL)
        end = time.monotonic() + 10
        notes: list[str] = []
        while time.monotonic() < end and not any("respawned" in n for n in notes):
            notes += supervisor.poll()
            time.sleep(0.1)
        assert any("vehicle 3" in n and "respawned" in n for n in notes), notes
        out_file = state / "vehicle-3.out"
        end = time.monotonic() + 20
        while time.monotonic() < end and f"resumed formation thesis-6.1 v{version}" not in out_file.read_text():
            time.sleep(0.2)
        assert f"resumed formation thesis-6.1 v{version}" in out_file.read_text()
        # it answers for that version: START is accepted by all four once they fly (here: refused on
        # the ground for the same reason by every one, the restarted one included)
        code, out = _run(capsys, "--port", str(gport), "formation", "start")
        assert out.count("not flying") == 4, out
    finally:
        supervisor.stop()
