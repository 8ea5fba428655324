"""Events in a log: where the robot fell, and where something pushed it.

Neither is logged by the twin's schema, and a field log seldom marks them, so both come
from the measurements:

* **Fall**: the first row where |roll| or |pitch| (the true state when logged, else the
  reference the replay uses: :func:`telemetry.replay.plant.reference_states`) is past
  ``params.run.fall_angle_deg``; its time and axis are reported. Rows from there on are
  not gated (the robot is on the floor, or about to be).
* **Disturbances** (pushes): a force the commanded duties do not explain. A log with raw
  IMU readings has the reference smoother's generalized disturbance forces d on φ, θw
  and ψ (:mod:`telemetry.replay.reference`, :mod:`telemetry.replay.axismodel`: random
  walks the smoother fits to whatever the model and the duties leave unexplained). A
  push is a burst of d a few control periods long; model error (a heavier wheel, more
  friction) moves d with the motion, over the robot's own time scale. So each d is
  measured from its running median over :data:`BASELINE_S` (over each smoothed segment)
  and scaled by the robust spread (1.4826 × median absolute deviation) of that
  difference over the log: :func:`disturbance_scores`. Rows where any of the three
  exceeds :data:`PUSH_Z` spreads are disturbed.

  A log without readings (a twin log with only the true state, a log that lacks the IMU
  columns) has no smoother; there the one-step residual of the body rates against the
  twin's linearized model discretized at the control period
  (:func:`twin.model.derived_model`, eqs. 23–29) stands in:
  ``r[k] = x[k+1] - (Φ x[k] + Γ u[k])``, with the duties clipped to ±1 and the reaction
  wheel's through the eq. 1 low-pass (without it, every large duty step of a release
  transient looks like a push), scaled by its robust spread over the log
  (:func:`rate_residuals`); rows where either rate's residual exceeds :data:`RATE_PUSH_Z`
  spreads and :data:`MIN_PUSH_STEP` are disturbed.

  Either way, disturbed rows less than :data:`MERGE_S` apart are one disturbance,
  reported at its onset: its first row at half its peak score (:func:`onset`). Model
  error and sensor noise set the spread, so a heavier wheel or more friction does not
  look like a push.

Replay then keeps windows that span a disturbance out of the gated metrics and reports
them on their own (:mod:`telemetry.replay.plantmode`).
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np
from scipy.ndimage import median_filter

from telemetry.replay.align import contiguous_segments
from telemetry.replay.plant import reference_states
from twin import runlog
from twin.params import Params

if TYPE_CHECKING:
    from telemetry.replay.reference import SmoothedReference

PUSH_Z = 18.0
"""A smoothed disturbance force's distance from its running median, in robust spreads,
above which a row is disturbed. From ``python -m telemetry.replay.calibrate -n 25``'s
calibration set (runs 0–24, nominal and changed robots, a 2–4 N push of 50 ms in each):
away from the pushes the largest score was 9.0, at the pushes the smallest 35.6; the
threshold is about their geometric mean (docs/replay.md, *Events*)."""
BASELINE_S = 0.5
"""Length of the running median a disturbance force is measured from [s]: ten times a
50 ms push, so a push (and the smoother's spread of it over a few periods) is less than
half the window and leaves the median alone; model error that follows the motion moves
it."""
RATE_PUSH_Z = 8.0
"""Without a smoother: the rate residual, in robust spreads, above which a row is
disturbed."""
MIN_PUSH_STEP = 0.02
"""... and at least this large [rad/s per control period]. A push of 0.05 N s at the
reaction wheel's height changes the roll rate by about 0.13 rad/s (that momentum times
L + d over the body's roll inertia about the contact, Table I), 0.025 rad/s per period
over 50 ms; the twin's own noise-free logs, where the robust spread is tiny, leave
residuals below 0.01 rad/s through a release from 5° with a 15 % heavier reaction wheel
(what a model error looks like)."""
MERGE_S = 0.2
"""Disturbed rows closer than this [s] belong to one disturbance."""
ONSET_FRACTION = 0.5
"""A disturbance is reported at the first of its rows whose score reaches this fraction
of its peak (its leading edge at half maximum): the smoother sees the whole log, so it
spreads a large push's force a few periods back, where a 30 N push already passes
:data:`PUSH_Z` 30 ms early; half its peak came 3–12 ms after the push's start in the
calibration logs of ``python -m telemetry.replay.calibrate -n 25``, 10 ms after the
30 N push of the shipped ``firmware-fall.csv``."""
MARGIN_ROWS = 1
"""Rows either side of a disturbed row that count as disturbed too (the residual of row k
spans rows k and k+1, and a push starts inside a control period)."""
SETTLE_ROWS = 3
"""Rows at each contiguous segment's start that are not tested (the first differences
there are one-sided, the onboard filter and the smoother, which starts each segment
from a vague prior, may still settle)."""

_RATES = tuple(runlog.STATE_NAMES.index(s) for s in ("roll_rate", "pitch_rate"))
_ANGLES = {s: runlog.STATE_NAMES.index(s) for s in ("roll", "pitch")}


@dataclass(frozen=True)
class Events:
    """What :func:`detect_events` found; times in seconds on the replay's time base."""

    fell_at_s: float | None = None
    fall_axis: str | None = None
    fall_row: int | None = None
    disturbances_s: list[float] = field(default_factory=list)
    disturbed: np.ndarray | None = None
    """Per row: inside a disturbance (with :data:`MARGIN_ROWS`)."""
    peak_scores: list[float] = field(default_factory=list)
    """Per disturbance: its largest score [robust spreads]."""
    quiet_peak_score: float | None = None
    """The largest score of the rows tested more than :data:`MERGE_S` from every
    disturbance [robust spreads]: how near the rest of the log came to the threshold."""

    def excluded(self, n: int) -> np.ndarray:
        """Per row of ``n``: disturbed or at/after the fall (not to be gated)."""
        out = np.zeros(n, dtype=bool) if self.disturbed is None else self.disturbed.copy()
        if self.fall_row is not None:
            out[self.fall_row:] = True
        return out

    def to_json(self) -> dict[str, Any]:
        return {"fell_at_s": self.fell_at_s, "fall_axis": self.fall_axis,
                "disturbances_s": list(self.disturbances_s),
                "peak_scores": list(self.peak_scores),
                "quiet_peak_score": self.quiet_peak_score}


def detect_fall(x: np.ndarray, params: Params) -> tuple[int, str] | None:
    """First row whose |roll| or |pitch| in ``x`` (n, 6) is past the fall angle, and the
    axis (the larger of the two there); None if it never is."""
    limit = math.radians(params.run.fall_angle_deg)
    angles = np.abs(np.column_stack([x[:, _ANGLES["roll"]], x[:, _ANGLES["pitch"]]]))
    over = np.flatnonzero(np.any(np.nan_to_num(angles) > limit, axis=1))
    if not len(over):
        return None
    k = int(over[0])
    return k, ("roll" if angles[k, 0] >= angles[k, 1] else "pitch")


def duty_at_period_starts(duty: np.ndarray, params: Params) -> np.ndarray:
    """The motor laws' filtered duty (N, 2) at the start of each control period, from rest:
    the twin's own actuator low-pass (:meth:`twin.motor.Actuator.held_duty_response`)."""
    from twin.motor import Actuator

    per_step = Actuator(params).held_duty_response(duty)
    n = params.timing.substeps
    return np.vstack([np.zeros((1, 2)), per_step[n - 1 :: n][:-1]])


def rate_residuals(x: np.ndarray, duty: np.ndarray, params: Params
                   ) -> tuple[np.ndarray, np.ndarray]:
    """One-step residuals of the roll and pitch rates against the linear model (module
    docstring): ``(z, size)``, each (n, 2): in robust spreads, and their absolute
    distance from the median [rad/s]; NaN where undefined."""
    from twin.controllers import discretize
    from twin.model import derived_model

    model = discretize(derived_model(params), params.timing.control_dt)
    z = np.full((len(x), 2), np.nan)
    size = np.full((len(x), 2), np.nan)
    if len(x) < 2:
        return z, size
    u = np.clip(np.nan_to_num(duty), -1.0, 1.0)
    # the reaction wheel motor sees its duty through the eq. 1 low-pass: over each
    # period, the mean of the filter's output at both ends
    filtered = duty_at_period_starts(u, params)[:, 0]
    u[:-1, 0] = 0.5 * (filtered[:-1] + filtered[1:])
    pred = x[:-1] @ model.Phi.T + u[:-1] @ model.Gamma.T
    r = (x[1:] - pred)[:, _RATES]
    for j in range(2):
        ok = np.isfinite(r[:, j])
        if ok.sum() < 10:
            continue
        med = np.median(r[ok, j])
        spread = 1.4826 * np.median(np.abs(r[ok, j] - med))
        size[:-1, j] = np.abs(r[:, j] - med)
        if spread > 0:
            z[:-1, j] = size[:-1, j] / spread
    return z, size


def disturbance_scores(smoothed: SmoothedReference, params: Params) -> np.ndarray:
    """The smoothed generalized disturbance forces (d on φ, θw, ψ) as scores (n, 3):
    each one's distance from its running median over :data:`BASELINE_S`, in robust
    spreads of that distance over the smoothed rows (less each segment's first
    :data:`SETTLE_ROWS` and its last; module docstring); NaN outside the smoothed
    segments.

    The median window is padded at each segment's ends with the end value. The smoother
    starts each segment from a vague prior, and its d can start far off and decay over
    a few periods (after a lost row, d on φ from −4 N m in one calibration log); that
    decay starts at the end value, so the padded median follows it and it is not called
    a push. Nor is a push that a lost row cuts into (the smoother restarts after the
    gap): 3 of the 25 held-out runs 50–74 of ``python -m telemetry.replay.calibrate``
    lost a row within the push, and their pushes were missed. Padding by reflection
    instead found two of those three, but called 0.10 disturbances per calibration log
    (runs 0–24) where there was none: the settling decays.
    """
    d = smoothed.disturbance
    width = 2 * (round(BASELINE_S / params.timing.control_dt) // 2) + 1  # odd, centred
    burst = np.full(d.shape, np.nan)
    tested = np.zeros(len(d), dtype=bool)
    for seg in smoothed.segments:
        burst[seg] = d[seg] - median_filter(d[seg], size=(width, 1), mode="nearest")
        tested[seg.start + SETTLE_ROWS:seg.stop - 1] = True
    z = np.full(d.shape, np.nan)
    for j in range(d.shape[1]):
        ok = tested & np.isfinite(burst[:, j])
        if ok.sum() < 10:
            continue
        med = np.median(burst[ok, j])
        spread = 1.4826 * np.median(np.abs(burst[ok, j] - med))
        if spread > 0:
            z[:, j] = np.abs(burst[:, j] - med) / spread
    return z


def onset(score: np.ndarray, first: int, last: int) -> int:
    """The row a disturbance spanning rows ``first..last`` is reported at: the first
    whose ``score`` (per row) is at least :data:`ONSET_FRACTION` of its peak there."""
    span = score[first:last + 1]
    return first + int(np.argmax(span >= ONSET_FRACTION * span.max()))


def detect_events(rows: np.ndarray, t_s: np.ndarray, params: Params,
                  smoothed: SmoothedReference | None = None) -> Events:
    """Fall and disturbances of a log (module docstring); ``t_s`` is each row's time.
    ``smoothed``: the log's smoothed reference (:func:`telemetry.replay.reference.smooth_reference`,
    or :func:`~telemetry.replay.reference.try_smooth`), whose disturbance forces find the
    pushes; None (a log without readings): the rate residual."""
    n = len(rows)
    if n == 0:
        return Events(disturbed=np.zeros(0, dtype=bool))
    x, _ = reference_states(rows, params)
    fall = detect_fall(x, params)
    end = fall[0] if fall is not None else n
    testable = np.zeros(n, dtype=bool)
    for seg in contiguous_segments(rows["t_us"], params.timing.control_dt_us, rows["seq"]):
        testable[seg.start + SETTLE_ROWS:seg.stop - 1] = True
    testable[max(0, end - 1):] = False
    if smoothed is not None:
        score, threshold = np.nan_to_num(disturbance_scores(smoothed, params)), PUSH_Z
    else:
        duty = np.column_stack([rows["duty_rw"], rows["duty_wheel"]]).astype(float)
        z, size = (np.nan_to_num(a) for a in rate_residuals(x, duty, params))
        score, threshold = np.where(size > MIN_PUSH_STEP, z, 0.0), RATE_PUSH_Z
    row_score = np.where(testable, score.max(axis=1), 0.0)
    hit = np.flatnonzero(row_score > threshold)
    disturbed = np.zeros(n, dtype=bool)
    for k in hit:
        disturbed[max(0, k - MARGIN_ROWS):k + 2 + MARGIN_ROWS] = True
    # disturbed rows closer than MERGE_S are one disturbance, reported at its onset
    clusters = [c for c in np.split(hit, np.flatnonzero(np.diff(t_s[hit]) > MERGE_S) + 1)
                if len(c)]
    over = np.where(row_score > threshold, row_score, 0.0)
    starts = [float(t_s[onset(over, int(c[0]), int(c[-1]))]) for c in clusters]
    peaks = [float(over[c[0]:c[-1] + 1].max()) for c in clusters]
    near = np.zeros(n, dtype=bool)  # within MERGE_S of a disturbance
    for c in clusters:
        near |= (t_s >= t_s[c[0]] - MERGE_S) & (t_s <= t_s[c[-1]] + MERGE_S)
    quiet = row_score[testable & ~near]
    quiet_peak = float(quiet.max()) if len(quiet) else None
    found = Events(None, None, None, starts, disturbed, peaks, quiet_peak)
    if fall is None:
        return found
    k, axis = fall
    return dataclasses.replace(found, fell_at_s=float(t_s[k]), fall_axis=axis, fall_row=k)


def describe(found: Events) -> str:
    """One line for the replay's notes."""
    fall = (f"fell at {found.fell_at_s:.2f} s ({found.fall_axis} past the fall angle)"
            if found.fell_at_s is not None else "no fall")
    pushes = ", ".join(f"{t:.2f}" for t in found.disturbances_s)
    return (f"events: {fall}; {len(found.disturbances_s)} disturbances"
            + (f" at {pushes} s" if pushes else ""))
