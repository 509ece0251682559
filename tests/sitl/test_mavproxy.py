"""MAVProxy (headless, driven on its stdin as a person types) flies a real autopilot process:
connect with --master, arm, take off, change mode, land.

MAVProxy 1.8's ``mode NAME`` fails for every PX4-type vehicle (it hands pymavlink's px4_map tuple to
set_mode: "required argument is not a float"), so modes are changed with MAVProxy's own ``long
DO_SET_MODE`` command, the way its users do for PX4.
"""

from __future__ import annotations

import shutil
import subprocess
import sys
import threading
import time

import pytest

from tests.sitl.harness import AutopilotProcess, Client, M


def _mavproxy_cmd() -> list[str]:
    exe = shutil.which("mavproxy.py")
    if exe is None:
        pytest.fail("MAVProxy is a test dependency: pip install -e '.[test]'")
    return [sys.executable, exe]


class MavProxy:
    def __init__(self, master_port: int, cwd) -> None:
        self.proc = subprocess.Popen([*_mavproxy_cmd(), f"--master=udpin:127.0.0.1:{master_port}", "--no-state"],
                                     stdin=subprocess.PIPE, stdout=subprocess.PIPE, stderr=subprocess.STDOUT,
                                     text=True, cwd=cwd)
        self.lines: list[str] = []
        self._t = threading.Thread(target=self._read, daemon=True)
        self._t.start()

    def _read(self) -> None:
        for line in self.proc.stdout:
            self.lines.append(line.rstrip())

    def send(self, line: str) -> None:
        self.proc.stdin.write(line + "\n")
        self.proc.stdin.flush()

    def wait_output(self, text: str, timeout: float) -> str:
        end = time.monotonic() + timeout
        while time.monotonic() < end:
            for ln in self.lines:
                if text in ln:
                    return ln
            time.sleep(0.1)
        raise TimeoutError(f"MAVProxy never printed {text!r}; last lines: {self.lines[-15:]}")

    def stop(self) -> None:
        if self.proc.poll() is None:
            try:
                self.send("exit")
            except OSError:
                pass
            self.proc.kill()
        self.proc.wait(10)


def test_mavproxy_arm_takeoff_mode_land(tmp_path):
    with AutopilotProcess(tmp_path / "state") as ap:
        watcher = Client(ap.api_port)
        watcher.wait_heartbeat()
        mp = MavProxy(ap.gcs_port, tmp_path)
        try:
            mp.wait_output("Detected vehicle 1:1", 30)
            mp.send("arm throttle")
            mp.wait_output("COMPONENT_ARM_DISARM: ACCEPTED", 15)
            mp.send("takeoff 3")
            mp.wait_output("NAV_TAKEOFF: ACCEPTED", 15)
            watcher.wait_for(lambda p: abs(p.z + 3) < 0.2, 30)
            mp.send("long DO_SET_MODE 1 4 3")  # AUTO.LOITER
            mp.wait_output("Mode LOITER", 15)
            mp.send("long DO_SET_MODE 1 4 6")  # AUTO.LAND
            mp.wait_output("Mode LAND", 15)
            watcher.wait_for(lambda h: not (h.base_mode & M.MAV_MODE_FLAG_SAFETY_ARMED), 40, "HEARTBEAT")
            mp.wait_output("DISARMED", 15)
            assert watcher.latest("LOCAL_POSITION_NED").z > -0.1
        finally:
            mp.stop()
            watcher.close()


def test_mavproxy_loads_parameters_without_ftp_wait_and_knows_the_ground_mode(tmp_path):
    # MAVProxy asks for @PARAM/param.pck over MAVLink FTP first: the vehicle says "file not found"
    # at once (PX4 has no param.pck), so MAVProxy falls back to PARAM_REQUEST_LIST instead of
    # timing out ten times; integer parameters arrive as PX4's bytewise INT32
    with AutopilotProcess(tmp_path / "state") as ap:
        mp = MavProxy(ap.gcs_port, tmp_path)
        try:
            mp.wait_output("Detected vehicle 1:1", 30)
            mp.wait_output("Mode LOITER", 15)  # PX4's ground mode, not UNKNOWN (AUTO.READY)
            mp.wait_output("Received", 30)
            assert not any("Mode UNKNOWN" in ln for ln in mp.lines)
            assert not any("fence breach" in ln for ln in mp.lines), mp.lines[-20:]  # no fence, no breach
            assert not any("timed out" in ln.lower() for ln in mp.lines), mp.lines[-20:]
            mp.send("param show CTL_LAW")
            shown = mp.wait_output("CTL_LAW ", 10)
            assert shown.split()[-1] in ("1", "1.0"), shown
        finally:
            mp.stop()


def test_mavproxy_with_the_signing_key_commands_a_signed_vehicle(tmp_path):
    # the key as MAVProxy makes it: 'signing key PASSPHRASE' = sha256(passphrase); the vehicle's file
    # holds the same passphrase (MAVProxy takes one word). MAVProxy before the key: the vehicle ignores its arm command
    from autopilot.swarm.auth import write_key_file

    write_key_file(tmp_path / "key", "field-day-passphrase")
    with AutopilotProcess(tmp_path / "state", extra=["--signing-key", str(tmp_path / "key")]) as ap:
        mp = MavProxy(ap.gcs_port, tmp_path)
        try:
            mp.wait_output("Detected vehicle 1:1", 30)
            mp.send("arm throttle")
            time.sleep(3.0)
            assert not any("COMPONENT_ARM_DISARM: ACCEPTED" in ln for ln in mp.lines)
            mp.send("module load signing")
            mp.send("signing key field-day-passphrase")
            time.sleep(1.0)
            mp.send("arm throttle")
            mp.wait_output("COMPONENT_ARM_DISARM: ACCEPTED", 15)
            mp.send("disarm")
            mp.wait_output("AP: disarmed", 15)
            mp.wait_output("parameters", 30)  # "Received N parameters": the download, signed both ways
        finally:
            mp.stop()
