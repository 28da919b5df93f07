"""Plots a person would rather look at than read: CoM, CoP and ICP tracks."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_standing(log, path: Path | str, title: str = "Standing") -> Path:
    """CoM (true and estimated), CoP, ICP and desired CMP over time, x and y, plus a top view."""
    plt = _pyplot()
    path = Path(path)
    fig, axes = plt.subplots(1, 3, figsize=(15, 4.5))
    t = log.time_s
    for ax, i, label in ((axes[0], 0, "x"), (axes[1], 1, "y")):
        ax.plot(t, log.com[:, i], label="CoM (true)", lw=2)
        ax.plot(t, log.com_est[:, i], "--", label="CoM (estimated)", lw=1)
        ax.plot(t, log.icp[:, i], label="ICP", lw=1)
        ax.plot(t, log.cop[:, i], label="CoP (QP forces)", lw=0.8, alpha=0.7)
        ax.plot(t, log.cmp_des[:, i], ":", label="CMP desired", lw=1)
        ax.set_xlabel("time (s)")
        ax.set_ylabel(f"{label} (m)")
        ax.grid(alpha=0.3)
    axes[0].legend(fontsize=8)
    ax = axes[2]
    ax.plot(log.com[:, 1], log.com[:, 0], label="CoM")
    ax.plot(log.icp[:, 1], log.icp[:, 0], label="ICP", lw=0.8)
    ax.plot(log.cop[:, 1], log.cop[:, 0], label="CoP", lw=0.6, alpha=0.7)
    ax.set_xlabel("y (m)")
    ax.set_ylabel("x (m)")
    ax.invert_xaxis()
    ax.set_aspect("equal", adjustable="datalim")
    ax.grid(alpha=0.3)
    ax.legend(fontsize=8)
    ax.set_title("top view")
    fig.suptitle(title)
    fig.tight_layout()
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=110)
    plt.close(fig)
    return path


def draw_support(ax, points_xy: np.ndarray, **kwargs) -> None:
    """A closed outline of a polygon on a top view (x up, y left)."""
    closed = np.vstack([points_xy, points_xy[:1]])
    ax.plot(closed[:, 1], closed[:, 0], **kwargs)
