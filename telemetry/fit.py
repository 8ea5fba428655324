"""Fit the twin's physical parameters to a log: the momentum balance and the prediction fit.

Methods (:data:`METHODS`, ``telemetry fit --method``): ``"balance"`` takes the
reaction wheel's inertia J_r and its motor's friction B_vr (:data:`BALANCE_FREE`) from
the wheel's own angular-momentum balance (:func:`telemetry.momentum.fit_wheel`: encoder,
gyro x, duties, battery; no body parameter enters, the motor constants are taken as
known); ``"prediction"`` fits every free parameter by least squares over plant-replay
windows (below); ``"auto"`` (the default) takes the free ones of
:data:`BALANCE_FREE` from the balance, applies them (coupled parameters follow), and fits
the others by prediction with the balance's parameters held at its values, their
covariance entering the held parameters' "consider" covariance in place of a build
tolerance. A log the balance cannot use falls back, under ``"auto"``, to the prediction
fit with a warning. Each :class:`Estimate` says which method gave it.

The prediction fit's residuals are the plant replay's k-step prediction errors
(:mod:`telemetry.replay.plant`) from the replay's reference state
(:func:`telemetry.replay.reference.replay_reference`: on a field log, the RTS-smoothed
state) at every step of every window, each channel
divided by the spread of its logged values (so a rad/s channel and a rad channel weigh
alike), stacked; scipy's
``least_squares`` (trust-region reflective, finite-difference Jacobian) moves the free
parameters, each scaled by its nominal value, within [0.2, 5] times nominal. Windows
that span a detected disturbance (a push the replay cannot know) or the fall
(:mod:`telemetry.replay.events`) are left out: one unexplained push would outweigh
every other window.

Sensor offsets (:data:`OFFSETS`, item "nuisance parameters"): the rebuilt reference
carries what is left of the gyro zero-rate offsets after the rebuild's estimate (still
segment, header or mean) and the onboard estimate's level offset; freed (``--free
offsets.gyro_x offsets.roll ...``) they are fitted with the physical parameters, the
reference corrected by them before the twin starts from it and is scored on it. With the
smoothed reference the pitch's level (:data:`REFERENCE_LEVEL`) is always fitted, and not
reported: the level calibration's error sits in the smoothed pitch, and no reading
separates it from a tilt.

The smoothed reference (:mod:`telemetry.replay.reference`) is built on the twin's own
model, so it may lean towards the parameters it was smoothed with; ``resmooth=True``
smooths the log again with the first fit's parameters and fits once more from there. It
is off by default: on the shipped journal (``examples/logs/perturbed-rw-inertia.journal``)
it moved J_r from +3.5 % to -13 % of the truth with an interval that misses it.

Uncertainty (:mod:`telemetry.fit_stats`): the variance of each estimate is the larger of
the time-correlated sandwich over windows (Bartlett weight over :data:`HAC_BANDWIDTH_S`)
and a block jackknife over :data:`JACKKNIFE_BLOCKS` blocks of adjacent windows (each
left out in turn, by one Gauss–Newton step), plus the contribution of the parameters
*not* freed, known only to :data:`HELD_TOLERANCE_DOC`'s tolerance (a robot as built is
not Table I). The 95 % interval is ± t standard errors, t the 97.5 % quantile of
Student's t with (blocks − 1) degrees of freedom (2.571 for 6 blocks): the variance
rests on a handful of independent blocks, not on thousands of samples.
The classical ``s² (JᵀJ)⁻¹`` is kept as ``stderr_iid`` for comparison.

Identifiability: before fitting, the Jacobian at the nominal point is checked; a free
parameter that does not move the prediction, or a set whose effects are nearly
collinear (condition number above :data:`MAX_CONDITION`), is refused with the reason.
After fitting, the correlation matrix and condition number are reported, and a warning
names a parameter at a bound, poorly determined (standard error above
:data:`POOR_REL_STDERR` of its value) or strongly correlated (above
:data:`STRONG_CORRELATION`) with another.

Coupled parameters follow their source as everywhere else (:data:`twin.params.COUPLINGS`):
with ``robot.rw_inertia`` free and ``robot.body_rw_pitch_inertia`` not, J_br moves by
half of J_r's change, so the body link's own moment stays fixed (a heavier wheel plate,
not a lighter body). Freeing both fits J_br independently.

Fittable parameters (:func:`fittable`, ``telemetry fit --list``): the real, non-zero
physical parameters of the robot, both motors and the contact, as
:meth:`twin.params.Params.describe` lists them with unit and meaning, and the sensor
offsets.
"""

from __future__ import annotations

import dataclasses
import difflib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from telemetry import fit_stats
from telemetry.frontdoor import make_callable
from twin import runlog
from twin.params import COUPLINGS, ParameterError, ParameterInfo, Params

if TYPE_CHECKING:
    from telemetry.momentum import WheelBalance
    from telemetry.replay.api import Prepared
    from telemetry.replay.logs import ReplayLog
    from twin.simulation import Simulation

DEFAULT_FREE: tuple[str, ...] = ("robot.rw_inertia", "motor_rw.viscous_friction",
                                  "motor_wheel.viscous_friction")
"""Free parameters by default: the reaction wheel's inertia and both motors' friction."""
METHODS: tuple[str, ...] = ("auto", "balance", "prediction")
"""How :func:`fit` fits (its ``method``; module docstring)."""
BALANCE_FREE: tuple[str, ...] = ("robot.rw_inertia", "motor_rw.viscous_friction")
"""The parameters the reaction wheel's momentum balance (:mod:`telemetry.momentum`)
determines, in the order of its covariance."""
BOUNDS = (0.2, 5.0)
"""Allowed range of each physical free parameter, as a multiple of its nominal value."""
OFFSET_BOUND = 20.0
"""Allowed range of each offset, in multiples of its typical size."""
HAC_BANDWIDTH_S = 1.0
"""Window scores closer than this in time [s] count as correlated (the onboard
estimate's and the encoders' errors drift over a fraction of a second)."""
MAX_CONDITION = 1e3
"""A free set whose unit-norm Jacobian is worse conditioned than this is refused (two
parameters whose effects differ by less than 1 part in 10^6 of their correlation)."""
SPEED_BASELINE_ROWS = 4
"""With the measured reference (``reference="measured"``), the wheel speeds come from
encoder count differences over ±4 rows (±40 ms): at 1000 counts per revolution the
neighbours' difference has ~0.15 rad/s of quantization noise, and windows that start
from wrong wheel speeds bias the fitted inertia low (errors in the regressors); ±4 rows
cut that noise fourfold. The smoothed reference needs no such help."""
OUTLIER_RATIO = 20.0
"""A window whose cost at the nominal point exceeds this many times the median window's
is left out (an unexplained push, or a stretch the reference gets wrong)."""
JACKKNIFE_BLOCKS = 6
"""Blocks of adjacent windows for the block jackknife (module docstring)."""
MIN_INTERVAL_WINDOWS = 5 * JACKKNIFE_BLOCKS
"""A prediction fit over fewer windows than this warns that its intervals are not to be
trusted: each of the jackknife's blocks then holds fewer than five 100 ms windows, the
six window sets differ by a stretch or two that rarely reaches a push, and they can
agree with each other while the log's stretches do not. On
``examples/logs/firmware-changed.csv`` 12 windows gave the wheel friction 13 % low with
an interval of ±3.6 % that misses the truth; 40 and 90 windows hold it
(docs/fitting.md, *On the shipped firmware-style logs*)."""
BALANCE_RESIDUAL_RATIO = 1.3
"""The momentum balance's encoder residual above this many times what the encoder's
quantization alone leaves draws a warning: the balance's model (a rigid gearbox, Table
I's motor constants) does not describe the log, and its interval, which counts the
sensors' noise only, is too narrow. Measured: 1.00 on
``examples/logs/firmware-changed.csv`` (the model holds), 1.87 on
``examples/logs/perturbed-rw-inertia.journal`` (a 0.5° backlash the parameters do not
have: J_r 8 % high)."""
STRONG_CORRELATION = 0.95
POOR_REL_STDERR = 0.5
Z95 = 1.959964
"""Two-sided 95 % quantile of the standard normal."""


@dataclass(frozen=True)
class Offset:
    """A sensor offset a fit may free: subtracted from reference state channels."""

    unit: str
    doc: str
    channels: tuple[str, ...]
    """State channels (:data:`twin.runlog.STATE_NAMES`) it is subtracted from."""
    typical: float
    """Its typical size [unit]: the optimizer's scale."""


OFFSETS: dict[str, Offset] = {
    "offsets.gyro_x": Offset("rad/s", "gyro x (roll rate) zero-rate offset left after the "
                             "rebuild's estimate", ("roll_rate",), 0.005),
    "offsets.gyro_y": Offset("rad/s", "gyro y (pitch rate) zero-rate offset left after the "
                             "rebuild's estimate (the rebuilt wheel speed includes it)",
                             ("pitch_rate", "wheel_speed"), 0.005),
    "offsets.roll": Offset("rad", "level offset of the logged roll estimate", ("roll",), 0.002),
    "offsets.pitch": Offset("rad", "level offset of the logged pitch estimate", ("pitch",),
                            0.002),
}
"""Sensor offsets (module docstring); 0 nominal."""


def _held_tolerance() -> dict[str, float]:
    from telemetry.replay.firmware_example import BUILD_SPREAD

    return dict(BUILD_SPREAD)


HELD_TOLERANCE_DOC = """Relative half-width of the uniform spread of each parameter not freed
(``telemetry.replay.firmware_example.BUILD_SPREAD``: ±3 % masses and inertias, ±2 % the
centre of mass, ±25 % friction; ``body_inertia`` the body's own three moments together)."""


FITTABLE_SECTIONS: tuple[str, ...] = ("robot", "motor_rw", "motor_wheel", "contact")
"""Parameter sections whose values the plant replay's physics uses."""


class FitError(ValueError):
    """A fit that cannot run; the message is one line."""


def fittable(params: Params | None = None) -> list[ParameterInfo]:
    """The parameters a fit may free: real, non-zero (each is scaled by its nominal) and
    physical (:data:`FITTABLE_SECTIONS`; visual-only ones left out), with unit and
    meaning from :meth:`twin.params.Params.describe`, then the sensor offsets
    (:data:`OFFSETS`, nominal 0)."""
    out = []
    for info in (params or Params()).describe():
        v = info.value
        if info.name.partition(".")[0] not in FITTABLE_SECTIONS or isinstance(v, bool) \
                or not isinstance(v, float) or v == 0.0 or "visual only" in info.doc:
            continue
        out.append(info)
    out += [ParameterInfo(name, 0.0, o.unit, o.doc, "fit nuisance parameter")
            for name, o in OFFSETS.items()]
    return out


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter [its own unit]."""

    name: str
    value: float
    stderr: float
    nominal: float
    stderr_iid: float
    unit: str = ""
    stderr_windows: float = math.nan
    """From the time-correlated sandwich over windows alone."""
    stderr_held: float = math.nan
    """From the parameters not freed alone (:data:`HELD_TOLERANCE_DOC`)."""
    window_sets: tuple[float, ...] = ()
    """The estimate with each block of adjacent windows left out in turn (block
    jackknife, time order)."""
    quantile: float = Z95
    """Multiple of the standard error that makes the 95 % interval."""
    method: str = "prediction"
    """Which fit gave it: ``"prediction"`` (plant-replay windows) or ``"balance"`` (the
    reaction wheel's momentum balance: ``stderr`` is its sensor-model bootstrap,
    ``quantile`` the normal 1.96, and ``stderr_iid``, ``stderr_windows``,
    ``stderr_held`` are NaN, ``null`` in JSON, ``window_sets`` empty)."""

    @property
    def ci95(self) -> tuple[float, float]:
        """95 % interval [low, high] (module docstring)."""
        return (self.value - self.quantile * self.stderr, self.value + self.quantile * self.stderr)

    def to_json(self) -> dict[str, Any]:
        return {"value": self.value, "stderr": self.stderr, "ci95": list(self.ci95),
                "nominal": self.nominal, "unit": self.unit, "method": self.method,
                "stderr_iid": _number(self.stderr_iid),
                "stderr_windows": _number(self.stderr_windows),
                "stderr_held": _number(self.stderr_held),
                "window_sets": list(self.window_sets)}


def _number(x: float) -> float | None:
    """``x``, or None (JSON ``null``) when it is not finite."""
    return x if math.isfinite(x) else None


@dataclass
class FitResult:
    """The fit: estimates, the fitted parameters, and how it went."""

    estimates: list[Estimate]
    params: Params
    cost_nominal: float
    cost: float
    windows: int
    evaluations: int
    wall_s: float
    message: str
    notes: list[str] = field(default_factory=list)
    columns: dict[str, list[str]] = field(default_factory=dict)
    """``{"used": [...], "rebuilt": [...]}``: the log's columns the fit read and rebuilt."""
    warnings: list[str] = field(default_factory=list)
    """Consistency warnings (:mod:`telemetry.replay.consistency`) and the fit's own
    (at a bound, poorly determined, strongly correlated)."""
    correlation: list[list[float]] = field(default_factory=list)
    """Correlation matrix of the estimates, in :attr:`estimates` order."""
    condition_number: float = math.nan
    """The larger of :attr:`condition_numbers`."""
    seconds: float = math.nan
    """Log time the prediction fit's windows span [s] (first window start to last window
    end); with the balance alone, the log time in its windows."""
    method: str = "prediction"
    """The ``method`` asked for (:data:`METHODS`); each estimate says which gave it."""
    condition_numbers: dict[str, float] = field(default_factory=dict)
    """``{"balance": ..., "prediction": ...}``: each fit's design condition number."""
    balance: dict[str, Any] | None = None
    """The momentum balance's result when it ran: both its parameters' values and
    covariance [SI], windows, seconds, encoder residual and quantization RMS [rad], the
    roll rate's source, condition number."""

    def estimate(self, name: str) -> Estimate:
        """The estimate of ``name``."""
        return next(e for e in self.estimates if e.name == name)

    def to_json(self) -> dict[str, Any]:
        """``{"params": {NAME: {"value", "stderr", "ci95", "nominal", ...}}, ...}``."""
        return {
            "method": self.method,
            "params": {e.name: e.to_json() for e in self.estimates},
            "identifiability": {"names": [e.name for e in self.estimates],
                                "correlation": self.correlation,
                                "condition_number": _number(self.condition_number),
                                "condition_numbers": {k: _number(v) for k, v in
                                                      self.condition_numbers.items()}},
            "balance": self.balance,
            "cost_nominal": _number(self.cost_nominal),
            "cost": _number(self.cost),
            "windows": self.windows,
            "seconds": self.seconds,
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "message": self.message,
            "notes": self.notes,
            "columns": self.columns,
            "warnings": self.warnings,
        }

    def to_toml(self) -> str:
        """A full parameter file (``twin.params.load_params`` reads it), estimates noted
        (sensor offsets are properties of the log, not of the robot: comments only)."""
        head = [f"# Fitted by `telemetry fit --method {self.method}` (the reaction wheel's "
                "momentum balance and/or least squares over plant-replay windows)."]
        if math.isfinite(self.cost):
            head.append(f"# {self.windows} windows, cost {self.cost_nominal:.4g} -> "
                        f"{self.cost:.4g}")
        head += [f"# {e.name} = {e.value:.6g} +- {e.stderr:.2g} {e.unit}, 95 % "
                 f"[{e.ci95[0]:.6g}, {e.ci95[1]:.6g}] (nominal {e.nominal:.6g}; {e.method})"
                 for e in self.estimates]
        head += [f"# WARNING {w}" for w in self.warnings]
        return "\n".join(head) + "\n\n" + self.params.to_toml()


def apply(base: Params, free: Sequence[str], values: np.ndarray) -> Params:
    """``base`` with the free physical parameters set (coupled ones follow, module
    docstring); sensor offsets are not parameters of the robot and are skipped."""
    return base.replace({name: float(v) for name, v in zip(free, values, strict=True)
                         if name not in OFFSETS})


def held_overrides(base: Params, name: str, rel: float) -> dict[str, float]:
    """Overrides that change held parameter ``name`` by the relative amount ``rel``;
    ``body_inertia`` scales the body's own three moments together."""
    rb = base.robot
    if name == "body_inertia":
        return {"robot.body_rw_pitch_inertia": rb.body_rw_pitch_inertia
                + rel * rb.body_pitch_inertia,
                "robot.body_wheel_roll_inertia": rb.body_wheel_roll_inertia
                + rel * rb.body_roll_inertia,
                "robot.body_yaw_inertia": rb.body_yaw_inertia * (1.0 + rel)}
    return {name: base.flat()[name] * (1.0 + rel)}


def corrected_reference(x_ref: np.ndarray, kind: str, free: Sequence[str],
                        values: np.ndarray) -> np.ndarray:
    """The reference states minus the free sensor offsets' values (:data:`OFFSETS`)."""
    x = x_ref.copy()
    for name, v in zip(free, values, strict=True):
        off = OFFSETS.get(name)
        if off is None or v == 0.0:
            continue
        for ch in off.channels:
            if ch == "wheel_speed" and kind != "measured":
                continue  # only the rebuilt wheel speed adds the pitch rate
            x[:, runlog.STATE_NAMES.index(ch)] -= v
    return x


def _check_free(free: Sequence[str], base: Params) -> None:
    flat = base.flat()
    allowed = {i.name for i in fittable(base)}
    for name in free:
        if name not in flat and name not in OFFSETS:
            close = difflib.get_close_matches(name, [*flat, *OFFSETS], n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else \
                " (telemetry fit --list shows the fittable ones)"
            raise FitError(f"{name}: unknown parameter{hint}")
        if name not in allowed:
            raise FitError(f"{name}: not a fittable parameter (a real, non-zero physical "
                           "one or a sensor offset; telemetry fit --list shows them)")


def _refuse_unidentifiable(free: Sequence[str], jac: np.ndarray) -> None:
    """FitError naming why ``free`` cannot be identified from the design ``jac``."""
    ident = fit_stats.identifiability(jac)
    top = float(np.max(ident.column_norms)) if len(free) else 0.0
    for name, norm in zip(free, ident.column_norms, strict=True):
        if not norm > 1e-6 * top or not norm > 0:
            raise FitError(f"cannot identify {name}: it does not change the predicted "
                           "motion of these windows; leave it out of --free")
    if not ident.condition_number <= MAX_CONDITION:
        # upper triangle: the pair named in the order of ``free`` (the matrix is
        # symmetric only to rounding, which must not decide the message)
        corr = np.triu(np.abs(ident.correlation), k=1)
        i, j = np.unravel_index(int(np.argmax(corr)), corr.shape)
        raise FitError(f"cannot identify {free[i]} and {free[j]} together: their effects "
                       f"on the predicted motion are nearly the same (correlation "
                       f"{ident.correlation[i, j]:+.5f}, condition number "
                       f"{ident.condition_number:.3g} > {MAX_CONDITION:g}); free one of them")


def _fit_warnings(free: Sequence[str], theta: np.ndarray, lo: np.ndarray, hi: np.ndarray,
                  estimates: list[Estimate], corr: np.ndarray) -> list[str]:
    out = []
    for n, t, a, b in zip(free, theta, lo, hi, strict=True):
        if math.isclose(t, a, rel_tol=1e-3, abs_tol=1e-6) or math.isclose(t, b, rel_tol=1e-3):
            out.append(f"{n} at a bound of its range: not trustworthy")
    for e in estimates:
        scale = abs(e.value) if e.name not in OFFSETS else OFFSETS[e.name].typical
        if not e.stderr <= POOR_REL_STDERR * scale:
            out.append(f"{e.name} poorly determined: standard error {e.stderr:.2g} {e.unit} "
                       f"against {scale:.3g}")
    for i in range(len(free)):
        for j in range(i + 1, len(free)):
            if abs(corr[i, j]) > STRONG_CORRELATION:
                out.append(f"{free[i]} and {free[j]} strongly correlated ({corr[i, j]:+.3f}): "
                           "the log determines mostly a combination of them")
    return out


REFERENCE_LEVEL = "offsets.pitch"
"""With the smoothed reference, the prediction fit frees this offset of the reference's
pitch even when not asked to, and leaves it out of the results (a note gives it): the
smoothed pitch sits on the accelerometer's level, and the level calibration removed from
it is an average of one second of readings, off by the accelerometer's noise over √n
(about 0.04° on the GY-86). Nothing in the readings tells that error from a tilt the
disturbance states hold up, and the windows restarted from it make the twin fall a
little, which on a quiet log the wheel friction would absorb (docs/fitting.md,
*The prediction fit*)."""


def _check_held_stderr(held_stderr: dict[str, float] | None, free: Sequence[str],
                       base: Params) -> dict[str, float]:
    """``held_stderr`` checked: held physical parameters with finite, non-negative
    standard errors."""
    allowed = {i.name for i in fittable(base)} - set(OFFSETS)
    out: dict[str, float] = {}
    for name, se in (held_stderr or {}).items():
        if name in free:
            raise FitError(f"{name}: free, so it cannot also be held with a standard error")
        if name not in allowed:
            raise FitError(f"{name}: not a fittable physical parameter, so it cannot be "
                           "held with a standard error (telemetry fit --list)")
        if not (isinstance(se, int | float) and math.isfinite(se) and se >= 0):
            raise FitError(f"{name}: held standard error must be finite and >= 0, got {se!r}")
        out[name] = float(se)
    return out


def _wheel_balance(prep: Prepared, base: Params) -> tuple[WheelBalance, str]:
    """The reaction wheel's momentum balance on the prepared log (:func:`fit`'s
    ``method``), as plant replay computes it (:func:`telemetry.replay.balance.fit_log`:
    rows from the detected fall on left out, gyro columns the log did not carry not
    taken for a still gyro); and where its roll rate came from. Raises
    :class:`telemetry.momentum.BalanceError`."""
    from telemetry.replay import balance, events

    rows = prep.rows
    t_s = (rows["t_us"].astype(np.int64) - int(rows["t_us"][0])) * 1e-6
    fall_row = events.detect_events(rows, t_s, base).fall_row
    return balance.fit_log(rows, base, prep.rebuilt.calibration, prep.rebuilt.logged,
                           fall_row)


@dataclass
class _Prediction:
    """What the prediction fit (:func:`_prediction_fit`) hands back to :func:`fit`."""

    estimates: list[Estimate]
    params: Params
    cost_nominal: float
    cost: float
    windows: int
    evaluations: int
    message: str
    notes: list[str]
    theta: np.ndarray
    """Optimum in scaled units (value over :attr:`scale`)."""
    lo: np.ndarray
    hi: np.ndarray
    scale: np.ndarray
    cov: np.ndarray
    """(P, P) covariance in scaled units: windows' sandwich plus held parameters'."""
    cross: np.ndarray
    """(P, B) covariance of the values [SI] with the balance parameters held in it."""
    condition_number: float
    span: float


def _prediction_fit(prep: Prepared, base: Params, free: list[str], all_free: Sequence[str],
                    *, windows: int, horizon_ms: int, max_nfev: int, reference: str,
                    resmooth: bool, tolerance: dict[str, float],
                    held_stderr: dict[str, float], balance_names: Sequence[str],
                    balance_cov: np.ndarray | None,
                    on_evaluation: Callable[[int], None] | None) -> _Prediction:
    """Least squares over plant-replay windows (module docstring) of ``free`` from
    ``base``. Held with an uncertainty: the :data:`HELD_TOLERANCE_DOC` parameters not in
    ``all_free`` (relative ``tolerance``), those of ``held_stderr`` (absolute), and
    ``balance_names`` (at ``base``'s values, with ``balance_cov`` [SI²])."""
    from scipy.optimize import least_squares
    from scipy.stats import t as student_t

    from telemetry.replay import checks, events, plant
    from telemetry.replay.api import ReplayError
    from telemetry.replay.reference import ReferenceUnavailable, replay_reference
    from twin.simulation import Simulation

    rows = prep.rows
    try:
        chosen = replay_reference(rows, base, reference, prep.rebuilt.calibration)
    except ReferenceUnavailable as exc:
        raise FitError(str(exc)) from None
    x_ref, kind = chosen.states, chosen.kind
    reported = len(free)
    if kind == "smoothed" and REFERENCE_LEVEL not in free:
        free = [*free, REFERENCE_LEVEL]  # fitted, not reported (REFERENCE_LEVEL)
    flat = base.flat()
    is_offset = np.array([n in OFFSETS for n in free])
    nominal = np.array([0.0 if n in OFFSETS else flat[n] for n in free], dtype=float)
    unit_of = {i.name: i.unit for i in fittable(base)}
    scale_p = np.array([OFFSETS[n].typical if n in OFFSETS else flat[n] for n in free])
    theta0 = np.where(is_offset, 0.0, 1.0)
    lo = np.where(is_offset, -OFFSET_BOUND, BOUNDS[0])
    hi = np.where(is_offset, OFFSET_BOUND, BOUNDS[1])
    if windows < 3:
        raise FitError(f"windows: at least 3, got {windows}")
    if horizon_ms * 1000 < base.timing.control_dt_us:
        raise FitError(f"a window of {horizon_ms} ms is shorter than one control period "
                       f"({base.timing.control_dt_us / 1000:g} ms)")
    steps = round(horizon_ms * 1000 / base.timing.control_dt_us)
    if kind == "measured":  # the fit's own wheel speeds (SPEED_BASELINE_ROWS)
        x_ref, kind = plant.reference_states(rows, base, SPEED_BASELINE_ROWS)
    starts, _ = plant.window_starts(rows, base, steps, steps, (x_ref, kind))
    if not len(starts):
        raise FitError(checks.no_window_problem(rows, base, x_ref, steps, prep.rebuilt))
    t_s = (rows["t_us"].astype(np.int64) - int(rows["t_us"][0])) * 1e-6
    found = events.detect_events(rows, t_s, base, chosen.smoothed)
    excluded = found.excluded(len(rows))
    clean = np.array([not excluded[s : s + steps + 1].any() for s in starts], dtype=bool)
    n_out = int((~clean).sum())
    starts = starts[clean]
    if len(starts) < 3:
        raise FitError(f"only {len(starts)} usable windows of {horizon_ms} ms (need 3)"
                       + (f"; {n_out} span a push or the fall" if n_out else ""))
    if len(starts) > windows:
        starts = starts[np.unique(np.linspace(0, len(starts) - 1, windows).round().astype(int))]
    scale = np.nanstd(x_ref, axis=0)
    scale[~(scale > 0)] = 1.0
    sims: dict[tuple[Any, ...], Simulation] = {}
    evaluations = 0
    resmoothed = False

    def residuals_of(p: Params, values: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        key = (p.robot, p.contact, p.timing)
        if key not in sims:
            for old in sims.values():
                old.close()
            sims.clear()
            sims[key] = Simulation(p)
        ref = corrected_reference(x_ref, kind, free, values) if is_offset.any() else x_ref
        pred = plant.predict_windows(rows, p, starts, steps, sim=sims[key],
                                     reference=(ref, kind))
        err = (pred.predicted[:, 1:] - pred.reference[:, 1:]) / scale
        if on_evaluation is not None:
            on_evaluation(evaluations)
        return np.nan_to_num(err, nan=1e3).ravel()  # a failed window is a large residual

    def params_at(theta: np.ndarray) -> Params:
        try:
            return apply(base, free, theta * scale_p)  # validates, triangle inequality too
        except (ParameterError, ReplayError) as exc:
            raise FitError(f"parameters left the valid range: {exc}") from None

    def residuals(theta: np.ndarray) -> np.ndarray:
        return residuals_of(params_at(theta), theta * scale_p)

    held_tol = [n for n in tolerance if n not in all_free and n not in held_stderr
                and not (n == "body_inertia" and "robot.body_rw_pitch_inertia" in all_free)]
    held = [*held_tol, *held_stderr, *balance_names]
    try:
        r0 = residuals(theta0)
        # windows the nominal twin misses by far more than the others (an undetected
        # push) are left out
        cost_w = np.sum(r0.reshape(len(starts), -1) ** 2, axis=1)
        outliers = cost_w > OUTLIER_RATIO * np.median(cost_w)
        n_outliers = int(outliers.sum())
        starts = starts[~outliers]
        r0 = residuals(theta0)
        jac0 = np.column_stack([(residuals(theta0 + 1e-3 * np.eye(len(free))[i]) - r0) / 1e-3
                                for i in range(len(free))])
        _refuse_unidentifiable(free[:reported], jac0[:, :reported])
        res = least_squares(residuals, theta0, bounds=(lo, hi), x_scale=1.0,
                            diff_step=1e-3, max_nfev=max_nfev, method="trf")
        if kind == "smoothed" and resmooth:
            # the smoother's model is the twin's: smooth again with the fitted robot, so
            # the reference does not pull the estimates back towards the nominal one
            x_again = replay_reference(rows, params_at(res.x), reference,
                                       prep.rebuilt.calibration).states
            if np.array_equal(np.isfinite(x_again), np.isfinite(x_ref)):
                x_ref = x_again
                r0 = residuals(theta0)
                res = least_squares(residuals, res.x, bounds=(lo, hi), x_scale=1.0,
                                    diff_step=1e-3, max_nfev=max_nfev, method="trf")
                resmoothed = True
        theta, jac, r = res.x, res.jac, res.fun
        fitted = params_at(theta)
        h = 1e-2
        jac_held = np.column_stack(
            [(residuals_of(fitted.replace(held_overrides(fitted, n, h)), theta * scale_p) - r)
             / h for n in held]) if held else np.zeros((len(r), 0))
    finally:
        for s in sims.values():
            s.close()
    n_w = len(starts)
    times = t_s[starts]
    held_flat = fitted.flat()
    if not held_stderr and not balance_names:
        sd_held: np.ndarray = np.array([tolerance[n] / math.sqrt(3.0) for n in held])  # ± a
    else:  # (Q, Q) covariance of the held parameters' relative errors
        sd_held = np.zeros((len(held), len(held)))
        for k, n in enumerate(held_tol):
            sd_held[k, k] = (tolerance[n] / math.sqrt(3.0)) ** 2
        for k, (n, se) in enumerate(held_stderr.items(), start=len(held_tol)):
            sd_held[k, k] = (se / held_flat[n]) ** 2
        if balance_names:
            assert balance_cov is not None
            b = slice(len(held) - len(balance_names), len(held))
            v_b = np.array([held_flat[n] for n in balance_names])
            sd_held[b, b] = balance_cov / np.outer(v_b, v_b)
    cov_w = fit_stats.hac_covariance(jac, r, times, HAC_BANDWIDTH_S)
    cov_h = fit_stats.consider_covariance(jac, jac_held, sd_held)
    cross = np.zeros((len(free), len(balance_names)))
    if balance_names:  # the optimum moves by -S δβ: cov(θ, β) = -S Σ_β
        b = slice(len(held) - len(balance_names), len(held))
        sens = fit_stats.consider_sensitivity(jac, jac_held[:, b])
        v_b = np.array([held_flat[n] for n in balance_names])
        cross = -(sens @ sd_held[b, b]) * scale_p[:, None] * v_b[None, :]
    blocks = min(JACKKNIFE_BLOCKS, n_w)
    block_of = np.arange(n_w) * blocks // n_w  # adjacent windows, time order
    sets = np.stack([theta + fit_stats.subset_estimate(jac, r, n_w, block_of != b)
                     for b in range(blocks)])
    var_jk = (blocks - 1) / blocks * np.sum((sets - sets.mean(axis=0)) ** 2, axis=0)
    var = np.maximum(np.diag(cov_w), var_jk) + np.diag(cov_h)
    quantile = float(student_t.ppf(0.975, blocks - 1))
    dof = max(1, len(r) - len(free))
    cov_iid = np.linalg.pinv(jac.T @ jac) * float(r @ r) / dof
    se = np.sqrt(np.clip(var, 0, None)) * scale_p
    se_w = np.sqrt(np.clip(np.diag(cov_w), 0, None)) * scale_p
    se_h = np.sqrt(np.clip(np.diag(cov_h), 0, None)) * scale_p
    se_iid = np.sqrt(np.clip(np.diag(cov_iid), 0, None)) * scale_p
    values = theta * scale_p
    estimates = [Estimate(n, float(values[i]), float(se[i]), float(nominal[i]),
                          float(se_iid[i]), unit_of.get(n, ""), float(se_w[i]), float(se_h[i]),
                          tuple(float(v) for v in sets[:, i] * scale_p[i]), quantile)
                 for i, n in enumerate(free)]
    span = float(t_s[min(len(rows) - 1, starts[-1] + steps)] - t_s[starts[0]])
    notes = [f"{n_w} windows of {horizon_ms} ms over {span:.1f} s, scored on the "
             f"{kind} state" + (f"; {n_out} windows spanning a push or the fall left out"
                                if n_out else "")
             + (f"; {n_outliers} windows the nominal twin misses by over {OUTLIER_RATIO:g}x "
                "the median left out" if n_outliers else "")]
    if reported < len(free):
        level = estimates[reported]
        notes.append(f"the smoothed pitch's level fitted with them (not reported, "
                     f"{REFERENCE_LEVEL}): {math.degrees(level.value):+.3f} deg ± "
                     f"{math.degrees(level.quantile * level.stderr):.3f} (95 %)")
    if resmoothed:
        notes.append("reference smoothed again with the fitted parameters, and refitted")
    if held_tol:
        notes.append(f"uncertainty includes {len(held_tol)} held parameters' build tolerance")
    if held_stderr:
        notes.append("uncertainty includes the given standard errors of held "
                     + ", ".join(held_stderr))
    if balance_names:
        notes.append("uncertainty includes the momentum balance's standard errors of "
                     + ", ".join(balance_names) + " (held at its values in the prediction fit)")
    k = slice(0, reported)  # the nuisance level, if fitted, is left out of the results
    return _Prediction(estimates[k], fitted, 0.5 * float(r0 @ r0), float(res.cost), n_w,
                       evaluations, str(res.message), notes, theta[k], lo[k], hi[k],
                       scale_p[k], (cov_w + cov_h)[k, k], cross[k],
                       fit_stats.identifiability(jac).condition_number, span)


def _correlation(cov: np.ndarray) -> np.ndarray:
    sd = np.sqrt(np.clip(np.diag(cov), 0, None))
    sd = np.where(sd > 0, sd, 1.0)
    return np.clip(cov / np.outer(sd, sd), -1.0, 1.0)


def fit(log: ReplayLog, params: Params | None = None, free: Sequence[str] | None = None, *,
        method: str = "auto", windows: int = 90, horizon_ms: int = 100, max_nfev: int = 30,
        reference: str = "auto", resmooth: bool = False,
        held_tolerance: dict[str, float] | None = None,
        held_stderr: dict[str, float] | None = None,
        on_evaluation: Callable[[int], None] | None = None) -> FitResult:
    """Fit ``free`` parameters to ``log`` (module docstring).

    Parameters
    ----------
    log
        The log; its windows are chosen as in the plant replay.
    params
        Nominal parameters (the starting point and the fixed ones).
    free
        Dotted parameter names, e.g. ``motor_rw.torque_constant``, or sensor offsets
        (:data:`OFFSETS`); None: :data:`DEFAULT_FREE` (:data:`BALANCE_FREE` with
        ``method="balance"``).
    method
        :data:`METHODS`: ``"auto"`` the free parameters of :data:`BALANCE_FREE` from the
        reaction wheel's momentum balance (:mod:`telemetry.momentum`), the others by the
        prediction fit with the balance's values applied and its standard errors carried;
        ``"balance"`` only :data:`BALANCE_FREE` may be free; ``"prediction"`` every free
        parameter by the prediction fit (module docstring). Under ``"auto"`` a log the
        balance cannot use (a backlash gearbox, too few windows, no roll rate) falls back
        to the prediction fit for those parameters, with a warning.
    windows
        Number of windows, spread evenly over the log's undisturbed stretches
        (prediction fit only; the balance uses every 0.5 s window of the log).
    horizon_ms
        Window length [ms] (prediction fit).
    max_nfev
        Most residual evaluations of the optimizer (each finite-difference Jacobian
        takes one more per free parameter).
    reference
        The state the windows start from and are scored on
        (:func:`telemetry.replay.reference.replay_reference`): ``"auto"`` the log's true
        state, else the RTS-smoothed state when the log has raw readings, else the
        measured one (encoder differences over ±:data:`SPEED_BASELINE_ROWS` rows);
        ``"true"``, ``"smoothed"``, ``"measured"``, ``"est"`` force one.
    resmooth
        With the smoothed reference, smooth the log again with the first fit's
        parameters and fit once more (module docstring).
    held_tolerance
        Relative half-width of the uniform uncertainty of each parameter not freed
        (default :data:`HELD_TOLERANCE_DOC`'s); ``{}``: the held ones are exact.
    held_stderr
        Absolute standard error [the parameter's unit] of held physical parameters known
        better than their build tolerance (e.g. a wheel weighed and measured); replaces
        ``held_tolerance`` for those.
    on_evaluation
        Called with the count of residual evaluations after each one (a progress display).

    Raises
    ------
    FitError
        Unknown or non-fittable parameter, an unknown method, a parameter ``"balance"``
        cannot fit or a log it cannot use, too few usable windows (the message says
        why), a free set the log cannot identify (the message says which and why), or a
        log the plant replay cannot use.

    The log is prepared as for the plant replay
    (:func:`telemetry.replay.api.prepare`): its sensor facts applied to ``params``,
    missing columns rebuilt from its raw measurements, its signals checked against each
    other; the notes say which columns were used and which rebuilt.
    """
    from telemetry.momentum import BalanceError
    from telemetry.replay.api import ReplayError, prepare

    if method not in METHODS:
        raise FitError(f"method {method!r}: not one of {', '.join(METHODS)}")
    try:
        prep = prepare(log, params or Params(), "plant")
    except ReplayError as exc:
        raise FitError(str(exc)) from None
    base = prep.params
    flat = base.flat()
    if free is None:
        free = BALANCE_FREE if method == "balance" else DEFAULT_FREE
    free = list(dict.fromkeys(free))
    if not free:
        raise FitError("no free parameters")
    _check_free(free, base)
    held_se = _check_held_stderr(held_stderr, free, base)
    by_balance = [n for n in free if n in BALANCE_FREE] if method != "prediction" else []
    if method == "balance" and len(by_balance) < len(free):
        others = [n for n in free if n not in BALANCE_FREE]
        raise FitError(f"method balance fits only {' and '.join(BALANCE_FREE)} (the "
                       f"reaction wheel's momentum balance), not {', '.join(others)}; use "
                       "--method auto or prediction")
    notes = [*prep.notes, *(f"WARNING {w}" for w in prep.warnings)]
    warnings = list(prep.warnings)
    t0 = time.perf_counter()
    balance: WheelBalance | None = None
    if by_balance:
        try:
            balance, source = _wheel_balance(prep, base)
        except BalanceError as exc:
            if method == "balance":
                raise FitError(str(exc)) from None
            warnings.append(f"momentum balance not used ({exc}): {', '.join(by_balance)} "
                            "from the prediction fit instead")
            notes.append(f"WARNING {warnings[-1]}")
            by_balance = []
    bal_value: dict[str, float] = {}
    bal_index: list[int] = []
    if balance is not None:
        bal_value = {"robot.rw_inertia": balance.inertia,
                     "motor_rw.viscous_friction": balance.friction}
        bal_index = [BALANCE_FREE.index(n) for n in by_balance]
        notes += [f"momentum balance: {n}" for n in balance.notes]
        notes.append(f"momentum balance: roll rate from {source}; encoder residual "
                     f"{balance.residual_rms:.3g} rad RMS (quantization alone "
                     f"{balance.quantization_rms:.3g})")
        ratio = balance.residual_rms / balance.quantization_rms
        if not ratio <= BALANCE_RESIDUAL_RATIO:
            warnings.append(f"momentum balance: encoder residual {ratio:.2f}x what "
                            "quantization alone leaves: the log does not follow its model "
                            "and its intervals are too narrow (a gearbox with backlash? "
                            "give actuation.backlash_rw_deg in --params and the prediction "
                            "fit is used; other motor constants than the parameters'?)")
    rest = [n for n in free if n not in by_balance]
    try:
        fit_base = base.replace({n: bal_value[n] for n in by_balance}) if by_balance else base
    except ParameterError as exc:
        raise FitError(f"the momentum balance's values are not valid parameters: {exc}"
                       ) from None
    bal_cov = balance.cov[np.ix_(bal_index, bal_index)] if balance is not None else None
    pred = None
    if rest:
        tolerance = _held_tolerance() if held_tolerance is None else held_tolerance
        pred = _prediction_fit(prep, fit_base, rest, free, windows=windows,
                               horizon_ms=horizon_ms, max_nfev=max_nfev,
                               reference=reference, resmooth=resmooth, tolerance=tolerance,
                               held_stderr=held_se, balance_names=by_balance,
                               balance_cov=bal_cov, on_evaluation=on_evaluation)
    wall = time.perf_counter() - t0
    unit_of = {i.name: i.unit for i in fittable(base)}
    bal_estimates = {n: Estimate(n, bal_value[n], math.sqrt(bal_cov[k, k]), float(flat[n]),
                                 math.nan, unit_of.get(n, ""), method="balance")
                     for k, n in enumerate(by_balance)} if bal_cov is not None else {}
    # nominal: the caller's value (J_br, when free, starts from the balance's coupling)
    pred_estimates = {e.name: e if e.name in OFFSETS else
                      dataclasses.replace(e, nominal=float(flat[e.name]))
                      for e in pred.estimates} if pred is not None else {}
    estimates = [bal_estimates.get(n) or pred_estimates[n] for n in free]
    # the joint covariance [SI²] in ``free`` order: the balance's block, the prediction
    # fit's block and their cross terms (the prediction moves with the balance's errors)
    index = {n: k for k, n in enumerate(free)}
    if pred is not None and not by_balance:
        corr = _correlation(pred.cov)  # as the prediction fit's scaled units give it
    else:
        cov = np.zeros((len(free), len(free)))
        ib = [index[n] for n in by_balance]
        cov[np.ix_(ib, ib)] = bal_cov
        if pred is not None:
            ip = [index[n] for n in rest]
            cov[np.ix_(ip, ip)] = pred.cov * np.outer(pred.scale, pred.scale)
            cov[np.ix_(ip, ib)] = pred.cross
            cov[np.ix_(ib, ip)] = pred.cross.T
        corr = _correlation(cov)
    conditions: dict[str, float] = {}
    if balance is not None:
        conditions["balance"] = balance.condition_number
    if pred is not None:
        conditions["prediction"] = pred.condition_number
    theta = np.array([e.value / e.nominal if n in bal_value else math.nan
                      for n, e in zip(free, estimates, strict=True)])
    lo, hi = np.full(len(free), -math.inf), np.full(len(free), math.inf)
    if pred is not None:
        ip = [index[n] for n in rest]
        theta[ip], lo[ip], hi[ip] = pred.theta, pred.lo, pred.hi
    if pred is not None:
        notes += pred.notes
    for src, (composite, share) in COUPLINGS.items():
        if src in free and composite not in free:
            notes.append(f"{composite} follows {src} by {share:g} of its change "
                         "(twin.params.COUPLINGS)")
    if by_balance:
        notes.append(f"{', '.join(by_balance)} from the reaction wheel's momentum balance"
                     + (f"; {', '.join(rest)} from the prediction fit with them applied"
                        if rest else " (no prediction fit)"))
    else:
        notes.append(f"{', '.join(free)} from the prediction fit")
    warnings += _fit_warnings(free, theta, lo, hi, estimates, corr)
    if pred is not None and pred.windows < MIN_INTERVAL_WINDOWS:
        warnings.append(f"only {pred.windows} windows in the prediction fit: its intervals "
                        f"rest on {min(JACKKNIFE_BLOCKS, pred.windows)} sets of a few "
                        f"windows each and may be far too narrow (keep at least "
                        f"{MIN_INTERVAL_WINDOWS}: --windows 40 or more)")
    balance_json = None
    if balance is not None:
        balance_json = {"names": list(BALANCE_FREE), "values": [balance.inertia,
                                                                balance.friction],
                        "covariance": balance.cov.tolist(), "windows": balance.windows,
                        "seconds": balance.seconds, "residual_rms": balance.residual_rms,
                        "quantization_rms": balance.quantization_rms,
                        "roll_rate": source, "condition_number": balance.condition_number}
    if pred is not None:
        return FitResult(estimates, pred.params, pred.cost_nominal, pred.cost, pred.windows,
                         pred.evaluations, wall, pred.message, notes,
                         prep.rebuilt.columns_json("plant"), warnings, corr.tolist(),
                         max(conditions.values()), pred.span, method, conditions,
                         balance_json)
    assert balance is not None
    return FitResult(estimates, fit_base, math.nan, math.nan, balance.windows, 0, wall,
                     f"momentum balance over {balance.windows} windows", notes,
                     prep.rebuilt.columns_json("plant"), warnings, corr.tolist(),
                     balance.condition_number, balance.seconds, method, conditions,
                     balance_json)


make_callable(__name__)  # telemetry.fit(...) is telemetry.api.fit (telemetry/frontdoor.py)
