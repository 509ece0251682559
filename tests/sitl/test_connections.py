"""The ground station over MAVLink connection strings, against real vehicle processes: a swarm
through ``udpin://`` (on loopback: nothing here listens elsewhere), one vehicle serving TCP
(``autopilot --gcs-url tcpin://``) through ``tcp://``, and one listening on UDP through
``udpout://``."""

from __future__ import annotations

import json
import socket

from tests.sitl.harness import AutopilotProcess, free_udp_port, run_gcs


def _free_tcp_port() -> int:
    with socket.socket() as s:
        s.bind(("127.0.0.1", 0))
        return s.getsockname()[1]


def test_gcs_drives_a_swarm_through_udpin(tmp_path, capsys):
    port = free_udp_port()
    procs = [AutopilotProcess(tmp_path / "s", instance=i, gcs_port=port, extra=["--no-log"]) for i in range(2)]
    try:
        url = f"udpin://127.0.0.1:{port}"
        code, out = run_gcs(capsys, "--connect", url, "vehicles", "--wait", "3", "--json")
        assert code == 0 and sorted(v["sysid"] for v in json.loads(out)) == [1, 2], out
        code, out = run_gcs(capsys, "--connect", url, "arm", "--all")
        assert code == 0 and out.count("arm ACCEPTED") == 2, out
        code, out = run_gcs(capsys, "--connect", url, "disarm", "--all")
        assert code == 0 and out.count("disarm ACCEPTED") == 2, out
    finally:
        for p in procs:
            p.stop()


def test_gcs_drives_one_vehicle_through_tcp_and_udpout(tmp_path, capsys):
    tport = _free_tcp_port()
    uport = free_udp_port()
    tcp_v = AutopilotProcess(tmp_path / "t", instance=0, extra=["--no-log", "--gcs-url", f"tcpin://127.0.0.1:{tport}"])
    udp_v = AutopilotProcess(tmp_path / "u", instance=1, extra=["--no-log", "--gcs-url", f"udpin://127.0.0.1:{uport}"])
    try:
        assert f"tcpin://127.0.0.1:{tport}" in tcp_v.banner
        for url, sysid in ((f"tcp://127.0.0.1:{tport}", 1), (f"udpout://127.0.0.1:{uport}", 2)):
            code, out = run_gcs(capsys, "--connect", url, "vehicles", "--wait", "3", "--json")
            assert code == 0 and [v["sysid"] for v in json.loads(out)] == [sysid], (url, out)
            code, out = run_gcs(capsys, "--connect", url, "arm", "--sysid", str(sysid))
            assert code == 0 and "arm ACCEPTED" in out, (url, out)
            code, out = run_gcs(capsys, "--connect", url, "takeoff", "2", "--sysid", str(sysid))
            assert code == 0 and "takeoff ACCEPTED" in out, (url, out)
            code, out = run_gcs(capsys, "--connect", url, "param", "get", "MPC_XY_VEL_MAX", "--sysid", str(sysid))
            assert code == 0 and "MPC_XY_VEL_MAX = 5" in out, (url, out)
        code, out = run_gcs(capsys, "--connect", f"tcp://127.0.0.1:{_free_tcp_port()}", "vehicles", "--wait", "1")
        assert code != 0 and "no MAVLink server" in out
    finally:
        tcp_v.stop()
        udp_v.stop()
