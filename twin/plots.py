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
    angles, speeds, torques = axes
    angles.plot(t, np.rad2deg(rows["true_roll"]), label="roll φ")
    angles.plot(t, np.rad2deg(rows["true_pitch"]), label="pitch ψ")
    if np.any(np.isfinite(rows["est_roll"])):
        angles.plot(t, np.rad2deg(rows["est_roll"]), "--", lw=0.8, label="roll estimate")
        angles.plot(t, np.rad2deg(rows["est_pitch"]), "--", lw=0.8, label="pitch estimate")
    speeds.plot(t, rows["true_rw_speed"], label="reaction wheel θ̇r")
    speeds.plot(t, rows["true_wheel_speed"], label="travel wheel θ̇w")
    torques.plot(t, rows["torque_rw"], label="reaction wheel τr")
    torques.plot(t, rows["torque_wheel"], label="travel wheel τw")
    for ax, label in zip(axes, ("angle [deg]", "speed [rad/s]", "torque [N m]"), strict=True):
        ax.set_ylabel(label)
        ax.legend(loc="upper right", fontsize=8)
        ax.grid(True, alpha=0.3)
    torques.set_xlabel("time [s]")
    if title:
        fig.suptitle(title)
    fig.tight_layout()
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(path, dpi=100)
    plt.close(fig)
    return path
