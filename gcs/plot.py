"""``gcs plot FILE.tlog``: PNG plots of a recorded flight (3-D trajectories, formation error and
velocity error over time, thrust), read back with pymavlink.

Positions come from LOCAL_POSITION_NED (the swarm's common NED frame), timed by time_boot_ms,
which in a swarm is the common simulation clock, so the vehicles' samples line up.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np


def read_tracks(tlog: Path) -> dict[int, np.ndarray]:
    """sysid -> (k, 7) rows of t_s, N, E, D, vN, vE, vD from LOCAL_POSITION_NED."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    rows: dict[int, list] = {}
    while (msg := log.recv_match(type="LOCAL_POSITION_NED")) is not None:
        rows.setdefault(msg.get_srcSystem(), []).append(
            (msg.time_boot_ms / 1000.0, msg.x, msg.y, msg.z, msg.vx, msg.vy, msg.vz))
    out = {}
    for s, r in rows.items():
        a = np.array(sorted(set(r)))
        out[s] = a
    return out


def read_thrust(tlog: Path) -> dict[int, np.ndarray]:
    """sysid -> (k, 2) rows of t_s, total thrust (N) from ACTUATOR_OUTPUT_STATUS (rotors 0-3)."""
    from pymavlink import mavutil

    log = mavutil.mavlink_connection(str(tlog), dialect="common")
    rows: dict[int, list] = {}
    while (msg := log.recv_match(type="ACTUATOR_OUTPUT_STATUS")) is not None:
        rows.setdefault(msg.get_srcSystem(), []).append((msg.time_usec * 1e-6, float(sum(msg.actuator[:4]))))
    return {s: np.array(sorted(set(r))) for s, r in rows.items()}


def formation_errors(tracks: dict[int, np.ndarray], scn) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """On a common time grid: (t, max pairwise formation error over the links (m), max velocity
    error (m/s): |v| at rest, |v - mean v| otherwise)."""
    ids = [v.vid for v in scn.vehicles]
    if not all(s in tracks and len(tracks[s]) > 1 for s in ids):
        return np.zeros(0), np.zeros(0), np.zeros(0)
    t0 = max(tracks[s][0, 0] for s in ids)
    t1 = min(tracks[s][-1, 0] for s in ids)
    t = np.arange(t0, t1, 0.1)
    pv = {s: np.stack([np.interp(t, tracks[s][:, 0], tracks[s][:, k]) for k in range(1, 7)], axis=1) for s in ids}
    slot = {v.vid: v.slot_ned_m for v in scn.vehicles}
    err = np.zeros(len(t))
    for lk in scn.links:
        a, b = ids[lk.i], ids[lk.j]
        err = np.maximum(err, np.linalg.norm(pv[a][:, :3] - pv[b][:, :3] - (slot[a] - slot[b]), axis=1))
    at_rest = not np.any(scn.reference.c) and not np.any(scn.reference.amp)
    vel = np.stack([pv[s][:, 3:] for s in ids])
    ref = 0.0 if at_rest else vel.mean(axis=0)
    verr = np.linalg.norm(vel - ref, axis=2).max(axis=0)
    return t, err, verr


def plot(tlog: Path, out_dir: Path, scn=None) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tracks = read_tracks(tlog)
    if not tracks:
        raise ValueError(f"{tlog}: no LOCAL_POSITION_NED in the log")
    out_dir.mkdir(parents=True, exist_ok=True)
    files = []
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for s, a in sorted(tracks.items()):
        ax.plot(a[:, 2], a[:, 1], -a[:, 3], label=f"vehicle {s}")
        ax.scatter(a[-1, 2], a[-1, 1], -a[-1, 3], s=12)
    ax.set_xlabel("east (m)")
    ax.set_ylabel("north (m)")
    ax.set_zlabel("up (m)")
    ax.legend()
    ax.set_title(f"trajectories ({tlog.name})")
    f = out_dir / "trajectories_3d.png"
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(f)
    thrust = read_thrust(tlog)
    if thrust:
        fig, ax = plt.subplots(figsize=(8, 3.5))
        for s, a in sorted(thrust.items()):
            ax.plot(a[:, 0], a[:, 1], label=f"vehicle {s}")
        ax.set_xlabel("simulation time (s)")
        ax.set_ylabel("thrust (N)")
        ax.legend()
        ax.set_title("total rotor thrust")
        f = out_dir / "thrust.png"
        fig.tight_layout()
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    if scn is not None:
        t, err, verr = formation_errors(tracks, scn)
        if len(t):
            fig, axs = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
            axs[0].semilogy(t, np.maximum(err, 1e-6))
            axs[0].set_ylabel("formation error (m)")
            axs[0].axhline(0.05, color="grey", lw=0.8, ls="--")
            axs[1].semilogy(t, np.maximum(verr, 1e-6))
            axs[1].set_ylabel("velocity error (m/s)")
            axs[1].set_xlabel("simulation time (s)")
            axs[0].set_title(f"{scn.name}: largest error over the links")
            f = out_dir / "formation_error.png"
            fig.savefig(f, dpi=110)
            plt.close(fig)
            files.append(f)
    return files
