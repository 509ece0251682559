"""``sitl up`` / ``sitl down`` as a user runs them: every process they start is gone afterwards."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    try:
        return b"sim.sitl_vehicle" in Path(f"/proc/{pid}/cmdline").read_bytes()
    except OSError:
        return False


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
    r = subprocess.run([sys.executable, "-m", "sim.cli", "down", "--state-dir", str(state)], capture_output=True,
                       text=True, timeout=60)
    assert r.returncode == 0 and "stopped 2" in r.stdout
    assert not any(_alive(p) for p in pids)


def test_ctrl_c_leaves_no_process_behind(tmp_path):
    state = tmp_path / "s"
    up = subprocess.Popen([sys.executable, "-m", "sim.cli", "up", "-n", "3", "--state-dir", str(state)],
                          stdout=subprocess.PIPE, stderr=subprocess.STDOUT, text=True)
    try:
        pids = _wait_swarm(state)
        time.sleep(1.0)
        assert all(_alive(p) for p in pids)
        up.send_signal(signal.SIGINT)
        out, _ = up.communicate(timeout=30)
    finally:
        if up.poll() is None:
            up.kill()
            up.wait(10)
    assert "stopped 3 vehicles" in out
    assert not any(_alive(p) for p in pids)
    assert not (state / "swarm.json").exists()
