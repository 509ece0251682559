"""The vehicle loop's wall-clock record: wakes, periods, slips, busy time and wake lateness
(:class:`LoopStats`), reported in SYS_STATUS and written to loop_stats.json at the end (the
benchmarks read it)."""

from __future__ import annotations

import json
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from autopilot.control.jit import cache_counts


@dataclass
class LoopStats:
    """Wall-clock behaviour of the loop, for telemetry and the benchmark."""

    wakes: int = 0
    periods: int = 0
    slips: int = 0  # batches that could not catch up with the wall clock
    busy_s: float = 0.0
    lateness_ms: list[float] | None = None  # wake lateness samples (bounded ring)

    def add_lateness(self, ms: float) -> None:
        if self.lateness_ms is None:
            self.lateness_ms = []
        if len(self.lateness_ms) >= 20000:
            del self.lateness_ms[:10000]
        self.lateness_ms.append(ms)


def loop_report(v) -> dict:
    """What :class:`autopilot.vehicle.Vehicle` ``v``'s loop did so far (for the benchmark and the log
    directory): rates, sim and wall time, wakes, slips, lateness percentiles (ms), link and bus counts."""
    lat = np.array(v.stats.lateness_ms or [0.0])
    wall = max(1e-9, time.monotonic() - v.started_s)
    kernels = cache_counts()
    return {
        "sysid": v.sysid, "control_rate_hz": v.ctrl_rate, "speed": v.speed, "sim_time_s": v.sim_t,
        "wall_time_s": wall, "wakes": v.stats.wakes, "periods": v.stats.periods, "slips": v.stats.slips,
        "wake_lateness_ms_p50": float(np.percentile(lat, 50)),
        "wake_lateness_ms_p99": float(np.percentile(lat, 99)),
        "wake_lateness_ms_max": float(lat.max()), "busy_fraction": v.stats.busy_s / wall,
        "rx_bad": sum(ln.stats.rx_bad for ln in v.links),
        "rx_unknown": sum(ln.stats.rx_unknown for ln in v.links),
        "rx_refused_signing": sum(ln.stats.rx_refused_signing for ln in v.links),
        "signing": {ln.name: ln.signing.stats.__dict__ for ln in v.links if ln.signing is not None},
        "rejected_setpoints": v.rejected_setpoints, "loop_faults": v.loop_faults,
        "bus": v.member.report(),
        # compiled-kernel specialisations this process (and, forked, its zygote) took from the
        # disk cache and compiled itself (autopilot.control.jit)
        "kernels_loaded": kernels[0], "kernels_compiled": kernels[1],
    }


def write_loop_stats(state_dir: Path, report: dict) -> None:
    """loop_stats.json in ``state_dir``, atomically (a vehicle that cannot write it flies on)."""
    try:
        state_dir.mkdir(parents=True, exist_ok=True)
        tmp = state_dir / "loop_stats.json.tmp"
        tmp.write_text(json.dumps(report, indent=1))
        tmp.replace(state_dir / "loop_stats.json")
    except OSError:
        pass
