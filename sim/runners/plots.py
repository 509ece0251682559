"""PNG plots of a run, like the document's figures: 3-D trajectories, velocity errors,
formation error over time, thrust; for a rigid-body run attitudes, rates, torques and the
relative attitudes (Figures 3.4-3.10)."""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from autopilot.scenario import Scenario

    from .batch import BatchResult
    from .common import RunResult
    from .sync_runner import AttitudeRunResult


def plot_run(res: RunResult, out_dir: Path) -> list[Path]:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name = res.summary.get("scenario", "")
    ids = res.summary.get("vehicle_ids") or list(range(1, res.x.shape[1] + 1))
    written = []
    # 3-D trajectories, altitude up (plot -down)
    fig = plt.figure(figsize=(7, 6))
    ax = fig.add_subplot(projection="3d")
    for i, vid in enumerate(ids):
        p = res.x[:, i, 0:3]
        (line,) = ax.plot(p[:, 0], p[:, 1], -p[:, 2], label=f"vehicle {vid}")
        ax.scatter(p[0, 0], p[0, 1], -p[0, 2], marker="o", s=14, color=line.get_color())  # start
        ax.scatter(p[-1, 0], p[-1, 1], -p[-1, 2], marker="s", s=14, color=line.get_color())  # end
    if res.x.shape[1] == 1:
        ax.plot(res.ref[:, 0, 0], res.ref[:, 0, 1], -res.ref[:, 0, 2], "k--", label="reference")
    ax.set_xlabel("north (m)")
    ax.set_ylabel("east (m)")
    ax.set_zlabel("up (m)")
    ax.set_title(f"{name}: trajectories")
    ax.legend(loc="upper left", fontsize=8)
    p = out_dir / "trajectories_3d.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(p)
    # velocity errors per vehicle and component
    fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
    for c, lab in enumerate(("north", "east", "down")):
        for i, vid in enumerate(ids):
            axes[c].plot(res.t, res.x[:, i, 3 + c] - res.ref[:, 1, c], label=f"vehicle {vid}")
        axes[c].set_ylabel(f"v~ {lab} (m/s)")
        axes[c].grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, ncol=4)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{name}: linear-velocity error v_i - v_d")
    p = out_dir / "velocity_error.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(p)
    # formation (or tracking) error and thrust
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    lab = "tracking error |p - p_d| (m)" if res.x.shape[1] == 1 else "max_ij |p_i - p_j - delta_ij| (m)"
    axes[0].semilogy(res.t, np.maximum(res.formation_error_m, 1e-9))
    axes[0].axhline(0.01, color="grey", ls=":", label="1 cm")
    axes[0].set_ylabel(lab)
    axes[0].legend(fontsize=8)
    axes[0].grid(True, which="both", alpha=0.3)
    for i, vid in enumerate(ids):
        axes[1].plot(res.t, res.applied[:, i, 0], label=f"vehicle {vid}")
    bound = res.summary.get("thrust_bound_n")
    if bound:
        axes[1].axhline(bound, color="red", ls="--", label="a-priori bound")
    axes[1].set_ylabel("thrust (N)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(fontsize=8, ncol=3)
    axes[1].grid(True, alpha=0.3)
    axes[0].set_title(f"{name}: formation error and thrust")
    p = out_dir / "formation_error.png"
    fig.savefig(p, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(p)
    return written


def _save(fig, path: Path, written: list[Path]) -> None:
    import matplotlib.pyplot as plt

    fig.savefig(path, dpi=110, bbox_inches="tight")
    plt.close(fig)
    written.append(path)


def plot_attitude_run(res: AttitudeRunResult, out_dir: Path) -> list[Path]:
    """A rigid-body run like Figures 3.4-3.10: the attitudes' vector parts q_i^j and the rates
    omega_i^j per component (with the reference's where the law tracks one), the torques, and the
    relative attitude of each link with the Lyapunov function."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    name = res.summary.get("scenario", "")
    ids = res.summary.get("vehicle_ids") or list(range(1, res.x.shape[1] + 1))
    tracking = res.tracking_attitude_deg is not None
    written: list[Path] = []
    for fname, col, ref_col, label, title in (
        ("attitudes.png", 6, 0, "q^{j}", "attitudes (vector parts)"),
        ("rates.png", 10, 4, "omega^{j} (rad/s)", "angular velocities (FRD)"),
    ):
        fig, axes = plt.subplots(3, 1, figsize=(8, 7), sharex=True)
        for c in range(3):
            for i, vid in enumerate(ids):
                axes[c].plot(res.t, res.x[:, i, col + c], label=f"body {vid}")
            if tracking:
                axes[c].plot(res.t, res.attitude_ref[:, ref_col + c], "k--", label="desired")
            axes[c].set_ylabel(label.format(j=c + 1))
            axes[c].grid(True, alpha=0.3)
        axes[0].legend(fontsize=8, ncol=5)
        axes[-1].set_xlabel("t (s)")
        axes[0].set_title(f"{name}: {title}")
        _save(fig, out_dir / fname, written)
    fig, axes = plt.subplots(4, 1, figsize=(8, 8), sharex=True)
    for c in range(3):
        for i, vid in enumerate(ids):
            axes[c].plot(res.t, res.applied[:, i, 1 + c], label=f"body {vid}")
        axes[c].set_ylabel(f"Gamma^{c + 1} (N m)")
        axes[c].grid(True, alpha=0.3)
    for i, vid in enumerate(ids):
        axes[3].plot(res.t, np.linalg.norm(res.applied[:, i, 1:4], axis=1), label=f"body {vid}")
    bound = res.summary.get("torque_bound_nm")
    if bound:
        axes[3].axhline(bound, color="red", ls="--", label="a-priori bound")
    axes[3].set_ylabel("|Gamma| (N m)")
    axes[3].grid(True, alpha=0.3)
    axes[0].legend(fontsize=8, ncol=4)
    axes[3].legend(fontsize=8, ncol=5)
    axes[-1].set_xlabel("t (s)")
    axes[0].set_title(f"{name}: torques")
    _save(fig, out_dir / "torques.png", written)
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    edges = res.summary.get("links") or []
    for e in range(res.link_angles_deg.shape[1]):
        lab = f"link {edges[e][0]}-{edges[e][1]}" if e < len(edges) else f"link {e}"
        axes[0].semilogy(res.t, np.maximum(res.link_angles_deg[:, e], 1e-6), label=lab)
    if tracking:
        axes[0].semilogy(res.t, np.maximum(res.tracking_attitude_deg, 1e-6), "k--", label="max tracking")
    axes[0].axhline(1.0, color="grey", ls=":", label="1 deg")
    axes[0].set_ylabel("relative attitude (deg)")
    axes[0].legend(fontsize=8, ncol=3)
    axes[0].grid(True, which="both", alpha=0.3)
    axes[1].semilogy(res.lyapunov_t, np.maximum(res.lyapunov, 1e-12))
    axes[1].set_ylabel(f"V of {res.summary.get('law', '')}")
    axes[1].set_xlabel("t (s)")
    axes[1].grid(True, which="both", alpha=0.3)
    axes[0].set_title(f"{name}: relative attitudes and the Lyapunov function")
    _save(fig, out_dir / "attitude_errors.png", written)
    return written


def plot_attitude_batch(res: AttitudeRunResult, out_dir: Path) -> list[Path]:
    """A large rigid-body formation: the largest pair's relative attitude, the largest and the
    median link's, and the largest body rate, over time."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    written: list[Path] = []
    fig, axes = plt.subplots(2, 1, figsize=(8, 6), sharex=True)
    axes[0].semilogy(res.t, np.maximum(res.relative_attitude_deg, 1e-6), label="largest pair")
    if res.link_angles_deg.size:
        axes[0].semilogy(res.t, np.maximum(res.link_angles_deg.max(axis=1), 1e-6), label="largest link")
        axes[0].semilogy(res.t, np.maximum(np.median(res.link_angles_deg, axis=1), 1e-6), label="median link")
    axes[0].axhline(1.0, color="grey", ls=":", label="1 deg")
    axes[0].set_ylabel("relative attitude (deg)")
    axes[0].legend(fontsize=8)
    axes[0].grid(True, which="both", alpha=0.3)
    axes[1].plot(res.t, np.linalg.norm(res.x[:, :, 10:13], axis=2).max(axis=1), label="largest |omega_i|")
    axes[1].plot(res.t, np.linalg.norm(res.x[:, :, 10:13], axis=2).min(axis=1), label="smallest |omega_i|")
    axes[1].set_ylabel("rate (rad/s)")
    axes[1].set_xlabel("t (s)")
    axes[1].legend(fontsize=8)
    axes[1].grid(True, alpha=0.3)
    axes[0].set_title(f"{res.summary.get('scenario', '')}: {res.x.shape[1]} rigid bodies")
    _save(fig, out_dir / "relative_attitude.png", written)
    return written


def plot_batch(res: BatchResult, scn: Scenario, out_dir, snapshots: int = 4) -> list:
    """formation_error.png (errors against time, log scale) and formation_snapshots.png (every
    vehicle at its slot, coloured by its deviation from it about the formation's centre, at a few
    times; links drawn up to 3000 of them): readable at a thousand vehicles."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt
    from matplotlib.collections import LineCollection

    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    files = []
    fig, ax = plt.subplots(figsize=(8, 4.5))
    ax.semilogy(res.t, np.maximum(res.formation_error_m, 1e-12), label="max over links |p_i - p_j - δ_ij| (m)")
    ax.semilogy(res.t, np.maximum(res.velocity_error_m_s, 1e-12), label="max over vehicles |v_i - v_d| (m/s)")
    ax.set_xlabel("t (s)")
    ax.set_title(f"{scn.name}: {scn.n} vehicles, {len(scn.links)} links")
    ax.grid(True, which="both", alpha=0.3)
    ax.legend()
    f = out / "formation_error.png"
    fig.tight_layout()
    fig.savefig(f, dpi=110)
    plt.close(fig)
    files.append(f)
    if res.traj.shape[0]:
        # each vehicle at its slot, coloured by how far it is from it relative to the formation's
        # centre: at a thousand vehicles the shape itself hides errors of metres
        picks = np.unique(np.linspace(0, res.traj.shape[0] - 1, snapshots).round().astype(int))
        slots = np.stack([v.slot_ned_m for v in scn.vehicles])
        dev = res.traj[:, :, 0:3] - res.traj[:, :, 0:3].mean(axis=1, keepdims=True) - (slots - slots.mean(axis=0))
        err = np.log10(np.maximum(np.linalg.norm(dev, axis=2), 1e-9))
        lo, hi = float(np.floor(err[picks].min())), float(np.ceil(err[picks].max()))
        fig, axes = plt.subplots(1, len(picks), figsize=(4 * len(picks) + 1, 4), squeeze=False)
        size = max(1.0, 40 / math.sqrt(scn.n))
        src = np.array([lk.i for lk in scn.links])
        dst = np.array([lk.j for lk in scn.links])
        for ax, p in zip(axes[0], picks, strict=True):
            if len(src) <= 3000:
                segs = np.stack([slots[src][:, [1, 0]], slots[dst][:, [1, 0]]], axis=1)  # east right, north up
                ax.add_collection(LineCollection(segs, colors="0.85", linewidths=0.4))
            sc = ax.scatter(slots[:, 1], slots[:, 0], s=size, c=err[p], cmap="viridis", vmin=lo, vmax=hi)
            ax.set_title(f"t = {res.traj_t[p]:.1f} s")
            ax.set_xlabel("slot east (m)")
            ax.set_aspect("equal", adjustable="datalim")
        axes[0][0].set_ylabel("slot north (m)")
        fig.colorbar(sc, ax=axes[0].tolist(), label="log10 |deviation from slot about the centre| (m)")
        f = out / "formation_snapshots.png"
        fig.savefig(f, dpi=110)
        plt.close(fig)
        files.append(f)
    return files
