"""Helpers shared by the benchmarks."""

from __future__ import annotations

import json
import os
from pathlib import Path

TICK = os.sysconf("SC_CLK_TCK")


def cpu_seconds(pid: int) -> float:
    """User + system CPU seconds a process has used (from /proc)."""
    f = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return (int(f[11]) + int(f[12])) / TICK


def emit(out: list[dict], r: dict) -> None:
    """Keep a result for --json and print it as one JSON line."""
    out.append(r)
    print(json.dumps(r), flush=True)
