"""Plant replay: k-step-ahead prediction of the logged motion from the logged duties.

The robot is open-loop unstable (a pole near +4.5 1/s), so one long open-loop run of
the logged duties diverges whatever the twin's quality. Instead the twin is restarted
from the logged state at the start of every window and driven with the logged duties;
its state after h control periods is compared with the logged state h periods later
(docs/paper-check.md, "Replaying an unstable plant").

Per window:

* the PyBullet twin starts as a closed-loop run starts (:class:`twin.loop.ClosedLoop`):
  the world as built (:meth:`twin.simulation.Simulation.restore_built`: the contact
  settled at rest), then :meth:`~twin.simulation.Simulation.reset` to the logged state
  (the true state when the log has it, else the one rebuilt from the measurements),
  with rolling without slip;
* each logged duty, clipped to [-1, 1] as the loop's actuator chain clips it, is held for
  its control period (zero-order hold) and drives the twin's actuator
  (:class:`twin.motor.Actuator`: the eq. 1 low-pass, the motor law and the gearbox) at
  every physics step, exactly as in the closed loop, at the nominal supply voltage;
* the low-passes start from the value they have at that instant when run over every
  logged duty since the start of the contiguous segment, from 0 (which is how the twin
  starts them; a non-finite duty counts as 0). The reaction wheel's time constant is
  33 ms, so after ~0.2 s of log the start value no longer matters; a window at a
  segment's very start gets 0. Backlash rotors start centred on their joints, moving
  with them;
* an optional extra delay ``delay_us`` shifts the duties later at the physics rate
  (to replay with the estimated command-to-motion lag).

A window that starts where one of the twin's own runs started reproduces that run
(``tests/telemetry/test_replay_plant.py``).
"""

from __future__ import annotations

import math
from collections.abc import Callable
from dataclasses import dataclass

import numpy as np

from telemetry.replay.align import contiguous_segments
from twin import runlog
from twin.motor import Actuator
from twin.params import Params
from twin.simulation import BodyMotion, JointState, Simulation, SimulationError

HORIZONS_MS: tuple[int, ...] = (10, 50, 100, 200)
"""Prediction horizons [ms] (docs/paper-check.md, "Replaying an unstable plant")."""


@dataclass(frozen=True)
class PlantPrediction:
    """Every window's predicted trajectory and the logged one it predicts.

    Attributes
    ----------
    starts
        Row index of each window's start, (W,).
    predicted
        Twin state after 0..H control periods, (W, H + 1, 6), ``STATE_NAMES`` order;
        NaN after a window's simulation failed.
    reference
        Logged state at the same rows, (W, H + 1, 6).
    reference_kind
        ``"true"``, ``"smoothed"``, ``"measured"`` or ``"est"``: which state the twin
        starts from and is scored on.
    torques
        Mean twin motor torques over each period [N m], (W, H, 2).
    skipped
        Windows that could not be formed, by reason (e.g. ``gap``).
    wall_s
        Wall time spent simulating [s].
    omega_body
        Twin body angular velocity in the body frame [rad/s], (W, H + 1, 3), at the same
        instants as ``predicted`` (what its gyro would read; :mod:`.sensorcmp`).
    joint_angles
        Twin joint angles (reaction wheel, travel wheel relative to the body) [rad],
        (W, H + 1, 2) (what its encoders would count).
    """

    starts: np.ndarray
    predicted: np.ndarray
    reference: np.ndarray
    reference_kind: str
    torques: np.ndarray
    skipped: dict[str, int]
    wall_s: float
    control_dt_us: int
    omega_body: np.ndarray | None = None
    joint_angles: np.ndarray | None = None

    @property
    def simulated_s(self) -> float:
        """Simulated seconds over all windows."""
        n = self.predicted.shape[0] * (self.predicted.shape[1] - 1)
        return n * self.control_dt_us * 1e-6


def reference_states(rows: np.ndarray, params: Params | None = None,
                     speed_baseline_rows: int = 1) -> tuple[np.ndarray, str]:
    """The logged state to restart from and score against, and its kind.

    ``"true"``: the log's true state (a twin-made log). Otherwise, with the encoder
    resolution known, ``"measured"``: the state rebuilt from the measurements with the
    least lag: wheel speeds from *central* differences of the raw encoder counts (the
    onboard speed filter lags ~16 ms, which would dominate any prediction error),
    rates and angles from the onboard estimate (gyro minus estimated bias; Kalman angle).
    A replay may look ahead, so the non-causal difference is fair. Without encoder
    resolution: ``"est"``, the onboard estimate as logged.

    ``speed_baseline_rows`` K: the wheel speeds are the count differences over ±K rows
    (K = 1: neighbours). A count is 2π/cpr of angle, so the speed's quantization noise
    falls as 1/K, at the price of averaging over ±K control periods (what a fit, whose
    windows start from these speeds, prefers: :mod:`telemetry.fit`).
    """
    true = runlog.states(rows, "true")
    if len(true) and np.all(np.isfinite(true)):
        return true, "true"
    est = runlog.states(rows, "est").astype(float)
    enc = getattr(params, "encoders", None) if params is not None else None
    if enc is None or len(rows) < 3:
        return est, "est"
    ts = params.timing.control_dt if params is not None else 0.01
    x = est.copy()
    idx = {s: i for i, s in enumerate(runlog.STATE_NAMES)}
    for col, cpr, name in (("enc_rw", enc.rw_counts_per_rev, "rw_speed"),
                           ("enc_wheel", enc.wheel_counts_per_rev, "wheel_speed")):
        c = rows[col].astype(np.int64).astype(float) * (2.0 * math.pi / cpr)
        v = np.gradient(c, ts)  # central inside, one-sided at the ends
        k = speed_baseline_rows
        if k > 1 and len(c) > 2 * k:
            v[k:-k] = (c[2 * k:] - c[:-2 * k]) / (2 * k * ts)
        if name == "wheel_speed":
            v = v + est[:, idx["pitch_rate"]]
        x[:, idx[name]] = v
    return x, "measured"


def filter_history(duty: np.ndarray, segments: list[slice], actuator: Actuator
                    ) -> np.ndarray:
    """The duty low-passes' output after every physics step of the log (module docstring):
    (len(duty) · substeps, 2), run from 0 in each contiguous segment."""
    out = np.zeros((len(duty) * actuator.substeps, 2))
    n = actuator.substeps
    for seg in segments:
        held = np.nan_to_num(duty[seg], nan=0.0, posinf=0.0, neginf=0.0)
        out[seg.start * n : seg.stop * n] = actuator.held_duty_response(held)
    return out


def window_starts(rows: np.ndarray, params: Params, steps: int, stride: int,
                  reference: tuple[np.ndarray, str] | None = None
                  ) -> tuple[np.ndarray, dict[str, int]]:
    """Window start rows: inside one contiguous segment, with finite states and duties.

    ``reference``: the (n, 6) states and their kind to use instead of
    :func:`reference_states` (e.g. the smoothed state, :mod:`telemetry.replay.reference`).
    """
    x, _ = reference if reference is not None else reference_states(rows, params)
    finite = np.all(np.isfinite(x), axis=1) & np.isfinite(rows["duty_rw"]) & np.isfinite(
        rows["duty_wheel"])
    starts: list[int] = []
    skipped = {"gap": 0, "non_finite": 0}
    for seg in contiguous_segments(rows["t_us"], params.timing.control_dt_us, rows["seq"]):
        n = seg.stop - seg.start
        if n <= steps:
            skipped["gap"] += 1
            continue
        for s in range(seg.start, seg.stop - steps, stride):
            if np.all(finite[s : s + steps + 1]):
                starts.append(s)
            else:
                skipped["non_finite"] += 1
    return np.asarray(starts, dtype=np.int64), skipped


def predict(rows: np.ndarray, params: Params, *, horizon_ms: int = max(HORIZONS_MS),
            stride: int | None = None, max_windows: int | None = None,
            delay_us: float = 0.0, sim: Simulation | None = None,
            reference: tuple[np.ndarray, str] | None = None,
            on_window: Callable[[int, int], None] | None = None) -> PlantPrediction:
    """Run the k-step-ahead plant replay (module docstring).

    Parameters
    ----------
    rows
        Run-log table.
    params
        The twin's parameters (the ones being tested).
    horizon_ms
        Longest horizon [ms]; windows are that long.
    stride
        Rows between window starts; default the window length (no overlap).
    max_windows
        Keep at most this many windows, evenly spread over the log.
    delay_us
        Extra command-to-motion delay applied to the logged duties [µs].
    sim
        A simulation built from ``params`` to reuse (it is reset per window).
    reference
        States (n, 6) and their kind to restart from and score against, instead of
        :func:`reference_states`.
    on_window
        Called with (windows done, windows in all) after each window (a progress bar).
    """
    dt_us = params.timing.control_dt_us
    steps = max(1, round(horizon_ms * 1000 / dt_us))
    stride = stride or steps
    starts, skipped = window_starts(rows, params, steps, stride, reference)
    if max_windows is not None and len(starts) > max_windows:
        pick = np.linspace(0, len(starts) - 1, max_windows).round().astype(int)
        skipped["thinned"] = len(starts) - max_windows
        starts = starts[np.unique(pick)]
    return predict_windows(rows, params, starts, steps, delay_us=delay_us, sim=sim,
                           skipped=skipped, reference=reference, on_window=on_window)


def predict_windows(rows: np.ndarray, params: Params, starts: np.ndarray, steps: int, *,
                    delay_us: float = 0.0, sim: Simulation | None = None,
                    skipped: dict[str, int] | None = None,
                    reference: tuple[np.ndarray, str] | None = None,
                    on_window: Callable[[int, int], None] | None = None) -> PlantPrediction:
    """Plant prediction of ``steps`` control periods from each row in ``starts``
    (``reference`` and ``on_window`` as in :func:`predict`)."""
    import time

    skipped = dict(skipped or {})
    dt_us = params.timing.control_dt_us
    x_ref, kind = reference if reference is not None else reference_states(rows, params)
    duty = np.clip(np.column_stack([rows["duty_rw"], rows["duty_wheel"]]), -1.0, 1.0)
    actuator = Actuator(params)
    n_sub = actuator.substeps
    segments = contiguous_segments(rows["t_us"], dt_us, rows["seq"])
    history = filter_history(duty, segments, actuator)
    segment_start = np.zeros(len(rows), dtype=np.int64)
    for seg in segments:
        segment_start[seg] = seg.start
    supply = params.motor_rw.supply_voltage
    own = sim is None
    sim = sim if sim is not None else Simulation(params)
    pred = np.full((len(starts), steps + 1, 6), np.nan)
    torques = np.full((len(starts), steps, 2), np.nan)
    ref = np.stack([x_ref[s : s + steps + 1] for s in starts]) if len(starts) else np.zeros(
        (0, steps + 1, 6))
    omega_b = np.full((len(starts), steps + 1, 3), np.nan)
    joints = np.full((len(starts), steps + 1, 2), np.nan)

    def sense(w: int, k: int, body: BodyMotion, joint_state: JointState) -> None:
        """What the twin's gyro and encoders read, from the reads the state is made of."""
        omega_b[w, k] = np.array(body.rotation).reshape(3, 3).T @ np.array(body.omega)
        joints[w, k] = actuator.motor_angles(joint_state)

    shift = delay_us / params.timing.physics_dt_us  # physics steps
    duty_rows = duty.tolist()  # Python floats: the physics-step loop indexes a list
    t0 = time.perf_counter()
    try:
        for w, s in enumerate(starts.tolist()):
            sim.restore_built()
            sim.reset(x_ref[s])
            # the delayed input is the held duties ceil(shift) physics steps later: the
            # filters start where they were after the input step before the window's first
            last = s * n_sub - 1 - math.ceil(shift)
            start_state = history[last] if last >= segment_start[s] * n_sub else (0.0, 0.0)
            at_start = sim.joint_state()
            actuator.reset(at_start, (float(start_state[0]), float(start_state[1])))
            pred[w, 0] = x_ref[s]
            sense(w, 0, sim.body_motion(), at_start)
            try:
                for k in range(steps):
                    sum_rw = sum_wheel = 0.0
                    for i in range(n_sub):
                        j = (k * n_sub + i) - shift  # physics step, delayed
                        kk = s + math.floor(j / n_sub) if shift else s + k
                        d_rw, d_wheel = duty_rows[max(kk, 0)]
                        tau_rw, tau_wheel = actuator.apply(sim, d_rw, d_wheel, supply)
                        sim.step()
                        sum_rw += tau_rw
                        sum_wheel += tau_wheel
                    torques[w, k] = (sum_rw / n_sub, sum_wheel / n_sub)
                    body, joint_state = sim.body_motion(), sim.joint_state()
                    pred[w, k + 1] = sim.true_state(body, joint_state)
                    sense(w, k + 1, body, joint_state)
            except SimulationError:
                skipped["sim_error"] = skipped.get("sim_error", 0) + 1
            if on_window is not None:
                on_window(w + 1, len(starts))
    finally:
        if own:
            sim.close()
    return PlantPrediction(starts, pred, ref, kind, torques, skipped,
                           time.perf_counter() - t0, dt_us, omega_b, joints)


def horizon_steps(horizons_ms: tuple[int, ...], control_dt_us: int) -> list[int]:
    """Control periods per horizon."""
    return [max(1, round(h * 1000 / control_dt_us)) for h in horizons_ms]


def prediction_errors(p: PlantPrediction, steps: int) -> tuple[np.ndarray, np.ndarray]:
    """``(error, increment)`` at ``steps`` ahead: twin - log, and the log's change, (W, 6)."""
    err = p.predicted[:, steps] - p.reference[:, steps]
    inc = p.reference[:, steps] - p.reference[:, 0]
    return err, inc
