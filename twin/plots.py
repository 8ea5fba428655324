"""Plots of a run, like the paper's Figs. 4–5. Matplotlib is imported here only.

Figures are made with ``matplotlib.figure.Figure`` directly, not through pyplot: no
global figure manager, no backend switch, and a returned figure still displays in a
notebook.
"""

from __future__ import annotations

from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

if TYPE_CHECKING:
    from matplotlib.figure import Figure


def run_figure(rows: np.ndarray, title: str = "") -> Figure:
    """Angles (estimates dashed), wheel speeds and motor torques against time."""
    from matplotlib.figure import Figure

    t = rows["t_us"] * 1e-6
    fig = Figure(figsize=(8, 8))
    axes = fig.subplots(3, 1, sharex=True)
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
    return fig


def plot_run(rows: np.ndarray, path: str | Path, title: str = "") -> Path:
    """:func:`run_figure` saved as a PNG at ``path`` (folders created); the path."""
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    run_figure(rows, title).savefig(path, dpi=100)
    return path
