"""MAVLink 2 signing end to end with a real vehicle process over real UDP: unsigned, wrongly signed
and replayed frames refused; a forged far-future timestamp does not lock the genuine ground station
out; the project's gcs with the key flies the vehicle; keys are 0600 files, never logged."""

from __future__ import annotations

import json
import os
import subprocess
import sys
import time

from autopilot.dialect import vtol_formation as m
from autopilot.mavlink.signing import SigningKey
from autopilot.swarm.auth import write_key_file
from gcs.link import GroundLink
from tests.sitl.harness import AutopilotProcess

PASSPHRASE = "correct horse battery staple 42"


def _encoder(key: SigningKey | None = None) -> m.MAVLink:
    """Frames as another ground station (sysid 250) would pack them: unsigned, or signed with ``key``."""
    mav = m.MAVLink(None, srcSystem=250, srcComponent=190)
    if key is not None:
        mav.signing.secret_key = key.secret
        mav.signing.sign_outgoing = True
        mav.signing.timestamp = 10**12
    return mav


def _param(link: GroundLink, name: str, value: float | None = None, wait: float = 2.0) -> float | None:
    """PARAM_SET (or, without a value, PARAM_REQUEST_READ); the value the vehicle echoes (None: none)."""
    got: list[float] = []
    link.poll(0.2)  # what is in flight (echoes of earlier frames) is read before asking

    def on(msg) -> None:
        if msg.get_type() == "PARAM_VALUE" and msg.param_id == name:
            got.append(msg.param_value)

    link.add_handler(on)
    try:
        if value is None:
            link.send(1, link.mav.param_request_read_encode(1, 1, name.encode(), -1))
        else:
            link.send(1, link.mav.param_set_encode(1, 1, name.encode(), value, m.MAV_PARAM_TYPE_REAL32))
        end = time.monotonic() + wait
        while not got and time.monotonic() < end:
            link.poll(0.05)
    finally:
        link.remove_handler(on)
    return got[-1] if got else None


def test_signing_refuses_unsigned_wrong_replayed_and_forged_frames(tmp_path):
    key_file = tmp_path / "key"
    key_file.write_text(PASSPHRASE + "\n")
    os.chmod(key_file, 0o644)
    r = subprocess.run([sys.executable, "-m", "sim.swarm.vehicle_process", "--signing-key", str(key_file),
                        "--state-dir", str(tmp_path / "s0"), "--gcs-url", "udp://127.0.0.1:9", "--api-url", "udp://127.0.0.1:9"],
                       capture_output=True, text=True, timeout=60)
    assert r.returncode == 2 and "readable by others" in r.stderr and "chmod 600" in r.stderr
    key_file.unlink()
    write_key_file(key_file, PASSPHRASE)
    key = SigningKey.from_file(key_file)
    good = GroundLink(0, signing_key=key)
    with AutopilotProcess(tmp_path / "state", extra=["--signing-key", str(key_file)], gcs_port=good.port) as ap:
        assert "signed links: gcs, api" in ap.banner
        assert 1 in good.discover(30.0, want={1})  # heard through the verifier: its frames are signed
        addr = good.vehicles[1].addr
        arm = good.mav.command_long_encode(1, 1, m.MAV_CMD_COMPONENT_ARM_DISARM, 0, 1, 0, 0, 0, 0, 0, 0)
        # unsigned, and signed with another key: ignored
        for frame in (arm.pack(_encoder()), arm.pack(_encoder(SigningKey.from_passphrase("wrong")))):
            good.conn.send(frame, addr)
        time.sleep(0.5)
        good.poll(0.2)
        assert not good.vehicles[1].armed
        # a replay of a genuine frame is refused: the parameter keeps the newer value
        assert _param(good, "MPC_XY_VEL_MAX", 4.0) == 4.0
        replayed = good.mav.param_set_encode(1, 1, b"MPC_XY_VEL_MAX", 3.0, m.MAV_PARAM_TYPE_REAL32).pack(good.mav)
        good.conn.send(replayed, addr)
        time.sleep(0.3)
        assert _param(good, "MPC_XY_VEL_MAX") == 3.0
        assert _param(good, "MPC_XY_VEL_MAX", 4.5) == 4.5
        good.conn.send(replayed, addr)
        time.sleep(0.3)
        assert _param(good, "MPC_XY_VEL_MAX") == 4.5
        # a forged frame of the ground station's own stream (same system, component, link id) stamped
        # far in the future with a bad signature: refused, and the station's next frames still pass
        forged = bytearray(arm.pack(good.mav))
        forged[-12:-6] = (2**47).to_bytes(6, "little")
        forged[-6:] = b"\0" * 6
        good.conn.send(bytes(forged), addr)
        time.sleep(0.3)
        assert good.commands([1], m.MAV_CMD_COMPONENT_ARM_DISARM, [1])[1][0] == m.MAV_RESULT_ACCEPTED
        assert good.commands([1], m.MAV_CMD_COMPONENT_ARM_DISARM, [0])[1][0] == m.MAV_RESULT_ACCEPTED
        good.close()
        # the project's ground station with the key flies it
        gcs = [sys.executable, "-m", "gcs.cli", "--port", str(ap.gcs_port), "--signing-key", str(key_file)]
        for cmd in (["arm", "--all"], ["takeoff", "3", "--all"], ["land", "--all"]):
            r = subprocess.run(gcs + cmd, capture_output=True, text=True, timeout=60)
            assert r.returncode == 0 and "ACCEPTED" in r.stdout, (cmd, r.stdout, r.stderr)
            time.sleep(4.0 if cmd[0] == "takeoff" else 0.2)
        # without the key it still hears the vehicle (signing authenticates, it does not hide) but
        # cannot command it
        r = subprocess.run([sys.executable, "-m", "gcs.cli", "--port", str(ap.gcs_port), "rtl", "--all"],
                           capture_output=True, text=True, timeout=60)
        assert "ACCEPTED" not in r.stdout and r.returncode != 0, r.stdout
    stats = json.loads(next((tmp_path / "state").glob("vehicle-*/loop_stats.json")).read_text())
    assert stats["rx_refused_signing"] >= 5, stats
    for f in (tmp_path / "state").rglob("*"):  # the key is in no log, no output
        if f.is_file() and f.suffix in (".csv", ".tsv", ".json", ".out"):
            text = f.read_text()
            assert PASSPHRASE not in text and key.secret.hex() not in text
