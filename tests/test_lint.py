"""The code base stays ruff clean (ruff is a test dependency), and the pure laws import no I/O."""

from __future__ import annotations

import re
import shutil
import subprocess
from pathlib import Path

import pytest

ROOT = Path(__file__).resolve().parents[1]


def test_ruff_clean():
    ruff = shutil.which("ruff")
    if ruff is None:
        pytest.fail("ruff is not installed: pip install -e '.[test]'")
    r = subprocess.run([ruff, "check", "."], cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert r.returncode == 0, r.stdout + r.stderr


def test_control_laws_import_no_transport_or_clock():
    bad = re.compile(r"^\s*(import|from)\s+(zenoh|pymavlink|socket|asyncio|time|threading|sim)\b", re.M)
    for f in (ROOT / "autopilot" / "control").glob("*.py"):
        assert not bad.search(f.read_text()), f"{f.name} imports I/O, a clock or the simulator"
