"""Time alignment: command-to-motion lag, MCU-to-host clock drift, one time base.

Lag
---
The reaction wheel obeys ``J_r (θ̈r + φ̈) = τ_r`` (its absolute spin axis is the roll
axis), with the motor torque of eq. 15 ``τ_r = G u_f - D θ̇r``, ``G = Kt V / R``,
``D = Kt Ke / R + B_v`` and ``u_f`` the duty after the eq. 1 low-pass. So the *motion
signal*

    m = d(θ̇r + φ̇)/dt + (D / J_r) θ̇r  ∝  u_f(t - lag)

is the command-explained wheel acceleration, and the lag is where the normalized
cross-correlation of ``m`` with the low-passed logged duty peaks. Both sides are
averaged over exactly the intervals the log's finite differences cover (a box over one
period for sampled true speeds, a triangle over two periods for encoder speeds), the
duty side is the twin's own motor-model input (:func:`twin_applied_duty`: the low-pass
stepped at the physics rate) held on a fine grid (:data:`FINE_US`), interpolated at each candidate
shift, and the peak is refined with a parabola through its three highest grid points:
sub-sample resolution although the control period is 10 ms. The lag is what remains
*beyond* the modelled low-pass: 0 for the twin, the computation and driver delay for a
robot.

Clock drift
-----------
The host receives each frame some latency after the MCU stamped it, and the latency is
never negative. Per bin of :data:`DRIFT_BIN_S` the smallest ``host - t_mcu`` is the
least-delayed frame; a Theil–Sen line through those minima (robust to bins where the
host stalled) gives ``host = offset + slope t_mcu``, and the drift is
``(1/slope - 1) 1e6`` ppm (positive: the MCU clock runs fast).
"""

from __future__ import annotations

import itertools
import math
from dataclasses import dataclass, field

import numpy as np

from twin.motor import Actuator
from twin.params import Params

FINE_US = 100
"""Fine grid step for the duty side of the cross-correlation [µs]."""
MAX_LAG_US = 100_000
"""Largest lag searched, either sign [µs]."""
DRIFT_BIN_S = 1.0
"""Bin length of the minimum-latency envelope [s]."""


@dataclass(frozen=True)
class Lag:
    """A command-to-motion lag estimate.

    Attributes
    ----------
    lag_us
        Lag beyond the modelled duty low-pass [µs]; NaN when not estimable.
    peak
        Normalized cross-correlation at the peak (1 is a perfect linear match).
    source
        Which logged signals gave the motion: ``"true"`` or ``"encoder"``.
    note
        Why the lag is NaN, or "".
    """

    lag_us: float
    peak: float
    source: str
    note: str = ""
    grid_us: np.ndarray = field(default_factory=lambda: np.zeros(0))
    corr: np.ndarray = field(default_factory=lambda: np.zeros(0))

    @property
    def lag_ms(self) -> float:
        return self.lag_us * 1e-3


@dataclass(frozen=True)
class Drift:
    """MCU-to-host clock relation ``host_s = offset_s + slope * t_mcu_s``.

    ``ppm`` is NaN when the log carries no host times or spans less than two bins.
    """

    ppm: float
    slope: float
    offset_s: float
    bins: int


NO_DRIFT = Drift(float("nan"), 1.0, 0.0, 0)


def twin_applied_duty(duty: np.ndarray, params: Params) -> np.ndarray:
    """The reaction wheel duty the twin's motor model applies at each physics step.

    The twin's actuator's own low-pass (:meth:`twin.motor.Actuator.held_duty_response`:
    eq. 1, ZOH at the physics step, output updated before it is applied) on the
    zero-order-held control duties, clipped to [-1, 1] as the loop clips them, from 0.
    Shape ``(len(duty) * substeps,)``.
    """
    clipped = np.clip(np.asarray(duty, dtype=float), -1.0, 1.0)
    both = np.column_stack([clipped, np.zeros_like(clipped)])
    return Actuator(params).held_duty_response(both)[:, 0]


def motion_signal(rows: np.ndarray, params: Params, *, encoder_cpr: int | None = None
                  ) -> tuple[np.ndarray, np.ndarray, int, str]:
    """The command-explained wheel acceleration ``m`` (module docstring).

    Returns ``(m, centre_us, kernel_periods, source)``: ``m[i]`` is an average over
    ``kernel_periods`` control periods centred at ``centre_us[i]`` (a box for 1, a
    triangle for 2).
    """
    t = rows["t_us"].astype(np.int64)
    ts = params.timing.control_dt
    jr = params.robot.rw_inertia
    ratio = params.motor_rw.damping / jr
    true_rw, true_rr = rows["true_rw_speed"], rows["true_roll_rate"]
    if np.all(np.isfinite(true_rw)) and np.all(np.isfinite(true_rr)):
        s = true_rw + true_rr
        # the motor model reads the joint speed at the start of each physics step: their
        # mean over a period sits (n - 1) / 2n of the way from t_k to t_{k+1}
        w = (params.timing.substeps - 1) / (2.0 * params.timing.substeps)
        m = np.diff(s) / ts + ratio * ((1.0 - w) * true_rw[:-1] + w * true_rw[1:])
        return m, 0.5 * (t[1:] + t[:-1]), 1, "true"
    if encoder_cpr is None:
        raise ValueError("no true state and no encoder resolution: lag not estimable")
    rad = 2.0 * math.pi / encoder_cpr
    v = np.diff(rows["enc_rw"].astype(np.int64)) * rad / ts  # mean over [t_{k-1}, t_k]
    rr = rows["est_roll_rate"]
    rr_mean = 0.5 * (rr[1:] + rr[:-1])
    s = v + rr_mean
    m = np.diff(s) / ts + ratio * 0.5 * (v[1:] + v[:-1])
    return m, t[1:-1].astype(float), 2, "encoder"


def estimate_lag(rows: np.ndarray, params: Params, *, encoder_cpr: int | None = None,
                 max_lag_us: int = MAX_LAG_US) -> Lag:
    """Command-to-motion lag by cross-correlation (module docstring).

    Rows must be contiguous (no seq gaps); the caller picks a contiguous segment.
    """
    if len(rows) < 20:
        return Lag(float("nan"), float("nan"), "", "fewer than 20 rows")
    try:
        m, centre, periods, source = motion_signal(rows, params, encoder_cpr=encoder_cpr)
    except ValueError as exc:
        return Lag(float("nan"), float("nan"), "", str(exc))
    dt_us = params.timing.control_dt_us
    n_fine = dt_us // FINE_US
    t0 = int(rows["t_us"][0])
    per_phys = max(1, params.timing.physics_dt_us // FINE_US)
    yf = np.repeat(twin_applied_duty(rows["duty_rw"], params), per_phys)
    # Box average over one period, applied once per period of the kernel.
    kern = np.ones(n_fine) / n_fine
    z = yf
    for _ in range(periods):
        z = np.convolve(z, kern, mode="full")[: len(yf)]
    # z[j] is the kernel average ending at fine time t0 + (j + 1) h; centred at
    # (j + 1) h - periods * Ts / 2.
    tz = t0 + (np.arange(len(z)) + 1) * FINE_US - periods * dt_us / 2.0
    lags = np.arange(-max_lag_us, max_lag_us + 1, FINE_US, dtype=float)
    ok = np.isfinite(m)
    m = m[ok] - np.mean(m[ok])
    centre = centre[ok]
    if not len(m) or np.std(m) == 0.0:
        return Lag(float("nan"), float("nan"), source, "no wheel motion")
    lo, hi = tz[0] + max_lag_us, tz[-1] - max_lag_us
    use = (centre - max_lag_us >= tz[0]) & (centre + max_lag_us <= tz[-1])
    if use.sum() < 10:
        use = (centre >= lo - max_lag_us) & (centre <= hi + max_lag_us)
    mc, cc = m[use], centre[use]
    corr = np.empty(len(lags))
    for i, lag in enumerate(lags):
        c = np.interp(cc - lag, tz, z)
        c = c - c.mean()
        den = np.linalg.norm(c) * np.linalg.norm(mc)
        corr[i] = float(c @ mc / den) if den > 0 else 0.0
    i = int(np.argmax(corr))
    lag = lags[i]
    if 0 < i < len(lags) - 1:
        y0, y1, y2 = corr[i - 1], corr[i], corr[i + 1]
        den = y0 - 2 * y1 + y2
        if den < 0:
            lag += 0.5 * (y0 - y2) / den * FINE_US
    return Lag(float(lag), float(corr[i]), source, "", lags, corr)


def estimate_drift(t_us: np.ndarray, host_s: np.ndarray | None,
                   bin_s: float = DRIFT_BIN_S) -> Drift:
    """MCU-to-host clock drift from host receive times (module docstring)."""
    if host_s is None or len(host_s) < 2:
        return NO_DRIFT
    t = np.asarray(t_us, dtype=float) * 1e-6
    host = np.asarray(host_s, dtype=float)
    h0 = host[0]
    lat = (host - h0) - t
    bins = np.floor((t - t[0]) / bin_s).astype(np.int64)
    keep_t, keep_h = [], []
    for b in np.unique(bins):
        sel = np.flatnonzero(bins == b)
        j = sel[np.argmin(lat[sel])]
        keep_t.append(t[j])
        keep_h.append(host[j] - h0)
    if len(keep_t) < 2:
        return Drift(float("nan"), 1.0, float(h0 + np.min(lat)), len(keep_t))
    from scipy import stats  # here: importing scipy.stats costs ~1 s at start-up

    res = stats.theilslopes(keep_h, keep_t)
    slope = float(res.slope)
    return Drift((1.0 / slope - 1.0) * 1e6, slope, float(h0 + res.intercept), len(keep_t))


MAX_STEP_PERIODS = 1.5
"""A time step of this many control periods or more ends a segment [-]."""


def contiguous_segments(t_us: np.ndarray, dt_us: int, seq: np.ndarray | None = None
                        ) -> list[slice]:
    """Runs of consecutive control steps, as slices.

    A segment ends where the time step is <= 0 (the clock stood or went back) or at
    least :data:`MAX_STEP_PERIODS` control periods (a lost row, or a step the loop
    skipped: either way a zero-order hold of one period no longer describes the duty),
    or where ``seq`` does not advance (a firmware restart or a repeated row).
    Timestamp jitter and single steps below that (an 11 ms step of a 10 ms loop) do not
    split a log, nor does a seq step above 1 at a regular time step: a firmware whose
    seq counts every frame, headers included, steps it by 2 after each header.
    """
    t = np.asarray(t_us, dtype=np.int64)
    if len(t) == 0:
        return []
    d = np.diff(t)
    good = (d > 0) & (d < MAX_STEP_PERIODS * dt_us)
    if seq is not None:
        good &= np.diff(np.asarray(seq, dtype=np.int64)) > 0
    cuts = np.flatnonzero(~good) + 1
    edges = [0, *cuts.tolist(), len(t)]
    return [slice(a, b) for a, b in itertools.pairwise(edges) if b > a]
