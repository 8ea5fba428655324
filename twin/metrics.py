"""Summary figures of a run: what ``twin simulate`` prints and ``--json`` reports."""

from __future__ import annotations

from typing import Any

import numpy as np

SETTLING_BAND = 0.02
"""Settling band: 2 % of the run's peak |angle| (the initial deviation in the paper's
scenario), the classical 2 % settling criterion."""

AXES = ("roll", "pitch")


def settling_time(t: np.ndarray, y: np.ndarray, band: float = SETTLING_BAND) -> float | None:
    """First time [s] after which |y| stays within ``band`` × max|y|; None if it never does.

    A signal that is already inside its band everywhere (zero) settles at t[0].
    """
    if len(y) == 0:
        return None
    peak = float(np.max(np.abs(y)))
    if peak == 0.0:
        return float(t[0])
    outside = np.flatnonzero(np.abs(y) > band * peak)
    last = int(outside[-1])
    if last == len(y) - 1:
        return None
    return float(t[last + 1])


def estimator_rms_deg(rows: np.ndarray) -> dict[str, float | None]:
    """RMS of estimate minus truth [deg] for roll and pitch; None without an estimate."""
    out: dict[str, float | None] = {}
    for a in AXES:
        err = rows[f"est_{a}"] - rows[f"true_{a}"]
        out[a] = float(np.degrees(np.sqrt(np.mean(err**2)))) if len(rows) and np.all(
            np.isfinite(err)) else None
    return out


def summarize(rows: np.ndarray, *, fell: bool, seconds: float,
              rt_factor: float) -> dict[str, Any]:
    """The run summary of the ``twin simulate --json`` contract (angles in degrees)."""
    t = rows["t_us"] * 1e-6
    out: dict[str, Any] = {"fell": bool(fell), "seconds": float(seconds)}
    angles = {a: np.rad2deg(rows[f"true_{a}"]) for a in AXES}
    if len(rows):
        out["max_abs_deg"] = {a: float(np.max(np.abs(v))) for a, v in angles.items()}
        out["final_abs_deg"] = {a: float(abs(v[-1])) for a, v in angles.items()}
    else:
        out["max_abs_deg"] = {a: None for a in AXES}
        out["final_abs_deg"] = {a: None for a in AXES}
    out["settling_time_s"] = {
        a: (None if fell else settling_time(t, v)) for a, v in angles.items()
    }
    out["peak_torque_nm"] = {
        "reaction_wheel": float(np.max(np.abs(rows["torque_rw"]))) if len(rows) else None,
        "wheel": float(np.max(np.abs(rows["torque_wheel"]))) if len(rows) else None,
    }
    out["peak_duty"] = {
        "reaction_wheel": float(np.max(np.abs(rows["duty_rw"]))) if len(rows) else None,
        "wheel": float(np.max(np.abs(rows["duty_wheel"]))) if len(rows) else None,
    }
    out["rt_factor"] = float(rt_factor)
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A short human-readable summary of :func:`summarize`'s output."""

    def num(v: Any, fmt: str = ".2f") -> str:
        return "never" if v is None else format(v, fmt)

    verdict = "FELL" if summary["fell"] else "balanced"
    lines = [
        f"{verdict} for {summary['seconds']:.2f} s simulated "
        f"({summary['rt_factor']:.0f}x real time)",
    ]
    for a in AXES:
        ts = summary["settling_time_s"][a]
        settle = "does not settle (2 %)" if ts is None else f"settles (2 %) at {ts:.2f} s"
        lines.append(
            f"  {a:5s}: peak {num(summary['max_abs_deg'][a])} deg, "
            f"final {num(summary['final_abs_deg'][a], '.3f')} deg, {settle}"
        )
    pt = summary["peak_torque_nm"]
    lines.append(
        f"  peak torque: reaction wheel {num(pt['reaction_wheel'])} N m, "
        f"wheel {num(pt['wheel'])} N m"
    )
    return "\n".join(lines)
