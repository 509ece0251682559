"""Helpers shared by the benchmarks."""

from __future__ import annotations

import json
import os
import time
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


def save(path: str | None, out) -> None:
    """Write the kept results to ``path`` (--json), if given."""
    if path:
        Path(path).write_text(json.dumps(out, indent=2))


def host_reference_s(n: int = 2_000_000) -> float:
    """Seconds one core takes for a fixed pure-Python loop (best of three): on a shared host it
    tells a busy minute (slower) from a change in the code being measured."""
    best = float("inf")
    for _ in range(3):
        t = time.perf_counter()
        s = 0
        for i in range(n):
            s += i
        best = min(best, time.perf_counter() - t)
    return best
