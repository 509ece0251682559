"""A run's files: ``trajectory.csv``, ``summary.json`` and the plots."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np

from autopilot.control.quaternion import xyzw_to_wxyz

from .common import TRAJ_COLUMNS, RunResult
from .plots import plot_attitude_run, plot_run

CSV_CHUNK_ROWS = 4096


def write_outputs(res: RunResult, out_dir: Path, plots: bool = True) -> list[Path]:
    """trajectory.csv, summary.json and PNG plots into out_dir (a rigid-body run's
    :class:`sim.runners.sync_runner.AttitudeRunResult` too: same columns, thrust 0); returns the written paths."""
    out_dir.mkdir(parents=True, exist_ok=True)
    written = []
    traj = out_dir / "trajectory.csv"
    tmp = traj.with_suffix(".csv.tmp")
    k, n = res.x.shape[0], res.x.shape[1]
    q_wxyz = xyzw_to_wxyz(res.x[:, :, 6:10])
    ids = res.summary.get("vehicle_ids") or list(range(1, n + 1))
    # one row per (sample, vehicle): t, id, pos, vel, q (w, x, y, z), rate, applied (4)
    table = np.empty((k, n, 2 + 6 + 4 + 3 + res.applied.shape[2]))
    table[:, :, 0] = np.asarray(res.t)[:, None]
    table[:, :, 1] = np.asarray(ids, dtype=float)[None, :]
    table[:, :, 2:8] = res.x[:, :, 0:6]
    table[:, :, 8:12] = q_wxyz
    table[:, :, 12:15] = res.x[:, :, 10:13]
    table[:, :, 15:] = res.applied
    rows = table.reshape(k * n, -1)
    # one %-format of many rows at a time (C), the same text as formatting each value alone
    # (t %.6f, the id an integer, every other value %.9g): a fifth of the csv module's time
    fmt = ",".join(["%.6f", "%d"] + ["%.9g"] * (rows.shape[1] - 2)) + "\r\n"
    with tmp.open("w", newline="") as f:
        f.write(",".join(TRAJ_COLUMNS) + "\r\n")
        for a in range(0, len(rows), CSV_CHUNK_ROWS):
            chunk = rows[a:a + CSV_CHUNK_ROWS]
            f.write((fmt * len(chunk)) % tuple(chunk.ravel().tolist()))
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
