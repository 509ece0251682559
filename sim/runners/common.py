"""What the scenario runners share: the progress bar, the link delivery (the bus's receive
semantics in one process), the refusal of a scenario its theorem does not cover, a run's result
and the trajectory file's columns."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from autopilot.control.delay_line import DelayLine
from autopilot.scenario import Scenario, failed
from autopilot.swarm.emulation import LinkEmulator, link_rng

TRAJ_COLUMNS = (
    "t,vehicle,pos_n,pos_e,pos_d,vel_n,vel_e,vel_d,qw,qx,qy,qz,rate_x,rate_y,rate_z,"
    "thrust_n,torque_x,torque_y,torque_z"
).split(",")


def progress_bar(name: str, total_steps: int):
    """A started rich progress bar over ``total_steps`` periods, with the sim time as a field
    (``bar.update(task, completed=k, simt="t=... s")``); returns (bar, task)."""
    from rich.progress import BarColumn, Progress, TextColumn, TimeRemainingColumn

    bar = Progress(TextColumn(f"[bold]{name}"), BarColumn(), TextColumn("{task.fields[simt]}"),
                   TimeRemainingColumn(), transient=False)
    task = bar.add_task("run", total=total_steps, simt="t=0.0 s")
    bar.start()
    return bar, task


class LinkDelivery:
    """Every directed link's emulation (loss, jitter) and delay line: the bus's receive semantics
    in one process. Row r of the link table is receiver ``dst[r]`` hearing sender ``src[r]``."""

    def __init__(self, scn: Scenario, dst: np.ndarray, src: np.ndarray, emus: list, msg_dim: int,
                 dt_ctrl: float) -> None:
        self.delays = [e.delay for e in emus]
        # the same emulation as the bus receiver, seeded per link (sysid = vehicle id)
        ids = [v.vid for v in scn.vehicles]
        self.emulators = [LinkEmulator(e, link_rng(scn.realism.seed, ids[i], ids[j]))
                          for e, i, j in zip(emus, dst, src, strict=True)]
        self.delayed = scn.has_delays
        horizon = scn.delay_bound_s + 4 * dt_ctrl + 0.1
        self.lines = [DelayLine(msg_dim, horizon) for _ in emus] if self.delayed else []

    def deliver(self, step_index: int, t: float, rows: np.ndarray) -> np.ndarray:
        """``rows`` (L, d): what each row's sender publishes at t; returns what each receiver holds
        (the same array when no link has a delay, jitter or loss)."""
        if not self.delayed:
            return rows
        out = np.empty_like(rows)
        for r, line in enumerate(self.lines):
            # each period's sample is one packet; the first always arrives (the bus's hello)
            shift = self.emulators[r].admit(t, t) if step_index else 0.0
            if shift is not None:
                line.push(t + shift, rows[r])
            out[r] = line.delayed(t, self.delays[r])
        return out


class ScenarioRefused(RuntimeError):
    """The scenario fails a condition of its theorem; the message lists each failure."""


def refuse_uncovered(scn: Scenario) -> None:
    """ScenarioRefused, listing each failed condition, unless the theorem covers ``scn``."""
    bad = failed(scn.verdicts)
    if bad:
        raise ScenarioRefused(f"scenario {scn.name!r} refused, it breaks its theorem's conditions:\n"
                              + "\n".join(f"  - {v.equation}: {v.detail}" for v in bad))


@dataclass
class RunResult:
    """Logged trajectories and the summary of one run."""

    t: np.ndarray  # (K,)
    x: np.ndarray  # (K, N, 13)
    applied: np.ndarray  # (K, N, 4) thrust and torque acting on the body
    ref: np.ndarray  # (K, 5, 3)
    formation_error_m: np.ndarray  # (K,) max over pairs, or the tracking error for one vehicle
    velocity_error_m_s: np.ndarray  # (K,) max over vehicles of |v_i - v_d|
    summary: dict
    wall_s: float
