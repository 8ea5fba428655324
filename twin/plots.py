"""Plots of a run, like the paper's Figs. 4–5. Matplotlib is imported here only, headless."""

from __future__ import annotations

from pathlib import Path

import numpy as np


def _pyplot():
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


def plot_run(rows: np.ndarray, path: str | Path, title: str = "") -> Path:
    """Angles, wheel speeds and motor torques against time, saved as a PNG at ``path``."""
    plt = _pyplot()
    t = rows["t_us"] * 1e-6
    fig, axes = plt.subplots(3, 1, figsize=(8, 8), sharex=True)
    ax = axes[0]
    ax.plot(t, np.rad2deg(rows["true_roll"]), label="roll φ")
    ax.plot(t, np.rad2deg(rows["true_pitch"]), label="pitch ψ")
    if np.any(np.isfinite(rows["est_roll"])):
        ax.plot(t, np.rad2deg(rows["est_roll"]), "--", lw=0.8, label="roll estimate")
        ax.plot(t, np.rad2deg(rows["est_pitch"]), "--", lw=0.8, label="pitch estimate")
    ax.set_ylabel("angle [deg]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax = axes[1]
    ax.plot(t, rows["true_rw_speed"], label="reaction wheel θ̇r")
    ax.plot(t, rows["true_wheel_speed"], label="travel wheel θ̇w")
    ax.set_ylabel("speed [rad/s]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3)
    ax = axes[2]
    ax.plot(t, rows["torque_rw"], label="reaction wheel τr")
    ax.plot(t, rows["torque_wheel"], label="travel wheel τw")
    ax.set_ylabel("torque [N m]")
    ax.set_xlabel("time [s]")
    ax.legend(loc="upper right", fontsize=8)
    ax.grid(True, alpha=0.3)
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
