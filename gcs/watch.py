"""``gcs watch``: the live view of a swarm (the vehicle table, and in formation flight the error of
every link, each vehicle's velocity error and its measured bus latency)."""

from __future__ import annotations

import math

import numpy as np

from autopilot.control.attitude_sync import quat_step

from .link import VehicleState


def attitude_status(vehicles: dict[int, VehicleState], scn) -> dict:
    """A rigid-body formation (Chapter 3): per link (i, j) the relative attitude angle
    2 acos |<Q_i, Q_j>| (deg) from the latest ATTITUDE_QUATERNION of each, every attitude carried
    with its rate to the newest one's time (the vehicles share the swarm's clock; a body turning at
    0.2 rad/s moves 1 degree in 0.09 s, more than telemetry's spacing); per vehicle its rate."""
    ids = [v.vid for v in scn.vehicles]
    have = {s: v for s, v in vehicles.items() if v.quat_xyzw is not None and v.attitude_time_s is not None}
    t_now = max((v.attitude_time_s for v in have.values()), default=0.0)
    quats = {s: np.asarray(quat_step(v.quat_xyzw, v.rate_frd_rad_s, t_now - v.attitude_time_s))
             for s, v in have.items()}
    links = []
    for lk in scn.links:
        a, b = ids[lk.i], ids[lk.j]
        qa, qb = quats.get(a), quats.get(b)
        if qa is None or qb is None:
            links.append({"link": [a, b], "relative_attitude_deg": None})
            continue
        dot = min(1.0, abs(float(np.dot(qa, qb))) / (np.linalg.norm(qa) * np.linalg.norm(qb)))
        links.append({"link": [a, b], "relative_attitude_deg": math.degrees(2.0 * math.acos(dot))})
    rates = {s: float(np.linalg.norm(vehicles[s].rate_frd_rad_s)) for s in ids
             if s in vehicles and vehicles[s].rate_frd_rad_s is not None}
    errs = [lk["relative_attitude_deg"] for lk in links if lk["relative_attitude_deg"] is not None]
    return {"links": links, "max_relative_attitude_deg": max(errs) if errs else None, "rate_rad_s": rates,
            "at_time_s": t_now, "missing": sorted(set(ids) - set(vehicles))}


def formation_status(vehicles: dict[int, VehicleState], scn) -> dict:
    """Per link (i, j) of the formation: |p_i - p_j - delta_ij| (m) from the latest positions; per
    vehicle: the velocity error (|v_i| at rest, Chapter 6; else |v_i - mean v|, the consensus
    error, since v_d(t)'s time origin is the vehicles' own). A rigid-body formation: see
    :func:`attitude_status`."""
    if scn.rigid_body:
        return attitude_status(vehicles, scn)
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
    if scn.rigid_body:
        worst = st["max_relative_attitude_deg"]
        f = Table(title=f"formation {scn.name} ({scn.law.name}): largest relative attitude "
                        + ("-" if worst is None else f"{worst:.3f} deg"))
        f.add_column("link")
        f.add_column("relative attitude (deg)", justify="right")
        for lk in st["links"]:
            e = lk["relative_attitude_deg"]
            f.add_row(f"{lk['link'][0]}-{lk['link'][1]}", "-" if e is None else f"{e:.3f}")
        rt = Table(title="body rates |omega| (rad/s)")
        rt.add_column("sysid")
        rt.add_column("|omega|", justify="right")
        for s, w in sorted(st["rate_rad_s"].items()):
            rt.add_row(str(s), f"{w:.4f}")
        return Group(t, f, rt)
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
