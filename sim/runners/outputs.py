"""A run's files: ``trajectory.csv``, ``summary.json`` and the plots."""

from __future__ import annotations

import csv
import json
from pathlib import Path

from autopilot.control.quaternion import xyzw_to_wxyz

from .common import TRAJ_COLUMNS, RunResult
from .plots import plot_attitude_run, plot_run


def write_outputs(res: RunResult, out_dir: Path, plots: bool = True) -> list[Path]:
    """trajectory.csv, summary.json and PNG plots into out_dir (a rigid-body run's
    :class:`sim.runners.sync_runner.AttitudeRunResult` too: same columns, thrust 0); returns the written paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    traj = out_dir / "trajectory.csv"
    tmp = traj.with_suffix(".csv.tmp")
    k, n = res.x.shape[0], res.x.shape[1]
    with tmp.open("w", newline="") as f:
        w = csv.writer(f)
        w.writerow(TRAJ_COLUMNS)
        q_wxyz = xyzw_to_wxyz(res.x[:, :, 6:10])
        ids = res.summary.get("vehicle_ids") or list(range(1, n + 1))
        for a in range(k):
            for i in range(n):
                xi = res.x[a, i]
                row = [f"{res.t[a]:.6f}", ids[i]]
                row += [f"{v:.9g}" for v in xi[0:6]]
                row += [f"{v:.9g}" for v in q_wxyz[a, i]]
                row += [f"{v:.9g}" for v in xi[10:13]]
                row += [f"{v:.9g}" for v in res.applied[a, i]]
                w.writerow(row)
    tmp.replace(traj)
    written.append(traj)
    summ = out_dir / "summary.json"
    tmp = summ.with_suffix(".json.tmp")
    tmp.write_text(json.dumps(res.summary, indent=2))
    tmp.replace(summ)
    written.append(summ)
    if plots:
        plot = plot_attitude_run if res.summary.get("vehicle_type") == "rigid-body" else plot_run
        written += plot(res, out_dir)
    return written
