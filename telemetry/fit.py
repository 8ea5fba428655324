"""Fit the twin's physical parameters to a log by least squares over plant-replay windows.

The residuals are the plant replay's k-step prediction errors (:mod:`telemetry.replay.plant`)
at every step of every window, each channel divided by the spread of its logged values
(so a rad/s channel and a rad channel weigh alike), stacked; scipy's
``least_squares`` (trust-region reflective, finite-difference Jacobian) moves the free
parameters, each scaled by its nominal value, within [0.2, 5] times nominal.

Uncertainty: windows are the independent units (errors inside one window are strongly
correlated, so treating every sample as independent would understate it), so the
standard errors are the cluster-robust sandwich over windows,

    cov = (JᵀJ)⁻¹ (Σ_w J_wᵀ r_w r_wᵀ J_w) (JᵀJ)⁻¹ · W / (W - 1),

with J the Jacobian at the optimum, r_w and J_w one window's residuals and rows. The
classical ``s² (JᵀJ)⁻¹`` is kept as ``stderr_iid`` for comparison.

Coupled parameters follow their source as everywhere else (:data:`twin.params.COUPLINGS`):
with ``robot.rw_inertia`` free and ``robot.body_rw_pitch_inertia`` not, J_br moves by
half of J_r's change, so the body link's own moment stays fixed (a heavier wheel plate,
not a lighter body). Freeing both fits J_br independently.

Fittable parameters (:func:`fittable`, ``telemetry fit --list``): the real, non-zero
physical parameters of the robot, both motors and the contact, as
:meth:`twin.params.Params.describe` lists them with unit and meaning.
"""

from __future__ import annotations

import difflib
import math
import time
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import TYPE_CHECKING, Any

import numpy as np

from telemetry.frontdoor import make_callable
from twin.params import COUPLINGS, ParameterError, ParameterInfo, Params

if TYPE_CHECKING:
    from telemetry.replay.logs import ReplayLog
    from twin.simulation import Simulation

DEFAULT_FREE: tuple[str, ...] = ("robot.rw_inertia", "motor_rw.viscous_friction")
"""Free parameters by default: the reaction wheel's inertia and its motor's friction."""
BOUNDS = (0.2, 5.0)
"""Allowed range of each free parameter, as a multiple of its nominal value."""


FITTABLE_SECTIONS: tuple[str, ...] = ("robot", "motor_rw", "motor_wheel", "contact")
"""Parameter sections whose values the plant replay's physics uses."""


class FitError(ValueError):
    """A fit that cannot run; the message is one line."""


def fittable(params: Params | None = None) -> list[ParameterInfo]:
    """The parameters a fit may free: real, non-zero (each is scaled by its nominal) and
    physical (:data:`FITTABLE_SECTIONS`; visual-only ones left out), with unit and
    meaning from :meth:`twin.params.Params.describe`."""
    out = []
    for info in (params or Params()).describe():
        v = info.value
        if info.name.partition(".")[0] not in FITTABLE_SECTIONS or isinstance(v, bool) \
                or not isinstance(v, float) or v == 0.0 or "visual only" in info.doc:
            continue
        out.append(info)
    return out


@dataclass(frozen=True)
class Estimate:
    """One fitted parameter [its own unit]."""

    name: str
    value: float
    stderr: float
    nominal: float
    stderr_iid: float

    def to_json(self) -> dict[str, float]:
        return {"value": self.value, "stderr": self.stderr, "nominal": self.nominal,
                "stderr_iid": self.stderr_iid}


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
    """Consistency warnings (:mod:`telemetry.replay.consistency`)."""

    def to_json(self) -> dict[str, Any]:
        """``{"params": {NAME: {"value", "stderr", "nominal"}}, ...}``."""
        return {
            "params": {e.name: e.to_json() for e in self.estimates},
            "cost_nominal": self.cost_nominal,
            "cost": self.cost,
            "windows": self.windows,
            "evaluations": self.evaluations,
            "wall_s": self.wall_s,
            "message": self.message,
            "notes": self.notes,
            "columns": self.columns,
            "warnings": self.warnings,
        }

    def to_toml(self) -> str:
        """A full parameter file (``twin.params.load_params`` reads it), estimates noted."""
        head = ["# Fitted by `telemetry fit` (least squares over plant-replay windows).",
                f"# {self.windows} windows, cost {self.cost_nominal:.4g} -> {self.cost:.4g}"]
        head += [f"# {e.name} = {e.value:.6g} +- {e.stderr:.2g} (nominal {e.nominal:.6g})"
                 for e in self.estimates]
        return "\n".join(head) + "\n\n" + self.params.to_toml()


def apply(base: Params, free: Sequence[str], values: np.ndarray) -> Params:
    """``base`` with the free parameters set (coupled ones follow, module docstring)."""
    return base.replace({name: float(v) for name, v in zip(free, values, strict=True)})


def fit(log: ReplayLog, params: Params | None = None, free: Sequence[str] = DEFAULT_FREE, *,
        windows: int = 12, horizon_ms: int = 100, max_nfev: int = 30,
        on_evaluation: Callable[[int], None] | None = None) -> FitResult:
    """Fit ``free`` parameters to ``log`` (module docstring).

    Parameters
    ----------
    log
        The log; its windows are chosen as in the plant replay.
    params
        Nominal parameters (the starting point and the fixed ones).
    free
        Dotted parameter names, e.g. ``motor_rw.torque_constant``.
    windows
        Number of windows, spread evenly over the log.
    horizon_ms
        Window length [ms].
    max_nfev
        Most residual evaluations of the optimizer (each finite-difference Jacobian
        takes one more per free parameter).
    on_evaluation
        Called with the count of residual evaluations after each one (a progress display).

    Raises
    ------
    FitError
        Unknown or non-numeric parameter, too few usable windows (the message says
        why), or a log the plant replay cannot use.

    The log is prepared as for the plant replay
    (:func:`telemetry.replay.api.prepare`): its sensor facts applied to ``params``,
    missing columns rebuilt from its raw measurements, its signals checked against each
    other; the notes say which columns were used and which rebuilt.
    """
    # Heavy imports here, so that ``telemetry --help`` and ``ports`` start fast.
    from scipy.optimize import least_squares

    from telemetry.replay import checks, plant
    from telemetry.replay.api import ReplayError, prepare
    from twin.simulation import Simulation

    try:
        prep = prepare(log, params or Params(), "plant")
    except ReplayError as exc:
        raise FitError(str(exc)) from None
    base = prep.params
    flat = base.flat()
    free = list(dict.fromkeys(free))
    if not free:
        raise FitError("no free parameters")
    allowed = {i.name for i in fittable(base)}
    for name in free:
        if name not in flat:
            close = difflib.get_close_matches(name, flat, n=3)
            hint = f"; did you mean {', '.join(close)}?" if close else \
                " (telemetry fit --list shows the fittable ones)"
            raise FitError(f"{name}: unknown parameter{hint}")
        if name not in allowed:
            raise FitError(f"{name}: not a fittable parameter (a real, non-zero physical "
                           "one; telemetry fit --list shows them)")
    nominal = np.array([flat[n] for n in free], dtype=float)
    steps = max(1, round(horizon_ms * 1000 / base.timing.control_dt_us))
    rows = prep.rows
    starts, _ = plant.window_starts(rows, base, steps, steps)
    x_ref, kind = plant.reference_states(rows, base)
    if not len(starts):
        raise FitError(checks.no_window_problem(rows, base, x_ref, steps, prep.rebuilt))
    if len(starts) < 3:
        raise FitError(f"only {len(starts)} usable windows of {horizon_ms} ms (need 3)")
    if len(starts) > windows:
        starts = starts[np.unique(np.linspace(0, len(starts) - 1, windows).round().astype(int))]
    scale = np.nanstd(x_ref, axis=0)
    scale[~(scale > 0)] = 1.0
    sims: dict[tuple[Any, ...], Simulation] = {}
    evaluations = 0

    def simulate(theta: np.ndarray) -> np.ndarray:
        nonlocal evaluations
        evaluations += 1
        try:
            p = apply(base, free, theta * nominal)  # validates, triangle inequality included
        except (ParameterError, ReplayError) as exc:
            raise FitError(f"parameters left the valid range: {exc}") from None
        key = (p.robot, p.contact, p.timing)
        if key not in sims:
            for old in sims.values():
                old.close()
            sims.clear()
            sims[key] = Simulation(p)
        pred = plant.predict_windows(rows, p, starts, steps, sim=sims[key])
        err = (pred.predicted[:, 1:] - pred.reference[:, 1:]) / scale
        if on_evaluation is not None:
            on_evaluation(evaluations)
        return np.nan_to_num(err, nan=1e3)  # a failed window is a large residual

    def residuals(theta: np.ndarray) -> np.ndarray:
        return simulate(theta).ravel()

    t0 = time.perf_counter()
    try:
        r0 = residuals(np.ones(len(free)))
        res = least_squares(residuals, np.ones(len(free)), bounds=BOUNDS, x_scale=1.0,
                            diff_step=1e-3, max_nfev=max_nfev, method="trf")
        theta = res.x
        jac = res.jac
        r = res.fun
    finally:
        for s in sims.values():
            s.close()
    wall = time.perf_counter() - t0
    n_w = len(starts)
    per_w = len(r) // n_w
    jtj_inv = np.linalg.pinv(jac.T @ jac)
    meat = np.zeros((len(free), len(free)))
    for w in range(n_w):
        sl = slice(w * per_w, (w + 1) * per_w)
        g = jac[sl].T @ r[sl]
        meat += np.outer(g, g)
    cov = jtj_inv @ meat @ jtj_inv * n_w / max(1, n_w - 1)
    dof = max(1, len(r) - len(free))
    cov_iid = jtj_inv * float(r @ r) / dof
    se = np.sqrt(np.clip(np.diag(cov), 0, None)) * nominal
    se_iid = np.sqrt(np.clip(np.diag(cov_iid), 0, None)) * nominal
    estimates = [Estimate(n, float(v), float(s), float(nom), float(si))
                 for n, v, s, nom, si in zip(free, theta * nominal, se, nominal, se_iid,
                                             strict=True)]
    notes = [*prep.notes, *(f"WARNING {w}" for w in prep.warnings),
             f"{n_w} windows of {horizon_ms} ms, scored on the logged {kind} state"]
    for source, (composite, share) in COUPLINGS.items():
        if source in free and composite not in free:
            notes.append(f"{composite} follows {source} by {share:g} of its change "
                         "(twin.params.COUPLINGS)")
    at_bound = [n for n, t in zip(free, theta, strict=True)
                if math.isclose(t, BOUNDS[0], rel_tol=1e-3) or math.isclose(t, BOUNDS[1],
                                                                              rel_tol=1e-3)]
    if at_bound:
        notes.append("at a bound (estimate not trustworthy): " + ", ".join(at_bound))
    fitted = apply(base, free, theta * nominal)
    return FitResult(estimates, fitted, 0.5 * float(r0 @ r0), float(res.cost), n_w,
                     evaluations, wall, str(res.message), notes,
                     prep.rebuilt.columns_json("plant"), prep.warnings)


make_callable(__name__)  # telemetry.fit(...) is telemetry.api.fit (telemetry/frontdoor.py)
