"""Plant replay's reaction-wheel check: J_r and B_vr from the wheel's momentum balance.

The reaction wheel's own angular-momentum balance (:mod:`telemetry.momentum`: encoder,
gyro x, duties, battery; no body parameter enters) gives the logged robot's wheel
inertia J_r and friction B_vr with a standard error. Plant replay reports them against
the twin's, as metrics (:data:`PREFIX`, all in percent of the twin's value):

* ``inertia_pct``, ``friction_pct``: ``100 (fitted / twin's - 1)``;
* ``inertia_se_pct``, ``friction_se_pct``: the estimate's standard error, same units;
* ``inertia_gap_pct``, ``friction_gap_pct``: how far the twin's value lies outside the
  fitted 95 % interval (0 inside it; positive when the whole interval is above the
  twin's value, negative when below), so that ``|gap| <= T`` reads "the interval,
  widened by T %, holds the twin's value";
* ``windows``: the balance's 0.5 s windows.

The balance assumes the motor constants (Kt, Ke, R) are the twin's: a motor whose Kt/R
is x % lower makes the wheel look about x % heavier (the fit measures J_r in units of
the motor's gain).

When the balance cannot run (the twin's gearbox has backlash, fewer than
:data:`telemetry.momentum.MIN_WINDOWS` usable windows before the fall, no reaction-wheel
encoder or roll rate in the log), its metrics are *absent* and a note says why: a log
that cannot have them is judged on the other gates. A fit that runs but gives a
non-finite value reports it as such, and a NaN gated metric fails
(:attr:`telemetry.replay.metrics.Metric.passed`).
"""

from __future__ import annotations

import math
from typing import Any

import numpy as np

from telemetry.momentum import Z95, BalanceError, WheelBalance, fit_wheel, roll_rate
from telemetry.replay.calibration import Calibration
from telemetry.replay.metrics import Metric, Thresholds
from twin.params import Params

PREFIX = "plant.rw_balance."
"""Name prefix of the balance's metrics."""
GYRO_COLUMNS = ("imu_gx", "imu_gy", "imu_gz")


def gap(value_pct: float, se_pct: float) -> float:
    """Signed distance [%] from 0 (the twin's value) to the 95 % interval
    ``value ± 1.96 se``: 0 when the interval holds it."""
    lo, hi = value_pct - Z95 * se_pct, value_pct + Z95 * se_pct
    if not (math.isfinite(lo) and math.isfinite(hi)):
        return math.nan
    return lo if lo > 0.0 else hi if hi < 0.0 else 0.0


def _rate_rows(rows: np.ndarray, logged: frozenset[str] | None) -> np.ndarray:
    """``rows``, without the gyro count columns when the log did not carry them (a
    table fills them with zeros, which :func:`telemetry.momentum.roll_rate` would take
    for a still gyro); then the logged estimate or the truth gives the roll rate."""
    if logged is None or all(c in logged for c in GYRO_COLUMNS):
        return rows
    keep = [n for n in rows.dtype.names if n not in GYRO_COLUMNS]
    return rows[keep]


def fit_log(rows: np.ndarray, params: Params, calibration: Calibration | None,
            logged: frozenset[str] | None = None, fall_row: int | None = None
            ) -> tuple[WheelBalance, str]:
    """The balance of a replayed log (rows before ``fall_row`` only) and where its roll
    rate came from.

    Raises
    ------
    telemetry.momentum.BalanceError
        The log cannot give it (module docstring); the message is one line.
    """
    if logged is not None and "enc_rw" not in logged:
        raise BalanceError("the log has no reaction-wheel encoder counts (enc_rw)")
    src_rows = _rate_rows(rows, logged)
    rate, source = roll_rate(src_rows, params, calibration)
    usable = np.ones(len(rows), dtype=bool)
    if fall_row is not None:
        usable[fall_row:] = False
    return fit_wheel(src_rows, params, rate, usable=usable), source


def metrics_of(fit: WheelBalance, thresholds: Thresholds) -> list[Metric]:
    """The balance's metrics (module docstring), gated by whatever matches."""
    out: list[Metric] = []
    for which in ("inertia", "friction"):
        nominal = getattr(fit, f"nominal_{which}")
        pct = 100.0 * (getattr(fit, which) / nominal - 1.0)
        se = 100.0 * getattr(fit, f"{which}_stderr") / nominal
        out += [thresholds.metric(f"{PREFIX}{which}_pct", pct, "%"),
                thresholds.metric(f"{PREFIX}{which}_se_pct", se, "%"),
                thresholds.metric(f"{PREFIX}{which}_gap_pct", gap(pct, se), "%")]
    out.append(thresholds.metric(f"{PREFIX}windows", float(fit.windows), "-"))
    return out


def _plus_minus(value: float, se: float) -> str:
    """``value ± se`` with four significant digits of ``value``, ``se`` to the same
    decimal place."""
    if not (math.isfinite(value) and math.isfinite(se)) or value == 0.0:
        return f"{value:.4g} ± {se:.2g}"
    decimals = max(0, 3 - math.floor(math.log10(abs(value))))
    return f"{value:.{decimals}f} ± {se:.{decimals}f}"


def describe(fit: WheelBalance, source: str) -> str:
    """One line: both estimates with one standard error, against the twin's."""
    def part(label: str, which: str, unit: str) -> str:
        v, se = getattr(fit, which), getattr(fit, f"{which}_stderr")
        rel = 100.0 * (v / getattr(fit, f"nominal_{which}") - 1.0)
        return f"{label} {_plus_minus(v, se)} {unit} ({rel:+.1f} % vs the twin)"

    return (f"reaction wheel, from its momentum balance ({fit.windows} windows, "
            f"{fit.seconds:g} s; roll rate: {source}): "
            + part("J_r", "inertia", "kg m²") + ", " + part("B_vr", "friction", "N m s/rad")
            + "; ± one standard error")


def to_json(fit: WheelBalance, source: str) -> dict[str, Any]:
    """The balance in SI units for ``--json`` (``rw_balance``)."""
    def val(x: float) -> float | None:
        return x if math.isfinite(x) else None

    out: dict[str, Any] = {}
    for which in ("inertia", "friction"):
        lo, hi = fit.ci95(which)
        out[which] = val(getattr(fit, which))
        out[f"{which}_stderr"] = val(getattr(fit, f"{which}_stderr"))
        out[f"{which}_ci95"] = [val(lo), val(hi)]
        out[f"twin_{which}"] = getattr(fit, f"nominal_{which}")
    out.update(windows=fit.windows, seconds=fit.seconds,
               residual_rms_rad=val(fit.residual_rms),
               quantization_rms_rad=fit.quantization_rms, roll_rate_source=source,
               notes=list(fit.notes))
    return out


def balance(rows: np.ndarray, params: Params, thresholds: Thresholds, *,
            calibration: Calibration | None = None, logged: frozenset[str] | None = None,
            fall_row: int | None = None) -> tuple[list[Metric], list[str], dict[str, Any]]:
    """Metrics, note lines and the ``--json`` object of the balance of a replayed log;
    when it cannot run, no metric, a note saying why and ``{"reason": ...}``."""
    try:
        fit, source = fit_log(rows, params, calibration, logged, fall_row)
    except BalanceError as exc:
        return ([], [f"reaction wheel: no momentum balance ({exc}); the {PREFIX}* "
                     "metrics are absent and their gates do not apply"],
                {"reason": str(exc)})
    return metrics_of(fit, thresholds), [describe(fit, source)], to_json(fit, source)
