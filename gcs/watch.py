"""``gcs watch``: the live view of a swarm (the vehicle table, and in formation flight the error of
every link, each vehicle's velocity error and its measured bus latency)."""

from __future__ import annotations

import math

import numpy as np

from .link import VehicleState


def formation_status(vehicles: dict[int, VehicleState], scn) -> dict:
    """Per link (i, j) of the formation: |p_i - p_j - delta_ij| (m) from the latest positions; per
    vehicle: the velocity error (|v_i| at rest, Chapter 6; else |v_i - mean v|, the consensus
    error, since v_d(t)'s time origin is the vehicles' own)."""
    slot = {v.vid: v.slot_ned_m for v in scn.vehicles}
    ids = [v.vid for v in scn.vehicles]
    links = []
    for lk in scn.links:
        a, b = ids[lk.i], ids[lk.j]
        va, vb = vehicles.get(a), vehicles.get(b)
        if va is None or vb is None or va.pos_ned_m is None or vb.pos_ned_m is None:
            links.append({"link": [a, b], "error_m": None})
            continue
        e = np.array(va.pos_ned_m) - np.array(vb.pos_ned_m) - (slot[a] - slot[b])
        links.append({"link": [a, b], "error_m": float(np.linalg.norm(e))})
    vel = {s: np.array(vehicles[s].vel_ned_m_s) for s in ids if s in vehicles and vehicles[s].vel_ned_m_s}
    at_rest = not np.any(scn.reference.c) and not np.any(scn.reference.amp)
    mean = np.mean(list(vel.values()), axis=0) if vel else np.zeros(3)
    vel_err = {s: float(np.linalg.norm(v if at_rest else v - mean)) for s, v in vel.items()}
    errs = [lk["error_m"] for lk in links if lk["error_m"] is not None]
    return {"links": links, "max_error_m": max(errs) if errs else None, "velocity_error_m_s": vel_err,
            "velocity_error_kind": "|v|" if at_rest else "|v - mean v|",
            "missing": sorted(set(ids) - set(vehicles))}


def render(vehicles: dict[int, VehicleState], scn=None, latency: dict[int, float] | None = None):
    """A rich renderable of the swarm (and of the formation when ``scn`` is given)."""
    from rich.console import Group
    from rich.table import Table

    latency = latency or {}
    t = Table(title="swarm")
    for col in ("sysid", "mode", "armed", "landed", "N (m)", "E (m)", "D (m)", "speed (m/s)", "battery", "link",
                "lost", "bus p99 (ms)"):
        t.add_column(col, justify="left" if col in ("mode", "landed") else "right")
    for s in sorted(vehicles):
        v = vehicles[s]
        p = v.pos_ned_m or (math.nan,) * 3
        spd = math.nan if v.vel_ned_m_s is None else float(np.linalg.norm(v.vel_ned_m_s))
        t.add_row(str(s), v.mode, "yes" if v.armed else "no", v.landed, *(f"{x:.2f}" for x in p), f"{spd:.2f}",
                  "?" if v.battery_pct is None else f"{v.battery_pct} %", f"{100 * v.link_quality:.1f} %",
                  str(v.lost), f"{latency[s]:.2f}" if s in latency else "-")
    if scn is None:
        return t
    st = formation_status(vehicles, scn)
    f = Table(title=f"formation {scn.name} ({scn.law.name}): max error "
                    + ("-" if st["max_error_m"] is None else f"{st['max_error_m']:.3f} m"))
    f.add_column("link")
    f.add_column("error (m)", justify="right")
    for lk in st["links"]:
        f.add_row(f"{lk['link'][0]}-{lk['link'][1]}", "-" if lk["error_m"] is None else f"{lk['error_m']:.3f}")
    ve = Table(title=f"velocity error {st['velocity_error_kind']} (m/s)")
    ve.add_column("sysid")
    ve.add_column("error", justify="right")
    for s, e in sorted(st["velocity_error_m_s"].items()):
        ve.add_row(str(s), f"{e:.3f}")
    return Group(t, f, ve)
