"""Reaction-wheel inertia and friction from the wheel's own angular-momentum balance.

The reaction wheel is a symmetric rotor on the body's x axis, driven by its motor and
by nothing else: its spin-axis momentum changes only by the motor torque (Euler's
equation for a rotor with equal transverse moments, exact in 3D)::

    J_r d/dt (omega_rel + omega_bx) = tau(u_f, omega_rel)
    tau = Kt/R (V u_f - Ke omega_rel) - B_vr omega_rel          (eqs. 15-16)

with ``omega_rel`` the wheel's speed relative to the body (its encoder), ``omega_bx``
the body's rate about x (the gyro's x axis in the body frame), ``u_f`` the duty after
the eq. 1 low-pass and ``V`` the supply (the logged battery voltage when the log has
it). Pushes, the ground, the body's masses and the travel wheel do not enter. With the
motor constants Kt, Ke, R of the parameters taken as known, the log determines
``J_r`` and ``b = Kt Ke / R + B_vr``, hence ``B_vr``. (A motor whose torque gain Kt/R
is x % off Table I makes the wheel look x % heavier: the fit measures J_r in units of
the motor's gain.)

Per window of :data:`WINDOW_S` inside one contiguous stretch of log, the balance is
integrated as an output-error model at the physics step h, as the twin steps it
(:class:`twin.motor.Actuator` computes each physics step's torque from the speed at the
step's start, PyBullet then moves the joint semi-implicitly)::

    s[i+1]   = s[i] + h / J_r (F[i] - b (s[i] - p[i]))      s = omega_rel + omega_bx
    psi[i+1] = psi[i] + h s[i+1]

with ``F = Kt/R V clip(u_f)`` from the one actuation path
(:meth:`twin.motor.Actuator.held_duty_response`, run over the stretch so that each
window starts from the low-pass's state) and ``p`` the gyro rate linearly interpolated
between samples. The predicted encoder angle is ``psi`` minus the integrated gyro rate;
the window's starting angle and speed are free (their least-squares values are
projected out, so gyro zero-rate offsets and the unknown start speed cost nothing). The
residual is the encoder's quantization (floor of the angle) and the gyro's noise.

Uncertainty, from the sensors' error model rather than from the few windows that carry
most of the information (a quiet window says little, the release and a push say much):
a parametric bootstrap redraws the encoder's quantization of the fitted angle (a
uniform phase per window), the gyro's white noise (``imu.gyro_noise_sigma``) and the
logged supply voltage's noise (estimated from the log, :func:`supply_reading_noise`:
the drive is computed from that reading), each draw mapped to the estimates by one
linearized least-squares step; the gyro's scale tolerance
(``imu.gyro_scale_tolerance``, uniform) adds its own term. The 95 % interval
is ± 1.96 standard errors. ``python -m telemetry.fit_coverage`` measures how often it
covers the truth (docs/fitting.md).

Windows start :data:`SETTLE_TIME_CONSTANTS` low-pass time constants into each contiguous
stretch (the low-pass's state after a gap is unknown). Windows left out: any row where
``usable`` is False (the fall, a gap in the rows), a
gyro sample at its full-scale limit, and any physics step where the electrical torque
reaches :data:`CLIP_MARGIN` of the gearbox limit (the motor law is not linear there).
The model holds for a rigid gearbox; with a backlash band (``params.actuation``) the
encoder sits on a motor rotor the balance does not describe, which :func:`fit_wheel`
refuses.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field

import numpy as np

from telemetry import fit_stats
from telemetry.replay.align import contiguous_segments
from telemetry.replay.calibration import Calibration
from telemetry.replay.plant import filter_history
from twin.imu import INT16_MAX, INT16_MIN
from twin.motor import Actuator
from twin.params import Params

WINDOW_S = 0.5
"""Window length [s]: long against the wheel's time constant (J_r / b ≈ 21 ms for
Table I) and the low-pass's (33 ms), short enough that a log gives many (each window's
start angle and speed cost two unknowns; longer windows lose more log at the
stretches' ends). The accuracy it gives is measured by ``python -m
telemetry.fit_coverage`` (docs/fitting.md, *Coverage*)."""
MIN_WINDOWS = 3
SETTLE_TIME_CONSTANTS = 5.0
"""Windows start this many duty low-pass time constants into each contiguous stretch of
log: before that the low-pass's state depends on duties the log does not hold (rows
lost in a gap, or before the log began), e^-5 < 1 % of it left."""
CLIP_MARGIN = 0.9
"""A window whose electrical torque reaches this fraction of the gearbox limit is left
out (the limit makes the motor law non-linear)."""
BOOTSTRAP_DRAWS = 200
"""Parametric bootstrap draws (module docstring); seeded, so a fit is reproducible."""
Z95 = 1.959964
"""Two-sided 95 % quantile of the standard normal."""


class BalanceError(ValueError):
    """A log the balance cannot use; the message is one line."""


@dataclass(frozen=True)
class WheelBalance:
    """The reaction wheel's inertia and friction from one log (module docstring)."""

    inertia: float
    """J_r [kg m²]."""
    friction: float
    """B_vr [N m s/rad]."""
    cov: np.ndarray
    """(2, 2) covariance of (inertia, friction) [SI²]."""
    nominal_inertia: float
    nominal_friction: float
    windows: int
    seconds: float
    """Log time in the windows [s]."""
    residual_rms: float
    """RMS encoder-angle residual [rad]."""
    quantization_rms: float
    """What the encoder's quantization alone would leave [rad] (one count / √12)."""
    notes: list[str] = field(default_factory=list)
    condition_number: float = math.nan
    """Condition number of the least-squares design (Jacobian of the residuals in
    (ln J_r, ln b), unit-norm columns): 1 for independent effects, large when the log
    determines mostly a combination of J_r and the damping."""

    @property
    def inertia_stderr(self) -> float:
        return math.sqrt(self.cov[0, 0])

    @property
    def friction_stderr(self) -> float:
        return math.sqrt(self.cov[1, 1])

    @property
    def inertia_ratio(self) -> float:
        """Fitted over nominal J_r."""
        return self.inertia / self.nominal_inertia

    @property
    def friction_ratio(self) -> float:
        """Fitted over nominal B_vr."""
        return self.friction / self.nominal_friction

    def ci95(self, which: str) -> tuple[float, float]:
        """95 % interval of ``"inertia"`` or ``"friction"`` (module docstring)."""
        v = getattr(self, which)
        se = getattr(self, f"{which}_stderr")
        return (v - Z95 * se, v + Z95 * se)


@dataclass(frozen=True)
class _Inputs:
    """The windows' data, stacked (W windows of L rows, L·substeps physics steps)."""

    angle: np.ndarray
    """(W, L) encoder angle [rad], relative to the window's first row."""
    gyro: np.ndarray
    """(W, L) body rate about x [rad/s] at the rows."""
    drive: np.ndarray
    """(W, (L-1)·n) electrical drive Kt/R V clip(u_f) at each physics step [N m]."""
    gyro_fine: np.ndarray
    """(W, (L-1)·n) body rate about x at each physics step [rad/s]."""
    drive_per_volt: np.ndarray
    """(W, (L-1)·n) the drive's change per volt of supply reading, Kt/R clip(u_f)
    [N m/V]: how an error of the logged battery voltage enters."""
    supply_noise: float
    """White noise of the logged supply reading [V] (:func:`supply_reading_noise`; 0
    when the nominal supply stands in)."""
    starts: np.ndarray
    substeps: int
    physics_dt: float
    control_dt: float


def _integrated(rate: np.ndarray, dt: float) -> np.ndarray:
    """Trapezoid integral of each row of ``rate`` (W, L) from its first sample."""
    inc = 0.5 * (rate[:, 1:] + rate[:, :-1]) * dt
    return np.concatenate([np.zeros((len(rate), 1)), np.cumsum(inc, axis=1)], axis=1)


def _between_rows(rate: np.ndarray, substeps: int) -> np.ndarray:
    """(W, L) samples at the rows -> (W, (L-1)·substeps) at each physics step, linearly
    interpolated (the step's start)."""
    frac = np.arange(substeps) / substeps
    left, right = rate[:, :-1, None], rate[:, 1:, None]
    return (left + (right - left) * frac).reshape(len(rate), -1)


def _first_order(x: np.ndarray, a: float) -> np.ndarray:
    """``y[:, i] = a y[:, i-1] + x[:, i]`` from ``y[:, -1] = 0`` along each row (what
    ``scipy.signal.lfilter([1], [1, -a], x, axis=1)`` computes, without importing
    scipy.signal, a second of a replay's start), as a scan: after the pass with shift
    ``d``, ``y[:, i]`` holds the sum over the last ``2 d`` inputs."""
    y = np.array(x, dtype=float)
    d = 1
    while d < y.shape[1]:
        y[:, d:] = y[:, d:] + a ** d * y[:, :-d]
        d *= 2
    return y


def _residuals(log_theta: np.ndarray, angle: np.ndarray, gyro: np.ndarray,
               drive: np.ndarray, gyro_fine: np.ndarray, inp: _Inputs) -> np.ndarray:
    """(W·L,) encoder-angle residuals at ``log_theta = (ln J_r, ln b)``, with each
    window's start angle and speed projected out. Linear in the data arguments (the
    bootstrap feeds them noise alone)."""
    inertia, damping = math.exp(log_theta[0]), math.exp(log_theta[1])
    h, n = inp.physics_dt, inp.substeps
    keep = 1.0 - damping * h / inertia  # explicit Euler, as the Actuator's physics step
    forcing = (drive + damping * gyro_fine) * (h / inertia)
    speed = _first_order(forcing, keep)  # s[i+1], from s[0] = 0
    psi = np.concatenate([np.zeros((len(speed), 1)), np.cumsum(speed, axis=1) * h], axis=1)
    steps = drive.shape[1]
    free_speed = np.concatenate([[0.0], np.cumsum(keep ** np.arange(1, steps + 1)) * h])
    predicted = psi[:, ::n] - _integrated(gyro, inp.control_dt)
    basis = np.column_stack([np.ones(angle.shape[1]), free_speed[::n]])  # start angle, speed
    r = angle - predicted
    coef, *_ = np.linalg.lstsq(basis, r.T, rcond=None)
    return (r - (basis @ coef).T).ravel()


def _window_inputs(rows: np.ndarray, params: Params, roll_rate: np.ndarray,
                   usable: np.ndarray, window_s: float) -> tuple[_Inputs, list[str]]:
    notes: list[str] = []
    t = params.timing
    n, h, dt = t.substeps, t.physics_dt, t.control_dt
    length = max(3, round(window_s / dt))
    actuator = Actuator(params)
    law = actuator.laws[0]
    duty = np.nan_to_num(np.clip(np.column_stack([rows["duty_rw"], rows["duty_wheel"]]),
                                 -1.0, 1.0), nan=0.0)
    segments = contiguous_segments(rows["t_us"], t.control_dt_us, rows["seq"])
    filtered = filter_history(duty, segments, actuator)[:, 0]
    volts = np.asarray(rows["battery_v"], dtype=float)
    if np.all(np.isfinite(volts)):
        supply_noise = supply_reading_noise(volts)
    else:
        notes.append(f"supply {params.motor_rw.supply_voltage:g} V (the log has no "
                     "finite battery_v)")
        volts = np.full(len(rows), params.motor_rw.supply_voltage)
        supply_noise = 0.0
    supply = np.repeat(volts, n)
    per_volt = law.gain * np.clip(filtered, -1.0, 1.0)
    drive = supply * per_volt
    counts = np.asarray(rows["enc_rw"], dtype=float)
    angle = counts * (2.0 * math.pi / params.encoders.rw_counts_per_rev)
    ok = usable & np.isfinite(angle) & np.isfinite(roll_rate) & np.isfinite(
        rows["duty_rw"]) & np.isfinite(rows["duty_wheel"])
    if "imu_gx" in rows.dtype.names:
        gx = np.asarray(rows["imu_gx"], dtype=float)
        saturated = (gx >= INT16_MAX) | (gx <= INT16_MIN)
        ok &= ~saturated
    speed = np.gradient(np.nan_to_num(angle), dt) if len(rows) > 1 else np.zeros(len(rows))
    electrical = law.gain * (supply * np.clip(filtered, -1.0, 1.0)
                             - law.emf * np.repeat(speed, n))
    clipped = np.abs(electrical).reshape(len(rows), n).max(axis=1) >= CLIP_MARGIN * law.limit
    cutoff = params.motor_rw.lpf_cutoff
    settle = math.ceil(SETTLE_TIME_CONSTANTS / (cutoff * dt)) if cutoff > 0 else 0
    starts = []
    n_clipped = 0
    for seg in segments:
        for s in range(seg.start + settle, seg.stop - length + 1, length):
            if not ok[s : s + length].all():
                continue
            if clipped[s : s + length].any():
                n_clipped += 1
                continue
            starts.append(s)
    if n_clipped:
        notes.append(f"{n_clipped} windows left out where the electrical torque reaches "
                     f"{CLIP_MARGIN:.0%} of the {law.limit:g} N m limit")
    if len(starts) < MIN_WINDOWS:
        raise BalanceError(f"only {len(starts)} usable windows of {window_s:g} s for the "
                           f"reaction wheel's balance (need {MIN_WINDOWS})")
    st = np.asarray(starts, dtype=np.int64)
    rows_of = st[:, None] + np.arange(length)[None, :]
    fine_of = st[:, None] * n + np.arange((length - 1) * n)[None, :]
    gyro = roll_rate[rows_of]
    return _Inputs(angle[rows_of] - angle[st][:, None], gyro, drive[fine_of],
                   _between_rows(gyro, n), per_volt[fine_of], supply_noise, st, n, h,
                   dt), notes


def supply_reading_noise(volts: np.ndarray) -> float:
    """White noise of a logged supply voltage [V], from its successive differences.

    The battery's own voltage moves slowly next to the 10 ms rows, so the difference of
    neighbouring readings is the reading's noise twice over: σ = MAD(Δv) · 1.4826 / √2
    (the median absolute deviation, robust to the few real steps under load). A reading
    quantized coarser than its noise gives 0 here; its rounding is then below the
    quantization the encoder leaves.
    """
    diff = np.diff(np.asarray(volts, dtype=float))
    if len(diff) < 2:
        return 0.0
    mad = float(np.median(np.abs(diff - np.median(diff))))
    return 1.4826 * mad / math.sqrt(2.0)


def roll_rate(rows: np.ndarray, params: Params, calibration: Calibration | None
              ) -> tuple[np.ndarray, str]:
    """The body's rate about x [rad/s] for :func:`fit_wheel`, and where it came from.

    The raw gyro counts when the log has them (``imu_gx``, ``imu_gy``, ``imu_gz``:
    :func:`telemetry.replay.rebuild.gyro_body_rates`, minus the calibration's zero-rate
    offset when there is one), else the logged ``est_roll_rate`` (a filter's estimate:
    smoother than the gyro, and possibly lagging it), else the log's true rate.
    """
    from telemetry.replay.rebuild import gyro_body_rates

    names = rows.dtype.names or ()
    raw = [f"imu_g{a}" for a in "xyz"]
    if all(c in names for c in raw) and np.isfinite(
            np.column_stack([rows[c] for c in raw]).astype(float)).any():
        rate = gyro_body_rates(rows, params)[:, 0]
        if calibration is not None:
            return rate - float(calibration.gyro_offset[0]), "the gyro (less its offset)"
        return rate, "the gyro"
    for col, source in (("est_roll_rate", "the logged roll-rate estimate"),
                        ("true_roll_rate", "the log's true roll rate")):
        if col in names and np.isfinite(rows[col]).any():
            return np.asarray(rows[col], dtype=float), source
    raise BalanceError("the reaction wheel's balance needs the body's roll rate: the log "
                       "has no gyro counts, est_roll_rate or true_roll_rate")


def fit_wheel(rows: np.ndarray, params: Params, roll_rate: np.ndarray, *,
              usable: np.ndarray | None = None, window_s: float = WINDOW_S,
              draws: int = BOOTSTRAP_DRAWS, seed: int = 0) -> WheelBalance:
    """J_r and B_vr from ``rows`` by the reaction wheel's momentum balance.

    Parameters
    ----------
    rows
        Run-log table with ``t_us``, ``seq``, ``enc_rw`` (counts), ``duty_rw``,
        ``duty_wheel`` and ``battery_v`` (NaN: the nominal supply).
    params
        The twin's parameters with the log's sensor facts (encoder resolution, gyro
        noise and scale tolerance); the motor constants are taken as known, J_r and
        B_vr are the starting point.
    roll_rate
        (n,) body rate about x [rad/s]: the gyro, its zero-rate offset removed as well
        as known (what is left costs nothing: module docstring).
    usable
        (n,) rows a window may hold (e.g. False from the fall on); default all.
    window_s
        Window length [s].
    draws, seed
        Bootstrap draws and their generator's seed.

    Raises
    ------
    BalanceError
        A backlash gearbox, or fewer than :data:`MIN_WINDOWS` usable windows.
    """
    from scipy.optimize import least_squares

    if params.actuation.backlash_rw_deg > 0.0:
        raise BalanceError("the reaction wheel's momentum balance needs a rigid gearbox "
                           f"(actuation.backlash_rw_deg = {params.actuation.backlash_rw_deg:g})")
    usable = np.ones(len(rows), dtype=bool) if usable is None else np.asarray(usable, bool)
    inp, notes = _window_inputs(rows, params, np.asarray(roll_rate, dtype=float), usable,
                                window_s)
    law = Actuator(params).laws[0]
    emf_damping = law.gain * law.emf
    x0 = np.log([params.robot.rw_inertia, emf_damping + params.motor_rw.viscous_friction])

    def residuals(x: np.ndarray) -> np.ndarray:
        return _residuals(x, inp.angle, inp.gyro, inp.drive, inp.gyro_fine, inp)

    sol = least_squares(residuals, x0, diff_step=1e-5, x_scale=1.0)
    jac = sol.jac
    step = np.linalg.pinv(jac)  # one linearized least-squares step per data perturbation
    x = sol.x
    cov_x = _bootstrap_cov(x, inp, params, step, draws, seed)
    if inp.supply_noise > 0:
        cov_x = cov_x + _supply_cov(x, inp, step, draws, seed)
    tol = params.imu.gyro_scale_tolerance
    if tol > 0:  # the gyro's scale error: uniform ± tol, its effect is linear in it
        zero = np.zeros_like(inp.drive)
        shift = step @ _residuals(x, np.zeros_like(inp.angle), tol * inp.gyro, zero,
                                  tol * inp.gyro_fine, inp)
        cov_x = cov_x + np.outer(shift, shift) / 3.0
    inertia, damping = float(np.exp(x[0])), float(np.exp(x[1]))
    # (ln J, ln b) -> (J, B_vr = b - Kt Ke / R)
    to_si = np.diag([inertia, damping])
    cov = to_si @ cov_x @ to_si
    q = 2.0 * math.pi / params.encoders.rw_counts_per_rev
    length = inp.angle.shape[1]
    condition = fit_stats.identifiability(jac).condition_number
    notes.insert(0, f"{len(inp.starts)} windows of {length * inp.control_dt:g} s")
    return WheelBalance(inertia, damping - emf_damping, cov, params.robot.rw_inertia,
                        params.motor_rw.viscous_friction, len(inp.starts),
                        len(inp.starts) * length * inp.control_dt,
                        float(np.sqrt(np.mean(sol.fun ** 2))), q / math.sqrt(12.0), notes,
                        condition)


def _supply_cov(x: np.ndarray, inp: _Inputs, step: np.ndarray, draws: int, seed: int
                ) -> np.ndarray:
    """Covariance of (ln J_r, ln b) from the supply reading's noise: each draw adds
    white noise of :attr:`_Inputs.supply_noise` to every row's reading (held over the
    row's physics steps, as the drive holds it). Its own generator (a child of
    ``seed``), so the other draws are unchanged.

    The drive enters :func:`_residuals` linearly and alike in every window, so its
    effect is the ((L-1)·n, L) matrix read off :func:`_residuals` at unit drives; a
    volt on row i of window w then moves that window's residuals by the rows of i's
    physics steps weighted by the window's drive per volt. One product per window
    instead of integrating every draw at the physics step (equal to that up to
    rounding), and no array of draws times physics steps.
    """
    rng = np.random.default_rng([seed, 1])
    w, length = inp.angle.shape
    n, fine = inp.substeps, inp.drive.shape[1]
    volts = rng.normal(0.0, inp.supply_noise, (draws * w, length - 1))
    none = np.zeros((fine, length))
    of_drive = _residuals(x, none, none, np.eye(fine), np.zeros((fine, fine)),
                          inp).reshape(length - 1, n, length)
    per_volt = np.einsum("wik,ikl->wil", inp.drive_per_volt.reshape(w, length - 1, n),
                         of_drive)  # (W, L-1, L): a volt on each row, each window
    r = np.matmul(volts.reshape(draws, w, 1, length - 1), per_volt)  # (draws, W, 1, L)
    shifts = r.reshape(draws, -1) @ step.T
    return np.cov(shifts, rowvar=False)


def _bootstrap_cov(x: np.ndarray, inp: _Inputs, params: Params, step: np.ndarray,
                   draws: int, seed: int) -> np.ndarray:
    """Covariance of (ln J_r, ln b) from redrawn quantization and gyro noise.

    A draw's data enter :func:`_residuals` linearly and alike in every window (no drive,
    the same start angle and speed projected out), so a window's residuals are
    ``angle @ A + gyro @ G`` with (L, L) matrices read off :func:`_residuals` at unit
    inputs: two small products per draw instead of integrating each draw at the physics
    step. (Equal to evaluating each draw by :func:`_residuals` up to rounding.)
    """
    rng = np.random.default_rng(seed)
    q = 2.0 * math.pi / params.encoders.rw_counts_per_rev
    sigma = params.imu.gyro_noise_sigma
    fitted = inp.angle - _residuals(x, inp.angle, inp.gyro, inp.drive, inp.gyro_fine,
                                    inp).reshape(inp.angle.shape)
    w, length = inp.angle.shape
    unit, none = np.eye(length), np.zeros((length, length))
    zero = np.zeros((length, inp.drive.shape[1]))
    of_angle = _residuals(x, unit, none, zero, zero, inp).reshape(length, length)
    of_gyro = _residuals(x, none, unit, zero, _between_rows(unit, inp.substeps),
                         inp).reshape(length, length)
    shifts = np.empty((draws, 2))
    for d in range(draws):
        phase = rng.uniform(0.0, 1.0, (w, 1))
        quantized = np.floor(fitted / q + phase) * q - fitted
        noise = rng.normal(0.0, sigma, (w, length)) if sigma > 0 else np.zeros((w, length))
        shifts[d] = step @ (quantized @ of_angle + noise @ of_gyro).ravel()
    return np.cov(shifts, rowvar=False)
