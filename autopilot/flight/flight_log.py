"""The flight log and the events log of one vehicle process.

- ``flight-STAMP-PID.csv``: the estimate, the reference, the command and the thrust acting, every
  LOG_PERIOD_S of sim time (NED, FRD, the quaternion scalar-first as in MAVLink); flushed every
  second, so a kill -9 loses at most the last second;
- ``flight-STAMP-PID.events.tsv``: every STATUSTEXT (mode changes, failsafes, refusals) with its sim
  time, flushed at once (rare, and what a crash must not lose).
"""

from __future__ import annotations

import csv
import os
import time
from pathlib import Path

import numpy as np

LOG_PERIOD_S = 0.02  # sim time between two rows (50 Hz)
FLUSH_PERIOD_S = 1.0  # wall time between two flushes of the flight log
COLUMNS = ["t", "mode", "armed", "landed", "pos_n", "pos_e", "pos_d", "vel_n", "vel_e", "vel_d", "qw", "qx", "qy",
           "qz", "rate_x", "rate_y", "rate_z", "ref_n", "ref_e", "ref_d", "ref_vn", "ref_ve", "ref_vd", "thrust_cmd_n",
           "torque_cmd_x", "torque_cmd_y", "torque_cmd_z", "thrust_n", "margin"]


class FlightLog:
    """The two logs of one run; ``FlightLog()`` logs nothing, :meth:`open` starts both files."""

    def __init__(self) -> None:
        self.path: Path | None = None
        self.events_path: Path | None = None
        self._file = None
        self._rows = None
        self._events = None
        self._next_t = 0.0
        self._flushed = time.monotonic()

    @classmethod
    def open(cls, state_dir: Path) -> FlightLog:
        """Both files in ``state_dir``, named for the wall time and this process."""
        log = cls()
        state_dir.mkdir(parents=True, exist_ok=True)
        log.path = state_dir / f"flight-{time.strftime('%Y%m%d-%H%M%S')}-{os.getpid()}.csv"
        log._file = log.path.open("w", newline="")
        log._rows = csv.writer(log._file)
        log._rows.writerow(COLUMNS)
        log.events_path = log.path.with_suffix(".events.tsv")
        log._events = log.events_path.open("w")
        log._events.write("t\tseverity\ttext\n")
        return log

    def row(self, sim_t: float, mode: str, armed: bool, landed: bool, x: np.ndarray, ref: np.ndarray,
            cmd: np.ndarray, thrust_n: float, margin: float) -> None:
        """A row, if LOG_PERIOD_S of sim time passed since the last: ``x`` (13,) the estimate,
        ``ref`` (5, 3) the reference, ``cmd`` (4,) [T N, G FRD N m], the thrust the actuators
        command (N, after the mixer's limits)."""
        if self._rows is None or sim_t < self._next_t:
            return
        self._next_t = sim_t + LOG_PERIOD_S
        q = x[6:10]
        self._rows.writerow([f"{sim_t:.4f}", mode, int(armed), int(landed), *(f"{v:.7g}" for v in x[0:6]),
                             *(f"{v:.6g}" for v in (q[3], q[0], q[1], q[2])), *(f"{v:.5g}" for v in x[10:13]),
                             *(f"{v:.5g}" for v in ref[0]), *(f"{v:.5g}" for v in ref[1]),
                             *(f"{v:.5g}" for v in cmd), f"{thrust_n:.5g}", f"{margin:.4g}"])
        now = time.monotonic()
        if now - self._flushed >= FLUSH_PERIOD_S:
            self._flushed = now
            self._file.flush()

    def event(self, sim_t: float, severity: int, text: str) -> None:
        if self._events is not None:
            self._events.write(f"{sim_t:.3f}\t{severity}\t{text}\n")
            self._events.flush()

    def close(self) -> None:
        for f in (self._file, self._events):
            if f is not None:
                f.close()
        self._file = self._rows = self._events = None
