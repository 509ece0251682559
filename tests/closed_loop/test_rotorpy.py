"""Theorem 5.1's formation of four on RotorPy 3.0's Hummingbird (examples/rotorpy-hummingbird-5.1.yaml):
the command line's ``--plant rotorpy``, each vehicle's flight software on a RotorPy multirotor of
its own, RotorPy's motors and aerodynamics acting."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

ROOT = Path(__file__).resolve().parents[2]
EXAMPLE = ROOT / "examples" / "rotorpy-hummingbird-5.1.yaml"


def test_the_example_converges_on_rotorpy(tmp_path):
    out = subprocess.run([sys.executable, "-m", "sim.cli", "scenario", str(EXAMPLE), "--plant", "rotorpy",
                          "--duration", "15", "--out", str(tmp_path), "--no-plots", "--quiet"],
                         capture_output=True, text=True, timeout=600, cwd=ROOT)
    assert out.returncode == 0, out.stdout + out.stderr
    s = json.loads((tmp_path / "summary.json").read_text())
    assert s["conditions_passed"]
    errs = [s["checkpoints"][k]["formation_error_m"] for k in ("5s", "10s", "15s")]
    # 30 s flown by hand: 1.2 m at 5 s, 0.18 at 10 s, 0.026 at 15 s, 1.2e-4 at 30 s
    assert errs[0] > errs[1] > errs[2] and errs[2] < 0.1, errs
    assert s["max_thrust_n"] < 4 * 12.53  # within the Hummingbird's rotors
