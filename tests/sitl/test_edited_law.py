"""An edited law flies as edited, everywhere: a one-line edit of the saturation chi (2.33) in a
temporary copy of the package changes thesis-5.1 in the scenario runner, the batch pass and four
vehicle processes, and a copy with nothing edited compiles nothing.

Before the kernel cache was addressed by every file a kernel reaches, the edited copy flew the old
law in all three (numba checked only the file of the function it had compiled).
"""

from __future__ import annotations

import json
import os
import shutil
import subprocess
import sys
import time
from pathlib import Path

import pytest

from autopilot.control import jit
from tests.sitl.harness import bus_port, free_udp_port

pytestmark = pytest.mark.skipif(not jit.JIT_ENABLED, reason="numba disabled")

ROOT = Path(__file__).resolve().parents[2]
DRIVER = Path(__file__).with_name("edited_law_driver.py")
CHI = "return (math.tanh(x[0]), math.tanh(x[1]), math.tanh(x[2]))"
CHI_SCALED = "return (0.2 * math.tanh(x[0]), 0.2 * math.tanh(x[1]), 0.2 * math.tanh(x[2]))"


def _fly(pkg: Path, xdg: Path, state: Path) -> tuple[dict, float]:
    env = dict(os.environ, PYTHONPATH=str(pkg), XDG_CACHE_HOME=str(xdg))
    env.pop("SITL_NO_JIT", None)
    t0 = time.monotonic()
    proc = subprocess.run([sys.executable, "-P", str(DRIVER), str(state), str(bus_port(4)), str(free_udp_port()),
                           str(free_udp_port())], env=env, capture_output=True, text=True, timeout=400, cwd=pkg)
    assert proc.returncode == 0, proc.stderr[-3000:]
    return json.loads(proc.stdout.strip().splitlines()[-1]), time.monotonic() - t0


def test_an_edited_law_flies_as_edited_in_the_runner_the_batch_and_the_vehicles(tmp_path):
    pkg, xdg = tmp_path / "pkg", tmp_path / "xdg"
    for name in ("autopilot", "sim", "gcs"):
        shutil.copytree(ROOT / name, pkg / name, ignore=shutil.ignore_patterns("__pycache__"))
    # the suite's cache (warmed by sim.warm), linked: identical sources load from it
    suite = jit.kernel_cache_dir()
    shutil.copytree(suite, xdg / suite.relative_to(jit.cache_root().parent), copy_function=os.link)

    same, wall_same = _fly(pkg, xdg, tmp_path / "same")
    assert same["package"] == str(pkg / "autopilot")
    assert same["runner_error_m"] == pytest.approx(0.8017, abs=1e-3)  # the document's law
    assert same["counts"][1] == 0, f"nothing edited, yet this process compiled {same['counts'][1]} kernels"
    assert same["vehicle_counts"] == [0, 0, 0, 0]

    sat = pkg / "autopilot/control/saturation.py"
    assert CHI in sat.read_text()
    sat.write_text(sat.read_text().replace(CHI, CHI_SCALED))
    edited, wall_edited = _fly(pkg, xdg, tmp_path / "edited")
    # chi scaled by 0.2: the same figure as SITL_NO_JIT=1 gives for that edit (14.4 m)
    assert edited["runner_error_m"] == pytest.approx(14.43, abs=0.05), edited
    assert edited["counts"][1] > 0
    # a new version of the law (what its bus packets and uploads carry): vehicles of the old refuse it
    assert edited["law_version"] != same["law_version"]
    assert edited["batch_error_m"] > 5 * same["batch_error_m"], (same, edited)
    assert edited["bus_error_m"] > 5 * same["bus_error_m"], (same, edited)

    again, wall_again = _fly(pkg, xdg, tmp_path / "again")
    assert again["counts"][1] == 0 and again["vehicle_counts"] == [0, 0, 0, 0], again
    assert again["law_version"] == edited["law_version"]
    assert again["runner_error_m"] == edited["runner_error_m"] and again["bus_error_m"] == edited["bus_error_m"]
    print(f"unchanged {wall_same:.1f} s, after the one-line edit {wall_edited:.1f} s "
          f"(recompiled {edited['counts'][1]}), again {wall_again:.1f} s")
