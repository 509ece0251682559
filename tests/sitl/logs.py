"""Reading what vehicle processes wrote: flight logs (every file of a respawned vehicle), events."""

from __future__ import annotations

import csv
from pathlib import Path

import numpy as np


def track(state: Path, vid: int) -> tuple[np.ndarray, np.ndarray]:
    """Every flight log of a vehicle (a respawned one has two), in time order: t (K,), pos NED (K, 3)."""
    rows = []
    for f in sorted((state / f"vehicle-{vid}").glob("flight-*.csv")):
        rows += list(csv.DictReader(f.open()))
    t = np.array([float(r["t"]) for r in rows])
    p = np.array([[float(r["pos_n"]), float(r["pos_e"]), float(r["pos_d"])] for r in rows])
    order = np.argsort(t, kind="stable")
    return t[order], p[order]


def formation_error(tracks, slots, pairs, tc: float) -> float:
    """max over ``pairs`` of |p_a - p_b - (slot_a - slot_b)| (m) at sim time ``tc``."""
    pos = {v: np.array([np.interp(tc, t, p[:, k]) for k in range(3)]) for v, (t, p) in tracks.items()}
    return max(np.linalg.norm(pos[a] - pos[b] - (slots[a] - slots[b])) for a, b in pairs)


def events(state: Path, vid: int) -> list[tuple[float, str]]:
    """(sim time, text) of every STATUSTEXT a vehicle said, from its events logs."""
    out = []
    for f in sorted((state / f"vehicle-{vid}").glob("flight-*.events.tsv")):
        for line in f.read_text().splitlines()[1:]:
            t, _sev, text = line.split("\t", 2)
            out.append((float(t), text))
    return out


def scenario_formation_error(tracks: dict, scn, tc: float) -> float:
    """:func:`formation_error` over every pair of the scenario's vehicles (its slots), at ``tc``."""
    slots = {v.vid: v.slot_ned_m for v in scn.vehicles}
    return formation_error(tracks, slots, [(a, b) for a in tracks for b in tracks if a < b], tc)
