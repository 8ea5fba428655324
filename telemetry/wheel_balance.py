"""Travel-wheel friction B_w from the pitch-plane momentum balance of wheel and body.

The travel wheel touches the ground, so its own spin balance holds the unknown ground
force. The θw row of the Lagrangian model (:class:`twin.model.UnicycleDynamics`, the
paper's eq. 13, generalized force τw on θw) has none. With θw the wheel's absolute angle
[rad], ψ the pitch [rad] and τw the wheel's net joint torque [N m]::

    d/dt [ A θ̇w + R β cos ψ ψ̇ ] = τw                                               (1)

    A = J_w + M R²  [kg m²]  wheel spin plus the whole robot (mass M) rolling
    β = Σ m_i ℓ_i   [kg m]   first moment of body and reaction wheel about the axle
    R = robot.wheel_radius [m]

(no gravity term: the potential does not depend on θw; the bracket is the momentum
conjugate to θw). The motor law is :class:`twin.motor.MotorLaw` (eqs. 15-16), at the
duty :meth:`twin.motor.Actuator.held_duty_response` gives for each physics step and at
the motor speed ω = θ̇w − ψ̇ (the encoder's, relative to the body)::

    τw = g V clip(u, ±1) − b ω,   g = Kt/R_a [N m/V],   b = g Ke + B_w [N m s/rad]    (2)

(:func:`windows` leaves out any window where the electrical torque could reach the
gearbox limit). With m = 1 + k, k = R β / A, and small pitch (cos ψ = 1: |ψ| stays below
a few degrees while balancing), z = θ̇w + k ψ̇ obeys one linear equation per window::

    A ż = F − b (z − m ψ̇),   F = g V clip(u),   ∫ z dt = θrel + m ∫ψ̇ dt           (3)

θrel being the encoder angle and ψ̇ the gyro's y rate (minus the log's calibration
offset). It is the reaction wheel's output-error model (``J_r d/dt(ω_rel + ω_bx) = τ``)
with the body rate scaled by m. (3) is stepped at the physics step as the twin's
:class:`~twin.motor.Actuator` applies torque (explicit Euler on the back-EMF: the motor law
sees the speed at each step's start; semi-implicit position update as PyBullet), and its
∫z compared per window with the encoder angle plus m times the integrated gyro rate;
each window's initial angle and initial z are nuisances, projected out.

Why it works: at low frequency the wheel's torque is ~0, so ω = F / b: b is the DC motor
balance, and A and m only shape the response faster than A/b (~40 ms). A gyro bias
cancels (it enters both sides of (3) alike), and a gyro scale error is absorbed by m.

Free parameters (``body``): ``"k"`` (default) fits ln b and m with A held at Table I (A
is weakly identified by 100 Hz quantized data; its build spread, :data:`MASS_SPREAD`, is
propagated into the standard error through the fit's sensitivity); ``"both"`` fits ln A
too, assuming no body parameter. Only the motor constants (g, Ke) and R are assumed.
B_w = b − g Ke.

Windows the balance cannot explain (a push or a bump is an external force on the robot,
which (1) leaves out) are left out: after a fit with only b free (the body at Table I),
and after each refit, a window whose residual RMS exceeds :data:`REJECT_MEDIAN_RMS` times
the median window's is dropped.

Standard error: a parametric requantization bootstrap. The encoder's rounding is the
error that dominates (``python -m telemetry.wheel_balance_coverage --counts 1000000``
runs the same robots with finer encoders; the error of B_w then nearly vanishes, so
what (3) leaves out costs little): each replicate re-rounds the fitted wheel angle to
the encoder's counts with a random phase per window, and the linearized fit maps the
new rounding errors to parameter changes (their SD is the standard error). The
interval uses the normal quantile. Measured
(``python -m telemetry.wheel_balance_coverage``): the error of B_w is 1.4-3.4 % RMS,
but the intervals cover the truth in only 65-93 % of the logs
depending on the set of runs (runs 0-29: 90 % / 93 % nominal / changed; runs 30-49:
65 % / 75 %). Two kinds of misses: logs where the screening left no window out (a
push's window stayed in and pulled b down; 6 of the 12 held-out misses), and positive
errors a few standard errors large, from a bias the bootstrap does not see: about +1 %
of B_w on the firmware logs, smaller with finer encoders (``--counts``), presumably
because the closed loop feeds the rounded counts back into the duty (the input is then
correlated with the rounding, which the bootstrap holds fixed). Measured, not corrected.

What the pitch-plane model leaves out (roll and yaw, the convex rim's rolling radius
(R − r) cos φ + r, the gyro y axis read as the pitch rate) is inside the finer-encoder
figure of ``python -m telemetry.wheel_balance_coverage --counts 1000000``.
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass
from typing import TYPE_CHECKING, Literal

import numpy as np

from telemetry.replay.align import contiguous_segments
from twin.imu import INT16_MAX, INT16_MIN
from twin.motor import Actuator, MotorLaw
from twin.params import Params

if TYPE_CHECKING:
    from telemetry.replay.logs import ReplayLog

Body = Literal["k", "both"]

MIN_WINDOWS = 6
"""Fewest windows a fit accepts."""
REJECT_MEDIAN_RMS = 2.0
"""A window whose residual RMS exceeds this many times the median window's is left out."""
BOOTSTRAP_REPLICATES = 400
"""Replicates of the requantization bootstrap."""


def mass_spread() -> float:
    """Half-width of the uniform relative build spread of masses and wheel inertia
    (``telemetry.replay.firmware_example.BUILD_SPREAD``: parts, glue, cables)."""
    from telemetry.replay.firmware_example import BUILD_SPREAD

    return max(BUILD_SPREAD[n] for n in ("robot.wheel_mass", "robot.body_mass",
                                         "robot.rw_mass", "robot.wheel_inertia"))


MASS_SPREAD = mass_spread()


class WheelBalanceError(ValueError):
    """The log cannot give a fit (missing columns, too few usable windows)."""


@dataclass(frozen=True)
class WheelData:
    """One log's signals for the balance, per control row and per physics step."""

    params: Params
    law: MotorLaw
    """The travel wheel's motor law."""
    force: np.ndarray
    """F = g V clip(u) at each physics step [N m] (rows × substeps)."""
    rate: np.ndarray
    """Gyro y rate minus its calibration offset, per row [rad/s]."""
    rate_steps: np.ndarray
    """:attr:`rate` linearly interpolated to the physics steps [rad/s]."""
    angle: np.ndarray
    """Travel-wheel encoder angle relative to the body, per row [rad]."""
    duty: np.ndarray
    """Duty the motor law sees at each physics step (before its clipping)."""
    voltage: np.ndarray
    """Battery voltage per row [V]."""
    segments: list[tuple[int, int]]
    """Runs of rows at the control period, [start, stop)."""
    saturated: np.ndarray
    """Rows where a gyro axis reads its full-scale limit (the rate is not known)."""

    @property
    def count(self) -> float:
        """One encoder count [rad]."""
        return 2.0 * math.pi / self.params.encoders.wheel_counts_per_rev


def wheel_data(rows: np.ndarray, params: Params, gyro_offset_y: float = 0.0) -> WheelData:
    """The balance's signals from prepared rows (``telemetry.replay.api.prepare``).

    ``gyro_offset_y``: the calibration's zero-rate offset of the body's y rate [rad/s].
    """
    from telemetry.replay.rebuild import gyro_body_rates

    for c in ("enc_wheel", "imu_gx", "imu_gy", "imu_gz", "duty_rw", "duty_wheel",
              "battery_v"):
        if not np.all(np.isfinite(rows[c].astype(float))):
            raise WheelBalanceError(f"the wheel balance needs a finite {c} column")
    if params.actuation.backlash_wheel_deg > 0:
        raise WheelBalanceError("the wheel balance needs a rigid travel-wheel gearbox: with "
                                "backlash the encoder sits on a motor rotor eq. 1 does not "
                                "describe")
    sub = params.timing.substeps
    act = Actuator(params)
    law = act.laws[1]
    duty = act.held_duty_response(np.column_stack([rows["duty_rw"], rows["duty_wheel"]]))[:, 1]
    volt = np.asarray(rows["battery_v"], dtype=float)
    force = law.gain * np.repeat(volt, sub) * np.clip(duty, -1.0, 1.0)
    rate = gyro_body_rates(rows, params)[:, 1] - gyro_offset_y
    n = len(rows)
    rate_steps = np.interp(np.arange(n * sub) / sub, np.arange(n), rate)
    angle = (rows["enc_wheel"].astype(np.int64).astype(float) * 2.0 * math.pi
             / params.encoders.wheel_counts_per_rev)
    gyro = np.column_stack([rows[c] for c in ("imu_gx", "imu_gy", "imu_gz")])
    saturated = np.any((gyro >= INT16_MAX) | (gyro <= INT16_MIN), axis=1)
    return WheelData(params, law, force, rate, rate_steps, angle, duty, volt,
                     [(seg.start, seg.stop) for seg in contiguous_segments(
                         rows["t_us"], params.timing.control_dt_us, rows["seq"])],
                     saturated)


def windows(data: WheelData, window_s: float) -> list[tuple[int, int]]:
    """Windows of at least ``window_s`` [s] inside each segment, [start, stop) rows.

    Each segment is cut into as many equal windows as fit (the remainder spread over
    them); a window where the electrical torque could reach the gearbox limit (its bound
    g (V |u| + Ke |ω|), ω from the encoder's differences plus one count per period, not
    below the limit) or a gyro axis reads its full scale is left out.
    """
    dt = data.params.timing.control_dt
    sub = data.params.timing.substeps
    win = max(3, round(window_s / dt))
    law = data.law
    speed = np.abs(np.gradient(data.angle, dt)) + data.count / dt
    out = []
    for a, b in data.segments:
        count = (b - a) // win
        edges = [a + round(i * (b - a) / count) for i in range(count + 1)] if count else []
        for s, e in itertools.pairwise(edges):
            u = min(1.0, float(np.abs(data.duty[s * sub:e * sub]).max()))
            bound = law.gain * (data.voltage[s:e].max() * u + law.emf * speed[s:e].max())
            if bound < law.limit and not data.saturated[s:e].any():
                out.append((s, e))
    return out


def _window_model(x: np.ndarray, data: WheelData, s: int, e: int
                  ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """One window's measured ∫z (less the encoder angle), modelled ∫z and nuisance basis
    [rad] at its rows, for ``x = [ln A, ln b, m]``."""
    from scipy.signal import lfilter

    a_, b_, m = math.exp(x[0]), math.exp(x[1]), float(x[2])
    p = data.params
    sub, h, dt = p.timing.substeps, p.timing.physics_dt, p.timing.control_dt
    alpha = 1.0 - b_ * h / a_  # explicit Euler on the back-EMF, as the Actuator
    i0, i1 = s * sub, (e - 1) * sub
    inp = (data.force[i0:i1] + b_ * m * data.rate_steps[i0:i1]) * h / a_
    z_next = lfilter([1.0], [1.0, -alpha], inp)  # z_{i+1} = α z_i + inp_i, z_0 = 0
    model = np.concatenate([[0.0], np.cumsum(z_next) * h])[::sub]  # ψ_{i+1} = ψ_i + h z_{i+1}
    hom = np.concatenate([[0.0], np.cumsum(alpha ** np.arange(1, i1 - i0 + 1)) * h])[::sub]
    g = data.rate[s:e]
    body = m * np.concatenate([[0.0], np.cumsum(0.5 * (g[1:] + g[:-1]) * dt)])
    return body, model, np.column_stack([np.ones(e - s), hom])


def _project(basis: np.ndarray, v: np.ndarray) -> np.ndarray:
    """``v`` less its least-squares fit on ``basis``'s columns."""
    coef, *_ = np.linalg.lstsq(basis, v, rcond=None)
    return v - basis @ coef


def parameters(params: Params) -> np.ndarray:
    """``x = [ln A, ln b, m]`` of eq. 3 at ``params``' values (the fit's start)."""
    rb = params.robot
    law = MotorLaw(params.motor_wheel)
    a = rb.wheel_inertia + rb.total_mass * rb.wheel_radius ** 2
    beta = rb.body_mass * rb.body_com_height + rb.rw_mass * rb.rw_height
    return np.array([math.log(a), math.log(law.gain * law.emf + law.friction),
                     1.0 + rb.wheel_radius * beta / a])


def window_residuals(x: np.ndarray, data: WheelData, wins: list[tuple[int, int]]
                     ) -> list[np.ndarray]:
    """Per window: measured minus modelled ∫z of eq. 3 [rad], nuisances projected out;
    ``x = [ln A, ln b, m]`` (A [kg m²], b [N m s/rad], m [-])."""
    out = []
    for s, e in wins:
        body, model, basis = _window_model(x, data, s, e)
        out.append(_project(basis, data.angle[s:e] - data.angle[s] + body - model))
    return out


def _solve(data: WheelData, wins: list[tuple[int, int]], x0: np.ndarray,
           free: np.ndarray, robust: bool = False
           ) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """Least squares over the ``free`` entries of x (the others held at ``x0``);
    returns (x, jacobian over all three entries, residuals). ``robust``: Cauchy loss at
    the encoder's rounding RMS (one count / √12), so that a few windows of large
    residuals cannot pull the fit."""
    from scipy.optimize import least_squares

    def full(xf: np.ndarray) -> np.ndarray:
        x = x0.copy()
        x[free] = xf
        return x

    def fun(xf: np.ndarray) -> np.ndarray:
        return np.concatenate(window_residuals(full(xf), data, wins))

    if robust:
        sol = least_squares(fun, x0[free], diff_step=1e-6, loss="cauchy",
                            f_scale=data.count / math.sqrt(12.0))
    else:
        sol = least_squares(fun, x0[free], diff_step=1e-6)
    x = full(sol.x)
    return x, _jacobian(data, wins, x), sol.fun


def _jacobian(data: WheelData, wins: list[tuple[int, int]], x: np.ndarray) -> np.ndarray:
    """Central-difference jacobian of the stacked window residuals over all of x."""
    out = []
    for j in range(3):
        step = 1e-5 * max(1.0, abs(x[j]))
        up, down = x.copy(), x.copy()
        up[j] += step
        down[j] -= step
        out.append((np.concatenate(window_residuals(up, data, wins))
                    - np.concatenate(window_residuals(down, data, wins))) / (2 * step))
    return np.column_stack(out)


@dataclass(frozen=True)
class WheelFit:
    """The balance's fit of one log."""

    friction: float
    """B_w [N m s/rad]."""
    friction_se: float
    """Its standard error [N m s/rad] (module docstring: requantization bootstrap, plus
    A's build spread when A is held)."""
    rolling_inertia: float
    """A = J_w + M R² [kg m²] (Table I's when held)."""
    moment: float
    """β = (m − 1) A / R [kg m] (with a gyro scale error, m absorbs it)."""
    windows: int
    rejected: int
    """Windows left out as unexplained (:data:`REJECT_MEDIAN_RMS`)."""
    residual_rms: float
    """RMS residual angle [rad]."""
    sandwich_se: float
    """The cluster-robust (per window) sandwich standard error of B_w, for comparison
    [N m s/rad]."""

    def interval(self, level: float = 0.95) -> tuple[float, float]:
        """Two-sided normal interval of B_w [N m s/rad]."""
        from scipy.stats import norm

        q = float(norm.ppf(0.5 + level / 2.0))
        return self.friction - q * self.friction_se, self.friction + q * self.friction_se


def _screen(x: np.ndarray, data: WheelData, wins: list[tuple[int, int]]
            ) -> list[tuple[int, int]]:
    """The windows whose residual RMS is within :data:`REJECT_MEDIAN_RMS` medians."""
    rms = np.array([np.sqrt(np.mean(r ** 2)) for r in window_residuals(x, data, wins)])
    limit = REJECT_MEDIAN_RMS * float(np.median(rms))
    return [w for w, r in zip(wins, rms, strict=True) if r <= limit]


def requantization_se(data: WheelData, wins: list[tuple[int, int]], x: np.ndarray,
                      jac: np.ndarray, free: np.ndarray, rng: np.random.Generator,
                      replicates: int = BOOTSTRAP_REPLICATES) -> np.ndarray:
    """SD of the free parameters over requantized encoder angles (module docstring).

    The fitted wheel angle (encoder angle minus residual) is rounded anew to the counts
    with a random phase per window; the new rounding error, nuisances projected out,
    moves the free parameters by ``−pinv(J) P e`` (the linearized fit).
    """
    pinv = np.linalg.pinv(jac[:, free])
    fitted = [(s, e, data.angle[s:e] - r, _window_model(x, data, s, e)[2])
              for (s, e), r in zip(wins, window_residuals(x, data, wins), strict=True)]
    q = data.count
    moves = np.empty((replicates, int(free.sum())))
    for b in range(replicates):
        pe = []
        for _, _, angle, basis in fitted:
            err = q * np.floor(angle / q + rng.uniform()) - angle
            pe.append(_project(basis, err))
        moves[b] = -(pinv @ np.concatenate(pe))
    return moves.std(axis=0, ddof=1)


def fit_data(data: WheelData, window_s: float = 1.0, body: Body = "k",
             reject: bool = True, seed: int = 0) -> WheelFit:
    """Fit eq. 3 to ``data`` (:func:`wheel_data`); see :func:`fit_wheel_friction`."""
    if body not in ("k", "both"):
        raise WheelBalanceError(f"unknown body choice {body!r} (k or both)")
    wins = windows(data, window_s)
    n_all = len(wins)
    if n_all < MIN_WINDOWS:
        raise WheelBalanceError(f"only {n_all} usable windows of {window_s:g} s (at least "
                                f"{MIN_WINDOWS} needed)")
    rb = data.params.robot
    law = data.law
    x = parameters(data.params)
    if reject:  # screen with a robust fit of b alone (body at Table I): a push cannot pull it
        x = _solve(data, wins, x, np.array([False, True, False]), robust=True)[0]
        wins = _screen(x, data, wins)
    free = np.array([body == "both", True, True])
    while True:
        if len(wins) < MIN_WINDOWS:
            raise WheelBalanceError(
                f"only {len(wins)} usable windows of {window_s:g} s (at least "
                f"{MIN_WINDOWS} needed; {n_all - len(wins)} left out as unexplained)")
        x, jac, res = _solve(data, wins, x, free)
        keep = _screen(x, data, wins) if reject else wins
        if len(keep) == len(wins):
            break
        wins = keep
    jf = jac[:, free]
    bread = np.linalg.inv(jf.T @ jf)
    sd = requantization_se(data, wins, x, jac, free, np.random.default_rng(seed))
    var_b = sd[list(np.flatnonzero(free)).index(1)] ** 2
    meat = np.zeros((len(jf[0]), len(jf[0])))
    i = 0
    for s, e in wins:
        score = jf[i:i + e - s].T @ res[i:i + e - s]
        meat += np.outer(score, score)
        i += e - s
    sandwich = bread @ meat @ bread * len(wins) / (len(wins) - int(free.sum()))
    ib = list(np.flatnonzero(free)).index(1)
    var_sandwich = sandwich[ib, ib]
    if body == "k":  # A held: its build spread through the fit's sensitivity d x / d ln A
        sens = -(bread @ jf.T @ jac[:, 0])[ib]
        sd_ln_a = _ln_a_sd(data.params)
        var_b += (sens * sd_ln_a) ** 2
        var_sandwich += (sens * sd_ln_a) ** 2
    a_, b_, m = math.exp(x[0]), math.exp(x[1]), float(x[2])
    # B_w = b − g Ke, and d b / d ln b = b
    return WheelFit(friction=b_ - law.gain * law.emf, friction_se=b_ * math.sqrt(var_b),
                    rolling_inertia=a_, moment=(m - 1.0) * a_ / rb.wheel_radius,
                    windows=len(wins), rejected=n_all - len(wins),
                    residual_rms=float(np.sqrt(np.mean(res ** 2))),
                    sandwich_se=b_ * math.sqrt(var_sandwich))


def _ln_a_sd(params: Params) -> float:
    """SD of ln A over robots as built: each mass and J_w uniform within ±MASS_SPREAD."""
    rb = params.robot
    r2 = rb.wheel_radius ** 2
    parts = np.array([rb.wheel_inertia, rb.wheel_mass * r2, rb.body_mass * r2, rb.rw_mass * r2])
    share = parts / parts.sum()
    return float(MASS_SPREAD / math.sqrt(3.0) * np.sqrt(np.sum(share ** 2)))


def fit_wheel_friction(log: ReplayLog, params: Params | None = None, window_s: float = 1.0,
                       body: Body = "k", reject: bool = True, seed: int = 0) -> WheelFit:
    """B_w of a field log from the pitch-plane momentum balance (module docstring).

    The log is prepared as for the plant replay (``telemetry.replay.api.prepare``): its
    sensor facts applied to ``params`` (default Table I), missing columns rebuilt; the
    calibration's gyro offset is taken off the y rate. ``window_s``: window length [s];
    ``body``: ``"k"`` (A held at ``params``') or ``"both"`` (A fitted too); ``reject``:
    leave out unexplained windows; ``seed``: the bootstrap's random phases.

    Raises
    ------
    WheelBalanceError
        The log cannot be prepared, lacks a column, or has too few usable windows.
    """
    from telemetry.replay.api import ReplayError, prepare

    try:
        prep = prepare(log, params or Params(), "plant")
    except ReplayError as exc:
        raise WheelBalanceError(str(exc)) from None
    cal = prep.rebuilt.calibration
    offset = 0.0 if cal is None else float(cal.gyro_offset[1])
    return fit_data(wheel_data(prep.rows, prep.params, offset), window_s, body, reject, seed)
