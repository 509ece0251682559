"""PNG plots of a run, like the document's figures: 3-D trajectories, velocity errors,
formation error over time, thrust."""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from .runner import RunResult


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
