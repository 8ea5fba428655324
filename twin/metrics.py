"""Summary figures of a run: what ``twin simulate`` prints and ``--json`` reports.

The figures themselves are :func:`twin.study.runmetrics.run_metrics`'s, so a run's
figure has one name and one implementation everywhere (``twin simulate --json``, study
tables, ``[expect]`` bounds); this module holds the settling and estimator-error pieces
they are built from.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import Any

import numpy as np

from twin.params import Params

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


def summarize(rows: np.ndarray, *, fell: bool, seconds: float, rt_factor: float,
              params: Params | None = None,
              disturbances: Sequence[float] = ()) -> dict[str, Any]:
    """The run summary of the ``twin simulate --json`` contract.

    ``fell``, ``seconds`` and ``rt_factor``, then every figure of
    :data:`twin.study.runmetrics.METRICS` under the same name as in a study's table and
    a scenario's ``[expect]`` table (one implementation, :func:`run_metrics`); a figure
    the run cannot have (NaN there) is None here, so the JSON stays valid.
    """
    from twin.study.runmetrics import run_metrics

    figures = run_metrics(rows, fell=fell, seconds=seconds, params=params or Params(),
                          disturbances=disturbances)
    out: dict[str, Any] = {"fell": bool(fell), "seconds": float(seconds)}
    out.update({k: (None if math.isnan(v) else v) for k, v in figures.items()})
    out["rt_factor"] = float(rt_factor)
    return out


def format_summary(summary: dict[str, Any]) -> str:
    """A short human-readable summary of :func:`summarize`'s output."""

    def num(v: Any, fmt: str = ".2f") -> str:
        return "n/a" if v is None else format(v, fmt)

    verdict = "FELL" if summary["fell"] else "balanced"
    lines = [
        f"{verdict} for {summary['seconds']:.2f} s simulated "
        f"({summary['rt_factor']:.0f}x real time)",
    ]
    for a in AXES:
        ts = summary[f"settling_{a}_s"]
        settle = "does not settle (2 %)" if ts is None else f"settles (2 %) at {ts:.2f} s"
        after = summary[f"disturbance_settling_{a}_s"]
        if after is not None:
            settle += f", {after:.2f} s after the slowest disturbance"
        lines.append(
            f"  {a:5s}: peak {num(summary[f'peak_{a}_deg'])} deg, "
            f"final {num(summary[f'final_{a}_deg'], '.3f')} deg, {settle}"
        )
    lines.append(
        f"  peak torque: reaction wheel {num(summary['peak_torque_rw_nm'])} N m, "
        f"wheel {num(summary['peak_torque_wheel_nm'])} N m"
    )
    return "\n".join(lines)
